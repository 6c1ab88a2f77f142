"""Every claim is traceable: results carry the fingerprint of the problem they answer and a
checksum of their content; ``--resume`` refuses another problem's result, an edited result and an
old result without a fingerprint (exit 2, OptionError); the core's limits are input errors at load;
``time_limit`` bounds the whole call; campaigns never reuse a run whose spec changed."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from commands import wfw
import yaml

import solver
from solver import examples
from solver.errors import OptionError, ProblemError
from solver.problem import MAX_CABLES, Problem
from solver.results import MapResult

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"



def assert_refused(proc: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    for fragment in fragments:
        assert fragment in proc.stderr, (fragment, proc.stderr)


# --- fingerprints ---------------------------------------------------------------------------------
def test_fingerprint_ignores_key_order_format_number_spelling_tension_form_and_name():
    problem = examples.get("planar-hp-0.1")
    d = problem.to_dict()
    reordered = {k: d[k] for k in reversed(list(d))}
    reordered["name"] = "another name"
    reordered["tensions"] = {"max": [d["tensions"]["max"]] * problem.m, "min": [d["tensions"]["min"]] * problem.m}
    text = yaml.safe_dump(reordered).replace("0.5", "5.0e-1")
    assert "5.0e-1" in text
    same = [Problem.loads(problem.dumps("json"), "json"), Problem.loads(text), Problem.from_dict(reordered)]
    assert {p.fingerprint() for p in same} == {problem.fingerprint()}


@pytest.mark.parametrize(
    "path, value",
    [
        (("robot", "anchors", 0, 0), -0.5001),
        (("robot", "tolerance"), {"anchors": 0.001}),
        (("tensions", "max"), 50.5),
        (("wrenches", "min", 2), -0.6),
        (("workspace", "max", 0), 0.21),
    ],
)
def test_fingerprint_changes_with_anything_that_decides_the_answer(path, value):
    problem = examples.get("planar-hp-0.1")
    d = problem.to_dict()
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    assert Problem.from_dict(d).fingerprint() != problem.fingerprint()


def test_results_carry_the_fingerprint_and_a_checksum_of_their_content():
    problem = examples.get("planar-hp-0.1")
    r = solver.verify(problem, eps=0.05)
    assert r.problem_fingerprint == problem.fingerprint()
    assert r.checksum == r.content_checksum()
    again = solver.load_result(json.loads(r.model_dump_json()))
    assert again.checksum == again.content_checksum()  # survives a JSON round trip
    again.stats.boxes += 1
    assert again.checksum != again.content_checksum()


# --- resume refuses strangers ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("trace")
    paths = {"cube": tmp / "c.yaml", "planar": tmp / "p.yaml", "planar0": tmp / "p0.yaml"}
    examples.get("cube8-s0.2").save(paths["cube"])
    examples.get("planar-hp0.2").save(paths["planar"])
    examples.get("planar-hp0").save(paths["planar0"])
    proc = wfw("verify", paths["cube"], "--output", tmp / "c.json")
    assert proc.returncode == 0, proc.stderr
    paths["cube_result"] = tmp / "c.json"
    proc = wfw("map", paths["planar"], "--eps", "0.05", "--output", tmp / "m.json")
    assert proc.returncode == 0, proc.stderr
    paths["map_result"] = tmp / "m.json"
    return paths


def test_verify_resumed_from_another_problems_result_is_refused(files):
    # Before: the cube's "true" came back as the planar robot's verdict, "(proven)", exit 0.
    assert wfw("verify", files["planar"]).returncode == 1
    proc = wfw("verify", files["planar"], "--resume", files["cube_result"])
    assert_refused(proc, "resume", "answers another problem")
    with pytest.raises(OptionError, match="another problem"):
        solver.verify(Problem.load(files["planar"]), resume=files["cube_result"])


def test_a_result_edited_to_unknown_without_undecided_boxes_is_refused(files, tmp_path):
    doc = json.loads(files["cube_result"].read_text())
    doc["verdict"], doc["undecided"] = "unknown", []
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    assert_refused(wfw("verify", files["cube"], "--resume", edited), "checksum does not match")


def test_a_result_edited_to_another_problems_fingerprint_is_refused(files, tmp_path):
    doc = json.loads(files["cube_result"].read_text())
    doc["problem_fingerprint"] = Problem.load(files["planar"]).fingerprint()
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    assert_refused(wfw("verify", files["planar"], "--resume", edited), "checksum does not match")


def test_an_old_result_without_a_fingerprint_is_refused(files, tmp_path):
    doc = json.loads(files["cube_result"].read_text())
    for key in ("problem_fingerprint", "checksum", "resumed_from"):
        doc.pop(key)
    old = tmp_path / "old.json"
    old.write_text(json.dumps(doc))
    assert_refused(wfw("verify", files["cube"], "--resume", old), "no problem fingerprint")


def test_a_map_resumed_on_another_problem_is_refused(files):
    # Before: a complete hp0.2 map resumed on hp0 reported hp0.2's boxes as hp0's.
    assert_refused(wfw("map", files["planar0"], "--resume", files["map_result"]), "answers another problem")
    with pytest.raises(OptionError, match="another problem"):
        solver.map_workspace(Problem.load(files["planar0"]), resume=files["map_result"])


def test_resuming_ones_own_result_continues_and_names_it(files, tmp_path):
    problem = examples.cube8(0.3, tolerance=0.0)
    part = solver.verify(problem, max_boxes=200)
    assert part.verdict == "unknown" and len(part.undecided)
    path = tmp_path / "part.json"
    path.write_text(part.model_dump_json())
    more = solver.verify(problem, resume=path, eps=0.02)  # another eps is allowed
    assert more.resumed_from == part.checksum and more.problem_fingerprint == problem.fingerprint()
    assert more.verdict == "true"


def test_a_binary_map_keeps_its_checksum_and_an_edited_box_file_is_refused(tmp_path):
    problem = examples.get("planar-hp0.2")
    part = solver.map_workspace(problem, eps=0.02, max_boxes=300)
    assert part.stats.status == "box_limit" and len(part.undecided)
    path = tmp_path / "m.json"
    part.save(path, binary=True)
    loaded = MapResult.load(path)
    loaded.check_answers(problem)
    more = solver.map_workspace(problem, eps=0.02, resume=path)
    assert more.resumed_from == part.checksum and more.stats.status == "complete"
    with np.load(path.with_suffix(".npz")) as data:
        arrays = {k: data[k].copy() for k in data.files}
    arrays["undecided_max"][0, 0] += 1e-3
    np.savez_compressed(path.with_suffix(".npz"), **arrays)
    with pytest.raises(OptionError, match="checksum"):
        solver.map_workspace(problem, resume=path)


# --- limits are input errors ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def many_cables(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = examples.get("cube8-s0.2").to_dict()
    d["robot"]["anchors"] = (d["robot"]["anchors"] * 3)[: MAX_CABLES + 1]
    d["robot"]["attachments"] = (d["robot"]["attachments"] * 3)[: MAX_CABLES + 1]
    path = tmp_path_factory.mktemp("limits") / "seventeen.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


@pytest.mark.parametrize("command", [["show"], ["verify"], ["check", "--pose", "0,0,0,0,0,0"], ["map"], ["orient"]])
def test_more_cables_than_the_core_holds_is_bad_input_naming_the_field(many_cables, command):
    proc = wfw(command[0], many_cables, *command[1:])
    assert_refused(proc, "robot.anchors", f"at most {MAX_CABLES} cables")


def test_the_cable_limit_is_the_cores_and_is_in_the_json_schema():
    assert MAX_CABLES == solver._core.MAX_CABLES
    schema = Problem.model_json_schema()
    robot = schema["$defs"]["Robot"]["properties"]
    assert robot["anchors"]["maxItems"] == MAX_CABLES
    d = examples.get("cube8-s0.2").to_dict()
    d["robot"]["anchors"] *= 3
    d["robot"]["attachments"] *= 3
    with pytest.raises(ProblemError, match="robot.anchors"):
        Problem.from_dict(d)


# --- budgets are wall-clock budgets -----------------------------------------------------------------
@pytest.fixture(scope="module")
def undecidable() -> Problem:
    """Anchors and attachments within +-5 cm: nothing can be proven, every box ends undecided
    (about 100,000 boxes a second), so the result is large."""
    d = examples.get("planar-hp-0.1").to_dict()
    d["robot"]["tolerance"] = {"anchors": 0.05, "attachments": 0.05}
    return Problem.from_dict(d)


@pytest.mark.parametrize("run", ["verify", "map"])
def test_time_limit_bounds_the_whole_call_with_its_result_and_document(undecidable, run):
    # A wall clock on a shared machine: the slack allows for a stalled process (CI once took 0.6 s
    # more than the limit), and still catches result building left out of the budget, which took
    # seconds for results of this size. On a machine loaded past its cores everything after the
    # core's stop (its last round, the result, the document) takes longer in proportion: so does
    # the slack (3.1 s at load 7 on 2 cores). The stopping rule itself is tested on a fake clock below.
    limit = 1.5
    slack = 1.5 * max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1))
    started = time.perf_counter()
    if run == "verify":
        r = solver.verify(undecidable, eps=0.002, time_limit=limit)
        held = len(r.undecided)
    else:
        r = solver.map_workspace(undecidable, eps=0.002, time_limit=limit)
        held = r.n_boxes
    document = r.model_dump_json()
    elapsed = time.perf_counter() - started
    assert r.stats.status == "time_limit" and held > 2_000, (r.stats, held)  # 5,000 to 40,000 quiet
    assert len(document) > 50_000
    assert elapsed <= limit + slack, (elapsed, slack)


def test_the_budget_stops_the_search_early_enough_to_build_the_result_it_will_hold(monkeypatch):
    """On a fake clock: rounds of 0.1 s, a 2 s budget. The more boxes the result will hold, the
    earlier the search stops, by the time they take to build; the caller's hook sees every report
    but the stopping one, and the final report (nothing pending) always."""
    from solver import api

    def stop_time(held: int) -> tuple[float, list]:
        clock = [0.0]
        monkeypatch.setattr(api.time, "perf_counter", lambda: clock[0])
        budget = api.Budget(2.0)
        seen = []
        hook = budget.hook(lambda d: seen.append(d) or False, lambda d: held)
        while True:
            clock[0] += 0.1
            if hook({"pending": 1}):
                break
        assert budget.stopped and budget.status("cancelled") == "time_limit"
        hook({"pending": 0})
        assert seen[-1] == {"pending": 0} and len(seen) == round(clock[0] / 0.1)
        return clock[0], seen

    few, _ = stop_time(0)
    many, _ = stop_time(100_000)  # 0.4 s of result building reserved
    deadline = 2.0 - api.Budget.FIXED
    # The core stops at the report that asks it to; one more round would have been too late.
    assert few <= deadline and few + 0.1 >= deadline - 1e-9
    assert many + 100_000 * api.Budget.PER_BOX <= deadline and few - many >= 0.4 - 0.1 - 1e-9
    assert api.Budget(None).hook(None, lambda d: 0) is None and api.Budget(None).core_limit() is None


# --- campaigns never report a stale answer ----------------------------------------------------------
def test_a_campaign_rerun_after_its_spec_changed_reruns_instead_of_reporting_the_old_answer(tmp_path):
    spec = yaml.safe_load((EXAMPLES / "synthesis" / "point-mass-4.yaml").read_text())
    spec["options"]["max_iterations"] = 4
    spec_path = tmp_path / "pm.yaml"
    spec_path.write_text(yaml.safe_dump(spec))
    camp = tmp_path / "campaign.yaml"
    camp.write_text("name: stale\nspecs: [pm.yaml]\nseeds: [0]\nworkers: 1\n")
    out = tmp_path / "out"
    first = wfw("campaign", camp, "-o", out, timeout=300)
    assert first.returncode == 0 and "1 of 1 runs certified" in first.stdout, (first.stdout, first.stderr)

    spec["requirements"]["tensions"] = {"min": 0.5, "max": 0.6}  # no robot holds 10 N with that
    spec_path.write_text(yaml.safe_dump(spec))
    second = wfw("campaign", camp, "-o", out, timeout=300)

    assert "skipped, finished earlier" not in second.stderr
    assert "0 of 1 runs certified" in second.stdout, (second.stdout, second.stderr)
    rows = (out / "summary.csv").read_text().splitlines()
    assert len(rows) == 2 and ",False," in rows[1], rows


# --- the wrong document says what it is -----------------------------------------------------------
def test_resuming_or_plotting_the_wrong_kind_of_document_says_what_it_is(files, tmp_path):
    proc = wfw("verify", files["cube"], "--resume", files["map_result"])
    assert_refused(proc, "this is a map result", "not a verification result")
    proc = wfw("map", files["planar"], "--resume", files["cube_result"])
    assert_refused(proc, "this is a verification result", "not a map result")
    damaged = tmp_path / "damaged.json"
    damaged.write_text(json.dumps({"verdict": "maybe", "stats": {}}))
    proc = wfw("verify", files["cube"], "--resume", damaged)
    assert_refused(proc, "verdict: Input should be 'true', 'false' or 'unknown'")
    for p in (wfw("verify", files["cube"], "--resume", files["map_result"]), proc):
        assert "errors.pydantic.dev" not in p.stderr and "validation error" not in p.stderr
