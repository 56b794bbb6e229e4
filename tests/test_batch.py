"""``paak batch`` on a local Ray instance (issue 13): outputs equal to ``paak place``, resume, failures, retries."""

import dataclasses
import json
import os

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from paak.batch import KILL_ONCE_ENV, BatchOptions, read_manifest, run_batch  # noqa: E402
from paak.cli import main  # noqa: E402
from paak.pipeline import DEMO_SCENE, RESOURCES  # noqa: E402

BEDROOM = RESOURCES / "rooms" / "bedroom.glb"
WALK = RESOURCES / "validation" / "clips" / "walk_short.npz"
SIT = RESOURCES / "clips" / "sit_down.npz"
KILLED = "demo-sit"  # the job whose first attempt kills its worker
SIX_JOBS = [
    {"id": "demo-walk", "scene": str(DEMO_SCENE), "clip": str(WALK), "seed": 1},
    {"id": KILLED, "scene": str(DEMO_SCENE), "clip": str(SIT), "seed": 2},
    {"id": "demo-walk-uniform", "scene": str(DEMO_SCENE), "clip": str(WALK), "method": "uniform", "seed": 3},
    {"id": "bedroom-sit", "scene": str(BEDROOM), "clip": str(SIT), "seed": 4},
    {"id": "bedroom-walk", "scene": str(BEDROOM), "clip": str(WALK), "seed": 5},
    {"id": "bedroom-sit-geometric", "scene": str(BEDROOM), "clip": str(SIT), "method": "geometric", "seed": 6},
]


def write_manifest(path, jobs):
    path.write_text("".join(json.dumps(job) + "\n" for job in jobs))
    return path


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance of 2 CPUs for the module (run_batch keeps an instance it did not start)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="WARNING")
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def six_jobs(local_ray, tmp_path_factory):
    """The 6-job batch over the demo room and the bedroom with 2 workers, one worker killed once, and among its
    jobs a corrupt scene and a missing clip; then the 6 placements by single ``paak place`` runs, two at a time on
    the same instance (one CPU each, as a job has)."""
    folder = tmp_path_factory.mktemp("batch")
    (folder / "corrupt.glb").write_bytes(b"not a scene at all")
    bad_jobs = [{"id": "corrupt", "scene": "corrupt.glb", "clip": str(WALK)},  # relative to the manifest
                {"id": "missing", "scene": str(BEDROOM), "clip": "nowhere.npz"}]
    manifest = write_manifest(folder / "jobs.jsonl", [*SIX_JOBS[:3], bad_jobs[0], *SIX_JOBS[3:], bad_jobs[1]])
    os.environ[KILL_ONCE_ENV] = KILLED
    try:
        summary = run_batch(read_manifest(manifest, "active", 0),
                            BatchOptions(out=folder / "out", workers=2, retries=2, show_progress=False))
    finally:
        del os.environ[KILL_ONCE_ENV]
    place = ray.remote(main).options(num_cpus=1)
    references = [place.remote(["place", job["scene"], job["clip"], "--seed", str(job["seed"]),
                                "--method", job.get("method", "active"),
                                "--json", str(folder / "reference" / f"{job['id']}.json")])
                  for job in SIX_JOBS]
    assert ray.get(references) == [0] * len(SIX_JOBS)
    return folder, manifest, summary


def without_timings(record):
    return {k: v for k, v in record.items() if k != "timings_s"}


def status_of(folder, job_id):
    return json.loads((folder / "out" / job_id / "status.json").read_text())


@pytest.mark.slow  # the six jobs and their six references: twelve placements on Ray (make test-all)
def test_six_jobs_equal_single_place_runs_with_their_seeds(six_jobs):
    folder, _, summary = six_jobs
    ok = {r.id: r for r in summary.results if r.ok}
    assert sorted(ok) == sorted(job["id"] for job in SIX_JOBS)
    for job in SIX_JOBS:
        out = folder / "out" / job["id"]
        assert sorted(p.name for p in out.iterdir()) == ["placement.json", "placement.npz", "populated.glb",
                                                         "status.json"]
        record = json.loads((out / "placement.json").read_text())
        reference = json.loads((folder / "reference" / f"{job['id']}.json").read_text())
        assert without_timings(record) == without_timings(reference), job["id"]
        placed = np.load(out / "placement.npz")
        assert placed["vertices"].dtype == np.float32 and len(placed["vertices"]) == len(record["frames"])
        status = status_of(folder, job["id"])
        assert status["status"] == "ok" and status["reason"] == "" and status["host"]
        assert {"placement", "outputs", "total"} <= set(status["timings_s"])
        assert status["metrics"] == {k: v for k, v in record["metrics"].items()}
        assert (out / "populated.glb").read_bytes()[:4] == b"glTF"
    lines = [json.loads(line) for line in (folder / "out" / "summary.jsonl").read_text().splitlines()]
    assert [line["id"] for line in lines] == [r.id for r in summary.results]
    assert [line["status"] for line in lines] == ["ok"] * 3 + ["failed"] + ["ok"] * 3 + ["failed"]


