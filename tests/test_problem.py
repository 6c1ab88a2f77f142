"""The problem model: every kind loads, files round-trip as given, and bad input names its field."""

from __future__ import annotations

import copy
import json
import math
import pickle

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solver.errors import ProblemError, WfwError
from solver.problem import KINDS, Problem

# One valid problem per kind (the minimum number of cables, m = n, except planar with 4).
VALID = {
    "point2": {
        "robot": {"kind": "point2", "anchors": [[1.0, 0.35], [3.25, 0.5], [2.0, 2.5]]},
        "tensions": {"min": 1, "max": 50},
        "wrenches": {"min": [-1, -1], "max": [1, 1]},
        "workspace": {"min": [1.5, 0.4], "max": [2.5, 1.8]},
    },
    "point3": {
        "robot": {"kind": "point3", "anchors": [[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 0]]},
        "tensions": {"min": [1, 1, 1, 1], "max": [10, 20, 30, 40]},
        "wrenches": {"min": [0, 0, -9.81], "max": [0, 0, -9.81]},  # min == max: gravity only
        "workspace": {"min": [0.4, 0.4, 0.2], "max": [0.6, 0.6, 0.3]},
    },
    "planar": {
        "name": "square",
        "robot": {
            "kind": "planar",
            "anchors": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
            "attachments": [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]],
            "tolerance": {"anchors": 0.001},
        },
        "tensions": {"min": 1.0, "max": [50, 50, 50, 60]},
        "wrenches": {"min": [-10, -10, -0.5], "max": [10, 10, 0.5]},
        "workspace": {"min": [-0.2, -0.2, -0.6283], "max": [0.2, 0.2, 0.6283]},
    },
    "spatial": {
        "robot": {
            "kind": "spatial",
            "anchors": [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)][:7],
            "attachments": [[0.1 * x, 0.1 * y, 0.0] for x in (-1, 1) for y in (-1, 1)] + [[0, 0, 0.1]] * 3,
            "tolerance": {"anchors": 0.001, "attachments": 0.0005},
        },
        "tensions": {"min": 0, "max": 100},
        "wrenches": {"min": [-1] * 6, "max": [1] * 6},
        "workspace": {"min": [-0.1, -0.1, -0.1, -0.2, -0.2, 0], "max": [0.1, 0.1, 0.1, 0.2, 0.2, 0]},
    },
}


def valid(kind: str = "planar") -> dict:
    return copy.deepcopy(VALID[kind])


def problem_error(data) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        Problem.from_dict(data)
    return info.value


def locs(err: ProblemError) -> list[str]:
    return [e["loc"] for e in err.errors]


# --- valid problems -------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", list(VALID))
def test_every_kind_loads_with_its_dimensions(kind):
    p = Problem.from_dict(valid(kind))
    info = KINDS[kind]
    assert (p.kind, p.n, p.space_dim) == (kind, info.n, info.space_dim)
    assert p.m == len(VALID[kind]["robot"]["anchors"])
    assert len(p.pose_names) == p.n
    assert len(p.tau_min) == len(p.tau_max) == p.m


def test_pose_names_and_orientation_indices_follow_the_conventions():
    got = {k: (Problem.from_dict(valid(k)).pose_names, Problem.from_dict(valid(k)).orientation_indices) for k in VALID}
    assert got == {
        "point2": (("x", "y"), ()),
        "point3": (("x", "y", "z"), ()),
        "planar": (("x", "y", "phi"), (2,)),
        "spatial": (("x", "y", "z", "phi", "theta", "psi"), (3, 4, 5)),
    }


def test_scalar_and_per_cable_tensions_expand_to_m_values():
    p = Problem.from_dict(valid("planar"))
    assert p.tau_min == [1.0] * 4
    assert p.tau_max == [50.0, 50.0, 50.0, 60.0]


def test_omitted_tolerance_defaults_to_zero_and_partial_tolerance_keeps_the_other_zero():
    assert Problem.from_dict(valid("point2")).robot.tolerance.anchors == 0.0
    t = Problem.from_dict(valid("planar")).robot.tolerance
    assert (t.anchors, t.attachments) == (0.001, 0.0)


def test_json_text_with_the_same_keys_is_accepted():
    assert Problem.loads(json.dumps(VALID["planar"]), fmt="json") == Problem.from_dict(valid("planar"))


