"""Synthesis that finds the best certifiable design, reproducibly: the gap to the sampled
relaxation is reported and small, the multi-start keeps the best certified design, the same spec
and seed give the same design bit for bit with any number of threads or campaign workers, and two
campaigns cannot share a folder."""

from __future__ import annotations

import csv
import fcntl
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from commands import wfw

import solver
from solver.problem import Problem
from synthesis import Spec, synthesize
from synthesis.campaign import LOCK

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "synthesis"



def point_mass(**options) -> Spec:
    d = Spec.load(EXAMPLES / "point-mass-4.yaml").model_dump(exclude_unset=True)
    d["options"].update(options)
    return Spec.from_dict(d)


@pytest.fixture(scope="module")
def planar() -> object:
    return synthesize(Spec.load(EXAMPLES / "planar-4.yaml"))


def test_the_certified_design_is_within_two_percent_of_the_sampled_relaxation(planar):
    r = planar
    assert r.certified and r.verification.verdict == "true"
    assert r.relaxation is not None and r.relaxation <= r.objective
    assert r.gap == pytest.approx((r.objective - r.relaxation) / abs(r.relaxation))
    assert r.gap <= 0.02, (r.objective, r.relaxation)
    assert "sampled relaxation" in r.message and "not a rigorous bound" in r.message
    # The design the gap is claimed for really is proven, by itself, at its own resolution.
    design = Problem.from_dict(r.problem)
    again = solver.verify(design, eps_position=r.eps_position, eps_orientation=r.eps_orientation)
    assert again.verdict == "true"


def test_the_multi_start_keeps_the_best_certified_design_of_its_starts(planar):
    r = planar
    # The spec's three starts, then (when the relaxation found a lower basin) the relaxed one.
    labels = [s.start for s in r.starts]
    assert labels[:3] == ["spec", "perturbed", "random-1"] and labels[3:] in ([], ["relaxed"])
    assert r.starts_certified >= 1
    objectives = [s.objective for s in r.starts if s.certified]
    assert r.objective == min(objectives)
    single = synthesize(Spec.load(EXAMPLES / "planar-4.yaml").with_options(starts=1, relax_starts=0))
    assert single.certified and [s.start for s in single.starts] == ["spec"]
    assert r.objective <= single.objective


def test_after_the_first_certificate_the_margin_is_lowered_and_certified_again(planar):
    closing = [h for h in planar.history if h.phase == "close"]
    certified = [h for h in closing if h.verdict == "true"]
    assert certified, [h.action for h in planar.history]
    first = next(h for h in planar.history if h.verdict == "true")
    assert min(h.delta for h in certified) < first.delta
    assert planar.objective < first.objective


def test_the_same_spec_and_seed_give_the_same_design_with_one_or_two_threads():
    one = synthesize(point_mass(threads=1, seed=3))
    two = synthesize(point_mass(threads=2, seed=3))
    assert one.certified and two.certified
    assert one.design == two.design and one.objective == two.objective
    assert [h.verdict for h in one.history] == [h.verdict for h in two.history]
    assert one.problem_fingerprint == two.problem_fingerprint


def _campaign(tmp_path: Path, workers: int) -> list[dict]:
    camp = tmp_path / f"campaign-{workers}.yaml"
    camp.write_text(
        f"name: repro\nspecs: [{EXAMPLES / 'point-mass-4.yaml'}]\nseeds: [0, 1]\n"
        f"options: {{max_iterations: 6}}\nworkers: {workers}\n"
    )
    out = tmp_path / f"out-{workers}"
    proc = wfw("campaign", camp, "-o", out)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        row["design"] = json.loads((out / "runs" / row["run"] / "result.json").read_text())["design"]
    return rows


def test_campaigns_give_the_same_designs_with_one_or_two_workers(tmp_path):
    one, two = _campaign(tmp_path, 1), _campaign(tmp_path, 2)
    keys = ("run", "certified", "objective", "delta", "iterations", "verifier_calls", "samples")
    assert [{k: r[k] for k in keys} for r in one] == [{k: r[k] for k in keys} for r in two]
    assert [r["design"] for r in one] == [r["design"] for r in two]