@pytest.mark.slow  # the six jobs and their six references: twelve placements on Ray (make test-all)
def test_a_worker_killed_mid_job_is_retried(six_jobs):
    folder, _, summary = six_jobs
    assert (folder / "out" / f".{KILLED}.killed").exists()  # its first attempt's worker was SIGKILLed
    assert next(r for r in summary.results if r.id == KILLED).ok


@pytest.mark.slow
def test_a_worker_killed_with_no_retries_left_fails_its_job_alone(local_ray, tmp_path, monkeypatch):
    jobs = [{"id": "killed", "scene": str(BEDROOM), "clip": str(WALK)},
            {"id": "missing", "scene": str(BEDROOM), "clip": "nowhere.npz"}]
    monkeypatch.setenv(KILL_ONCE_ENV, "killed")
    summary = run_batch(read_manifest(write_manifest(tmp_path / "jobs.jsonl", jobs), "active", 0),
                        BatchOptions(out=tmp_path / "out", workers=2, retries=0, show_progress=False))
    assert [(r.status, r.reason) for r in summary.results][0] == ("failed", "its worker died (after 1 attempt)")
    assert status_of(tmp_path, "killed")["reason"] == "its worker died (after 1 attempt)"
    assert status_of(tmp_path, "missing")["reason"].endswith("nowhere.npz: file not found")
    assert status_of(tmp_path, "killed")["bad_input"] is False and status_of(tmp_path, "missing")["bad_input"]
    # A rerun runs the job that failed for another reason than bad input (the kill hook fires once only), and
    # skips the one that failed on a clip still missing.
    again = run_batch(read_manifest(tmp_path / "jobs.jsonl", "active", 0),
                      BatchOptions(out=tmp_path / "out", workers=2, retries=0, show_progress=False))
    assert [r.id for r in again.ran] == ["killed"] and [r.status for r in again.results] == ["ok", "failed"]


@pytest.mark.slow  # the six jobs and their six references: twelve placements on Ray (make test-all)
def test_a_corrupt_scene_and_a_missing_clip_fail_their_jobs_alone_with_the_cli_errors(six_jobs, capsys):
    folder, _, summary = six_jobs
    assert [r.status for r in summary.results].count("failed") == 2
    for job_id, argv in (("corrupt", ["place", str(folder / "corrupt.glb"), str(WALK)]),
                         ("missing", ["place", str(BEDROOM), str(folder / "nowhere.npz")])):
        assert main(argv) == 2
        cli_error = capsys.readouterr().err.strip()
        status = status_of(folder, job_id)
        assert status["status"] == "failed" and f"paak: {status['reason']}" == cli_error
        assert sorted(p.name for p in (folder / "out" / job_id).iterdir()) == ["status.json"]


@pytest.mark.slow  # the six jobs and their six references: twelve placements on Ray (make test-all)
def test_a_rerun_skips_every_finished_job_and_the_failures_on_unchanged_bad_input(six_jobs, capsys):
    folder, manifest, _ = six_jobs
    ids = [job["id"] for job in SIX_JOBS] + ["corrupt", "missing"]
    before = {job_id: (folder / "out" / job_id / "status.json").stat().st_mtime_ns for job_id in ids}
    code = main(["batch", str(manifest), "--out", str(folder / "out"), "--workers", "2"])
    out = capsys.readouterr().out
    assert code == 1  # the two bad jobs are still failed, from the first run
    assert out.splitlines()[1].split()[:5] == ["8", "6", "2", "8", "0"]  # jobs, ok, failed, skipped, not run
    assert "failed corrupt: " in out and "failed missing: " in out and "--retry-failed runs it again" in out
    after = {job_id: (folder / "out" / job_id / "status.json").stat().st_mtime_ns for job_id in ids}
    assert after == before
    lines = [json.loads(line) for line in (folder / "out" / "summary.jsonl").read_text().splitlines()]
    assert [line["skipped"] for line in lines] == [True] * 8
    assert all(line["metrics"] for line in lines if line["status"] == "ok")


