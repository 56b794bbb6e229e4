"""Faults a user meets, tried with real processes (issue 28): a damaged grid cache, two builders of one room at
once, processes SIGKILLed at random points while they write the cache, a placement's outputs, a project or a batch
folder. Afterwards no half-written file is read as whole, nothing already written is lost, and the next run works.
No file system call is mocked: the children are real ``paak`` processes (or short scripts) killed by PID."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")

import numpy as np
import pytest
from rooms import Room

from paak import grid_cache
from paak.io.atomic import STALE_TEMPORARY_S
from paak.io.scenes import load_scene_mesh
from paak.pipeline import DEMO_CLIP, DEMO_SCENE, RESOURCES
from paak.scene import grid_box

ROOT = Path(__file__).resolve().parents[1]
PAAK = "import sys; from paak.cli import main; sys.exit(main(sys.argv[1:]))"
CELL = 0.02  # the default: the command line builds these grids
BUILD = """
import sys, json
from paak.scene import load_scene
said = []
scene = load_scene(sys.argv[1], progress=lambda fraction, message: said.append(message))
print(json.dumps({"said": said, "warnings": scene.grid_warnings, "sdf": float(scene.sdf.sum())}))
"""


def _environment(cache: Path, **more: str) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "PAAK_CACHE_DIR": str(cache), **more}


def _room(folder: Path, width: float = 2.0) -> Path:
    """A floor slab with a stool on it, written as a user's OBJ (its grids build in about a second)."""
    room = Room(0.0, (-width / 2, -width / 2, width / 2, width / 2))
    room.add_box("floor", np.array([0.0, 0.0, -0.05]), np.array([width, width, 0.1]))
    room.add_box("stool", np.array([0.2, 0.1, 0.225]), np.array([0.4, 0.4, 0.45]), yaw=0.3)
    path = folder / f"room{width:g}.obj"
    room.write_obj(path, 1.0, False)
    return path


def _entry(scene: Path, cache: Path) -> Path:
    return grid_cache.cache_path(load_scene_mesh(scene), CELL, 0.3, cache)


