"""Dimensional synthesis with the verifier as the judge: certified designs re-verify by themselves
in another process, an impossible requirement is never certified, a bad Ipopt start is recovered,
bad specifications fail with errors naming the field, and campaigns resume."""

from __future__ import annotations

import copy
import json
import math
import shlex
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from commands import wfw
from reference import point_test

from solver.errors import ProblemError
from solver.problem import Problem
from synthesis import NO_DESIGN, Spec, synthesize, write_outputs
from synthesis.layout import Layout

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "synthesis"
PAPER_WORKSPACE = {"min": [-0.2, -0.2, -math.pi / 5], "max": [0.2, 0.2, math.pi / 5]}



def reverify(result, outdir: Path) -> subprocess.CompletedProcess[str]:
    """``wfw verify design.yaml`` in a separate process, at the resolution of the certificate."""
    paths = write_outputs(result, outdir)
    args = ["verify", paths["design"], "--eps-position", repr(result.eps_position)]
    if result.problem["robot"]["kind"] in ("planar", "spatial"):
        args += ["--eps-orientation", repr(result.eps_orientation)]
    return wfw(*args)


def planar_spec(**changes) -> dict:
    """The paper's Section VIII-A requirements; platform fixed (lp = 0.2, hp = -0.1, crossed);
    anchors free within a 1.2 m square."""
    spec = {
        "name": "planar-4",
        "robot": {
            "kind": "planar",
            "cables": 4,
            "anchors": [[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]],
            "attachments": [[0.1, -0.05], [-0.1, -0.05], [-0.1, 0.05], [0.1, 0.05]],
        },
        "variables": [{"coords": "anchors[*]", "min": -0.6, "max": 0.6}],
        "objective": {"footprint": 1.0},
        "requirements": {
            "workspace": PAPER_WORKSPACE,
            "wrenches": {"min": [-10, -10, -0.5], "max": [10, 10, 0.5]},
            "tensions": {"min": 1.0, "max": 50.0},
        },
        "options": {"max_iterations": 10, "eps_position": 0.04, "eps_orientation": 0.04, "time_limit": 300},
    }
    for key, value in changes.items():
        spec[key] = {**spec[key], **value} if isinstance(value, dict) and key != "variables" else value
    return copy.deepcopy(spec)


def spatial_spec() -> dict:
    """8 cables, anchors near the vertices of a 1 m cube (free within +-0.3 m), the tetrahedral
    platform fixed, a small box of positions at zero orientation."""
    d = Spec.load(EXAMPLES / "spatial-8.yaml").model_dump(exclude_unset=True)
    d["requirements"]["tensions"] = {"min": 1.0, "max": 150.0}
    d["options"].update(max_iterations=6, time_limit=300)
    return d