def test_a_job_failed_on_bad_input_runs_again_when_asked_or_when_its_inputs_change(local_ray, tmp_path):
    """The rerun rule (issue 28): a job that failed on bad input is skipped on a rerun while its inputs are unchanged,
    run again with ``retry_failed`` or once one of its files (or its settings) changed."""
    (tmp_path / "corrupt.glb").write_bytes(b"not a scene at all")
    jobs = [{"id": "corrupt", "scene": "corrupt.glb", "clip": str(WALK)},
            {"id": "missing", "scene": str(BEDROOM), "clip": "nowhere.npz"}]
    manifest = write_manifest(tmp_path / "jobs.jsonl", jobs)
    options = BatchOptions(out=tmp_path / "out", workers=2, show_progress=False)

    def run(**changes):
        summary = run_batch(read_manifest(manifest, "active", 0), dataclasses.replace(options, **changes))
        assert [r.status for r in summary.results] == ["failed", "failed"]
        return {r.id for r in summary.ran}

    assert run() == {"corrupt", "missing"}
    assert status_of(tmp_path, "missing")["bad_input"] is True
    assert run() == set()  # both unchanged: neither runs, and Ray is not needed
    assert run(retry_failed=True) == {"corrupt", "missing"}
    (tmp_path / "corrupt.glb").write_bytes(b"still not a scene")
    assert run() == {"corrupt"}
    write_manifest(manifest, [jobs[0], {**jobs[1], "seed": 7}])
    assert run() == {"missing"}


@pytest.mark.parametrize(("name", "content", "expected"), [
    ("jobs.jsonl", '{"scene": "a.glb", "clip": "b.npz"}\nnot json\n', "line 2: not JSON"),
    ("jobs.jsonl", '{"clip": "b.npz"}\n', 'line 1: no "scene"'),
    ("jobs.jsonl", '{"scene": "a.glb", "clip": "b.npz", "clipz": 1}\n', "unknown column 'clipz'"),
    ("jobs.jsonl", '{"scene": "a.glb", "clip": "b.npz", "method": "best"}\n', "method 'best' is not one of"),
    ("jobs.jsonl", '{"id": "x", "scene": "a.glb", "clip": "b.npz"}\n{"id": "x", "scene": "a.glb", "clip": "c.npz"}\n',
     "id 'x' is used twice"),
    ("jobs.csv", "clip,seed\nb.npz,1\n", 'must name the columns, with "scene"'),
    ("jobs.csv", "scene,clip,seed\na.glb,b.npz,one\n", '"seed" must be a whole number'),
])
def test_a_bad_manifest_is_one_line_and_exit_2(tmp_path, capsys, name, content, expected):
    manifest = tmp_path / name
    manifest.write_text(content)
    assert main(["batch", str(manifest), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"paak: {manifest}: ") and expected in err
    assert not (tmp_path / "out").exists()


def test_csv_manifest_columns_defaults_and_relative_paths(tmp_path):
    manifest = tmp_path / "jobs.csv"
    manifest.write_text("id,scene,clips,count,seed\n,rooms/a.glb,x.npz;y.bvh,2,\nkeep,/abs/b.glb,z.npz,,7\n")
    first, second = read_manifest(manifest, method="uniform", seed=3)
    assert first.scene == str(tmp_path / "rooms" / "a.glb") and first.clips == (str(tmp_path / "x.npz"),
                                                                                  str(tmp_path / "y.bvh"))
    assert (first.count, first.method, first.seed, first.populates) == (2, "uniform", 3, True)
    assert first.id == "a-x_y-x2-uniform-s3" and first.outputs[0] == "populate.json"
    assert (second.id, second.scene, second.seed, second.populates) == ("keep", "/abs/b.glb", 7, False)


def test_ctrl_c_keeps_the_finished_jobs_and_leaves_no_partial_folder(local_ray, tmp_path, monkeypatch):
    import paak.batch

    jobs = [{"id": f"job{k}", "scene": str(BEDROOM), "clip": f"missing{k}.npz"} for k in range(3)]  # quick to fail
    commit = paak.batch._commit

    def commit_then_ctrl_c(out, result):
        commit(out, result)
        raise KeyboardInterrupt

    monkeypatch.setattr(paak.batch, "_commit", commit_then_ctrl_c)
    summary = run_batch(read_manifest(write_manifest(tmp_path / "jobs.jsonl", jobs), "active", 0),
                        BatchOptions(out=tmp_path / "out", workers=2, show_progress=False))
    assert summary.interrupted
    (finished,) = [r for r in summary.results if r.status != "not run"]
    assert status_of(tmp_path, finished.id)["status"] == "failed"
    lines = [json.loads(line) for line in (tmp_path / "out" / "summary.jsonl").read_text().splitlines()]
    assert sorted(line["status"] for line in lines) == ["failed", "not run", "not run"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [finished.id, "summary.jsonl"]
