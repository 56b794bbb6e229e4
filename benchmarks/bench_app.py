"""Responsiveness of the desktop application on the demo: the room drawn after the process started, view frame
rate while orbiting (a mouse drag, one actor then three) and playing (frames delivered to the widget per
second), a weight edit, Run to first live seed and to result against the command line's placement of the same
clip, Place all of three actors.

Run: .venv/bin/python benchmarks/bench_app.py [--size 1400x900] [--seconds 6]
     .venv/bin/python benchmarks/bench_app.py --live-every 400,1000 [--runs 12]: only Runs, alternating how often
     live seeds redraw (milliseconds), each Run's time and live frames, and the median of each
Offscreen (QT_QPA_PLATFORM=offscreen, EGL_PLATFORM=surfaceless). Also reports the longest stall of the
GUI event loop (a 10 ms QTimer's largest gap) during each phase, and the cost of one weight edit. The last line
is the main figures as JSON (``benchmarks/bench_speed.py`` reads it).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("EGL_PLATFORM", "surfaceless")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from PySide6.QtCore import QEvent, QPointF, QSettings, Qt, QTimer
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication, QWidget

from app.main import wait_until


def seconds_since_process_start() -> float:
    """How long this process has run, from the kernel's record of its start (imports included)."""
    start_ticks = float(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return uptime - start_ticks / os.sysconf("SC_CLK_TCK")


class StallMeter:
    """The largest gap between ticks of a 10 ms timer: how long the GUI thread was busy at most."""

    def __init__(self) -> None:
        self.timer = QTimer(interval=10, timeout=self._tick)
        self.worst = 0.0
        self.last = time.perf_counter()

    def _tick(self) -> None:
        now = time.perf_counter()
        self.worst = max(self.worst, now - self.last)
        self.last = now

    def start(self) -> StallMeter:
        self.worst, self.last = 0.0, time.perf_counter()
        self.timer.start()
        return self

    def stop(self) -> float:
        self.timer.stop()
        return self.worst * 1000


class OrbitDrag:
    """A left-button drag across the view, a mouse move every 16 ms, as a hand orbiting the camera sends."""

    def __init__(self, view: QWidget) -> None:
        self.view, self.x = view, 0.0
        self.timer = QTimer(interval=16, timeout=self._move)

    def _send(self, kind: QEvent.Type, buttons: Qt.MouseButton) -> None:
        position = QPointF(self.view.width() / 2 + self.x, self.view.height() / 2)
        event = QMouseEvent(kind, position, self.view.mapToGlobal(position), Qt.MouseButton.LeftButton, buttons,
                            Qt.KeyboardModifier.NoModifier)
        QApplication.sendEvent(self.view, event)

    def _move(self) -> None:
        self.x = (self.x + 4) % 200  # 1.6 degrees a move
        self._send(QEvent.Type.MouseMove, Qt.MouseButton.LeftButton)

    def start(self) -> None:
        self._send(QEvent.Type.MouseButtonPress, Qt.MouseButton.LeftButton)
        self.timer.start()

    def stop(self) -> None:
        self.timer.stop()
        self._send(QEvent.Type.MouseButtonRelease, Qt.MouseButton.NoButton)


def command_line_seconds(scene: object, prepared: object, weights: object, repeats: int = 2) -> float:
    """The median seconds of the command line's placement (``paak place``'s ``run_placement``) of the clip, after
    one untimed run (its one-time loading)."""
    from paak.pipeline import run_placement

    times = []
    for _ in range(repeats + 1):
        started = time.perf_counter()
        run_placement(scene, prepared, weights)
        times.append(time.perf_counter() - started)
    return sorted(times[1:])[len(times[1:]) // 2]


def compare_live_redraws(args: argparse.Namespace, model: object, view: object,
                         placing: Callable[[Callable[[], object], float], tuple[float, float, int, float]]) -> None:
    """Runs in one window, alternating the live seeds' redraw interval: on a shared machine only runs side by side
    compare."""
    intervals = [int(ms) for ms in args.live_every.split(",")]
    seconds: dict[int, list[float]] = {ms: [] for ms in intervals}
    for run in range(args.runs):
        interval = intervals[run % len(intervals)]
        view._live.setInterval(interval)
        _, total, drawn, _ = placing(model.run_placement, 300)
        seconds[interval].append(total)
        print(f"Run {run} with live seeds every {interval} ms: {total:.2f} s, {drawn} frames drawn")
        wait_until(lambda: False, 1.5)  # the candidates' metrics measured, the view at rest
    for interval, values in seconds.items():
        print(f"live seeds every {interval} ms: median Run {statistics.median(values):.2f} s over {len(values)}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--size", default="1400x900")
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--live-every", help="only Runs, alternating these live redraw intervals (ms, comma-separated)")
    parser.add_argument("--runs", type=int, default=12, help="with --live-every: how many Runs")
    args = parser.parse_args()
    from app.render_process import start_early

    start_early()  # as app.main does, before the heavy imports
    from app.window import MainWindow  # here, not above: the render process re-imports this script
    from paak.pipeline import DEMO_CLIP, DEMO_SCENE

    width, height = (int(v) for v in args.size.split("x"))
    app = QApplication.instance() or QApplication([])
    settings = QSettings(str(Path(tempfile.mkdtemp()) / "bench.ini"), QSettings.Format.IniFormat)
    window = MainWindow(settings=settings)
    window.resize(width, height)
    window.show()
    model, view, meter = window.model, window.view, StallMeter()
    print(f"{os.cpu_count()} cores; window {width}x{height}")
    room: list[float] = []  # seconds after the process started when the first frame of the room was shown
    view.frameShown.connect(lambda serial: room or view.shown.scene is None or room.append(
        seconds_since_process_start()))

    started = time.perf_counter()
    meter.start()
    model.open_scene(DEMO_SCENE)
    model.add_clip(DEMO_CLIP)
    wait_until(lambda: model.scene is not None and model.prepared is not None, 300)
    loaded = time.perf_counter() - started
    shown = view.request()
    wait_until(lambda: view.shown_serial >= shown, 60)
    first = time.perf_counter() - started
    print(f"scene + clip loaded in workers: {loaded:.2f} s; a frame of both shown after {first:.2f} s "
          f"({seconds_since_process_start():.2f} s after the process started); the room first drawn "
          f"{room[0]:.2f} s after the process started; longest GUI stall {meter.stop():.0f} ms")
    figures: dict[str, float] = {"room_drawn_after_start_s": room[0]}

    size = view.render_size()
    frames: list[float] = []
    view.frameShown.connect(lambda serial: frames.append(time.perf_counter()))

    def frame_rate(label: str, start: Callable[[], object], stop: Callable[[], object]) -> float:
        frames.clear()
        meter.start()
        start()
        wait_until(lambda: False, args.seconds)
        stop()
        stall = meter.stop()
        count = len(frames)
        fps = (count - 1) / (frames[-1] - frames[0]) if count > 1 else 0.0
        shown = view.image.size().toTuple()
        print(f"{label} at {size[0]}x{size[1]} render size: {fps:.1f} frames/s ({count} frames of "
              f"{shown[0]}x{shown[1]} delivered in {args.seconds:.0f} s, last render "
              f"{1000 * view.last_render_s:.0f} ms); longest GUI stall {stall:.0f} ms")
        return fps

    def orbit(label: str) -> float:
        drag = OrbitDrag(view)
        return frame_rate(f"orbiting {label} (a mouse drag, a move every 16 ms)", drag.start, drag.stop)

    figures["orbit_fps"] = orbit("one actor")
    figures["playback_fps"] = frame_rate(f"playing the clip ({model.fps:.0f} frames/s)",
                                         lambda: window.timeline.set_playing(True),
                                         lambda: window.timeline.set_playing(False))

    meter.start()
    edits = 40
    edit_started = time.perf_counter()
    for index in range(edits):
        model.drag_weight(index % model.frames, 0.5 + 0.01 * index, gesture=1)
        app.processEvents()
    per_edit = (time.perf_counter() - edit_started) / edits * 1000
    model.undo_stack.undo()
    app.processEvents()
    print(f"one weight drag step (model, undo stack, curves redraw): {per_edit:.1f} ms; longest GUI stall "
          f"{meter.stop():.0f} ms")

    def placing(start: Callable[[], object], timeout_s: float) -> tuple[float, float, int, float]:
        """Seconds from ``start()`` to its first live seed and to its end, live frames drawn, longest stall."""
        first_seed: list[float] = []
        model.liveChanged.connect(lambda: first_seed or first_seed.append(time.perf_counter()))
        meter.start()
        frames.clear()
        started = time.perf_counter()
        start()
        wait_until(lambda: not model.placing, timeout_s)
        total = time.perf_counter() - started
        return (first_seed[0] - started if first_seed else float("nan")), total, len(frames), meter.stop()

    if args.live_every:
        compare_live_redraws(args, model, view, placing)
        window.shutdown()
        return
    seed, total, drawn, stall = placing(model.run_placement, 300)
    print(f"placement: Run to first live seed {seed:.2f} s, to result {total:.2f} s ({drawn} live frames "
          f"drawn); longest GUI stall {stall:.0f} ms; metrics {model.metrics}")
    figures["run_to_result_s"] = total
    figures["command_line_s"] = command_line_seconds(model.scene, model.prepared, model.weights)
    figures["run_to_command_line"] = total / figures["command_line_s"]
    print(f"the command line's placement of the same clip: {figures['command_line_s']:.2f} s; Run to result / "
          f"command line {figures['run_to_command_line']:.2f}")

    model.duplicate_actor(model.session.actors[0])
    model.duplicate_actor(model.session.actors[0])
    wait_until(lambda: False, 1.0)  # the duplicates' bodies are the first's: nothing new to send
    view.fit_scene()
    figures["orbit_fps_three_actors"] = orbit("three actors")

    _, total, drawn, stall = placing(model.place_all, 600)
    inter = model.session.inter_actor()
    print(f"Place all, three actors: {total:.2f} s ({drawn} live frames drawn); longest GUI stall "
          f"{stall:.0f} ms; closest approach between bodies {inter['closest_m']:.3f} m")
    window.shutdown()
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
