"""The built-in examples are the paper's robots, and examples/*.yaml are faithful copies of them."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from solver import examples
from solver.problem import Problem

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples"
FILES = sorted(EXAMPLES_DIR.glob("*.yaml")) + sorted(EXAMPLES_DIR.glob("*.json"))


def test_the_issue_s_examples_are_all_registered():
    assert set(examples.EXAMPLES) == {
        "planar-hp0.2", "planar-hp0.1", "planar-hp0", "planar-hp-0.1", "planar-hp-0.2",
        "point-mass", "cube8-s0.2", "cube8-s0.3", "cube8-s0.4",
    }  # fmt: skip
    assert set(examples.DESCRIPTIONS) == set(examples.EXAMPLES)


@pytest.mark.parametrize("name", list(examples.EXAMPLES))
def test_each_built_in_is_named_after_its_key_and_has_a_file(name):
    assert examples.get(name).name == name
    assert (EXAMPLES_DIR / f"{name}.yaml").is_file()


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_every_example_file_loads_and_equals_its_built_in(path):
    assert Problem.load(path) == examples.get(path.stem)


def test_unknown_example_is_a_key_error_listing_the_known_ones():
    with pytest.raises(KeyError, match="unknown example 'nope'.*point-mass"):
        examples.get("nope")


@pytest.mark.parametrize("hp", [0.2, 0.1, 0.0, -0.1, -0.2])
def test_planar_robot_matches_section_viii_a(hp):
    p = examples.planar(hp=hp)
    assert (p.kind, p.m) == ("planar", 4)
    a, b = p.robot.anchors, p.robot.attachments
    assert sorted(map(tuple, a)) == sorted(itertools.product([-0.5, 0.5], repeat=2))  # 1 m square base
    assert {abs(v[0]) for v in b} == {0.1} and {abs(v[1]) for v in b} == {abs(hp) / 2}  # lp x hp
    for ai, bi in zip(a, b):  # cable i: base vertex and platform vertex of quadrant i (hp < 0 crosses)
        assert math.copysign(1, bi[0]) == math.copysign(1, ai[0])
        if hp != 0:
            assert (bi[1] > 0) == ((ai[1] > 0) == (hp > 0))
    assert (p.tau_min, p.tau_max) == ([1.0] * 4, [50.0] * 4)
    assert (p.wrenches.min, p.wrenches.max) == ([-10, -10, -0.5], [10, 10, 0.5])
    assert p.workspace.min == [-0.2, -0.2, -math.pi / 5] and p.workspace.max == [0.2, 0.2, math.pi / 5]


def test_planar_parameters_show_in_the_name_and_tolerance():
    p = examples.planar(lp=0.3, hp=-0.1, tolerance=0.001)
    assert p.name == "planar-lp0.3-hp-0.1-tol0.001"
    assert p.robot.attachments[0] == [0.15, -0.05]
    assert (p.robot.tolerance.anchors, p.robot.tolerance.attachments) == (0.001, 0.001)


def test_point_mass_robot_matches_fig_3():
    p = examples.get("point-mass")
    assert (p.kind, p.n, p.m) == ("point2", 2, 3)
    assert p.robot.anchors == [[1.0, 0.35], [3.25, 0.5], [2.0, 2.5]]
    assert p.robot.attachments is None
    assert (p.workspace.min, p.workspace.max) == ([1.5, 0.4], [2.5, 1.8])
    assert (p.tau_min, p.tau_max) == ([1.0] * 3, [50.0] * 3)


@pytest.mark.parametrize("s", [0.2, 0.3, 0.4])
def test_cube8_geometry(s):
    p = examples.cube8(s=s)
    assert (p.kind, p.n, p.m, p.name) == ("spatial", 6, 8, f"cube8-s{s:g}")
    a, b = p.robot.anchors, p.robot.attachments
    assert sorted(map(tuple, a)) == sorted(itertools.product([-0.5, 0.5], repeat=3))  # 1 m cube
    vertices = sorted(set(map(tuple, b)))
    assert len(vertices) == 4 and all(list(map(tuple, b)).count(v) == 2 for v in vertices)
    for u, v in itertools.combinations(vertices, 2):  # regular tetrahedron of edge 0.2 m
        assert math.dist(u, v) == pytest.approx(0.2, rel=1e-12)
    assert a[0] == [-0.5, -0.5, 0.5] and b[0] == pytest.approx([0.2 / (2 * math.sqrt(2))] * 3)
    assert (p.tau_min, p.tau_max) == ([1.0] * 8, [540.0] * 8)
    assert p.wrenches.max == [10, 10, 10, 0.5, 0.5, 0.5] and p.wrenches.min == [-10, -10, -10, -0.5, -0.5, -0.5]
    ang = math.pi / 12
    assert p.workspace.min == [-s / 2] * 3 + [-ang, -ang, 0.0]
    assert p.workspace.max == [s / 2] * 3 + [ang, ang, 0.0]


def test_cube8_tolerance_applies_to_anchors_and_attachments():
    t = examples.cube8(tolerance=0.001).robot.tolerance
    assert (t.anchors, t.attachments) == (0.001, 0.001)
