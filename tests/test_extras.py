"""The install's extras (pyproject.toml, service/cli/extras.py): the base commands run with every
optional module made unimportable, and a command whose extra is missing says, on one line with
exit status 2, which extra to install.

"Unimportable" is real: the subprocess puts None in ``sys.modules`` for the module before the
``wfw`` command starts, so that every ``import`` of it raises ModuleNotFoundError, as in a venv
without the extra.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import pytest
from commands import ROOT

from service.cli.extras import EXTRAS

OPTIONAL = sorted({m for mods in EXTRAS.values() for m in mods} | {"cvxpy", "starlette", "httpx", "ray"})


def wfw_without(modules: list[str], *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    shim = (
        "import sys, runpy\n"
        f"for name in {modules!r}:\n"
        "    sys.modules[name] = None\n"
        "runpy.run_module('service', run_name='__main__')\n"
    )
    return subprocess.run(
        [sys.executable, "-c", shim, *args],
        check=False,
        cwd=ROOT,
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=timeout,
    )


@pytest.mark.parametrize(
    ("command", "module", "extra"),
    [
        (["synth", "examples/synthesis/point-mass-4.yaml", "-o", "{tmp}/out"], "casadi", "synth"),
        (["campaign", "examples/synthesis/campaign.yaml", "-o", "{tmp}/out"], "casadi", "synth"),
        (["serve", "--port", "0"], "fastapi", "service"),
        (["serve", "--port", "0"], "uvicorn", "service"),
        (["worker"], "huey", "service"),
        (["worker"], "sqlalchemy", "service"),
    ],
)
def test_a_command_whose_extra_is_missing_names_the_extra_on_one_line(tmp_path, command, module, extra):
    r = wfw_without([module], *(a.format(tmp=tmp_path) for a in command), timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: `wfw {command[0]}` needs the {extra} extra ({module} is not installed)")
    assert f"pip install 'wfw[{extra}]'" in lines[0]
    assert not (tmp_path / "out").exists()


def test_the_base_commands_run_without_any_optional_module(tmp_path):
    help_ = wfw_without(OPTIONAL, "--help")
    assert help_.returncode == 0, help_.stderr
    for name in ("verify", "map", "orient", "check", "tensions", "plot", "synth", "serve", "import", "export"):
        assert f"\n  {name} " in help_.stdout

    check = wfw_without(OPTIONAL, "check", "examples/planar-hp0.2.yaml", "--pose", "0,0,0")
    assert check.returncode == 1, check.stderr  # the paper's hp = 0.2 robot fails at the centre

    tensions = wfw_without(OPTIONAL, "tensions", "examples/planar-hp-0.1.yaml", "--pose", "0,0,0", "--json")
    assert tensions.returncode == 0, tensions.stderr
    assert all(row["feasible"] for row in json.loads(tensions.stdout)["results"])

    result = tmp_path / "result.json"
    verify = wfw_without(OPTIONAL, "verify", "examples/planar-hp0.2.yaml", "--output", str(result))
    assert verify.returncode == 1, verify.stderr
    assert json.loads(result.read_text())["verdict"] == "false"

    for picture in ("map.png", "map.html"):  # without plotly the HTML page holds the SVG picture
        plot = wfw_without(OPTIONAL, "plot", str(result), "--problem", "examples/planar-hp0.2.yaml", "-o", str(tmp_path / picture))
        assert plot.returncode == 0, plot.stderr
        assert (tmp_path / picture).stat().st_size > 1000
    assert "<svg" in (tmp_path / "map.html").read_text()


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _names(requirements: list[str]) -> set[str]:
    out = set()
    for req in requirements:
        name = req.split(";")[0].strip()
        for stop in "<>=!~ ":
            name = name.split(stop)[0]
        out.add(name.lower())
    return out


def test_the_base_install_holds_no_module_of_an_extra_and_all_and_test_hold_every_extra():
    project = _pyproject()
    extras = project["optional-dependencies"]
    base = _names(project["dependencies"])
    for extra, requirements in extras.items():
        if extra not in ("all", "test"):
            assert not (_names(requirements) & base), extra
    assert "cvxpy" not in base and "casadi" not in base and "fastapi" not in base
    every = {name for name in extras if name not in ("all", "test")}
    all_ = next(r for r in extras["all"] if r.startswith("wfw["))
    assert set(all_[len("wfw[") : -1].split(",")) == every
    assert "wfw[all]" in extras["test"]
    for extra in EXTRAS:
        assert extra in extras


def test_the_service_runs_without_the_synth_extra_and_says_a_synthesize_job_is_unavailable(tmp_path):
    script = f"""
import sys
sys.modules["casadi"] = None
from fastapi.testclient import TestClient
from service.app import create_app
from service.settings import Settings
problem = {{"robot": {{"kind": "point2", "anchors": [[-1, -1], [1, -1], [0, 1]]}},
           "tensions": {{"min": 1, "max": 10}}, "wrenches": {{"min": [0, 0], "max": [0, 0]}},
           "workspace": {{"min": [-0.1, -0.1], "max": [0.1, 0.1]}}}}
with TestClient(create_app(Settings(data_dir={str(tmp_path)!r}))) as client:
    ok = client.post("/v1/jobs", json={{"kind": "verify", "problem": problem}})
    spec = open("examples/synthesis/point-mass-4.yaml").read()
    import yaml
    no = client.post("/v1/jobs", json={{"kind": "synthesize", "spec": yaml.safe_load(spec)}})
    print(ok.status_code, no.status_code, no.json()["detail"])
"""
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    ok, no, detail = r.stdout.strip().split(" ", 2)
    assert (ok, no) == ("202", "422")
    assert detail.startswith("kind 'synthesize' is not available on this server") and "casadi" in detail


def test_the_installed_distribution_states_its_license_and_the_paper_it_implements():
    import importlib.metadata

    import yaml

    meta = importlib.metadata.metadata("wfw")
    assert meta["License-Expression"] == "MIT"
    assert "LICENSE" in (meta.get_all("License-File") or [])
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    doi = "10.1109/TRO.2010.2090064"
    assert any(doi in url for url in meta.get_all("Project-URL") or [])
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert [r["doi"] for r in cff["references"]] == [doi] and cff["license"] == "MIT"
