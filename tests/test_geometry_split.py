"""Bisection in the geometry (issue 17): pose boxes undecided at the resolution, proven inside by
halving the tolerance box instead of the pose box (solver/core/src/geosplit.rs).

A box so proven must hold for every geometry within tolerance: the soundness test samples poses
of such boxes and geometries of the whole tolerance box (its corners first) and checks each with
the exact point test on a problem built with that geometry (no tolerance). The verdict guards: the
planar hp = -0.1 robot with 2 and 3 mm stays not true; the split counts are reported.
"""

from __future__ import annotations

import numpy as np
import pytest
import reference as ref
from commands import wfw
from test_tolerance import exact_status_for

import solver
from solver import _core, examples


def with_geometry(problem: solver.Problem, anchors: np.ndarray, attachments: np.ndarray) -> solver.Problem:
    """The problem with this exact geometry and no tolerance."""
    d = problem.model_dump()
    d["robot"]["anchors"] = anchors.tolist()
    d["robot"]["attachments"] = attachments.tolist()
    d["robot"]["tolerance"] = {"anchors": 0.0, "attachments": 0.0}
    return solver.Problem.model_validate(d)


def boxes_proven_by_geometry(problem: solver.Problem, want: int, eps: float = 0.01) -> list[np.ndarray]:
    """Boxes left undecided at ``eps`` without geometry bisection that a verification of that box
    alone proves with it (each verified as its own start box)."""
    n = problem.n
    before = _core.pave(problem.core_args(), [eps] * n, mode="verify", geometry_splits=0, max_boxes=100_000)
    assert before["witness"] is None
    out = []
    for b in before["undecided"]:
        r = _core.pave(problem.core_args(), [eps] * n, mode="verify", start=[(b[0].tolist(), b[1].tolist())])
        if r["witness"] is None and not len(r["undecided"]) and r["status"] == "complete":
            assert r["geometry_proven"] == 1 and sum(r["geometry_splits"].values()) > 0
            out.append(b)
            if len(out) >= want:
                break
    return out


@pytest.mark.parametrize(
    "make",
    [lambda: examples.planar(lp=0.2, hp=-0.1, tolerance=0.003), lambda: examples.cube8(0.3, tolerance=0.001)],
    ids=["planar-hp-0.1-tol0.003", "cube8-s0.3-tol0.001"],
)
def test_boxes_proven_by_geometry_bisection_hold_for_sampled_geometries(make):
    problem = make()
    boxes = boxes_proven_by_geometry(problem, want=6)
    assert len(boxes) >= 3, f"only {len(boxes)} boxes proven by geometry bisection"
    rng = np.random.default_rng(1717)
    checked = 0
    for b in boxes:
        poses = ref.sample_poses(b[0], b[1], rng, 2, 4)
        for a, att in ref.sample_geometries(problem, rng, 7):
            exact = with_geometry(problem, a, att)
            for x in poses:
                assert solver.point_check(exact, x.tolist()).feasible or exact_status_for(problem, x, a, att) != "infeasible", (
                    f"box {b.tolist()} proven inside, but pose {x.tolist()} is infeasible for anchors "
                    f"{a.tolist()}, attachments {att.tolist()}"
                )
                checked += 1
    assert checked >= 3 * 7 * 6


@pytest.mark.parametrize("tol", [0.002, 0.003])
def test_planar_hp_minus_0_1_stays_not_true_with_geometry_bisection(tol):
    problem = examples.planar(lp=0.2, hp=-0.1, tolerance=tol)
    r = solver.verify(problem, eps=0.01, geometry_splits=64)
    assert r.stats.status == "complete"
    assert r.verdict != "true"
    # The bisection ran, and some boxes it could not prove stay undecided.
    assert sum(r.stats.geometry_splits.values()) > 0 and len(r.undecided) > 0
    assert all(k.startswith(("anchors[", "attachments[")) for k in r.stats.geometry_splits)


def test_geometry_bisection_decides_boxes_and_is_reported(tmp_path):
    """Fewer undecided boxes with the bisection than without (each box it proves is one fewer),
    the same counts on one thread, nothing to split without tolerances, and the counts in
    `wfw verify`'s text."""
    problem = examples.planar(lp=0.2, hp=-0.1, tolerance=0.002)
    off = solver.verify(problem, eps=0.01, geometry_splits=0)
    on = solver.verify(problem, eps=0.01)
    assert off.stats.geometry_splits == {} and off.stats.geometry_proven == 0
    assert on.stats.geometry_proven > 0 and len(on.undecided) < len(off.undecided)
    assert on.stats.geometry_proven == len(off.undecided) - len(on.undecided)
    again = solver.verify(problem, eps=0.01, threads=1)
    assert again.stats.geometry_splits == on.stats.geometry_splits and len(again.undecided) == len(on.undecided)
    nominal = solver.verify(examples.planar(lp=0.2, hp=-0.1), eps=0.01)
    assert nominal.stats.geometry_splits == {}
    path = tmp_path / "planar.json"
    path.write_text(problem.model_dump_json())
    out = wfw("verify", path, "--eps", "0.01")
    line = next((x for x in out.stdout.splitlines() if x.startswith("geometry: ")), None)
    assert line is not None, out.stdout + out.stderr
    assert f"{sum(on.stats.geometry_splits.values())} tolerance splits, {on.stats.geometry_proven} boxes proven" in line


def test_geometry_splits_option_is_checked():
    problem = examples.planar(lp=0.2, hp=-0.1, tolerance=0.002)
    for bad in (-1, 1.5, True):
        with pytest.raises(solver.OptionError, match="geometry_splits"):
            solver.verify(problem, eps=0.01, geometry_splits=bad)


def test_certificate_of_a_true_reached_by_geometry_bisection_names_it():
    """A `true` that needed the geometry bisection: the map at its resolution leaves those boxes
    undecided (maps do not bisect the geometry), so the certificate takes them as boxes to prove
    with its hull proofs, splitting pose and geometry; where those cannot prove one (here, next to
    the workspace boundary) the error says that the verification proved it by bisecting the
    geometry, instead of a bare count of undecided map boxes."""
    from solver import certificate

    problem = examples.planar(lp=0.2, hp=-0.1, tolerance=0.0011)
    r = solver.verify(problem, eps=0.01)
    assert r.verdict == "true" and r.stats.geometry_proven > 0
    with pytest.raises(certificate.CertificateBuildError, match=r"proved \d+ boxes by bisecting the geometry") as e:
        certificate.build(problem, r, max_depth=10)
    assert "cannot be proven inside" in str(e.value)
