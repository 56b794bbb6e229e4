"""Train the posture forest (paak/resources/postures/posture_forest.npz) on generated clips with authored postures.

Run: .venv/bin/python scripts/train_postures.py [--seed N] [--out PATH]

Prints the held-out confusion table (authored posture against the estimate, with the runtime smoothing).
"""

from __future__ import annotations

import argparse
import time

from tqdm import tqdm

from paak.posture import MODEL_PATH
from paak.posture_training import DEFAULT_SEED, confusion, confusion_markdown, fit, generate, split


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--out", default=str(MODEL_PATH))
    args = parser.parse_args()
    started = time.perf_counter()
    with tqdm(unit="clip", desc="generating") as bar:

        def advance(done: int, total: int, name: str) -> None:
            bar.total = total
            bar.set_postfix_str(name, refresh=False)
            bar.update(done - bar.n)

        clips = generate(args.seed, advance)
    train, held_out = split(clips, args.seed)
    forest = fit(train, args.seed)
    forest.save(args.out)
    frames = sum(len(clip.labels) for clip in train)
    print(f"trained on {len(train)} clips ({frames} frames), {len(held_out)} held out, "
          f"{time.perf_counter() - started:.0f} s; wrote {args.out}")
    print("held-out clips:")
    print(confusion_markdown(confusion(forest, held_out)))


if __name__ == "__main__":
    main()
