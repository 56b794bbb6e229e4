"""``paak batch``: a manifest of placement jobs run on Ray, a local instance or a cluster, resumable (issue 13).

Grids are shared through Ray's object store: one task per scene loads it (through the on-disk grid cache, so a
later run does not build them again) and every job of that scene takes the task's result by reference. A scene's
grids are built once per run, read without a copy by the workers of a node, and sent once to each other node of
a cluster, with no shared filesystem needed. A job's task writes its outputs with the same code as ``paak place``
and ``paak populate`` into a private temporary folder and hands their bytes back; the driver alone writes the
output folder, each job's folder by one rename (complete or absent), so a killed worker or Ctrl+C leaves no
half-written job behind. Ray is imported only here, and only when a batch runs.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from paak.errors import InputError
from paak.io.atomic import PARTIAL_SUFFIX, atomic_directory, write_json
from paak.io.orientation import UP_AXES
from paak.touchup import TOUCH_UP_DEFAULT

if TYPE_CHECKING:
    from paak.scene import Scene

COLUMNS = ("id", "scene", "clip", "clips", "count", "method", "seed", "up")
STATUS_FILE = "status.json"
SUMMARY_FILE = "summary.jsonl"
PLACE_FILES = ("placement.json", "placement.npz", "populated.glb")
POPULATE_FILES = ("populate.json", "placement.npz", "populated.glb")
USDZ_FILE = "populated.usdz"  # with --usdz
METRICS = ("non_collision", "contact", "semantic_match", "foot_floor", "pass_through")
CPUS_PER_JOB = 1  # a placement runs on one core: the tasks of a node together use its CPUs, no more
# Memory declared to Ray's scheduler per task, so a node runs no more tasks at once than its memory holds.
JOB_MEMORY_BYTES = 3 * 512 * 1024**2  # a demo placement with its outputs peaked at 0.8 GB (ru_maxrss), and headroom
ACTOR_MEMORY_BYTES = 512 * 1024**2  # per extra actor of a populate job (an estimate: its body and obstacle spheres)
SCENE_MEMORY_BYTES = 2 * 1024**3  # building a room's grids with Open3D and libigl (an estimate)
POLL_S = 0.5  # how often the progress bar is refreshed while no job finishes
# Test hook: the first attempt of the job with this id SIGKILLs its own worker process a moment after it starts, so
# Ray sees a real worker death and retries the task; the marker file in the output folder records the attempt.
KILL_ONCE_ENV = "PAAK_BATCH_KILL_ONCE"
KILL_AFTER_S = 1.0


@dataclass(frozen=True)
class Job:
    """One line of the manifest: a clip placed in a scene, or several clips (``count`` actors each) populating it."""

    id: str
    scene: str  # absolute path
    clips: tuple[str, ...]  # absolute paths
    count: int = 1
    method: str = "active"
    seed: int = 0
    up: str | None = None  # the scene file's up axis ("y" or "z"), None: detected (OBJ, PLY)
    usdz: bool = False  # also the scene as USDZ (``paak batch --usdz``)

    @property
    def populates(self) -> bool:
        """Whether it is a ``paak populate`` job (several actors) rather than a ``paak place`` one."""
        return len(self.clips) > 1 or self.count > 1

    @property
    def outputs(self) -> tuple[str, ...]:
        """The files its folder holds besides ``status.json`` when it is done."""
        files = POPULATE_FILES if self.populates else PLACE_FILES
        return (*files, USDZ_FILE) if self.usdz else files


@dataclass(frozen=True)
class JobResult:
    """What a job's task hands back: its status (and its files' bytes when ok)."""

    id: str
    status: str  # "ok" or "failed"
    reason: str = ""  # one line when failed
    timings_s: dict[str, float] = field(default_factory=dict)
    host: str = ""
    metrics: dict[str, float] = field(default_factory=dict)  # the placement's (populate: the mean over actors)
    files: dict[str, bytes] = field(default_factory=dict, repr=False)
    bad_input: bool = False  # failed on an InputError: the same inputs fail the same way (``input_digests``)
    inputs: dict[str, str] = field(default_factory=dict)  # ``input_digests`` of the job when it ran

    @property
    def ok(self) -> bool:
        """Whether the job succeeded."""
        return self.status == "ok"

    def status_record(self) -> dict[str, Any]:
        """The ``status.json`` document."""
        return {"status": self.status, "reason": self.reason, "timings_s": self.timings_s, "host": self.host,
                "id": self.id, "metrics": self.metrics, "bad_input": self.bad_input, "inputs": self.inputs}


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs: where its outputs go, on which Ray, how many attempts a job gets."""

    out: Path
    workers: int = os.cpu_count() or 1  # CPUs of the local Ray instance (ignored with ``address``)
    address: str | None = None  # a Ray cluster's address ("auto", "HOST:6379", "ray://HOST:10001")
    retries: int = 2  # attempts after the first when a task raises or its worker dies
    share_grids: bool = True  # False: every job loads its scene itself (benchmarks/bench_batch.py)
    show_progress: bool = True
    touch_up: bool = TOUCH_UP_DEFAULT  # every placement touched up, as ``paak place`` does by default
    retry_failed: bool = False  # run again the jobs that failed on bad input that has not changed since


