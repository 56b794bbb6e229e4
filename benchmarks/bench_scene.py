"""Time loading the demo scene: grids built cold (empty cache) and loaded from the cache."""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from paak.scene import load_scene  # noqa: E402 (after the sys.path insert)

DEMO = ROOT / "paak" / "resources" / "demo" / "living_room.glb"


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (or the platform's processor string)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    """Print the machine, then cold and cached load times with grid shape and memory."""
    print(f"machine: {os.cpu_count()} CPUs, {cpu_model()}, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as cache:
        start = time.perf_counter()
        scene = load_scene(DEMO, cache_dir=cache)
        cold = time.perf_counter() - start
        start = time.perf_counter()
        load_scene(DEMO, cache_dir=cache)
        cached = time.perf_counter() - start
    megabytes = (scene.sdf.nbytes + scene.classes.nbytes + scene.floor_height.nbytes) / 1e6
    print(f"scene: {DEMO.name}, {len(scene.mesh.faces)} triangles, {len(scene.mesh.object_names)} objects")
    cells = scene.sdf.size / 1e6
    print(f"grid: {scene.shape} cells of {scene.cell} m = {cells:.1f} M cells, {megabytes:.0f} MB")
    print(f"cold load (build grids): {cold:.2f} s")
    print(f"cached load:             {cached:.2f} s")


if __name__ == "__main__":
    main()
