"""The training corpus of the keyframe network: procedural clips from ``paak.synth``, reproducible from a seed."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from paak import synth

DEFAULT_SEED = 20240611
HELD_OUT_FRACTION = 0.2
# Clips per motion: every posture of the interaction estimator, alone and in combination.
MOTION_COUNTS: dict[str, int] = {
    "sit_down": 30,
    "stand_up": 25,
    "lie_back": 20,
    "get_up": 15,
    "walk": 25,
    "reach": 25,
    "jump": 20,
    "idle": 15,
    "crouch": 20,
    "walk_then_sit": 15,
    "sit_then_stand": 15,
    "walk_then_reach": 15,
}
TURNING = {"walk", "walk_then_sit", "walk_then_reach"}


@dataclass(frozen=True)
class Recipe:
    """Everything that generates one corpus clip: the motion, its parameters and its extra options."""

    name: str
    motion: str
    params: synth.MotionParams
    options: dict[str, float] = field(default_factory=dict)

    def generate(self) -> synth.Motion:
        """The clip's motion (deterministic)."""
        generator: Callable[..., synth.Motion] = synth.MOTIONS[self.motion]
        return generator(self.params, **self.options)

    def as_dict(self) -> dict:
        """A JSON-ready description."""
        return {"name": self.name, "motion": self.motion, "params": asdict(self.params), "options": self.options}


def _recipe(name: str, motion: str, rng: np.random.Generator) -> Recipe:
    betas = np.clip(rng.normal(0.0, 0.8, 10), -2.0, 2.0)
    params = synth.MotionParams(
        seat_height=round(float(rng.uniform(0.38, 0.8)), 3),
        bed_height=round(float(rng.uniform(0.35, 0.65)), 3),
        table_height=round(float(rng.uniform(0.6, 0.95)), 3),
        duration_scale=round(float(rng.uniform(0.75, 1.3)), 3),
        heading=round(float(rng.uniform(-np.pi, np.pi)), 4),
        betas=tuple(round(float(b), 3) for b in betas),
        jitter=0.15,
        seed=int(rng.integers(2**31)),
    )
    options: dict[str, float] = {}
    if motion in TURNING:
        options["turn"] = round(float(rng.uniform(-90.0, 90.0)), 1)
    if motion == "jump":
        options["height"] = round(float(rng.uniform(0.1, 0.3)), 3)
    return Recipe(name, motion, params, options)


def corpus_recipes(seed: int = DEFAULT_SEED, counts: dict[str, int] = MOTION_COUNTS) -> list[Recipe]:
    """The corpus's recipes, named ``<index>_<motion>``, all drawn from one seeded generator."""
    rng = np.random.default_rng(seed)
    motions = [motion for motion, count in counts.items() for _ in range(count)]
    return [_recipe(f"{index:04d}_{motion}", motion, rng) for index, motion in enumerate(motions)]


def split(recipes: list[Recipe], seed: int = DEFAULT_SEED) -> dict[str, list[str]]:
    """Training and held-out clip names: a seeded fraction of every motion is held out."""
    rng = np.random.default_rng(seed + 1)
    held_out: list[str] = []
    for motion in dict.fromkeys(recipe.motion for recipe in recipes):
        names = [recipe.name for recipe in recipes if recipe.motion == motion]
        count = max(1, round(HELD_OUT_FRACTION * len(names)))
        held_out += sorted(rng.choice(names, size=count, replace=False).tolist())
    train = [recipe.name for recipe in recipes if recipe.name not in set(held_out)]
    return {"train": train, "held_out": sorted(held_out)}


def write_corpus(
    out_dir: str | Path, seed: int = DEFAULT_SEED, progress: Callable[[int, int, str], None] | None = None
) -> list[Recipe]:
    """Generate every clip of the corpus into ``out_dir`` as AMASS-layout npz, with ``recipes.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recipes = corpus_recipes(seed)
    for index, recipe in enumerate(recipes):
        recipe.generate().save(out / f"{recipe.name}.npz")
        if progress is not None:
            progress(index + 1, len(recipes), recipe.name)
    (out / "recipes.json").write_text(json.dumps([recipe.as_dict() for recipe in recipes], indent=1))
    return recipes


def recipe_named(name: str, seed: int = DEFAULT_SEED) -> Recipe:
    """The recipe of one corpus clip, regenerated from the seed."""
    for recipe in corpus_recipes(seed):
        if recipe.name == name:
            return recipe
    raise KeyError(name)