@dataclass(frozen=True)
class BatchSummary:
    """A run's results, one per job of the manifest in its order (skipped jobs read back from their folder)."""

    results: list[JobResult]
    skipped: set[str]  # ok in an earlier run, or failed there on bad input that has not changed since
    seconds: float
    interrupted: bool
    cpus: int

    @property
    def ran(self) -> list[JobResult]:
        """The jobs this run ran (not skipped, not left unrun by an interruption)."""
        return [r for r in self.results if r.id not in self.skipped and r.status != "not run"]

    def count(self, status: str) -> int:
        """How many jobs have this status."""
        return sum(r.status == status for r in self.results)


# ---------------------------------------------------------------- the manifest


def read_manifest(path: str | Path, method: str, seed: int, usdz: bool = False) -> list[Job]:
    """The jobs of a JSON Lines (or ``.csv``) manifest, paths resolved against its folder; ``method`` and ``seed``
    are the defaults of jobs that leave them out, ``usdz`` whether every job also writes a USDZ. A manifest that
    cannot be read is an ``InputError``."""
    from paak.keyframes.weights import METHODS

    manifest = Path(path)
    try:
        text = manifest.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(manifest, f"cannot read the manifest ({error.__class__.__name__})") from None
    rows = _csv_rows(manifest, text) if manifest.suffix.lower() == ".csv" else _json_rows(manifest, text)
    jobs: list[Job] = []
    ids: set[str] = set()
    for line, row in rows:
        where = f"line {line}"
        unknown = sorted(set(row) - set(COLUMNS))
        if unknown:
            raise InputError(manifest, f"{where}: unknown column {unknown[0]!r} (columns: {', '.join(COLUMNS)})")
        if not row.get("scene"):
            raise InputError(manifest, f'{where}: no "scene"')
        clips = _clips(manifest, where, row)
        job_method = row.get("method") or method
        if job_method not in METHODS:
            raise InputError(manifest, f"{where}: method {job_method!r} is not one of {', '.join(METHODS)}")
        count = _integer(manifest, where, row, "count", 1)
        if count < 1:
            raise InputError(manifest, f'{where}: "count" must be 1 or more, got {count}')
        up = row.get("up") or None
        if up not in (None, *UP_AXES):
            raise InputError(manifest, f'{where}: "up" must be one of {", ".join(UP_AXES)}, got {up!r}')
        job = Job(id="", scene=_resolve(manifest, row["scene"]), clips=tuple(_resolve(manifest, c) for c in clips),
                  count=count, method=job_method, seed=_integer(manifest, where, row, "seed", seed), up=up,
                  usdz=usdz)
        job_id = str(row["id"]) if row.get("id") not in (None, "") else _unique(_default_id(job), ids)
        if not all(_fits_folder_name(c) for c in job_id) or job_id.startswith("."):
            raise InputError(manifest, f"{where}: id {job_id!r} is not a folder name (letters, digits, - _ .)")
        if job_id in ids:
            raise InputError(manifest, f"{where}: id {job_id!r} is used twice")
        ids.add(job_id)
        jobs.append(replace(job, id=job_id))
    if not jobs:
        raise InputError(manifest, "the manifest has no jobs")
    return jobs