def random_poses(problem: Problem, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = np.array(problem.workspace.min), np.array(problem.workspace.max)
    return lo + (hi - lo) * rng.uniform(size=(count, problem.n))


# --- certified designs --------------------------------------------------------------------------
def test_planar_design_for_the_papers_requirements_is_certified_and_re_verifies_in_another_process(tmp_path):
    result = synthesize(planar_spec())

    assert result.certified and result.status == "certified"
    assert next(h.iteration for h in result.history if h.verdict == "true") <= 10  # the first certificate
    assert result.verification.verdict == "true"
    anchors = np.array(result.problem["robot"]["anchors"])
    assert np.all(np.abs(anchors) <= 0.6 + 1e-12)  # within the 1.2 m square
    assert result.problem["robot"]["attachments"] == planar_spec()["robot"]["attachments"]  # platform fixed
    # An independent check (numpy + HiGHS) at random poses: every wrench vertex is producible.
    problem = Problem.from_dict(result.problem)
    assert all(point_test(problem, x).margin > -1e-7 for x in random_poses(problem, 40))

    proc = reverify(result, tmp_path)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    assert "verdict: true" in proc.stdout


def test_spatial_8_cable_design_on_a_cube_frame_is_certified_and_re_verifies_in_another_process(tmp_path):
    result = synthesize(spatial_spec())

    assert result.certified, result.message
    problem = Problem.from_dict(result.problem)
    start = np.array(spatial_spec()["robot"]["anchors"])
    assert np.all(np.abs(np.array(problem.robot.anchors) - start) <= 0.3 + 1e-9)  # within bounds
    assert all(point_test(problem, x).margin > -1e-7 for x in random_poses(problem, 10))

    proc = reverify(result, tmp_path)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    assert "verdict: true" in proc.stdout


def test_ties_keep_the_design_symmetric_and_fixed_coordinates_stay_put():
    result = synthesize(EXAMPLES / "point-mass-4.yaml")

    assert result.certified
    a = np.array(result.problem["robot"]["anchors"])
    assert a[0, 0] == 1.0 and a[1, 1] == 1.0 and a[2, 0] == -1.0 and a[3, 1] == -1.0  # on the frame's sides
    assert a[2, 1] == -a[0, 1] and a[3, 0] == -a[1, 0]  # the ties
    assert set(result.design) == {"anchors[0].y", "anchors[1].x"}


def test_the_re_check_command_of_a_6d_design_with_free_orientations_proves_it_again_from_scratch(tmp_path):
    # phi, theta, psi free within +-0.05 rad; a first resolution of 7 digits, so that the proof's
    # (refined: resumed from the coarse call's undecided boxes) is not a number of 6 digits.
    d = spatial_spec()
    d["name"] = "spatial-8-small-rot"
    d["requirements"]["workspace"] = {"min": [-0.02] * 3 + [-0.05] * 3, "max": [0.02] * 3 + [0.05] * 3}
    d["requirements"]["tensions"] = {"min": 1.0, "max": 60.0}
    d["options"].update(starts=1, relax_starts=0, probe=3, eps_position=0.04321234, eps_orientation=0.04321234,
                        min_eps_position=0.005, min_eps_orientation=0.005)
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(d))

    proc = wfw("synth", path, "-o", tmp_path / "out", "--quiet")

    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    assert result["eps_orientation"] < 0.04321234  # a refined proof, not the first call's
    printed = [line.removeprefix("re-check: ") for line in proc.stdout.splitlines() if line.startswith("re-check: ")]
    recorded = [line.removeprefix("# re-check: ") for line in (tmp_path / "out" / "design.yaml").read_text().splitlines()
                if line.startswith("# re-check: ")]
    assert len(printed) == 1 and recorded == printed
    command = shlex.split(printed[0])
    assert command[:2] == ["wfw", "verify"]
    options = dict(zip(command[3::2], command[4::2]))
    # The proof's resolutions, exactly: a rounded eps is another verification.
    assert float(options["--eps-position"]) == result["eps_position"]
    assert float(options["--eps-orientation"]) == result["eps_orientation"]

    check = wfw(*command[1:])

    assert check.returncode == 0, (check.stdout, check.stderr)
    assert "verdict: true" in check.stdout


# --- never certified when it cannot be ------------------------------------------------------------
def test_impossible_requirement_ends_with_no_certified_design_and_the_candidate_marked_not_certified(tmp_path):
    # 4 cables of at most 5 N cannot hold +-10 N: the NLP has no solution even without margin.
    spec = planar_spec(requirements={"tensions": {"min": 1.0, "max": 5.0}}, options={"starts": 1, "attempts": 2, "min_delta": 0.02})
    path = tmp_path / "impossible.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / "out"

    proc = wfw("synth", path, "-o", out)

    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert NO_DESIGN in proc.stdout
    assert "certified: true" not in proc.stdout
    result = json.loads((out / "result.json").read_text())
    assert result["certified"] is False and result["status"] == "infeasible"
    assert NO_DESIGN in result["message"]
    assert "# certified: false" in (out / "design.yaml").read_text()
    Problem.load(out / "design.yaml")  # still a valid problem file, for inspection


def test_a_budget_too_small_to_certify_is_reported_plainly():
    result = synthesize(
        planar_spec(options={"max_iterations": 1, "min_eps_position": 0.04, "min_eps_orientation": 0.04})
    )
    if result.certified:  # one iteration can be enough; then the claim must hold
        assert result.verification.verdict == "true"
    else:
        assert result.status in ("iteration_limit", "stalled")
        assert result.message.startswith(NO_DESIGN)
        assert result.verification is None or result.verification.verdict != "true"


# --- Ipopt failures ---------------------------------------------------------------------------------
def test_a_bad_start_is_recovered_by_another_start():
    # Anchor 0 sits on attachment 0 at the workspace centre: the cable has no direction there,
    # Ipopt stops at once on an invalid number; a random start takes over.
    spec = planar_spec(options={"starts": 1, "attempts": 8, "eps_position": 0.05, "eps_orientation": 0.05, "max_iterations": 6})
    spec["robot"]["anchors"][0] = [0.1, -0.05]
    result = synthesize(spec)

    first = result.history[0].attempts
    assert not first[0].success and first[0].status == "Invalid_Number_Detected"
    assert any(a.success for a in first[1:]), [a.status for a in first]
    assert result.certified, result.message


