"""Write the validation clips of the placement-quality benchmark (paak/resources/validation/clips/, deterministic).

Each is an AMASS-layout clip from ``paak.synth`` with its authored posture per frame (key ``postures``), at
the heights of the validation rooms' furniture (paak/resources/rooms/README.md) and with body shapes, timings
and seeds none of the demo clips use. ``sit_mocap_smplh`` is written the way a real AMASS SMPL-H take is:
120 fps, 16 betas, a gender, 156 pose values (no jaw or eyes), mocap jitter, the older ``mocap_framerate``
key and the ``dmpls`` array, seated from its first frame to its last.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from paak import synth
from paak.io.clips import save_clip_npz
from paak.resources import resource

OUT = resource("validation", "clips")
TALL = (0.9, 0.3, -0.2, 0.4, 0.0, 0.1, -0.3, 0.2, 0.0, 0.1)
SLIM = (-0.6, -0.8, 0.3, 0.0, 0.2, -0.1, 0.0, 0.1, 0.0, 0.0)
MOCAP_JITTER_DEG = 0.4  # per-axis rotation noise of a marker-based solve, smoothed over three frames
MOCAP_JITTER_M = 0.002

CLIPS = {
    "sit_chair": (synth.sit_down, synth.MotionParams(seat_height=0.45, betas=TALL, duration_scale=1.1, seed=11), {}),
    "sit_bar_stool": (synth.sit_high, synth.MotionParams(seat_height=0.70, betas=SLIM, seed=12),
                      {"tuck": 20.0}),
    "lie_down": (synth.lie_back, synth.MotionParams(bed_height=0.50, betas=SLIM, duration_scale=1.15, seed=13), {}),
    "reach_table": (synth.reach, synth.MotionParams(table_height=0.71, betas=TALL, seed=14), {}),
    "reach_counter": (synth.reach, synth.MotionParams(table_height=0.95, betas=SLIM, seed=15), {}),
    "sit_stand_walk": (synth.sit_stand_walk, synth.MotionParams(seat_height=0.45, seed=16), {"steps": 3.0}),
    "walk": (synth.walk, synth.MotionParams(betas=TALL, fps=60.0, seed=17), {"steps": 4.0, "turn": 0.0}),
    "walk_short": (synth.walk, synth.MotionParams(betas=SLIM, seed=20), {"steps": 2.0, "turn": 0.0}),
    "jump_arms_up": (synth.jump, synth.MotionParams(betas=SLIM, seed=18), {"height": 0.25}),
    # Recorded on furniture 4-8 cm off the rooms' (issue 26: the touch-up's mismatched family).
    "sit_chair_s40": (synth.sit_down, synth.MotionParams(seat_height=0.40, betas=TALL, duration_scale=1.1, seed=21),
                      {}),
    "sit_chair_s50": (synth.sit_down, synth.MotionParams(seat_height=0.50, betas=TALL, duration_scale=1.1, seed=22),
                      {}),
    "sit_chair_s38": (synth.sit_down, synth.MotionParams(seat_height=0.38, betas=SLIM, seed=23), {}),
    "sit_chair_s53": (synth.sit_down, synth.MotionParams(seat_height=0.53, betas=SLIM, seed=24), {}),
    "lie_down_b45": (synth.lie_back, synth.MotionParams(bed_height=0.45, betas=SLIM, duration_scale=1.15, seed=25), {}),
    "reach_table_t66": (synth.reach, synth.MotionParams(table_height=0.66, betas=TALL, seed=26), {}),
    "reach_table_t79": (synth.reach, synth.MotionParams(table_height=0.79, betas=TALL, seed=27), {}),
}


def write_mocap_smplh(path: Path) -> None:
    """A seated take in real AMASS SMPL-H form (see the module docstring)."""
    rng = np.random.default_rng(19)
    motion = synth.sit_still(synth.MotionParams(seat_height=0.45, betas=TALL, fps=120.0, seed=19), seconds=5.0)
    frames = len(motion.poses)
    noise = rng.normal(0.0, np.radians(MOCAP_JITTER_DEG), (frames + 2, 52, 3))
    noise = (noise[:-2] + noise[1:-1] + noise[2:]) / 3
    smplh = np.concatenate([motion.poses[:, :66], motion.poses[:, 75:165]], axis=1).reshape(frames, 52, 3)
    jittered = (Rotation.from_rotvec(noise.reshape(-1, 3)) * Rotation.from_rotvec(smplh.reshape(-1, 3))).as_rotvec()
    trans = motion.trans + rng.normal(0.0, MOCAP_JITTER_M, motion.trans.shape) + [0.0, 0.0, 0.008]
    betas = np.concatenate([motion.betas, rng.normal(0.0, 0.3, 6)]).astype(np.float32)
    save_clip_npz(path, jittered.reshape(frames, 156), trans, betas, 120.0, "male",
                  extra={"dmpls": np.zeros((frames, 8), np.float32), "postures": np.asarray(motion.postures)})
    # AMASS's SMPL-H files spell the rate mocap_framerate: rewrite the key as they do.
    with np.load(path) as data:
        arrays = {("mocap_framerate" if key == "mocap_frame_rate" else key): data[key] for key in data.files}
    np.savez_compressed(path, **arrays)


def main() -> None:
    """Generate every validation clip into the output directory."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    out = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    for name, (generate, params, options) in CLIPS.items():
        motion = generate(params, **options)
        motion.save(out / f"{name}.npz")
        print(f"{name}: {len(motion.poses)} frames at {motion.fps:g} fps")
    write_mocap_smplh(out / "sit_mocap_smplh.npz")
    print("sit_mocap_smplh: 120 fps SMPL-H, 16 betas, male")


if __name__ == "__main__":
    main()