def _json_rows(manifest: Path, text: str) -> Iterator[tuple[int, dict[str, Any]]]:
    for line, content in enumerate(text.splitlines(), start=1):
        if not content.strip():
            continue
        try:
            row = json.loads(content)
        except json.JSONDecodeError as error:
            raise InputError(manifest, f"line {line}: not JSON ({error.msg}); expected one JSON object a line, "
                                       "or a .csv file") from None
        if not isinstance(row, dict):
            raise InputError(manifest, f"line {line}: expected a JSON object, got {type(row).__name__}")
        yield line, row


def _csv_rows(manifest: Path, text: str) -> Iterator[tuple[int, dict[str, Any]]]:
    reader = csv.DictReader(text.splitlines())
    if "scene" not in (reader.fieldnames or []):
        raise InputError(manifest, f'the first line must name the columns, with "scene" ({", ".join(COLUMNS)})')
    for row in reader:
        cleaned = {k.strip(): v.strip() for k, v in row.items() if k is not None and v is not None and v.strip()}
        if cleaned:
            yield reader.line_num, cleaned


def _clips(manifest: Path, where: str, row: dict[str, Any]) -> list[str]:
    if "clip" in row and "clips" in row:
        raise InputError(manifest, f'{where}: give "clip" or "clips", not both')
    clips = row.get("clips", row.get("clip"))
    if isinstance(clips, str):
        clips = [c.strip() for c in clips.split(";") if c.strip()]  # CSV: clips separated by semicolons
    if not isinstance(clips, list) or not clips or not all(isinstance(c, str) and c for c in clips):
        raise InputError(manifest, f'{where}: no "clip" (a path) or "clips" (a list of paths)')
    return clips


def _integer(manifest: Path, where: str, row: dict[str, Any], name: str, default: int) -> int:
    value = row.get(name)
    if value in (None, ""):
        return default
    try:
        if isinstance(value, bool) or float(value) != int(float(value)):
            raise ValueError
        return int(float(value))
    except (TypeError, ValueError):
        raise InputError(manifest, f'{where}: "{name}" must be a whole number, got {value!r}') from None


def _resolve(manifest: Path, path: str) -> str:
    return str((manifest.parent / Path(path).expanduser()).absolute())


def _default_id(job: Job) -> str:
    """scene-clip[_clip...][-xCOUNT]-method-sSEED, with any character unfit for a folder name as _."""
    clips = "_".join(Path(c).stem for c in job.clips)
    wanted = f"{Path(job.scene).stem}-{clips}{f'-x{job.count}' if job.count > 1 else ''}-{job.method}-s{job.seed}"
    return "".join(c if _fits_folder_name(c) else "_" for c in wanted)


def _fits_folder_name(character: str) -> bool:
    return character.isascii() and (character.isalnum() or character in "-_.")


def _unique(wanted: str, taken: set[str]) -> str:
    name, n = wanted, 1
    while name in taken:
        n += 1
        name = f"{wanted}-{n}"
    return name


# ---------------------------------------------------------------- the tasks (run in Ray's workers)


def load_scene_for_jobs(path: str, up: str | None = None) -> Scene | str:
    """The scene with its grids (through the on-disk cache), or the one-line reason it cannot be used."""
    from paak.scene import load_scene

    try:
        return load_scene(path, up=up)
    except InputError as error:
        return str(error)


def _warn_in_worker(line: str) -> None:
    """A grid warning of a job that loads its own scene, on the worker's stderr (which Ray shows on the driver's)
    as ``paak place`` writes it."""
    sys.stderr.write(f"paak: warning: {line}\n")


