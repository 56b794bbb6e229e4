"""Generate the keyframe network's training corpus (not committed) and the train/held-out split."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

from paak.corpus import DEFAULT_SEED, split, write_corpus
from paak.resources import resource

SPLIT_PATH = resource("keyframes", "split.json")


def main() -> None:
    """Write every corpus clip into the output directory; ``--split`` also rewrites split.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out", type=Path, help="directory for the generated .npz clips")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--split", action="store_true", help=f"write the split to {SPLIT_PATH}")
    args = parser.parse_args()
    with tqdm(unit="clip", desc="generating") as bar:

        def advance(done: int, total: int, name: str) -> None:
            bar.total = total
            bar.set_postfix_str(name, refresh=False)
            bar.update(done - bar.n)

        recipes = write_corpus(args.out, args.seed, advance)
    if args.split:
        existing = json.loads(SPLIT_PATH.read_text()) if SPLIT_PATH.exists() else {}
        existing.update({"seed": args.seed, **split(recipes, args.seed)})
        SPLIT_PATH.parent.mkdir(parents=True, exist_ok=True)
        SPLIT_PATH.write_text(json.dumps(existing, indent=1) + "\n")
    print(f"{len(recipes)} clips in {args.out}")


if __name__ == "__main__":
    main()
