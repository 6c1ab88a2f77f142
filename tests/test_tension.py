"""``solver.tension_distribution``: agrees with an independent LP (HiGHS, for feasibility) and QP
(scipy's SLSQP, for the tensions themselves) at random poses of random robots, respects the
tension limits, reports unreachable wrenches as not feasible, and reuses one OSQP workspace."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st
from reference import vertex_margins, wrench_matrix
from scipy.optimize import minimize
from strategies import problems

import solver
from solver import examples, tension
from solver.errors import OptionError

#: Reference margins (fraction of the tension range) closer to 0 than this are not judged.
BAND = 1e-4


def reference_qp(w: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray) -> np.ndarray:
    """min |tau - c|^2 s.t. W tau = f, lo <= tau <= hi, through its dual (a smooth concave function
    of n multipliers, maximised by BFGS): tau(lam) = clip(c + W^T lam / 2, lo, hi)."""

    def tau_of(lam: np.ndarray) -> np.ndarray:
        return np.clip(c + 0.5 * (w.T @ lam), lo, hi)

    def negative_dual(lam: np.ndarray) -> tuple[float, np.ndarray]:
        t = tau_of(lam)
        r = w @ t - f
        return -(float(np.sum((t - c) ** 2)) - float(lam @ r)), r

    res = minimize(negative_dual, np.zeros(len(f)), jac=True, method="BFGS", options={"gtol": 1e-11, "maxiter": 2000})
    tau = tau_of(res.x)
    assert np.max(np.abs(w @ tau - f)) <= 1e-6 * (1 + np.max(np.abs(f))), res.message
    return tau


def margin_bound(w: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """An upper bound of the margin from the independent vertex test: with limits narrowed by d on
    both sides, f stays producible only while d is at most this (bisection, 40 steps)."""
    a, b = 0.0, float(np.min(hi - lo)) / 2
    for _ in range(40):
        d = 0.5 * (a + b)
        if vertex_margins(w, f[None, :], lo + d, hi - d)[0] >= 0:
            a = d
        else:
            b = d
    return b


def nominal_w(problem, pose) -> np.ndarray:
    a = np.array(problem.robot.anchors, dtype=float)
    b = np.zeros_like(a) if problem.robot.attachments is None else np.array(problem.robot.attachments)
    return wrench_matrix(problem.kind, pose, a, b)[0]


@given(problem=problems(tolerance=False), data=st.data(), method=st.sampled_from(["min-norm", "centred", "min-max"]))
def test_tension_distribution_agrees_with_independent_lp_and_qp_at_random_poses(problem, data, method):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    lo_x, hi_x = np.array(problem.workspace.min), np.array(problem.workspace.max)
    pose = lo_x + (hi_x - lo_x) * rng.uniform(size=problem.n)
    # A wrench in the box, or (one time in three) well beyond it.
    f_lo, f_hi = np.array(problem.wrenches.min), np.array(problem.wrenches.max)
    f = f_lo + (f_hi - f_lo) * rng.uniform(size=problem.n)
    if rng.uniform() < 1 / 3:
        f = f * 3.0 + rng.normal(size=problem.n)
    lo, hi = np.array(problem.tau_min), np.array(problem.tau_max)
    w = nominal_w(problem, pose)
    margin = float(vertex_margins(w, f[None, :], lo, hi)[0])

    result = solver.tension_distribution(problem, pose.tolist(), f.tolist(), method=method)

    assert result.method == method
    event("feasible" if margin > BAND else "infeasible" if margin < -BAND else "boundary")
    if margin > BAND:
        assert result.feasible, (margin, result)
        tau = np.array(result.tensions)
        assert np.all(tau >= lo) and np.all(tau <= hi)
        assert np.max(np.abs(w @ tau - f)) <= 1e-6 * (1 + np.max(np.abs(f)))
        # The feasibility margin: tensions kept that far from both limits still produce f.
        assert result.margin is not None and 0 <= result.margin <= margin_bound(w, f, lo, hi) + 1e-6
        if method == "min-max":
            # No tension distribution has a smaller largest tension: none within [lo, max(tau) - tol].
            top = float(np.max(tau))
            if top - 1e-4 * np.max(hi - lo) > np.max(lo):
                squeezed = np.minimum(hi, top - 1e-4 * np.max(hi - lo))
                assert vertex_margins(w, f[None, :], lo, squeezed)[0] < BAND
            return
        c = np.zeros(problem.m) if method == "min-norm" else 0.5 * (lo + hi)
        ref = reference_qp(w, f, lo, hi, c)
        # Ours is the optimum: no worse than the reference's objective, and the same point.
        assert np.sum((tau - c) ** 2) <= np.sum((ref - c) ** 2) * (1 + 1e-6) + 1e-8
        assert np.allclose(tau, ref, atol=1e-4 * np.max(hi - lo))
    elif margin < -BAND:
        assert not result.feasible, (margin, result)
        assert result.tensions is None


def test_min_norm_and_centred_differ_and_are_each_optimal_at_the_paper_robot():
    p = examples.get("planar-hp-0.1")
    pose, f = [0.1, -0.05, 0.2], [5.0, -3.0, 0.2]
    lo, hi = np.array(p.tau_min), np.array(p.tau_max)
    w = nominal_w(p, pose)
    small = solver.tension_distribution(p, pose, f, method="min-norm")
    mid = solver.tension_distribution(p, pose, f, method="centred")
    assert small.feasible and mid.feasible
    assert np.linalg.norm(small.tensions) < np.linalg.norm(mid.tensions)
    assert np.linalg.norm(np.array(mid.tensions) - (lo + hi) / 2) < np.linalg.norm(
        np.array(small.tensions) - (lo + hi) / 2
    )
    assert np.allclose(small.tensions, reference_qp(w, np.array(f), lo, hi, np.zeros(4)), atol=1e-5)
    assert min(small.tensions) == pytest.approx(1.0)  # least norm sits on the lower limit


def test_unreachable_wrench_is_reported_not_feasible():
    p = examples.get("planar-hp-0.1")
    result = solver.tension_distribution(p, [0.0, 0.0, 0.0], [500.0, 0.0, 0.0])
    assert not result.feasible
    assert result.tensions is None


def test_spatial_robot_tensions_respect_per_cable_limits():
    d = examples.get("cube8-s0.2").to_dict()
    d["tensions"] = {"min": [1.0 + k for k in range(8)], "max": [500.0 - 10 * k for k in range(8)]}
    p = solver.Problem.from_dict(d)
    result = solver.tension_distribution(p, [0.05, 0, -0.05, 0.1, 0, 0], [10, -10, 10, 0.5, 0, -0.5], "centred")
    assert result.feasible
    tau = np.array(result.tensions)
    assert np.all(tau >= np.array(p.tau_min)) and np.all(tau <= np.array(p.tau_max))


def test_the_osqp_workspace_is_set_up_once_per_kind_and_cable_count():
    p = examples.get("planar-hp-0.1")
    solver.tension_distribution(p, [0, 0, 0], [1, 1, 0])
    qp = tension._CACHE[("planar", 4)]
    for k in range(3):
        solver.tension_distribution(p, [0.01 * k, 0, 0], [1, -1, 0.1], method="centred")
    assert tension._CACHE[("planar", 4)] is qp


@pytest.mark.parametrize(
    ("pose", "wrench", "method", "field"),
    [
        ([0, 0], [0, 0, 0], "min-norm", "pose"),
        ([0, 0, 0], [0, 0], "min-norm", "wrench"),
        ([0, 0, float("nan")], [0, 0, 0], "min-norm", "pose"),
        ([0, 0, 0], [0, 0, 0], "least", "method"),
    ],
)
def test_bad_arguments_raise_option_errors_naming_the_argument(pose, wrench, method, field):
    with pytest.raises(OptionError) as err:
        solver.tension_distribution(examples.get("planar-hp-0.1"), pose, wrench, method=method)
    assert err.value.field == field


def test_wfw_tensions_labels_every_cable_per_wrench_vertex_and_exits_by_feasibility(tmp_path):
    from click.testing import CliRunner

    from service.cli import cli

    path = tmp_path / "p.yaml"
    examples.get("planar-hp-0.1").save(path)
    ok = CliRunner().invoke(cli, ["tensions", str(path), "--pose", "0,0,0", "--method", "centred"])
    assert ok.exit_code == 0, ok.output
    assert ok.output.count("feasible, margin") == 8 and "all 8 wrenches producible" in ok.output
    assert "cable 4" in ok.output and "(limits 1 .. 50 N)" in ok.output
    doc = CliRunner().invoke(cli, ["tensions", str(path), "--pose", "0,0,0", "--wrench=1,2,0", "--json"])
    results = json.loads(doc.output)["results"]
    assert doc.exit_code == 0 and len(results) == 1 and results[0]["wrench"] == [1.0, 2.0, 0.0]
    assert results[0]["margin"] > 0 and len(results[0]["tensions"]) == 4
    bad = tmp_path / "bad.yaml"
    examples.get("planar-hp0.2").save(bad)
    no = CliRunner().invoke(cli, ["tensions", str(bad), "--pose", "0,0,0", "--wrench=-10,-10,-0.5"])
    assert no.exit_code == 1 and "NOT producible" in no.output
    wrong = CliRunner().invoke(cli, ["tensions", str(path), "--pose", "0,0"])
    assert wrong.exit_code == 2 and "--pose" in wrong.output


def test_an_answer_does_not_depend_on_the_calls_before_it():
    # One OSQP workspace serves every call of a (kind, m): no warm start, rho reset each time.
    p = examples.get("planar-hp-0.1")
    first = solver.tension_distribution(p, [0.05, -0.02, 0.1], [3, -4, 0.2], "centred")
    for k in range(5):
        solver.tension_distribution(p, [0.01 * k, 0.02, -0.3], [-8 + k, 9, -0.4], "min-norm")
    again = solver.tension_distribution(p, [0.05, -0.02, 0.1], [3, -4, 0.2], "centred")
    assert first.feasible and again.tensions == first.tensions