def run_job(job: Job, scene: Scene | str | None, kill_marker: str | None = None,
            touch_up: bool = TOUCH_UP_DEFAULT) -> JobResult:
    """Run one job in a worker: ``paak place`` (or ``paak populate``) into a temporary folder, its files' bytes
    returned. ``scene`` is the shared scene, the reason it failed to load, or None to load it here."""
    from paak.jobs import place_clip, populate_scene

    started = time.perf_counter()
    host = socket.gethostname()
    if isinstance(scene, str):
        return JobResult(job.id, "failed", scene, {"total": time.perf_counter() - started}, host, bad_input=True)
    killer = None
    if kill_marker is not None and not Path(kill_marker).exists():
        Path(kill_marker).touch()
        killer = threading.Timer(KILL_AFTER_S, os.kill, (os.getpid(), signal.SIGKILL))
        killer.start()
    try:
        with tempfile.TemporaryDirectory(prefix="paak-batch-") as folder:
            paths = {name: Path(folder) / name for name in job.outputs}
            if job.populates:
                record = populate_scene(job.scene, job.clips, count=job.count, method=job.method, seed=job.seed,
                                        up=job.up, scene=scene, json_out=paths["populate.json"],
                                        npz_out=paths["placement.npz"], glb_out=paths["populated.glb"],
                                        usdz_out=paths.get(USDZ_FILE),
                                        warn=_warn_in_worker, report=lambda line: None, touch_up=touch_up)
                placing = sum(actor["timings_s"]["total"] for actor in record["actors"])
                metrics = {name: sum(a["metrics"][name] for a in record["actors"]) / len(record["actors"])
                           for name in METRICS}
            else:
                record, _ = place_clip(job.scene, job.clips[0], method=job.method, seed=job.seed, up=job.up,
                                       scene=scene, json_out=paths["placement.json"], npz_out=paths["placement.npz"],
                                       glb_out=paths["populated.glb"], usdz_out=paths.get(USDZ_FILE),
                                       warn=_warn_in_worker, touch_up=touch_up)
                placing = record["timings_s"]["total"]
                metrics = {name: record["metrics"][name] for name in METRICS}
            files = {name: path.read_bytes() for name, path in paths.items()}
    except InputError as error:
        return JobResult(job.id, "failed", str(error), {"total": time.perf_counter() - started}, host,
                         bad_input=True)
    finally:
        if killer is not None:
            killer.cancel()
    total = time.perf_counter() - started
    return JobResult(job.id, "ok", "", {"placement": placing, "outputs": total - placing, "total": total}, host,
                     metrics, files)


# ---------------------------------------------------------------- the driver


