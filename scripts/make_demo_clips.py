"""Write the committed demo clips in paak/resources/clips/ (AMASS-layout SMPL-X .npz, deterministic)."""

from __future__ import annotations

import argparse
from pathlib import Path

from paak import synth
from paak.resources import resource

# Heights of the demo scene's furniture: sofa seat 0.43 and chair seat 0.45 (one clip fits both),
# bed top 0.45, table top 0.74.
DEMO_CLIPS = {
    "sit_down": (synth.sit_down, synth.MotionParams(seat_height=0.44)),
    "lie_back": (synth.lie_back, synth.MotionParams(bed_height=0.45)),
    "walk": (synth.walk, synth.MotionParams(fps=60.0)),
    "reach_table": (synth.reach, synth.MotionParams(table_height=0.74)),
}


def main() -> None:
    """Generate every demo clip into the output directory."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--out", type=Path, default=resource("clips")
    )
    out = parser.parse_args().out
    for name, (generate, params) in DEMO_CLIPS.items():
        motion = generate(params)
        motion.save(out / f"{name}.npz")
        print(f"{name}: {len(motion.poses)} frames at {motion.fps:g} fps")


if __name__ == "__main__":
    main()
