"""Cable clearance and anchor spacing in the synthesis loop (issue 18): a spec whose unconstrained
optimum has two cables meeting gives, with a clearance requirement, a certified design whose
cables are clear (numpy segment distances at poses all over the workspace, and the verifier with
the clearance requirement); a clearance witness joins the samples with its pair, and the next
proposal keeps that pair apart there; anchor spacing holds exactly; bad values are refused with
the field named."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest
from test_clearance import reference_distances

import solver
from solver.errors import ProblemError
from synthesis import Spec, synthesize
from synthesis.layout import Layout
from synthesis.loop import _Run
from synthesis.model import Nlp

CLEARANCE = 0.01


def top_spec(**requirements) -> dict:
    """A point mass hung from two anchors sliding on the top of a 2 m frame (two fixed below):
    the anchors nearest the centre (``anchor_distance``) are one point, both cables then meet
    everywhere. A clearance keeps the cables apart beyond the exempt radius around P (2 * 0.01 m:
    cables at 29 degrees or more), anchor spacing keeps the anchors apart."""
    spec = {
        "name": "point-top-2",
        "robot": {"kind": "point2", "anchors": [[-0.5, 1.0], [0.5, 1.0], [-1.0, -1.0], [1.0, -1.0]]},
        "variables": [
            {"coords": "anchors[0].x", "min": -1.0, "max": 1.0},
            {"coords": "anchors[1].x", "min": -1.0, "max": 1.0},
        ],
        "objective": {"anchor_distance": 1.0},
        "requirements": {
            "workspace": {"min": [-0.2, -0.2], "max": [0.2, 0.2]},
            "wrenches": {"min": [-2, -20], "max": [2, -10]},
            "tensions": {"min": 0.5, "max": 40.0},
            **requirements,
        },
        "options": {"max_iterations": 10, "starts": 1, "time_limit": 120},
    }
    return spec


def workspace_poses(problem: solver.Problem, per_axis: int = 9, random: int = 200) -> list[np.ndarray]:
    """A grid (corners included) and uniform random poses of the workspace."""
    lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
    grid = [np.array(p) for p in itertools.product(*[np.linspace(a, b, per_axis) for a, b in zip(lo, hi)])]
    rng = np.random.default_rng(7)
    return grid + [lo + (hi - lo) * rng.uniform(size=len(lo)) for _ in range(random)]


def least_cable_distance(problem: solver.Problem, poses: list[np.ndarray]) -> float:
    """The least distance between two cables' checked parts over ``poses`` (numpy reference)."""
    return min(d for x in poses for _, other, d in reference_distances(problem, list(x)) if other is not None)


@pytest.fixture(scope="module")
def unconstrained():
    return synthesize(top_spec())


@pytest.fixture(scope="module")
def clear():
    return synthesize(top_spec(clearance={"cables": CLEARANCE}))


def test_the_unconstrained_optimum_violates_the_clearance(unconstrained):
    assert unconstrained.certified
    d = copy.deepcopy(unconstrained.problem)
    d["clearance"] = {"cables": CLEARANCE}
    problem = solver.Problem.from_dict(d)
    assert least_cable_distance(problem, workspace_poses(problem)) < 1e-6
    v = solver.verify(problem, eps_position=unconstrained.eps_position, max_boxes=100_000)
    assert v.verdict == "false" and (v.clearance.witness.cable, v.clearance.witness.other) == (0, 1)


def test_a_clearance_requirement_gives_a_certified_design_with_clear_cables(clear, unconstrained):
    assert clear.certified, clear.message
    assert "clear" in clear.message
    problem = solver.Problem.from_dict(clear.problem)
    assert problem.clearance is not None and problem.clearance.cables == CLEARANCE  # design.yaml re-checks it
    assert least_cable_distance(problem, workspace_poses(problem)) >= CLEARANCE
    v = solver.verify(problem, eps_position=clear.eps_position, max_boxes=200_000)
    assert v.verdict == "true" and v.clearance.verdict == "true"
    # The requirement is what moved the design: the anchors left the centre, the objective rose,
    # and the tightest pose is near the requirement (the constraint is active).
    a = np.array(clear.problem["robot"]["anchors"])
    assert a[1, 0] - a[0, 0] > 0.5
    assert clear.objective > unconstrained.objective + 0.1
    assert least_cable_distance(problem, workspace_poses(problem)) < 1.2 * CLEARANCE