def test_a_second_campaign_on_a_folder_in_use_is_refused(tmp_path):
    camp = tmp_path / "campaign.yaml"
    camp.write_text(f"specs: [{EXAMPLES / 'point-mass-4.yaml'}]\noptions: {{max_iterations: 2}}\nworkers: 1\n")
    out = tmp_path / "out"
    out.mkdir()
    with open(out / LOCK, "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running campaign holds it
        held.write("pid 12345\n")
        held.flush()
        proc = wfw("campaign", camp, "-o", out)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "another campaign is running in this folder" in proc.stderr and "Traceback" not in proc.stderr
    assert not (out / "runs").exists()
    after = wfw("campaign", camp, "-o", out)  # released: it runs
    assert after.returncode in (0, 1), after.stderr
    assert (out / "summary.csv").exists()


def test_six_cables_reach_a_certified_design_that_re_verifies():
    # Before: no certified design in 80 iterations (one start stuck in a local optimum).
    r = synthesize(Spec.load(EXAMPLES / "planar-6.yaml"))
    assert r.certified, r.message
    assert r.starts_certified >= 2 and r.relaxation is not None and r.relaxation <= r.objective
    # Every start of the spec certifies 0.415 or more; the relaxation's own starts find a lower
    # basin (designs near its relaxed 0.339 certify at about 0.36).
    assert "relaxed" in [s.start for s in r.starts] and r.objective < 0.40, r.objective
    # Before: certified 0.352 (margin 0.0039), 6.1 % above a relaxed design that failed only
    # between the coarse boxes, and the finest resolution 0.0003125 left margin 0.0025 unproven;
    # then the finest 0.00015625 proved margin 0.00125 but not 0.000625 (certified 0.3428, gap
    # 2.9 %). Now the finest resolution is 0.04 / 2^14: margin 0.000625 is proven (the relaxed
    # designs' failures are found finer too, which raises the relaxation).
    assert r.objective < 0.342 and r.gap <= 0.02, (r.objective, r.relaxation)
    design = Problem.from_dict(r.problem)
    assert solver.verify(design, eps_position=r.eps_position, eps_orientation=r.eps_orientation).verdict == "true"


def test_campaign_grids_sweep_spec_fields_into_a_trade_off_plot(tmp_path):
    camp = tmp_path / "campaign.yaml"
    camp.write_text(
        f"name: sweep\nspecs: [{EXAMPLES / 'point-mass-4.yaml'}]\n"
        "grid: {requirements.tensions.max: [25.0, 40.0]}\noptions: {max_iterations: 6, starts: 1}\nworkers: 2\n"
    )
    out = tmp_path / "out"
    proc = wfw("campaign", camp, "-o", out)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert [json.loads(r["options"]) for r in rows] == [
        {"requirements.tensions.max": 25.0},
        {"requirements.tensions.max": 40.0},
    ]
    for row, limit in zip(rows, (25.0, 40.0)):
        result = json.loads((out / "runs" / row["run"] / "result.json").read_text())
        assert result["problem"]["tensions"]["max"] == limit and result["certified"]
        assert float(row["gap"]) >= 0 and float(row["relaxation"]) <= float(row["objective"])
    assert (out / "tradeoff_requirements.tensions.max.png").read_bytes()[:4] == b"\x89PNG"


def test_a_campaign_grid_naming_a_field_the_spec_lacks_is_bad_input(tmp_path):
    camp = tmp_path / "campaign.yaml"
    camp.write_text(f"specs: [{EXAMPLES / 'point-mass-4.yaml'}]\ngrid: {{requirements.tension.max: [25]}}\n")
    proc = wfw("campaign", camp, "-o", tmp_path / "out")
    assert proc.returncode == 2 and "no field 'requirements.tension.max'" in proc.stderr, proc.stderr


@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_synthesis_writes_its_best_candidate_and_exits_130_or_143(tmp_path, signum, status):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "synth", str(EXAMPLES / "planar-6.yaml"), "-o", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    deadline = time.monotonic() + 120
    line = ""
    while "iteration 2:" not in line and time.monotonic() < deadline:  # well inside the search
        line = proc.stderr.readline()
        assert line or proc.poll() is None, "the synthesis ended before it could be interrupted"
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == status, (proc.returncode, stdout, stderr)
    result = json.loads((out / "result.json").read_text())
    assert result["stopped_by"] in ("cancelled", "interrupted")
    assert (out / "design.yaml").exists() and "Traceback" not in stderr
    if result["certified"]:  # a design certified before the interrupt is still a proof
        assert result["verification"]["verdict"] == "true"
