"""The `wfw` command line: bad input is one `error:` line set and status 2, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import click
import pytest
import yaml
from click.testing import CliRunner

import service.cli as cli_module
import solver
from service.cli import cli
from solver import examples
from solver.errors import WfwError
from solver.problem import Problem
from solver.results import PointCheckResult, VertexCheck

ROOT = Path(__file__).resolve().parent.parent


def run(*args: str):
    return CliRunner().invoke(cli, list(args), prog_name="wfw")


def assert_clean_error(result, *fragments: str):
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert "Traceback" not in result.output
    assert result.stdout == ""
    lines = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert lines, result.stderr
    for fragment in fragments:
        assert any(fragment in line for line in lines), (fragment, result.stderr)


@pytest.fixture
def planar_file(tmp_path) -> Path:
    path = tmp_path / "planar.yaml"
    examples.get("planar-hp0.2").save(path)
    return path


# --- errors ----------------------------------------------------------------------------------------
def test_missing_file_is_exit_2_with_the_path_on_stderr(tmp_path):
    assert_clean_error(run("show", str(tmp_path / "nope.yaml")), "nope.yaml", "cannot read file")


def test_malformed_file_is_exit_2_with_line_and_column(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("robot: [\n")
    assert_clean_error(run("show", str(path)), "malformed YAML at line 2")


def test_invalid_field_is_exit_2_naming_the_field(tmp_path):
    data = examples.get("planar-hp0.2").to_dict()
    data["robot"]["anchors"][2] = [0.5, 0.5, 0.0]
    data["tensions"]["min"] = -1.0
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    result = run("show", str(path))
    assert_clean_error(
        result, "robot.anchors[2]: expected 2 coordinates for kind planar, got 3", "tensions.min: must be >= 0"
    )
    assert all(line.startswith(f"error: {path}: ") for line in result.stderr.splitlines())


def test_usage_errors_are_exit_2_with_an_error_line():
    assert_clean_error(run("shw"), "No such command 'shw'")
    assert_clean_error(run("show"), "Missing argument 'FILE'")
    assert_clean_error(run("--bogus"), "--bogus")
    assert "Usage: wfw show" in run("show").stderr


def test_a_wfw_error_raised_in_any_command_is_reported_cleanly():
    @click.command("boom")
    def boom():
        raise WfwError("the solver said no")

    cli.add_command(boom)
    try:
        assert_clean_error(run("boom"), "error: the solver said no")
    finally:
        cli.commands.pop("boom")


def test_the_real_process_exits_2_without_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "service", "show", str(tmp_path / "nope.yaml")],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr
    assert proc.stdout == ""


# --- examples and show -------------------------------------------------------------------------------
def test_examples_lists_every_name():
    result = run("examples")
    assert result.exit_code == 0
    assert [line.split()[0] for line in result.stdout.splitlines()] == list(examples.EXAMPLES)


@pytest.mark.parametrize("ext", [".yaml", ".json"])
def test_examples_name_writes_a_file_equal_to_the_built_in(tmp_path, ext):
    out = tmp_path / f"cube{ext}"
    result = run("examples", "cube8-s0.3", "-o", str(out))
    assert result.exit_code == 0, result.output
    assert Problem.load(out) == examples.get("cube8-s0.3")


def test_examples_name_without_output_prints_yaml():
    result = run("examples", "point-mass")
    assert result.exit_code == 0
    assert result.stdout.startswith("# point-mass: ")
    assert Problem.loads(result.stdout) == examples.get("point-mass")


def test_unknown_example_is_exit_2():
    assert_clean_error(run("examples", "nope"), "unknown example 'nope'")
    assert_clean_error(run("examples", "-o", "x.yaml"), "needs an example NAME")


def test_show_summarises_kind_dimensions_tensions_and_workspace(planar_file):
    result = run("show", str(planar_file))
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "kind:       planar (pose x, y, phi; n = 3)" in out
    assert "cables:     m = 4" in out
    assert "tensions:   [1, 50] N (every cable)" in out
    assert "workspace:  x [-0.2, 0.2], y [-0.2, 0.2], phi [-0.628319, 0.628319]" in out


def test_show_lists_per_cable_tensions(tmp_path):
    data = examples.get("point-mass").to_dict()
    data["tensions"] = {"min": [1, 2, 3], "max": 50}
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    assert "tensions:   [1, 50], [2, 50], [3, 50] N (per cable)" in run("show", str(path)).stdout


def test_show_json_is_the_validated_problem(planar_file):
    result = run("show", str(planar_file), "--json")
    assert result.exit_code == 0
    assert json.loads(result.stdout) == Problem.load(planar_file).to_dict()


# --- check -------------------------------------------------------------------------------------------
def fake_point_check(feasible_vertices: set[int]):
    """A stand-in for solver.point_check (the core is built elsewhere): vertex i feasible iff in the set."""

    def point_check(problem, pose):
        assert isinstance(problem, Problem) and len(pose) == problem.n
        vertices = [
            VertexCheck(wrench=[float(i)] * problem.n, feasible=i in feasible_vertices,
                        tensions=[1.0] * problem.m if i in feasible_vertices else None)
            for i in range(2**problem.n)
        ]  # fmt: skip
        return PointCheckResult(pose=list(pose), feasible=all(v.feasible for v in vertices),
                                vertices=vertices, cable_lengths=[0.5] * problem.m)  # fmt: skip

    return point_check


def test_check_feasible_pose_exits_0_and_prints_each_vertex(monkeypatch, planar_file):
    monkeypatch.setattr(solver, "point_check", fake_point_check(set(range(8))), raising=False)
    result = run("check", str(planar_file), "--pose", "0,0,0")
    assert result.exit_code == 0, result.output
    assert result.stdout.count(" ok ") == 8
    assert "feasible: all 8 wrench vertices are producible" in result.stdout


def test_check_infeasible_pose_exits_1(monkeypatch, planar_file):
    monkeypatch.setattr(solver, "point_check", fake_point_check({0, 1, 2}), raising=False)
    result = run("check", str(planar_file), "--pose", "0.1, -0.1, 0.2")
    assert result.exit_code == 1, result.output
    assert result.stdout.count(" NO ") == 5
    assert "not feasible: 5 of 8 wrench vertices cannot be produced" in result.stdout


def test_check_json_is_the_point_check_result(monkeypatch, planar_file):
    monkeypatch.setattr(solver, "point_check", fake_point_check({1}), raising=False)
    result = run("check", str(planar_file), "--pose=-0.1,0,0", "--json")
    assert result.exit_code == 1
    parsed = PointCheckResult.model_validate_json(result.stdout)
    assert parsed.pose == [-0.1, 0.0, 0.0] and [v.feasible for v in parsed.vertices].count(True) == 1


@pytest.mark.parametrize(
    "pose,fragment",
    [("0,0", "expected 3 values (x, y, phi), got 2"), ("0,a,0", "comma-separated"), ("0,nan,0", "finite")],
)
def test_check_bad_pose_is_exit_2(monkeypatch, planar_file, pose, fragment):
    monkeypatch.setattr(solver, "point_check", fake_point_check(set()), raising=False)
    assert_clean_error(run("check", str(planar_file), "--pose", pose), "--pose", fragment)


def _highs_feasible(problem: Problem, pose: list[float]) -> bool:
    """Reference point test: W tau = f with tau in [tau_min, tau_max], at every wrench vertex."""
    import itertools

    import numpy as np
    from scipy.optimize import linprog

    args = problem.core_args()
    p, phi = np.array(pose[:2] + [0.0]), pose[2] if problem.kind == "planar" else 0.0
    rot = np.array([[np.cos(phi), -np.sin(phi), 0], [np.sin(phi), np.cos(phi), 0], [0, 0, 1]])
    cols = []
    for a, b in zip(args["anchors"], args["attachments"]):
        rb = rot @ np.array(b)
        d = np.array(a) - p - rb
        d /= np.linalg.norm(d)
        cols.append(d[:2] if problem.kind == "point2" else [d[0], d[1], rb[0] * d[1] - rb[1] * d[0]])
    w = np.array(cols).T
    for f in itertools.product(*zip(args["f_min"], args["f_max"])):
        bounds = list(zip(args["tau_min"], args["tau_max"]))
        if linprog(np.zeros(problem.m), A_eq=w, b_eq=f, bounds=bounds, method="highs").status != 0:
            return False
    return True


@pytest.mark.parametrize(
    "name,pose",  # HiGHS: feasible, infeasible, feasible, infeasible
    [
        ("point-mass", [2.0, 1.0]),
        ("point-mass", [1.2, 2.3]),
        ("planar-hp-0.2", [0.0] * 3),
        ("planar-hp0.2", [0.15, -0.1, 0.5]),
    ],
)
def test_check_with_the_real_core_agrees_with_highs(tmp_path, name, pose):
    pytest.importorskip("solver._core", reason="the Rust core is not built")
    path = tmp_path / "p.yaml"
    examples.get(name).save(path)
    result = run("check", str(path), "--pose", ",".join(map(str, pose)))
    assert result.exit_code == (0 if _highs_feasible(examples.get(name), pose) else 1), result.output


# --- registration of other modules' commands ----------------------------------------------------
def test_command_modules_register_and_absent_ones_are_skipped(tmp_path, monkeypatch):
    pkg = tmp_path / "wfwplugins"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "good.py").write_text(
        "import click\n@click.command('hello')\ndef hello():\n    click.echo('hi')\nCOMMANDS = [hello]\n"
    )
    (pkg / "broken.py").write_text("import no_such_dependency_xyz\nCOMMANDS = []\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cli_module, "_COMMAND_MODULES", ["wfwplugins.absent", "nopkg_xyz.cli", "wfwplugins.good"])
    try:
        cli_module._register_commands()
        assert run("hello").stdout == "hi\n"
    finally:
        cli.commands.pop("hello", None)
    monkeypatch.setattr(cli_module, "_COMMAND_MODULES", ["wfwplugins.broken"])
    with pytest.raises(ModuleNotFoundError, match="no_such_dependency_xyz"):
        cli_module._register_commands()


@pytest.mark.parametrize(
    "module",
    ["service.cli.basics", "service.cli.verify", "service.cli.maps", "service.cli.synth", "service.cli.serve",
     "service.cli.audit", "service.cli.tensions", "service.cli.formats", "service.cli.keys", "service.cli.clearance",
     "service.cli.common", "service.cli.progress", "service.cli.extras"],
)  # fmt: skip
def test_every_command_module_can_be_imported_first(module):
    # They share service.cli.common, not service.cli (which imports them all to register them).
    code = f"import {module}; import service.cli; print(len(service.cli.cli.commands))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout) >= 15