# --- round trips ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", list(VALID))
@pytest.mark.parametrize(
    "src_ext,dst_ext", [(".yaml", ".yaml"), (".json", ".json"), (".yml", ".json"), (".json", ".yaml")]
)
def test_load_then_save_round_trips_identically_as_data(tmp_path, kind, src_ext, dst_ext):
    src, dst = tmp_path / f"a{src_ext}", tmp_path / f"b{dst_ext}"
    text = json.dumps(VALID[kind]) if src_ext == ".json" else yaml.safe_dump(VALID[kind])
    src.write_text(text)
    Problem.load(src).save(dst)
    saved = dst.read_text()
    reread = json.loads(saved) if dst_ext == ".json" else yaml.safe_load(saved)
    assert reread == VALID[kind]  # same keys (defaults stay out), same values, scalars stay scalar
    assert Problem.load(dst) == Problem.load(src)


def test_save_writes_json_by_extension_and_yaml_otherwise(tmp_path):
    p = Problem.from_dict(valid("point2"))
    p.save(tmp_path / "p.json")
    p.save(tmp_path / "p.txt", header="a comment\nover two lines")
    assert json.loads((tmp_path / "p.json").read_text()) == VALID["point2"]
    text = (tmp_path / "p.txt").read_text()
    assert text.startswith("# a comment\n# over two lines\n")
    assert Problem.load(tmp_path / "p.txt") == p  # unknown extension: read as YAML


def test_to_dict_keeps_only_what_was_given():
    d = Problem.from_dict(valid("point2")).to_dict()
    assert "name" not in d and "tolerance" not in d["robot"] and "attachments" not in d["robot"]
    assert d["tensions"] == {"min": 1.0, "max": 50.0}


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, width=64)


@st.composite
def problems(draw):
    kind = draw(st.sampled_from(list(KINDS)))
    info = KINDS[kind]
    m = draw(st.integers(info.n, info.n + 3))
    vec = st.lists(finite, min_size=info.space_dim, max_size=info.space_dim)
    robot = {"kind": kind, "anchors": draw(st.lists(vec, min_size=m, max_size=m))}
    if info.has_attachments:
        robot["attachments"] = draw(st.lists(vec, min_size=m, max_size=m))
    lo = draw(st.lists(st.floats(0, 1e3), min_size=m, max_size=m))
    hi = [a + draw(st.floats(1e-3, 1e3)) for a in lo]
    boxes = {}
    for key in ("wrenches", "workspace"):
        a = draw(st.lists(finite, min_size=info.n, max_size=info.n))
        boxes[key] = {"min": a, "max": [x + draw(st.floats(0, 6)) for x in a]}
    tensions = {"min": lo if draw(st.booleans()) else min(lo), "max": hi if draw(st.booleans()) else max(hi) + 1}
    return {"robot": robot, "tensions": tensions, **boxes}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=problems(), fmt=st.sampled_from(["yaml", "json"]))
def test_random_valid_problems_round_trip_exactly_through_text(data, fmt):
    p = Problem.from_dict(data)
    text = p.dumps(fmt)
    assert (json.loads(text) if fmt == "json" else yaml.safe_load(text)) == data
    assert Problem.loads(text, fmt=fmt) == p


# --- bad input: each class names its field ----------------------------------------------------------
def _set(path: str, value):
    def mutate(d):
        *parents, last = path.split(".")
        for k in parents:
            d = d[int(k)] if isinstance(d, list) else d[k]
        if isinstance(d, list):
            d[int(last)] = value
        else:
            d[last] = value

    return mutate


def _delete(path: str):
    def mutate(d):
        *parents, last = path.split(".")
        for k in parents:
            d = d[k]
        del d[last]

    return mutate