# --- progress and cancellation --------------------------------------------------------------------
def test_progress_reports_each_phase_and_cancel_stops_the_loop():
    seen: list = []
    stop = threading.Event()

    def progress(p):
        seen.append(p)
        if p.phase == "verdict":
            stop.set()  # cancel after the first judgement

    spec = Spec.load(EXAMPLES / "planar-4.yaml").with_options(max_iterations=10)
    result = synthesize(spec, progress=progress, cancel=stop)

    phases = [p.phase for p in seen]
    assert phases[:2] == ["nlp", "proposal"] and "verdict" in phases and phases[-1] == "done"
    verdict = next(p for p in seen if p.phase == "verdict")
    assert verdict.iteration == 1 and verdict.delta > 0 and verdict.objective is not None and verdict.samples >= 9
    assert verdict.stats is not None and verdict.stats.boxes > 0
    assert any(p.phase == "verify" and p.verifier is not None for p in seen) or verdict.stats.seconds < 0.5
    assert result.iterations == 1
    assert result.certified == (result.status == "certified")
    if not result.certified:
        assert result.status == "cancelled"


# --- outputs ----------------------------------------------------------------------------------------
def test_outputs_are_a_problem_file_a_history_and_a_picture(tmp_path):
    result = synthesize(EXAMPLES / "point-mass-4.yaml")
    paths = write_outputs(result, tmp_path)

    assert Problem.load(paths["design"]).to_dict() == Problem.from_dict(result.problem).to_dict()
    assert "# certified: true" in paths["design"].read_text()
    history = json.loads(paths["history"].read_text())
    assert [h["iteration"] for h in history] == list(range(1, result.iterations + 1))
    assert history[-1]["verdict"] == "true"
    assert paths["picture"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(paths["result"].read_text())["certified"] is True


# --- bad specifications -----------------------------------------------------------------------------
BAD_SPECS = [
    (lambda d: d.update(colour="red"), "colour", "unknown key"),
    (lambda d: d["objective"].update(area=1.0), "objective.area", "allowed: footprint"),
    (lambda d: d["objective"].update(footprint=-1.0), "objective.footprint", "greater than or equal to 0"),
    (
        lambda d: d["variables"].append({"coords": "anchors[7]", "min": 0, "max": 1}),
        "variables[1].coords",
        "anchors[7] does not exist",
    ),
    (
        lambda d: d["variables"].append({"coords": "anchor[0]", "min": 0, "max": 1}),
        "variables[1].coords",
        "expected anchors[i]",
    ),
    (
        lambda d: d["variables"].append({"coords": "attachments[0].x", "min": 1, "max": 0}),
        "variables[1]",
        "min must not exceed max",
    ),
    (lambda d: d["variables"].append({"coords": "anchors[0].x", "min": 0, "max": 1}), "variables[1]", "already free"),
    (
        lambda d: d["variables"].append({"coords": "attachments[0].z", "min": 0, "max": 1}),
        "variables[1].coords",
        "axis z does not exist",
    ),
    (lambda d: d["variables"].append({"coords": "attachments[1]"}), "variables[1].min", "required key missing"),
    (
        lambda d: d.update(ties=[{"coords": "anchors[1].x", "equals": "anchors[0].x"}]),
        "ties[0]",
        "already set by variables[0]",
    ),
    (lambda d: d["robot"].update(pairing=[0, 1, 2, 9]), "robot.pairing[3]", "attachment 9 does not exist"),
    (lambda d: d["robot"].update(cables=5), "robot.anchors", "expected 5 anchors"),
    (lambda d: d["robot"]["anchors"].__setitem__(1, [0.0, 0.0, 0.0]), "robot.anchors[1]", "expected 2 coordinates"),
    (
        lambda d: d["requirements"]["workspace"].update(min=[0, 0]),
        "requirements.workspace.max",
        "expected 2 values like min",
    ),
    (
        lambda d: d["requirements"]["tensions"].update(min=60.0),
        "requirements.tensions.min",
        "min must be less than max",
    ),
    (lambda d: d["requirements"].pop("wrenches"), "requirements.wrenches", "required key missing"),
    (lambda d: d["options"].update(delta=0.7), "options.delta", "less than 0.5"),
    (lambda d: d["options"].update(min_eps_position=1.0), "options.min_eps_position", "must not exceed eps_position"),
    (
        lambda d: d["options"].update(ipopt={"output_file": "/tmp/ipopt.out"}),
        "options.ipopt.output_file",
        "not an Ipopt option a specification may set (allowed: max_iter, tol",
    ),
    (
        lambda d: d["options"].update(ipopt={"option_file_name": "ipopt.opt"}),
        "options.ipopt.option_file_name",
        "not an Ipopt option",
    ),
    (lambda d: d["options"].update(ipopt={"print_level": 12}), "options.ipopt.print_level", "less than or equal to 5"),
    (lambda d: d["options"].update(ipopt={"max_iter": True}), "options.ipopt.max_iter", "valid integer"),
    (lambda d: d["options"].update(ipopt={"tol": -1.0}), "options.ipopt.tol", "greater than 0"),
    (lambda d: d["options"].update(ipopt={"mu_strategy": "fast"}), "options.ipopt.mu_strategy", "'monotone'"),
    (
        lambda d: d["robot"].update(
            anchors=[[0.5, 0.1 * i] for i in range(17)], attachments=[[0.0, 0.0]] * 17, cables=None
        ),
        "robot.anchors",
        "at most 16 cables",
    ),
]


@pytest.mark.parametrize(("mutate", "loc", "fragment"), BAD_SPECS)
def test_bad_specifications_raise_errors_naming_the_field(mutate, loc, fragment):
    d = planar_spec()
    mutate(d)
    with pytest.raises(ProblemError) as err:
        Spec.from_dict(d)
    assert any(e["loc"] == loc and fragment in e["msg"] for e in err.value.errors), err.value.errors


def test_bad_spec_files_on_the_command_line_exit_2_with_clear_errors(tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("robot: {kind: planar\n")
    wrong = tmp_path / "wrong.yaml"
    d = planar_spec()
    d["variables"][0]["coords"] = "anchors[4]"
    wrong.write_text(json.dumps(d))
    for path, fragment in (
        (tmp_path / "missing.yaml", "cannot read file"),
        (broken, "malformed YAML"),
        (wrong, "variables[0].coords: anchors[4] does not exist"),
    ):
        proc = wfw("synth", path, "-o", tmp_path / "out")
        assert proc.returncode == 2, (proc.stdout, proc.stderr)
        assert "Traceback" not in proc.stderr and proc.stdout == ""
        assert any(line.startswith("error: ") and fragment in line for line in proc.stderr.splitlines()), proc.stderr


def test_an_ipopt_option_outside_the_allowed_list_exits_2_on_the_command_line_and_writes_nothing(tmp_path):
    target = tmp_path / "ipopt-output.txt"
    spec = tmp_path / "spec.yaml"
    d = json.loads(json.dumps(Spec.load(EXAMPLES / "point-mass-4.yaml").model_dump(exclude_unset=True)))
    d["options"]["ipopt"] = {"output_file": str(target), "file_print_level": 5}
    spec.write_text(json.dumps(d))
    proc = wfw("synth", spec, "-o", tmp_path / "out", "-q")
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert any("options.ipopt.output_file: not an Ipopt option" in line for line in errors), proc.stderr
    assert any("options.ipopt.file_print_level" in line for line in errors), proc.stderr
    assert not target.exists()


def test_the_allowed_ipopt_options_reach_ipopt_and_nothing_else_does(tmp_path):
    d = Spec.load(EXAMPLES / "point-mass-4.yaml").model_dump(exclude_unset=True)
    d["options"].update(max_iterations=1, starts=1, ipopt={"max_iter": 0, "tol": "1e-6", "print_level": 0})
    spec = Spec.from_dict(d)  # "1e-6" as PyYAML reads it: a number
    assert spec.options.ipopt.given() == {"max_iter": 0, "tol": 1e-6, "print_level": 0}
    result = synthesize(spec)
    attempt = result.history[0].attempts[0]
    assert attempt.status == "Maximum_Iterations_Exceeded" and attempt.iterations == 0

    # The NLP itself takes only the allowed options too, whoever calls it.
    from pydantic import ValidationError

    from synthesis import samples as S
    from synthesis.model import Nlp

    layout = Layout.of(spec)
    req = spec.requirements
    vertices = S.wrench_vertices(req.wrenches.min, req.wrenches.max)
    samples = S.initial(np.array(req.workspace.min), np.array(req.workspace.max), len(vertices))
    nlp = Nlp(layout, samples, vertices, delta=0.05)
    target = tmp_path / "ipopt.txt"
    with pytest.raises(ValidationError, match="output_file"):
        nlp.solve(nlp.initial(layout.start), {"output_file": str(target)})
    assert not target.exists()


def test_layout_counts_free_tied_and_fixed_coordinates():
    d = planar_spec(
        variables=[
            {"coords": "anchors[0]", "within": [0.1, 0.0]},
            {"coords": "attachments[*].y", "min": -0.1, "max": 0.1},
        ]
    )
    d["ties"] = [{"coords": "anchors[1]", "equals": "anchors[0]", "scale": [-1, 1]}]
    layout = Layout.of(Spec.from_dict(d))
    # anchors[0].y has a zero half-width: fixed; four attachment y's are free.
    assert layout.names == [
        "anchors[0].x",
        "attachments[0].y",
        "attachments[1].y",
        "attachments[2].y",
        "attachments[3].y",
    ]
    assert layout.lb[0] == pytest.approx(0.4) and layout.ub[0] == pytest.approx(0.6)
    anchors, _ = layout.points(np.array([0.55, 0, 0, 0, 0]))
    assert anchors[1] == [pytest.approx(-0.55), 0.5]


# --- campaigns --------------------------------------------------------------------------------------
def test_campaign_runs_a_grid_in_parallel_writes_summaries_and_resumes(tmp_path):
    camp = tmp_path / "campaign.yaml"
    camp.write_text(
        f"name: tiny\nspecs: [{EXAMPLES / 'point-mass-4.yaml'}]\nseeds: [0]\n"
        "grid: {delta: [0.02, 0.05]}\noptions: {max_iterations: 5}\nworkers: 2\n"
    )
    out = tmp_path / "out"

    first = wfw("campaign", camp, "-o", out)

    assert first.returncode == 0, (first.stdout, first.stderr)
    assert "2 of 2 runs certified" in first.stdout
    rows = (out / "summary.csv").read_text().splitlines()
    assert rows[0].startswith("run,spec,seed,options,certified") and len(rows) == 3
    assert "| run |" in (out / "summary.md").read_text()
    for name in ("objective_vs_iteration.png", "objective_vs_margin.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs == ["point-mass-4-seed0-delta0.02", "point-mass-4-seed0-delta0.05"]

    again = wfw("campaign", camp, "-o", out)
    assert again.returncode == 0
    assert again.stderr.count("skipped, finished earlier") == 2


def test_campaign_with_an_unknown_option_is_bad_input(tmp_path):
    camp = tmp_path / "campaign.yaml"
    camp.write_text(f"specs: [{EXAMPLES / 'point-mass-4.yaml'}]\ngrid: {{colour: [1, 2]}}\n")
    proc = wfw("campaign", camp, "-o", tmp_path / "out")
    assert proc.returncode == 2
    assert any("grid.colour: unknown option" in line for line in proc.stderr.splitlines()), proc.stderr


def test_nlp_start_point_is_consistent_with_its_design():
    import casadi as ca

    from synthesis import samples as S
    from synthesis.model import Nlp

    spec = Spec.from_dict(planar_spec(objective={"footprint": 1.0, "max_tension": 0.01}))
    layout = Layout.of(spec)
    req = spec.requirements
    vertices = S.wrench_vertices(req.wrenches.min, req.wrenches.max)
    samples = S.initial(np.array(req.workspace.min), np.array(req.workspace.max), len(vertices))
    nlp = Nlp(layout, samples, vertices, delta=0.05)
    z0 = nlp.initial(layout.start)
    g = np.array(ca.Function("g", [nlp.z], [nlp.g])(z0)).ravel()

    assert z0.shape == (nlp.size,) and np.all(z0 >= nlp.lbz) and np.all(z0 <= nlp.ubz)
    ineq = np.isinf(nlp.ubg)
    assert np.all(g[ineq] >= -1e-12)  # frame box around the anchors, largest tension above all
    lifted = int(spec.n * spec.m * len(samples))
    assert np.allclose(g[2 * 2 * spec.m : 2 * 2 * spec.m + lifted], 0.0)  # W variables = W(x, pose)