def _paak(*args: str, env: dict[str, str], timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", PAAK, *args], env=env, capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _kill(command: list[str], env: dict[str, str], delay: float | None = None, watch: Path | None = None,
          jitter: float = 0.0, rng: random.Random | None = None, timeout: float = 300) -> bool:
    """Start ``command`` and SIGKILL it by PID after ``delay`` seconds, or ``jitter`` seconds (random) after a hidden
    temporary file first shows in the folder ``watch`` (a write begun); whether it was killed before it ended."""
    child = subprocess.Popen(command, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    started = time.monotonic()
    try:
        while child.poll() is None and time.monotonic() - started < timeout:
            if delay is not None and time.monotonic() - started >= delay:
                break
            if watch is not None and watch.is_dir() and any(p.name.startswith(".") for p in watch.iterdir()):
                time.sleep((rng or random).uniform(0.0, jitter))
                break
            time.sleep(0.002)
        if child.poll() is not None:
            return False
        os.kill(child.pid, signal.SIGKILL)
        return True
    finally:
        child.wait(30)


def _whole_entry(entry: Path, scene: Path) -> None:
    """The entry, if there is one, reads whole with the right shapes (no half-written file under its name)."""
    if entry.exists():
        grids, problem = grid_cache.read_cache(entry, grid_box(load_scene_mesh(scene), CELL, 0.3)[1])
        assert grids is not None and problem == "", problem


# ---------------------------------------------------------------- the grid cache


@pytest.mark.parametrize("where", ["start", "middle", "end"])
def test_a_cache_file_with_4_kb_zeroed_is_reported_in_one_line_removed_and_rebuilt(tmp_path: Path,
                                                                                    where: str) -> None:
    """Issue 28, item 1: 4 KB zeroed (a bad sector, an interrupted copy) at the start (the zip's first header), in
    the middle (the sdf's bytes: zip's CRC-32) or at the end (the central directory) of a cache file."""
    scene, cache = _room(tmp_path), tmp_path / "cache"
    first = _paak("info", str(scene), env=_environment(cache))
    assert first.returncode == 0 and first.stderr == "", first.stderr
    entry = _entry(scene, cache)
    whole = entry.read_bytes()
    offset = {"start": 0, "middle": len(whole) // 2, "end": len(whole) - 4096}[where]
    entry.write_bytes(whole[:offset] + bytes(4096) + whole[offset + 4096:])
    damaged = _paak("info", str(scene), env=_environment(cache))
    assert damaged.returncode == 0 and damaged.stdout == first.stdout
    (line,) = damaged.stderr.splitlines()
    assert line.startswith(f"paak: warning: {scene}: the cached grids {entry} cannot be read (")
    assert line.endswith("): removed and rebuilt")
    assert entry.read_bytes() == whole  # rebuilt, the same grids bit for bit
    again = _paak("info", str(scene), env=_environment(cache))
    assert again.returncode == 0 and again.stderr == ""


BUILD_TOGETHER = """
import sys, time
from pathlib import Path
import paak.grids, paak.scene  # the imports (seconds) before the start line: the two loads begin together
ready, go = Path(sys.argv[2]), Path(sys.argv[3])
ready.touch()
while not go.exists():
    time.sleep(0.005)
""" + BUILD


def test_two_builders_of_one_new_room_build_its_grids_once(tmp_path: Path) -> None:
    """Issue 28, item 3: two processes loading the same new room at once; the second waits for the first's lock and
    reads its grids."""
    scene, cache, go = _room(tmp_path, width=4.0), tmp_path / "cache", tmp_path / "go"
    ready = [tmp_path / f"ready{k}" for k in range(2)]
    children = [subprocess.Popen([sys.executable, "-c", BUILD_TOGETHER, str(scene), str(ready[k]), str(go)],
                                 env=_environment(cache), cwd=ROOT, stdout=subprocess.PIPE, text=True)
                for k in range(2)]
    deadline = time.monotonic() + 120
    while not all(path.exists() for path in ready) and time.monotonic() < deadline:
        time.sleep(0.01)
    go.touch()
    outputs = [json.loads(child.communicate(timeout=300)[0]) for child in children]
    built = [out for out in outputs if "grids built" in out["said"]]
    loaded = [out for out in outputs if "loaded grids from cache" in out["said"]]
    assert len(built) == 1 and len(loaded) == 1, outputs
    assert "waiting for another process building these grids" in loaded[0]["said"]  # they overlapped
    assert built[0]["sdf"] == loaded[0]["sdf"] and not built[0]["warnings"] and not loaded[0]["warnings"]
    assert sorted(p.name for p in cache.iterdir()) == sorted([_entry(scene, cache).name,
                                                              grid_cache.lock_path(_entry(scene, cache)).name])


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_a_process_killed_while_it_builds_or_writes_the_cache_leaves_no_half_file(tmp_path: Path, seed: int) -> None:
    """SIGKILLed at a random time of its run, then (a second kill) a random moment after its temporary appears: the
    entry is whole or absent, a leftover temporary is removed once stale, and the next run builds or reads it."""
    rng = random.Random(seed)
    scene, cache = _room(tmp_path), tmp_path / "cache"
    command = [sys.executable, "-c", BUILD, str(scene)]
    entry = _entry(scene, cache)
    _kill(command, _environment(cache), delay=rng.uniform(0.5, 5.0))
    _whole_entry(entry, scene)
    entry.unlink(missing_ok=True)
    killed = _kill(command, _environment(cache), watch=cache, jitter=0.2, rng=rng)
    _whole_entry(entry, scene)
    leftovers = [p for p in cache.iterdir() if p.name.startswith(".")]
    assert killed or not leftovers
    day_old = time.time() - STALE_TEMPORARY_S - 60
    for leftover in leftovers:
        os.utime(leftover, (day_old, day_old))
    out = subprocess.run(command, env=_environment(cache), cwd=ROOT, capture_output=True, text=True, timeout=300,
                         check=True).stdout
    assert not json.loads(out)["warnings"]
    _whole_entry(entry, scene)
    assert entry.exists()
    if "grids built" in json.loads(out)["said"]:  # the write swept the stale temporaries
        assert not [p for p in cache.iterdir() if p.name.startswith(".")]
    grid_cache.enforce_bound(cache)
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_the_cache_keeps_to_its_bound_evicting_the_least_recently_used(tmp_path: Path) -> None:
    """Three rooms' entries under a bound that holds two: the least recently used one goes, the one just read
    stays; a fresh temporary is left (a write in progress), a day-old one removed."""
    cache = tmp_path / "cache"
    scenes = [_room(tmp_path, width) for width in (2.0, 2.2, 2.4)]
    for scene in scenes[:2]:
        assert _paak("info", str(scene), env=_environment(cache)).returncode == 0
    entries = [_entry(scene, cache) for scene in scenes]
    sizes = [entries[0].stat().st_size, entries[1].stat().st_size]
    old = time.time() - 3600
    os.utime(entries[1], (old, old))  # the second room's grids used an hour ago
    assert _paak("info", str(scenes[0]), env=_environment(cache)).returncode == 0  # the first read: used now
    fresh, stale = cache / f".{entries[0].name}.0123456789ab.npz", cache / f".{entries[1].name}.ba9876543210.npz"
    for temporary in (fresh, stale):
        temporary.write_bytes(b"PK partial")
    day_old = time.time() - STALE_TEMPORARY_S - 60
    os.utime(stale, (day_old, day_old))
    bound = (sizes[0] + sizes[1] * 1.5) / 1e9  # the first and the third fit, not all three
    third = _paak("info", str(scenes[2]), env=_environment(cache, PAAK_CACHE_MAX_GB=f"{bound:.9f}"))
    assert third.returncode == 0
    assert [entry.exists() for entry in entries] == [True, False, True]
    assert fresh.exists() and not stale.exists()
    info = _paak("cache", "info", env=_environment(cache))
    assert info.returncode == 0 and f"grid cache: {cache}" in info.stdout and "entries: 2," in info.stdout
    cleared = _paak("cache", "clear", env=_environment(cache))
    assert cleared.returncode == 0 and "removed 2 cached grid files" in cleared.stdout
    assert sorted(p.name for p in cache.iterdir()) == [fresh.name]  # a write in progress is its writer's
    bad = _paak("cache", "info", env=_environment(cache, PAAK_CACHE_MAX_GB="lots"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "PAAK_CACHE_MAX_GB='lots'" in bad.stderr


# ---------------------------------------------------------------- outputs: a placement, a project, a batch


def _whole_json(path: Path) -> dict:
    return json.loads(path.read_text())


def _whole_npz(path: Path) -> None:
    with np.load(path) as data:  # every member read: zip's CRC-32 checked
        assert all(data[key].size >= 0 for key in data.files) and "vertices" in data.files


def _whole_glb(path: Path) -> None:
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    chunk_length, chunk_type = struct.unpack_from("<I4s", data, 12)
    assert chunk_type == b"JSON" and json.loads(data[20:20 + chunk_length])["asset"]["version"] == "2.0"


@pytest.mark.slow
def test_paak_place_killed_while_it_writes_its_outputs_leaves_each_whole_or_absent(tmp_path: Path) -> None:
    rng = random.Random(28)
    out = tmp_path / "out"
    paths = {"json": out / "placement.json", "npz": out / "placement.npz", "glb": out / "populated.glb"}
    command = [sys.executable, "-c", PAAK, "place", str(DEMO_SCENE), str(DEMO_CLIP), "--json", str(paths["json"]),
               "--npz", str(paths["npz"]), "--glb", str(paths["glb"])]
    env = _environment(Path(grid_cache.cache_dir_default()))  # the shared cache: the demo's grids are there
    kills = 0
    for _ in range(3):
        for path in paths.values():
            path.unlink(missing_ok=True)
        kills += _kill(command, env, watch=out, jitter=0.15, rng=rng)
        for kind, path in paths.items():
            if path.exists():
                {"json": _whole_json, "npz": _whole_npz, "glb": _whole_glb}[kind](path)
    assert kills >= 2
    # A killed write leaves its temporary, a hidden file beside the output that is never read as it; the next
    # write of that output removes the ones older than a day.
    leftovers = [p for p in out.iterdir() if p.name.startswith(".")]
    assert all(p.name.startswith((".placement.json.", ".placement.npz.", ".populated.glb.")) for p in leftovers)
    day_old = time.time() - STALE_TEMPORARY_S - 60
    for leftover in leftovers:
        os.utime(leftover, (day_old, day_old))
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "metrics" in _whole_json(paths["json"])
    _whole_npz(paths["npz"])
    _whole_glb(paths["glb"])
    assert sorted(p.name for p in out.iterdir()) == ["placement.json", "placement.npz", "populated.glb"]


PROJECT_WRITER = """
import sys
from paak.session import Session, write_project
session = Session(scene_path=sys.argv[2])
for version in range(10**6):
    session.frame = version
    session.exclude = [(float(version), 0.0, float(version) + k, 1.0) for k in range(1, 2001)]  # 150 kB a file
    write_project(sys.argv[1], session)
    print(version, flush=True)
"""


@pytest.mark.parametrize("seed", range(3))
def test_a_project_being_saved_when_killed_is_the_previous_save_or_the_new_one(tmp_path: Path, seed: int) -> None:
    from paak.session import read_project

    project = tmp_path / "room.paak.json"
    env = _environment(tmp_path / "cache")
    child = subprocess.Popen([sys.executable, "-c", PROJECT_WRITER, str(project), str(DEMO_SCENE)], env=env,
                             cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    saved = [int(child.stdout.readline())]  # the first save is on disk
    time.sleep(random.Random(seed).uniform(0.05, 1.0))
    os.kill(child.pid, signal.SIGKILL)
    saved += [int(line) for line in child.stdout.read().split()]
    child.wait(30)
    session = read_project(project)
    assert saved[-1] <= session.frame <= saved[-1] + 1  # the last save said done, or the one under way renamed
    assert session.exclude[0][0] == session.frame and len(session.exclude) == 2000


@pytest.mark.slow
def test_paak_batch_killed_at_random_points_loses_no_finished_job_and_resumes(tmp_path: Path) -> None:
    """The driver SIGKILLed twice at random points of a run (its Ray processes after it); each job folder is whole
    or absent, a job finished before a kill is never redone, and the next run finishes the rest."""
    pytest.importorskip("ray")
    rng = random.Random(13)
    (tmp_path / "corrupt.glb").write_bytes(b"not a scene")
    jobs = [{"id": "walk", "scene": str(DEMO_SCENE), "clip": str(RESOURCES / "validation" / "clips" /
                                                                 "walk_short.npz")},
            *({"id": f"missing{k}", "scene": str(DEMO_SCENE), "clip": f"nowhere{k}.npz"} for k in range(6)),
            {"id": "corrupt", "scene": "corrupt.glb", "clip": str(DEMO_CLIP)}]
    manifest = tmp_path / "jobs.jsonl"
    manifest.write_text("".join(json.dumps(job) + "\n" for job in jobs))
    out = tmp_path / "out"
    command = [sys.executable, "-c", PAAK, "batch", str(manifest), "--out", str(out), "--workers", "2"]
    env = _environment(Path(grid_cache.cache_dir_default()), RAY_USAGE_STATS_ENABLED="0")
    finished: dict[str, int] = {}
    for delay in (rng.uniform(8, 20), rng.uniform(3, 12)):
        _kill_session(command, env, delay)
        for job in jobs:
            folder = out / job["id"]
            if folder.exists():
                status = _whole_json(folder / "status.json")
                if status["status"] == "ok":
                    _whole_json(folder / "placement.json")
                    _whole_npz(folder / "placement.npz")
                    _whole_glb(folder / "populated.glb")
                finished.setdefault(job["id"], (folder / "status.json").stat().st_mtime_ns)
                assert (folder / "status.json").stat().st_mtime_ns == finished[job["id"]]  # never redone
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 1, done.stderr  # the bad jobs fail, the rest is ok
    lines = [json.loads(line) for line in (out / "summary.jsonl").read_text().splitlines()]
    assert [line["status"] for line in lines] == ["ok"] + ["failed"] * 7
    assert all(line["skipped"] for line in lines if line["id"] in finished)
    assert not [p.name for p in out.iterdir() if p.name.endswith(".partial")]


def _kill_session(command: list[str], env: dict[str, str], delay: float) -> None:
    """Run ``command`` in a session of its own, SIGKILL it by PID after ``delay`` s, then every process left in its
    session (the Ray instance it started), by PID."""
    child = subprocess.Popen(command, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    try:
        child.wait(delay)
    except subprocess.TimeoutExpired:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(30)
    for _ in range(50):
        left = _session_members(child.pid)
        if not left:
            return
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)
    raise AssertionError(f"processes of the killed session still run: {left}")


def _session_members(session: int) -> list[int]:
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == session and fields[0] != "Z":  # the session id; zombies are already dead
            members.append(int(stat.parent.name))
    return members


# ---------------------------------------------------------------- the application


@pytest.fixture(scope="module")
def studio(qapp, tmp_path_factory):
    """A main window on the demo scene and clip (quick search settings), every dialog recorded instead of shown."""
    pytest.importorskip("pytestqt")
    from PySide6.QtCore import QSettings
    from pytestqt.qtbot import QtBot

    from app import dialogs
    from app.window import MainWindow

    shown: list[tuple[str, str]] = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(dialogs, "show_error", lambda parent, title, message: shown.append((title, message)))
        patch.setattr(dialogs, "ask_save_changes", lambda parent, action: "discard")
        settings = QSettings(str(tmp_path_factory.mktemp("settings") / "studio.ini"), QSettings.Format.IniFormat)
        window = MainWindow(settings=settings)
        window.resize(900, 640)
        window.show()
        window.model.set_config(grid_step=0.4, iterations=10)
        window.model.open_scene(DEMO_SCENE)
        window.model.add_clip(DEMO_CLIP)
        QtBot(qapp).waitUntil(lambda: window.model.scene is not None and window.model.prepared is not None
                              and window.view.shown is not None, timeout=120_000)
        # The faults and cycles here are the placement's, the exports' and the render process's; the touch-up (on
        # by default since issue 26) would add a background task to every cycle, measured apart.
        window.model.touch_ups.set_enabled(window.model.actor, False)
        yield window, shown
        window.model.modified = False
        window.shutdown()
        window.deleteLater()


def _render_processes() -> list:
    """The 3D view's render processes alive, found as children of this process (not through the view): one, or
    none between a killed one's end and its replacement's start."""
    import multiprocessing

    return [p for p in multiprocessing.active_children() if p.name == "paak-render"]


def test_the_render_process_killed_during_playback_is_replaced_and_playback_goes_on(qtbot, studio) -> None:
    window, dialogs_shown = studio
    view, status = window.view, []
    window.statusBar().messageChanged.connect(status.append)
    shown: list[int] = []
    view.frameShown.connect(lambda serial: shown.append(view.shown.request.actors[0].frame))
    window.timeline.set_playing(True)
    try:
        qtbot.waitUntil(lambda: len(shown) >= 3, timeout=60_000)
        (killed,) = _render_processes()
        os.kill(killed.pid, signal.SIGKILL)
        qtbot.waitUntil(lambda: not killed.is_alive() and len(_render_processes()) == 1, timeout=30_000)
        before = len(shown)
        qtbot.waitUntil(lambda: len(set(shown[before:])) >= 3, timeout=60_000)  # the new process draws, frames move on
    finally:
        window.timeline.set_playing(False)
    assert [p.pid for p in _render_processes()] != [killed.pid]
    assert "The 3D view's render process stopped (killed by signal 9): a new one took over" in status
    assert dialogs_shown == []


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for {pid}")


def _memory_mb() -> dict[str, float]:
    """Resident memory of this (the window's) process and of its child processes, by name."""
    import multiprocessing

    memory = {"window": _rss_mb(os.getpid())}
    for child in multiprocessing.active_children():
        with contextlib.suppress(FileNotFoundError):
            memory[child.name] = memory.get(child.name, 0.0) + _rss_mb(child.pid)
    return memory


CYCLES = 50
WARM_CYCLES = 5  # caches, Qt's and torch's pools filled: growth is measured from here
# The window's process from cycle 5 to 50, measured offscreen: +32 MB (739-891 MB on the way, the highs right after
# a project opened); before the fix of docs/app.md (An ended task holds nothing) +573 and +677 MB.
GROWTH_BOUND_MB = 250


@pytest.mark.slow
def test_fifty_run_undo_export_cycles_keep_memory_bounded(qtbot, studio, tmp_path) -> None:
    """Issue 28, item 5: 50 cycles of Run, a nudge undone and redone, a GLB export, and every tenth cycle a project
    saved and opened again; the resident memory of the window's process grows by less than GROWTH_BOUND_MB from
    the fifth cycle to the fiftieth, and its child processes stay as many."""
    window, dialogs_shown = studio
    model = window.model
    samples: list[dict[str, float]] = []
    for cycle in range(CYCLES):
        with qtbot.waitSignal(model.placementEnded, timeout=120_000) as ended:
            assert model.run_placement() is not None
        assert ended.args == [True]
        assert model.nudge(dx=0.05)
        model.undo_stack.undo()
        model.undo_stack.redo()
        with qtbot.waitSignal(model.exported, timeout=60_000):
            model.export_glb(tmp_path / "populated.glb")
        if cycle % 10 == 9:
            assert model.save_project(tmp_path / "cycle.paak.json")
            with qtbot.waitSignal(model.fileOpened, timeout=120_000):
                model.open_project(tmp_path / "cycle.paak.json")
        samples.append(_memory_mb())
    print("memory MB per cycle:", json.dumps([round(s["window"]) for s in samples]))
    print("children MB at cycle 5 and 50:", samples[WARM_CYCLES - 1], samples[-1])
    growth = samples[-1]["window"] - samples[WARM_CYCLES - 1]["window"]
    assert growth < GROWTH_BOUND_MB, f"the window's process grew by {growth:.0f} MB"
    assert set(samples[-1]) == set(samples[WARM_CYCLES - 1])
    assert dialogs_shown == []