BAD = [
    # (kind, mutation, expected loc, fragment of the message)
    (
        "planar",
        _set("robot.anchors.2", [0.5, 0.5, 0.0]),
        "robot.anchors[2]",
        "expected 2 coordinates for kind planar, got 3",
    ),
    (
        "spatial",
        _set("robot.anchors.0", [1.0, 1.0]),
        "robot.anchors[0]",
        "expected 3 coordinates for kind spatial, got 2",
    ),
    ("point3", _set("robot.anchors.1", [1.0]), "robot.anchors[1]", "expected 3 coordinates"),
    ("planar", _set("robot.attachments.1", [0.1]), "robot.attachments[1]", "expected 2 coordinates"),
    ("planar", _delete("robot.attachments"), "robot.attachments", "required for kind planar"),
    ("spatial", _set("robot.attachments", None), "robot.attachments", "required for kind spatial"),
    ("point2", _set("robot.attachments", [[0, 0]] * 3), "robot.attachments", "not allowed for kind point2"),
    ("planar", _set("robot.attachments", [[0, 0]] * 3), "robot.attachments", "expected 4 attachments"),
    ("planar", _set("robot.kind", "hexapod"), "robot.kind", "'planar'"),
    ("planar", _set("robot.anchors", [[0, 0], [1, 0]]), "robot.anchors", "fewer cables than wrench components"),
    ("point2", _set("robot.anchors", [[0, 0]]), "robot.anchors", "fewer cables than wrench components"),
    ("planar", _set("robot.anchors", "square"), "robot.anchors", "valid list"),
    (
        "planar",
        _set("robot.tolerance.attachments", -0.001),
        "robot.tolerance.attachments",
        "greater than or equal to 0",
    ),
    ("planar", _set("tensions.min", -1.0), "tensions.min", ">= 0"),
    ("point3", _set("tensions.min", [1, -2, 1, 1]), "tensions.min[1]", ">= 0"),
    ("point2", _set("tensions.min", 50), "tensions.min", "min must be less than max"),
    ("point2", _set("tensions.max", 0.5), "tensions.min", "min must be less than max"),
    ("point3", _set("tensions.max", [10, 1, 30, 40]), "tensions.min[1]", "min must be less than max"),
    ("planar", _set("tensions.max", [50, 50, 0.5, 60]), "tensions.max[2]", "min must be less than max"),
    ("planar", _set("tensions.max", [50, 50, 60]), "tensions.max", "expected 4 values (one per cable), got 3"),
    ("point3", _set("tensions.max", [10, 20]), "tensions.max", "expected 4 values like min"),
    ("point2", _set("tensions.min", []), "tensions.min", "expected 3 values (one per cable), got 0"),
    ("point2", _set("tensions.max", []), "tensions.max", "expected 3 values (one per cable), got 0"),
    ("point2", _set("tensions.min", "one"), "tensions.min", "valid number"),
    ("point2", _set("tensions.max", True), "tensions.max", "expected a number, got True"),
    ("point2", _set("robot.anchors.0.1", False), "robot.anchors[0][1]", "expected a number, got False"),
    ("planar", _set("wrenches.min", [-10, -10]), "wrenches.max", "expected 2 values like min"),
    ("planar", _set("wrenches", {"min": [-1, -1], "max": [1, 1]}), "wrenches.min", "expected 3 wrench components"),
    ("spatial", _set("workspace", {"min": [0] * 3, "max": [0] * 3}), "workspace.max", "expected 6 pose coordinates"),
    ("planar", _set("workspace.min.0", 0.3), "workspace.min[0]", "min must not exceed max"),
    ("planar", _set("wrenches.max.2", -0.6), "wrenches.min[2]", "min must not exceed max"),
    ("planar", _set("colour", "red"), "colour", "unknown key (allowed: name, robot, tensions, wrenches, workspace, clearance, platform)"),
    ("planar", _set("robot.motor", 1), "robot.motor", "unknown key (allowed: kind, anchors, attachments, tolerance)"),
    ("planar", _set("robot.tolerance.a", 1), "robot.tolerance.a", "unknown key (allowed: anchors, attachments)"),
    ("planar", _set("tensions.mean", 1), "tensions.mean", "unknown key"),
    ("planar", _delete("workspace"), "workspace", "required key missing"),
    ("planar", _delete("robot.kind"), "robot.kind", "required key missing"),
    ("planar", _delete("wrenches.max"), "wrenches.max", "required key missing"),
]


@pytest.mark.parametrize("kind,mutate,loc,fragment", BAD, ids=[f"{b[2]}:{b[3][:30]}" for b in BAD])
def test_bad_input_gives_a_problem_error_naming_the_field(kind, mutate, loc, fragment):
    data = valid(kind)
    mutate(data)
    err = problem_error(data)
    matching = [e for e in err.errors if e["loc"] == loc]
    assert matching, f"no error at {loc}: {err.errors}"
    assert any(fragment in e["msg"] for e in matching), matching
    assert f"{loc}: " in str(err)


def test_numbers_written_as_yaml_strings_are_read_as_numbers():
    text = yaml.safe_dump(VALID["point2"]).replace("max: 50", "max: 5e1")  # PyYAML: the string "5e1"
    assert Problem.loads(text).tensions.max == 50.0


def test_equal_wrench_bounds_are_allowed():
    p = Problem.from_dict(valid("point3"))
    assert p.wrenches.min == p.wrenches.max