def test_a_clearance_witness_joins_the_samples_and_the_next_proposal_clears_it():
    spec = Spec.from_dict(top_spec(clearance={"cables": CLEARANCE}))
    run = _Run(spec, None, None)
    for s in run.samples:  # only the witness tells the NLP about the pair
        s.checks = []
    layout = Layout.of(spec)
    crossing = np.array([0.0, 0.0])  # both top anchors at (0, 1): the cables meet everywhere
    problem = layout.problem(crossing)
    result = solver.verify(problem, eps_position=0.05, max_boxes=10_000)
    assert result.verdict == "false" and result.clearance.witness is not None
    new = run.new_samples(problem, result)
    assert new[0].origin == "clearance" and new[0].checks == [(0, 1)]
    np.testing.assert_array_equal(new[0].pose, result.clearance.witness.pose)
    for s in new:
        run.samples.append(s)
    nlp = Nlp(layout, run.samples, run.vertices, 0.02)
    sol = nlp.solve(nlp.initial(np.array([-0.3, 0.3])))
    assert sol.success
    after = layout.problem(sol.x)
    need = CLEARANCE * 1.02
    assert least_cable_distance(after, [new[0].pose]) >= need - 1e-7


def test_anchor_spacing_holds_exactly_on_the_certified_design(unconstrained):
    spacing = 0.4
    r = synthesize(top_spec(anchor_spacing=spacing))
    assert r.certified, r.message
    a = np.array(r.problem["robot"]["anchors"])
    gaps = [np.linalg.norm(a[i] - a[j]) for i in range(4) for j in range(i + 1, 4)]
    assert min(gaps) >= spacing
    assert min(gaps) < spacing + 1e-3  # active: the unconstrained anchors are one point
    top = np.array(unconstrained.problem["robot"]["anchors"][:2])
    assert np.linalg.norm(top[0] - top[1]) < 1e-6


@pytest.mark.parametrize(
    "requirements, field",
    [
        ({"clearance": {"cables": -0.01}}, "requirements.clearance.cables"),
        ({"clearance": {"cables": 0}}, "requirements.clearance.cables"),
        ({"clearance": {}}, "requirements.clearance.cables"),
        ({"clearance": {"cable": 0.01}}, "requirements.clearance.cable"),
        ({"clearance": {"platform": 0.01}}, "requirements.clearance.platform"),  # a point has no body
        ({"platform": {"vertices": [[0.0, 0.0]]}}, "requirements.platform"),
        ({"anchor_spacing": 0}, "requirements.anchor_spacing"),
        ({"anchor_spacing": -1}, "requirements.anchor_spacing"),
        ({"anchor_spacing": "far"}, "requirements.anchor_spacing"),
        ({"anchor_spacing": 2.5}, "requirements.anchor_spacing"),  # the fixed anchors are 2 m apart
    ],
)
def test_bad_clearance_and_spacing_are_refused_naming_the_field(requirements, field):
    with pytest.raises(ProblemError) as exc:
        Spec.from_dict(top_spec(**requirements))
    assert any(e["loc"] == field for e in exc.value.errors), exc.value.errors
    assert field in str(exc.value)


def test_a_planar_platform_body_must_match_the_kind():
    d = top_spec()
    d["robot"] = {
        "kind": "planar",
        "anchors": [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]],
        "attachments": [[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]],
    }
    d["variables"] = [{"coords": "anchors[*]", "within": 0.05}]
    d["requirements"] = {
        "workspace": {"min": [-0.1, -0.1, 0.0], "max": [0.1, 0.1, 0.0]},
        "wrenches": {"min": [-1, -1, 0], "max": [1, 1, 0]},
        "tensions": {"min": 1.0, "max": 50.0},
        "clearance": {"platform": 0.005},
        "platform": {"vertices": [[0.1, 0.05, 0.0]]},
    }
    with pytest.raises(ProblemError, match=r"requirements\.platform\.vertices\[0\]: expected 2 coordinates"):
        Spec.from_dict(d)
    d["requirements"]["platform"] = {"vertices": [[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]]}
    layout = Layout.of(Spec.from_dict(d))
    problem = layout.problem(layout.start)  # the problem the verifier gets carries the body
    assert problem.platform is not None and problem.clearance.platform == 0.005


