"""Soundness of the verifier against an independent reference (scipy's HiGHS, tests/reference.py):
for random robots of every kind, random small workspaces and tolerances,

- every ``true`` verdict survives poses and geometries (anchors and attachments perturbed within
  tolerance, corners of the tolerance box included) sampled in the workspace;
- every ``false`` witness fails: at the witness pose and at poses sampled in the witness box, the
  witness wrench is not produced for any sampled geometry;
- in mapping mode, sampled poses of inside boxes pass and those of outside boxes fail;

and these checks have teeth: a deliberately broken inside test (Rohn's sign convention flipped) is
caught by the very check the first property uses, where the correct inside test claims nothing.

Budgets are small (eps 0.01 m and 0.02 rad over workspaces of half-width 0.05 m and 0.1 rad).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, find, given, settings

import checks
import reference as ref
import solver
import strategies as S
from solver import _core
from solver.api import resolution

EPS_POSITION = 0.01
EPS_ORIENTATION = 0.02
MAX_BOXES = 3000


def small_problems(kind: str):
    return S.problems(kind=kind, max_half_position=0.05, max_half_angle=0.1)


def eps_vector(problem) -> list[float]:
    return resolution(problem, None, EPS_POSITION, EPS_ORIENTATION)[0]


def _examples(kind: str) -> int:
    # Spatial reference checks solve 64 vertex systems per pose: fewer examples.
    return max(settings.default.max_examples // (2 if kind == "spatial" else 1), 5)


def _samples(kind: str) -> dict:
    return (
        {"poses": 3, "corners": 3, "geometries": 2}
        if kind == "spatial"
        else {"poses": 5, "corners": 5, "geometries": 3}
    )


def _verify(problem):
    return solver.verify(problem, eps_position=EPS_POSITION, eps_orientation=EPS_ORIENTATION, max_boxes=MAX_BOXES)


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_every_true_verdict_survives_sampled_poses_and_geometries(kind):
    counts: Counter = Counter()

    @settings(max_examples=_examples(kind))
    @given(small_problems(kind), S.seeds())
    def run(problem, seed):
        r = _verify(problem)
        counts[r.verdict] += 1
        if r.verdict != "true":
            return
        assert r.witness is None and r.undecided == [] and r.stats.status == "complete"
        bad = checks.counterexample_to_inside(problem, np.random.default_rng(seed), **_samples(kind))
        assert bad is None, (
            f"verdict true, but the reference finds an infeasible pose: {bad}\nproblem: {problem.to_dict()}"
        )

    run()
    assert counts["true"] >= 0.1 * sum(counts.values()), counts  # the property is not vacuous


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_every_false_witness_fails_the_reference_for_sampled_geometries(kind):
    counts: Counter = Counter()

    @settings(max_examples=_examples(kind))
    @given(small_problems(kind), S.seeds())
    def run(problem, seed):
        r = _verify(problem)
        counts[r.verdict] += 1
        if r.verdict == "unknown" and r.stats.status == "complete":
            # Undecided boxes are at the resolution and inside the workspace.
            eps = eps_vector(problem)
            for b in r.undecided:
                assert all(hi - lo <= e for lo, hi, e in zip(b.min, b.max, eps))
                assert all(
                    w0 <= lo <= hi <= w1
                    for lo, hi, w0, w1 in zip(b.min, b.max, problem.workspace.min, problem.workspace.max)
                )
        if r.verdict != "false":
            return
        w = r.witness
        checks.assert_witness_is_well_formed(problem, w)
        bad = checks.counterexample_to_outside(
            problem, np.random.default_rng(seed), (w.box.min, w.box.max), wrench=w.wrench, first_pose=w.pose
        )
        assert bad is None, f"witness {w}, but the reference produces its wrench: {bad}\nproblem: {problem.to_dict()}"
        # The witness pose itself fails for the nominal geometry too (clearly, or on the boundary).
        assert ref.point_test(problem, w.pose, wrenches=w.wrench).status != "feasible"
        counts["witness checked"] += 1

    run()
    assert counts["false"] >= 0.1 * sum(counts.values()), counts


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_map_mode_inside_boxes_pass_and_outside_boxes_fail(kind):
    counts: Counter = Counter()

    @settings(max_examples=max(_examples(kind) // 2, 5))
    @given(small_problems(kind), S.seeds())
    def run(problem, seed):
        rng = np.random.default_rng(seed)
        r = _core.pave(problem.core_args(), eps_vector(problem), mode="map", max_boxes=MAX_BOXES)
        assert r["witness"] is None
        sizes = {"poses": 1, "corners": 1, "geometries": 2}
        for k in rng.permutation(len(r["inside"]))[:3]:
            bad = checks.counterexample_to_inside(problem, rng, box=r["inside"][k], **sizes)
            assert bad is None, f"inside box {r['inside'][k]}: {bad}\nproblem: {problem.to_dict()}"
            counts["inside"] += 1
        for k in rng.permutation(len(r["outside"]))[:3]:
            bad = checks.counterexample_to_outside(problem, rng, r["outside"][k], **sizes)
            assert bad is None, f"outside box {r['outside'][k]}: {bad}\nproblem: {problem.to_dict()}"
            counts["outside"] += 1

    run()
    assert counts["inside"] > 0 and counts["outside"] > 0, counts


# --- the checks have teeth ------------------------------------------------------------------------
def _claims_inside(problem, flip: bool) -> bool:
    """The Rohn-only verification (no one-shot certificate), correct or with the sign flipped:
    does it claim the whole workspace inside?"""
    r = _core.pave(
        problem.core_args(),
        eps_vector(problem),
        mode="verify",
        one_shot=False,
        flip_rohn_for_testing=flip,
        max_boxes=MAX_BOXES,
    )
    return r["status"] == "complete" and r["witness"] is None and not r["undecided"]


def _caught(problem) -> bool:
    """The soundness check refutes a claim of inside for the whole workspace."""
    return (
        checks.counterexample_to_inside(problem, np.random.default_rng(0), poses=24, corners=16, geometries=1)
        is not None
    )


def _worth_checking(problem) -> bool:
    """Search filter (fast, the core's point test): a sampled pose of the check fails."""
    xs = ref.sample_poses(problem.workspace.min, problem.workspace.max, np.random.default_rng(0), 24, 16)
    return any(not solver.point_check(problem, x.tolist()).feasible for x in xs)


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_a_flipped_rohn_sign_convention_is_caught_by_the_soundness_check(kind):
    """A deterministic search over random robots finds one where the broken inside test claims the
    workspace inside; the soundness check of the first property refutes the claim, and the correct
    inside test on the same robot does not claim it."""
    search = settings(
        max_examples=3000,
        database=None,
        derandomize=True,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    problem = find(
        small_problems(kind),
        lambda p: _claims_inside(p, flip=True) and _worth_checking(p) and _caught(p),
        settings=search,
    )
    assert _claims_inside(problem, flip=True)
    assert _caught(problem)
    assert not _claims_inside(problem, flip=False), (
        f"the correct inside test claims an infeasible workspace: {problem.to_dict()}"
    )
    assert (
        solver.verify(problem, eps_position=EPS_POSITION, eps_orientation=EPS_ORIENTATION, max_boxes=MAX_BOXES).verdict
        != "true"
    )