def test_independent_errors_are_all_reported():
    data = valid("planar")
    data["robot"]["anchors"][1] = [0.0]
    data["robot"]["anchors"][3] = [0.0, 0.0, 0.0]
    data["tensions"]["min"] = -1
    assert locs(problem_error(data)) == ["robot.anchors[1]", "robot.anchors[3]", "tensions.min"]


NONFINITE = [
    ("robot.anchors.1.0", "robot.anchors[1][0]"),
    ("robot.attachments.3.1", "robot.attachments[3][1]"),
    ("robot.tolerance.anchors", "robot.tolerance.anchors"),
    ("tensions.min", "tensions.min"),
    ("wrenches.max.2", "wrenches.max[2]"),
    ("workspace.min.0", "workspace.min[0]"),
]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("path,loc", NONFINITE)
def test_nan_and_infinity_are_rejected_with_the_field_named(path, loc, value):
    data = valid("planar")
    _set(path, value)(data)
    err = problem_error(data)
    assert err.errors == [{"loc": loc, "msg": f"must be a finite number, got {value!r}"}]


def test_nan_and_infinity_in_per_cable_tensions_are_rejected():
    data = valid("planar")
    data["tensions"]["max"][1] = math.inf
    assert locs(problem_error(data)) == ["tensions.max[1]"]


@pytest.mark.parametrize(
    "text,fmt,loc",
    [
        ("robot: {kind: point2, anchors: [[0, .nan], [1, 0], [0, 1]]}", "yaml", "robot.anchors[0][1]"),
        ('{"workspace": {"min": [Infinity, 0], "max": [1, 1]}}', "json", "workspace.min[0]"),
        ('{"tensions": {"min": NaN, "max": 1}}', "json", "tensions.min"),
    ],
)
def test_nan_and_infinity_spelled_in_files_are_rejected(text, fmt, loc):
    with pytest.raises(ProblemError) as info:
        Problem.loads(text, fmt=fmt)
    assert loc in locs(info.value)
    assert "finite" in next(e["msg"] for e in info.value.errors if e["loc"] == loc)


# --- files ---------------------------------------------------------------------------------------
def load_error(path) -> ProblemError:
    with pytest.raises(ProblemError) as info:
        Problem.load(path)
    assert info.value.path == str(path)
    assert str(info.value).startswith(f"{path}: ")
    return info.value


def test_missing_file_is_reported_with_its_path(tmp_path):
    err = load_error(tmp_path / "nope.yaml")
    assert "cannot read file" in str(err) and "No such file" in str(err)


def test_a_directory_is_not_a_problem_file(tmp_path):
    assert "cannot read file" in str(load_error(tmp_path))