def test_a_proposal_short_of_the_anchor_spacing_is_not_proposed():
    from synthesis.results import Iteration

    run = _Run(Spec.from_dict(top_spec(anchor_spacing=0.4)), None, None)
    record = Iteration(iteration=1, start="spec", phase="certify", delta=0.02, samples=0, pairs=0)
    assert run.spaced(np.array([-0.2, 0.2]), record)  # 0.4 m apart: exactly the spacing
    assert not run.spaced(np.array([-0.2, 0.2 - 1e-12]), record)
    assert record.action == "anchors 0 and 1 closer than anchor_spacing 0.4 m"


def test_the_clearance_example_certifies_a_clear_design():
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "synthesis" / "point-top-2-clearance.yaml"
    r = synthesize(Spec.load(path))
    assert r.certified
    problem = solver.Problem.from_dict(r.problem)
    assert problem.clearance is not None and problem.clearance.cables == CLEARANCE
    assert least_cable_distance(problem, workspace_poses(problem)) >= CLEARANCE


def test_the_clearance_margin_is_added_to_every_clearance_the_nlp_asks():
    """The NLP keeps d (1 + delta) plus the clearance margin (m) at a sample, and no more: the
    objective pulls the two anchors together, so the pair sits at exactly that distance."""
    spec = Spec.from_dict(top_spec(clearance={"cables": CLEARANCE}))
    layout = Layout.of(spec)
    run = _Run(spec, None, None)
    pose = np.array([0.0, 0.0])
    distances = []
    for margin in (0.0, 0.004):
        nlp = Nlp(layout, run.samples, run.vertices, 0.02, clearance_margin=margin)
        sol = nlp.solve(nlp.initial(np.array([-0.3, 0.3])))
        assert sol.success
        need = CLEARANCE * 1.02 + margin
        d = least_cable_distance(layout.problem(sol.x), [s.pose for s in run.samples])
        assert need - 1e-7 <= d < need + 1e-4, (margin, d)
        distances.append(least_cable_distance(layout.problem(sol.x), [pose]))
    assert distances[1] > distances[0] + 0.003


def test_the_margin_raised_is_that_of_the_pass_left_undecided():
    """Nothing to add at an unknown verdict: the clearance margin grows when the clearance pass
    left boxes undecided (the wrench pass proved every box), from a quarter of the requirement by
    delta_growth up to the requirement, and the tension margin stays; the tension margin grows
    when the wrench pass left boxes, and the clearance margin stays."""
    spec = Spec.from_dict(top_spec(clearance={"cables": CLEARANCE}))
    layout = Layout.of(spec)
    run = _Run(spec, None, None)
    near = solver.verify(layout.problem(np.array([-0.318, 0.318])), eps_position=0.1, max_boxes=10_000)
    assert near.verdict == "unknown" and near.clearance.verdict == "unknown"
    assert len(near.undecided) == near.clearance.stats.undecided  # the wrench pass proved every box
    steps = []
    while (raised := run.raise_margins(near, run.delta)) != "":
        assert raised.startswith("clearance margin raised") and run.delta == 0.02
        steps.append(run.clearance_margin)
    np.testing.assert_allclose(steps, [0.0025, 0.00375, 0.005625, 0.0084375, 0.01])

    d = top_spec(clearance={"cables": CLEARANCE})
    d["requirements"]["tensions"]["max"] = 20.0
    layout = Layout.of(Spec.from_dict(d))
    run = _Run(Spec.from_dict(d), None, None)
    short = solver.verify(layout.problem(np.array([-0.6, 0.6])), eps_position=0.1, max_boxes=10_000)
    assert short.verdict == "unknown" and short.clearance.verdict == "true"
    assert run.raise_margins(short, 0.02) == "margin raised to 0.03"
    assert run.delta == pytest.approx(0.03) and run.clearance_margin == 0.0
