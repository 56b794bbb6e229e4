"""The PyInstaller bundle: its size by component and its start-up time to the first drawn frame.

Run after `make bundle`: .venv/bin/python benchmarks/bench_bundle.py [--bundle dist/paak-studio]
Start-up runs `paak-studio DEMO_SCENE DEMO_CLIP --screenshot OUT.png` (the window, the scene and clip loaded,
the first frame rendered and grabbed) in a clean environment with a fresh HOME: first with the scene-grid
cache empty, then with it filled; `paak --version` gives the cost of starting the executable and importing.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def folder_sizes(internal: Path) -> Counter[str]:
    """Bytes per top-level entry of _internal/ (a package folder, or a shared library)."""
    sizes: Counter[str] = Counter()
    for path in internal.rglob("*"):
        if path.is_file() and not path.is_symlink():
            top = path.relative_to(internal).parts[0]
            sizes[top] += path.stat().st_size
    return sizes


def timed(command: list[str], home: Path) -> float:
    """Seconds to run ``command`` with nothing of this environment but PATH and a given HOME."""
    started = time.perf_counter()
    subprocess.run(command, env={"PATH": "/usr/bin:/bin", "HOME": str(home)}, check=True, capture_output=True,
                   timeout=900)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--bundle", default=str(ROOT / "dist" / "paak-studio"))
    args = parser.parse_args()
    bundle = Path(args.bundle).resolve()
    internal = bundle / "_internal"
    if not internal.is_dir():
        print(f"no bundle at {bundle}: run `make bundle` first")
        return
    print(f"{platform.node()}: {os.cpu_count()} cores, {platform.platform()}")

    sizes = folder_sizes(internal)
    total = sum(sizes.values()) + sum(p.stat().st_size for p in bundle.iterdir() if p.is_file())
    print(f"bundle {bundle}: {total / 2**20:.0f} MiB on disk")
    for name, size in sizes.most_common(12):
        print(f"  {name:<40} {size / 2**20:8.1f} MiB  {100 * size / total:5.1f} %")
    tarballs = sorted(bundle.parent.glob("paak-studio-*.tar.gz"))
    for tarball in tarballs:
        print(f"tarball {tarball.name}: {tarball.stat().st_size / 2**20:.0f} MiB")

    scene = internal / "paak" / "resources" / "demo" / "living_room.glb"
    clip = internal / "paak" / "resources" / "clips" / "sit_down.npz"
    with tempfile.TemporaryDirectory() as folder:
        home = Path(folder)
        version = timed([str(bundle / "paak"), "--version"], home)
        shot = [str(bundle / "paak-studio"), str(scene), str(clip), "--screenshot", str(home / "shot.png")]
        cold = timed(shot, home)
        warm = timed(shot, home)
    print(f"paak --version: {version:.2f} s (start the executable, unpack nothing, import the CLI)")
    print(f"paak-studio to the first drawn frame, saved: {cold:.1f} s with an empty grid cache, "
          f"{warm:.1f} s with the grids cached")


if __name__ == "__main__":
    main()
