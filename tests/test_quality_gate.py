"""The quality gate (issue 24): a subset of the validation benchmark on the default method, in make test-all.

``paak/resources/validation/gate.json`` lists cases that succeeded at a recorded baseline commit (judged by
``paak.validation`` on the meshes, apart from the objective, as ``benchmarks/bench_quality.py`` does). A case
that passed there and fails here fails the gate, so that a speed change cannot ship a wrong answer again. The
list is the benchmark's, not tuned: to move the baseline, run the benchmark, and record the cases and commit.
"""

from __future__ import annotations

import pytest

from paak.io.json_file import read_json
from paak.io.scenes import load_scene_mesh
from paak.pipeline import prepare_clip, run_placement, weigh
from paak.scene import load_scene
from paak.validation import VALIDATION, MeshJudge, authored_postures, judge, load_cases

pytestmark = pytest.mark.slow
GATE = read_json(VALIDATION / "gate.json")
CASES = {case.name: case for case in load_cases()}


def test_the_gate_names_cases_of_the_benchmark() -> None:
    assert set(GATE["passed"]) <= set(CASES) and len(GATE["passed"]) >= 10


@pytest.mark.parametrize("name", GATE["passed"])
def test_a_case_that_passed_at_the_baseline_still_passes(name: str) -> None:
    case = CASES[name]
    prepared = prepare_clip(case.clip)
    outcome = run_placement(load_scene(case.room, scale=case.scale), prepared, weigh(prepared, GATE["method"]))
    verdict = judge(MeshJudge(load_scene_mesh(case.room, scale=case.scale)), prepared.body, outcome.transform,
                    authored_postures(case.clip, prepared.clip.source_frames), case.rule)
    assert verdict.success, f"{name} passed at {GATE['baseline']} and fails now: {'; '.join(verdict.reasons)}"
