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
    assert counts["true"] >= 3, counts  # the property is not vacuous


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
    assert counts["witness checked"] >= 3, counts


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
    return r["status"] == "complete" and r["witness"] is None and len(r["undecided"]) == 0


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


#: Robots on which the flipped inside test claims an infeasible workspace, found by the search
#: below (kept so that the test is fast; the search runs again if the solver changes under them).
FLIPPED_CASES = {
    "point2": {
        "robot": {
            "kind": "point2",
            "anchors": [
                [0.780733, 0.174515],
                [0.006345, 1.149982],
                [-0.647212, 0.470231],
                [-1.119334, -0.620659],
                [0.333738, -1.027141],
            ],
            "tolerance": {"anchors": 0.002713480123059481, "attachments": 0.0},
        },
        "tensions": {"min": 1.03, "max": 32.785},
        "wrenches": {"min": [-0.1946, -36.6003], "max": [2.7945, 55.9838]},
        "workspace": {"min": [-0.123592, -0.1], "max": [-0.059702, -0.1]},
    },
    "point3": {
        "robot": {
            "kind": "point3",
            "anchors": [
                [0.027926, -1.405532, 0.005062],
                [-0.9416, 0.536673, 0.674836],
                [0.882721, -0.15369, -1.050617],
            ],
            "tolerance": {"anchors": 0.0027478586168952547, "attachments": 0.0},
        },
        "tensions": {"min": 2.0, "max": 78.273},
        "wrenches": {"min": [5.1825, -31.53, -16.1551], "max": [8.3896, 0.1801, -16.1551]},
        "workspace": {"min": [-0.053911, -0.0, 0.04], "max": [0.019515, 0.0, 0.04]},
    },
    "planar": {
        "robot": {
            "kind": "planar",
            "anchors": [
                [-0.000195, -1.335977],
                [0.911229, -0.230784],
                [0.550836, 0.853272],
                [-0.067224, 0.797171],
                [-1.006363, -0.085631],
            ],
            "attachments": [
                [-0.042956, -0.041707],
                [0.093918, -0.023786],
                [0.016271, 0.025204],
                [-0.012572, 0.149079],
                [-0.111778, -0.009511],
            ],
            "tolerance": {"anchors": 1.175494351e-38, "attachments": 0.001662230118324991},
        },
        "tensions": {"min": [1.079, 0.747, 0.752, 0.387, 0.704], "max": [6.028, 4.042, 6.864, 7.506, 7.355]},
        "wrenches": {"min": [0.1208, 0.7589, 0.1668], "max": [0.1208, 0.7589, 0.7125]},
        "workspace": {"min": [0.0, 0.08892, -0.224307], "max": [0.0, 0.08892, -0.224307]},
    },
    "spatial": {
        "robot": {
            "kind": "spatial",
            "anchors": [
                [0.507378, 0.095433, -0.611114],
                [-0.54242, 0.111534, -0.577357],
                [0.881521, -0.865963, -0.616698],
                [0.561961, 0.975377, -0.164966],
                [-1.30771, -0.644629, 0.3361],
                [0.800479, -0.062028, 0.20714],
                [-0.583674, 0.484023, 0.498694],
                [-0.103711, -0.694896, 0.382576],
                [0.373187, -0.068137, 0.704336],
            ],
            "attachments": [
                [-0.00431, 0.001944, -0.029625],
                [0.003591, -0.02728, -0.095769],
                [-0.004489, -0.029011, -0.006179],
                [0.039748, 0.092227, -0.047023],
                [-0.030699, -0.012696, 0.006619],
                [0.140891, -0.005391, 0.018002],
                [-0.022379, 0.053302, 0.026066],
                [0.040661, -0.037644, 0.07092],
                [0.055133, -0.004403, 0.096768],
            ],
            "tolerance": {"anchors": 0.0007890853732758713, "attachments": 0.0007890853732758713},
        },
        "tensions": {
            "min": [0.05, 0.124, 0.111, 0.051, 0.106, 0.051, 0.07, 0.066, 0.06],
            "max": [117.696, 130.129, 79.911, 122.186, 77.558, 103.408, 70.069, 82.936, 94.854],
        },
        "wrenches": {
            "min": [62.6444, -21.9186, -30.9397, 3.4995, 2.8951, -3.345],
            "max": [62.6444, -21.9186, -24.542, 7.5897, 4.4246, -2.5172],
        },
        "workspace": {
            "min": [0.0, -0.033022, 0.016991, 0.006997, -0.161309, 0.098898],
            "max": [0.0, 0.033022, 0.016991, 0.006997, -0.161309, 0.230984],
        },
    },
}


def _flipped_case(kind: str):
    def qualifies(p) -> bool:
        return _claims_inside(p, flip=True) and _worth_checking(p) and _caught(p)

    known = solver.Problem.from_dict(FLIPPED_CASES[kind])
    if qualifies(known):
        return known
    search = settings(
        max_examples=5000,
        database=None,
        derandomize=True,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    return find(small_problems(kind), qualifies, settings=search)


@pytest.mark.parametrize("kind", S.KIND_NAMES)
def test_a_flipped_rohn_sign_convention_is_caught_by_the_soundness_check(kind):
    """A robot (kept from, or found by, a deterministic search over random robots) where the broken
    inside test claims the workspace inside: the soundness check of the first property refutes the
    claim, and the correct inside test on the same robot does not claim it."""
    problem = _flipped_case(kind)
    assert _claims_inside(problem, flip=True)
    assert _caught(problem)
    assert not _claims_inside(problem, flip=False), (
        f"the correct inside test claims an infeasible workspace: {problem.to_dict()}"
    )
    r = solver.verify(problem, eps_position=EPS_POSITION, eps_orientation=EPS_ORIENTATION, max_boxes=MAX_BOXES)
    assert r.verdict != "true"