def run_batch(jobs: list[Job], options: BatchOptions) -> BatchSummary:
    """Run the jobs whose folder under ``options.out`` is not ok yet, on Ray, and write ``summary.jsonl``."""
    import ray

    started = time.perf_counter()
    out = options.out
    out.mkdir(parents=True, exist_ok=True)
    for leftover in out.glob(f".*{PARTIAL_SUFFIX}"):  # what a run killed in the middle of a commit left
        shutil.rmtree(leftover, ignore_errors=True)
    digests = _Digests()
    inputs = {job.id: digests.of(job) for job in jobs}
    done = {job.id: result for job in jobs
            if (result := _recorded(out / job.id, job)) is not None
            and (result.ok or (result.bad_input and result.inputs == inputs[job.id] and not options.retry_failed))}
    skipped = set(done)
    todo = [job for job in jobs if job.id not in done]
    interrupted = False
    started_ray = _start_ray(options) if todo else False
    cpus = int(ray.cluster_resources().get("CPU", 1)) if ray.is_initialized() else 0
    pending: dict[Any, Job] = {}
    try:
        pending.update(_submit(todo, options))
        with _ProgressBar(len(todo), cpus // CPUS_PER_JOB, options.show_progress) as progress:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
                for ref in ready:
                    job = pending.pop(ref)
                    result = replace(_collect(ref, job, options.retries), inputs=inputs[job.id])
                    _commit(out, result)
                    done[result.id] = result
                progress.update(done, len(pending))
    except KeyboardInterrupt:
        interrupted = True
        for ref in pending:
            ray.cancel(ref, force=True)
    finally:
        if started_ray:
            ray.shutdown()
    # after Ctrl+C, what the folders hold (a job committed just before it came, a failure of an earlier run)
    results = [done.get(job.id) or _recorded(out / job.id, job) or JobResult(job.id, "not run") for job in jobs]
    summary = BatchSummary(results, skipped, time.perf_counter() - started, interrupted, cpus)
    _write_summary(out / SUMMARY_FILE, jobs, summary)
    return summary


def _start_ray(options: BatchOptions) -> bool:
    """Connect to the cluster, or start a local instance with ``workers`` CPUs; whether this run started it (a
    caller that initialised Ray itself, as the tests do, keeps its instance)."""
    import ray

    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report sent home
    if options.address:
        ray.init(address=options.address, log_to_driver=False, logging_level=logging.WARNING)
    else:
        # "local": a new instance even when a cluster started by `ray start` runs on this machine
        ray.init(address="local", num_cpus=options.workers, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.WARNING)
    return True


def _submit(jobs: list[Job], options: BatchOptions) -> dict[Any, Job]:
    """Start a task per scene (when sharing grids) and per job; the job of each task reference."""
    import ray

    load: Any = ray.remote(load_scene_for_jobs).options(num_cpus=CPUS_PER_JOB, memory=SCENE_MEMORY_BYTES,
                                                   max_retries=options.retries, retry_exceptions=True)
    scenes = {}
    if options.share_grids:
        scenes = {key: load.remote(*key) for key in dict.fromkeys((job.scene, job.up) for job in jobs)}
    kill_once = os.environ.get(KILL_ONCE_ENV)
    pending = {}
    for job in jobs:
        task: Any = ray.remote(run_job).options(
            num_cpus=CPUS_PER_JOB, memory=JOB_MEMORY_BYTES + ACTOR_MEMORY_BYTES * _extra_actors(job),
            max_retries=options.retries, retry_exceptions=True)
        marker = str(options.out / f".{job.id}.killed") if job.id == kill_once else None
        pending[task.remote(job, scenes.get((job.scene, job.up)), marker, options.touch_up)] = job
    return pending


def _extra_actors(job: Job) -> int:
    return len(job.clips) * job.count - 1


def _collect(ref: Any, job: Job, retries: int) -> JobResult:
    """The task's result, or a failed one with the one-line reason its last attempt died of."""
    import ray
    from ray.exceptions import RayTaskError, WorkerCrashedError

    try:
        return ray.get(ref)
    except RayTaskError as error:
        cause = error.cause if isinstance(error.cause, BaseException) else error
        reason = f"{type(cause).__name__}: {cause}"
    except WorkerCrashedError:
        reason = "its worker died"
    except ray.exceptions.RayError as error:
        reason = f"{type(error).__name__}: {error}"
    first_line = reason.strip().splitlines()[0] if reason.strip() else "failed"
    attempts = retries + 1
    return JobResult(job.id, "failed", f"{first_line} (after {attempts} attempt{'s' if attempts > 1 else ''})")


class _Digests:
    """``input_digests`` of jobs, each file read once a run."""

    def __init__(self) -> None:
        self._files: dict[str, str] = {}

    def of(self, job: Job) -> dict[str, str]:
        """The job's inputs as they are now: its settings, and the SHA-256 of its scene, the scene's labels sidecar
        and its clips ("missing" or "unreadable" for a file that is not there or cannot be read)."""
        from paak.io.labels import sidecar_path

        files = [job.scene, str(sidecar_path(Path(job.scene))), *job.clips]
        return {"settings": f"count {job.count}, method {job.method}, seed {job.seed}, up {job.up or 'detected'}",
                **{path: self._file(path) for path in files}}

    def _file(self, path: str) -> str:
        if path not in self._files:
            try:
                with open(path, "rb") as stream:
                    self._files[path] = hashlib.file_digest(stream, "sha256").hexdigest()
            except FileNotFoundError:
                self._files[path] = "missing"
            except OSError:
                self._files[path] = "unreadable"
        return self._files[path]


def _recorded(folder: Path, job: Job) -> JobResult | None:
    """The job's result read back from its folder (an ok one only if its outputs are all there), else None."""
    try:
        status = json.loads((folder / STATUS_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(status, dict) or status.get("status") not in ("ok", "failed"):
        return None
    if status["status"] == "ok" and not all((folder / name).is_file() for name in job.outputs):
        return None
    inputs = status.get("inputs")
    return JobResult(job.id, status["status"], status.get("reason", ""), status.get("timings_s", {}),
                     status.get("host", ""), status.get("metrics", {}), bad_input=status.get("bad_input") is True,
                     inputs=inputs if isinstance(inputs, dict) else {})


def _commit(out: Path, result: JobResult) -> None:
    """Write the job's folder in one rename: its files and status.json (a failed job: status.json alone)."""
    with atomic_directory(out / result.id) as folder:
        for name, data in result.files.items():
            (folder / name).write_bytes(data)
        write_json(folder / STATUS_FILE, result.status_record())


def _write_summary(path: Path, jobs: list[Job], summary: BatchSummary) -> None:
    from paak.io.atomic import write_atomic

    lines = []
    for job, result in zip(jobs, summary.results, strict=True):
        line = {"id": job.id, "status": result.status, "reason": result.reason, "skipped": job.id in summary.skipped,
                "scene": job.scene, "clips": list(job.clips), "count": job.count, "method": job.method,
                "seed": job.seed, "metrics": result.metrics, "timings_s": result.timings_s, "host": result.host}
        lines.append(json.dumps(line) + "\n")
    write_atomic(path, lambda stream: stream.write("".join(lines).encode()))


class _ProgressBar:
    """The progress bar on stderr: jobs done of those to run, failed, running, throughput and ETA."""

    def __init__(self, total: int, slots: int, shown: bool) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=total, unit="job", file=sys.stderr, disable=not shown or total == 0, desc="batch",
                         bar_format="{desc} {n_fmt}/{total_fmt} |{bar}| {elapsed}<{remaining}{postfix}")
        self._slots = max(1, slots)
        self._started = time.perf_counter()

    def __enter__(self) -> _ProgressBar:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._bar.close()

    def update(self, done: dict[str, JobResult], pending: int) -> None:
        finished = self._bar.total - pending
        failed = sum(not r.ok for r in done.values())
        per_minute = 60 * finished / max(time.perf_counter() - self._started, 1e-9)
        self._bar.set_postfix_str(f"ok {len(done) - failed}, failed {failed}, running {min(pending, self._slots)}, "
                                  f"{per_minute:.1f} jobs/min", refresh=False)
        self._bar.update(finished - self._bar.n)


def summary_table(summary: BatchSummary) -> str:
    """The run's summary for the terminal: jobs ok / failed / skipped, mean metrics and time per job."""
    ran_ok = [r for r in summary.ran if r.ok]
    minutes = summary.seconds / 60
    rate = f"{len(summary.ran) / minutes:.1f} jobs/min" if summary.ran and minutes > 0 else "-"
    lines = [f"{'jobs':<16}{'ok':>6}{'failed':>8}{'skipped':>9}{'not run':>9}{'wall s':>9}   throughput",
             f"{len(summary.results):<16}{summary.count('ok'):>6}{summary.count('failed'):>8}"
             f"{len(summary.skipped):>9}{summary.count('not run'):>9}{summary.seconds:>9.1f}   {rate} "
             f"({summary.cpus} CPUs)"]
    scored = [r for r in summary.results if r.ok and r.metrics]
    if scored:
        lines.append("mean over ok jobs: " + "  ".join(
            f"{name} {sum(r.metrics[name] for r in scored) / len(scored):.3f}" for name in METRICS
            if all(name in r.metrics for r in scored)))
    if ran_ok:
        lines.append(f"time per job: {sum(r.timings_s['total'] for r in ran_ok) / len(ran_ok):.1f} s in a worker")
    lines += [f"failed {r.id}: {r.reason}" + (" (an earlier run's: its inputs have not changed; --retry-failed "
                                             "runs it again)" if r.id in summary.skipped else "")
              for r in summary.results if r.status == "failed"]
    return "\n".join(lines)