def test_non_utf8_file_is_reported(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: caf\xe9\n")
    assert "cannot read file" in str(load_error(path))


def test_malformed_yaml_gives_line_and_column(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("robot:\n  kind: planar\n  anchors: [[0, 0], [1, 0]\ntensions: {}\n")
    msg = str(load_error(path))
    assert "malformed YAML at line 4, column 1" in msg


def test_malformed_json_gives_line_and_column(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{\n  "robot": {"kind": "planar",}\n}\n')
    assert "malformed JSON at line 2, column 30" in str(load_error(path))


@pytest.mark.parametrize("text", ["", "# only a comment\n", "- 1\n- 2\n", "just a string\n", "42\n"])
def test_top_level_must_be_a_mapping(tmp_path, text):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    assert "expected a mapping with keys robot, tensions, wrenches, workspace at the top level" in str(load_error(path))


def test_duplicate_keys_are_malformed_not_silently_overridden(tmp_path):
    y, j = tmp_path / "d.yaml", tmp_path / "d.json"
    y.write_text("robot: {kind: point2}\nrobot: {kind: planar}\n")
    j.write_text('{"tensions": {"min": 1, "min": 2}}')
    assert "duplicate key 'robot'" in str(load_error(y)) and "line 2" in str(load_error(y))
    assert "duplicate key 'min'" in str(load_error(j))


def test_invalid_content_of_a_file_names_file_and_field(tmp_path):
    data = valid("planar")
    data["robot"]["anchors"][2] = [0.5, 0.5, 0.0]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    assert str(load_error(path)) == f"{path}: robot.anchors[2]: expected 2 coordinates for kind planar, got 3"


# --- the error type --------------------------------------------------------------------------------
def test_problem_error_is_a_value_error_in_the_wfw_family_and_pickles():
    err = ProblemError([{"loc": "a.b[1]", "msg": "bad"}, {"loc": "", "msg": "worse"}], path="f.yaml")
    assert isinstance(err, WfwError) and isinstance(err, ValueError)
    assert str(err) == "f.yaml: a.b[1]: bad\nf.yaml: worse"
    back = pickle.loads(pickle.dumps(err))
    assert (back.errors, back.path, str(back)) == (err.errors, err.path, str(err))
    assert str(ProblemError([{"loc": "x", "msg": "m"}])) == "x: m"


# --- what the core receives ------------------------------------------------------------------------
@pytest.mark.parametrize("kind", list(VALID))
def test_core_args_are_plain_padded_arrays(kind):
    p = Problem.from_dict(valid(kind))
    args = p.core_args()
    m, n = p.m, p.n
    assert args["kind"] == kind
    assert len(args["anchors"]) == len(args["attachments"]) == m
    assert all(len(v) == 3 for v in args["anchors"] + args["attachments"])
    assert all(type(x) is float for v in args["anchors"] + args["attachments"] for x in v)
    assert len(args["tau_min"]) == len(args["tau_max"]) == m
    assert all(len(args[k]) == n for k in ("f_min", "f_max", "ws_min", "ws_max"))
    assert json.loads(json.dumps(args)) == args  # only plain data
    raw = VALID[kind]["robot"]
    if p.space_dim == 2:
        assert [v[:2] for v in args["anchors"]] == raw["anchors"] and all(v[2] == 0.0 for v in args["anchors"])
    else:
        assert args["anchors"] == raw["anchors"]
    if "attachments" not in raw:
        assert args["attachments"] == [[0.0, 0.0, 0.0]] * m
    else:
        assert [v[: p.space_dim] for v in args["attachments"]] == raw["attachments"]


def test_core_args_carry_tolerances_and_expanded_tensions():
    args = Problem.from_dict(valid("planar")).core_args()
    assert (args["tol_anchor"], args["tol_attach"]) == (0.001, 0.0)
    assert (args["tau_min"], args["tau_max"]) == ([1.0] * 4, [50.0, 50.0, 50.0, 60.0])
    assert args["attachments"][0] == [-0.1, 0.1, 0.0]


def test_with_workspace_returns_a_validated_copy():
    p = Problem.from_dict(valid("planar"))
    q = p.with_workspace([0, 0, 0], [0.1, 0.1, 0.1])
    assert (q.workspace.min, q.workspace.max) == ([0.0, 0.0, 0.0], [0.1, 0.1, 0.1])
    assert p.workspace.min == [-0.2, -0.2, -0.6283]  # the original is untouched
    assert q.robot == p.robot and q.name == p.name
    with pytest.raises(ProblemError) as info:
        p.with_workspace([0, 0], [1, 1])
    assert "workspace.min" in locs(info.value)


# --- kind aliases and angle ranges (issue 19) -------------------------------------------------------
@pytest.mark.parametrize("alias, kind", [("2T", "point2"), ("3t", "point3"), ("1R2T", "planar"), ("3R3T", "spatial")])
def test_the_fields_kind_names_are_accepted_as_aliases(alias, kind):
    from solver import examples

    name = {"point2": "point-mass", "point3": None, "planar": "planar-hp0", "spatial": "cube8-s0.2"}[kind]
    if name is None:
        d = {
            "robot": {"kind": alias, "anchors": [[1, 0, 0], [0, 1, 0], [-1, -1, 0], [0, 0, 1]]},
            "tensions": {"min": 0, "max": 10},
            "wrenches": {"min": [0, 0, 0], "max": [0, 0, 0]},
            "workspace": {"min": [0, 0, 0], "max": [0, 0, 0]},
        }
    else:
        d = examples.get(name).to_dict()
        d["robot"]["kind"] = alias
    p = Problem.from_dict(d)
    assert p.kind == kind and p.to_dict()["robot"]["kind"] == kind


def test_2r3t_says_how_to_write_it():
    from solver import examples

    d = examples.get("cube8-s0.2").to_dict()
    d["robot"]["kind"] = "2R3T"
    with pytest.raises(ProblemError, match="kind spatial with psi's workspace range of zero width") as info:
        Problem.from_dict(d)
    assert info.value.errors[0]["loc"] == "robot.kind" and "Value error" not in str(info.value)


def test_an_angle_range_wider_than_a_turn_is_refused_as_degrees_typed_for_radians():
    from solver import examples

    d = examples.get("planar-hp0").to_dict()
    d["workspace"]["min"][2], d["workspace"]["max"][2] = -36.0, 36.0
    with pytest.raises(ProblemError, match=r"workspace.max\[2\]: the phi range is 72 rad, wider than a full turn"):
        Problem.from_dict(d)
