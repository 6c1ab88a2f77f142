"""Workspace maps (issue 4): ``solver.map_workspace`` (the paper's Fig. 4), ``solver.total_orientation``
(Fig. 6), their result files, pictures and command line.

- The three classes of boxes partition the search box: volumes add up, interiors are pairwise
  disjoint, every box lies in the search box and the box volumes add up to the search box's.
- Soundness against the independent reference (tests/reference.py, scipy's HiGHS): poses sampled in
  inside boxes are feasible (for sampled geometries within tolerance), poses in outside boxes are
  not; for total-orientation maps, every orientation of the range counts.
- Boundary: where the reference verdict changes along a segment from an inside box to an outside
  box, the crossing lies in an undecided box.
- The paper's Fig. 7 and Fig. 8 maps are produced, with their volumes.
- Resume, save/load (JSON and the binary form), ``wfw map``/``orient``/``plot``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import reference as ref
import strategies as S
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

import solver
from service.cli import cli
from solver import MapResult, OptionError, examples
from solver.results import (
    BINARY_THRESHOLD,
    MAP_CLASSES,
    Box,
    Boxes,
    Stats,
    Volumes,
)

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("point2", "point3", "planar", "spatial")
EPS = {"eps_position": 0.02, "eps_orientation": 0.05}
MAX_BOXES = 400
# The core's grid of orientations for outside proofs at the resolution (paver.rs, ORIENTATION_STEPS).
ORIENTATION_STEPS = 4


def small_problems(kind: str):
    return S.problems(kind=kind, max_half_position=0.08, max_half_angle=0.2)


def examples_for(kind: str) -> int:
    return 6 if kind == "spatial" else 10


def arrays(result: MapResult) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {c: result.arrays(c) for c in MAP_CLASSES}


def search_box(problem) -> tuple[np.ndarray, np.ndarray]:
    return np.array(problem.workspace.min, dtype=float), np.array(problem.workspace.max, dtype=float)


def volumes_of(lo: np.ndarray, hi: np.ndarray, dims: list[int]) -> float:
    if not len(lo):
        return 0.0
    return float(np.sum(np.prod((hi - lo)[:, dims], axis=1)))


# --- partition of the search box -----------------------------------------------------------------
def assert_partition(problem, result: MapResult) -> None:
    """Volumes add up; boxes lie in the search box, interiors pairwise disjoint, union = search box."""
    lo0, hi0 = search_box(problem)
    angles = set(problem.orientation_indices)
    dims = [k for k in range(problem.n) if hi0[k] > lo0[k] and not (result.kind == "orient" and k in angles)]
    total = float(np.prod((hi0 - lo0)[dims])) if dims else 1.0
    v = result.volumes
    assert v.inside + v.outside + v.undecided == pytest.approx(v.total, rel=1e-9, abs=1e-15)
    assert v.total == pytest.approx(total, rel=1e-9)
    a = arrays(result)
    for c in MAP_CLASSES:
        lo, hi = a[c]
        assert len(lo) == getattr(result.stats, c)
        assert np.all(lo <= hi)
        assert np.all(lo >= lo0 - 1e-12) and np.all(hi <= hi0 + 1e-12), c
        assert volumes_of(lo, hi, dims) == pytest.approx(getattr(v, c), rel=1e-9, abs=1e-15), c
        if result.kind == "orient":  # full pose boxes whose orientation part is the whole range
            for k in angles:
                assert np.all(lo[:, k] == lo0[k]) and np.all(hi[:, k] == hi0[k])
    lo = np.concatenate([a[c][0] for c in MAP_CLASSES])
    hi = np.concatenate([a[c][1] for c in MAP_CLASSES])
    assert volumes_of(lo, hi, dims) == pytest.approx(total, rel=1e-9)
    assert not any_overlap(lo[:, dims], hi[:, dims]), "two boxes of the map overlap"


def any_overlap(lo: np.ndarray, hi: np.ndarray, pairs_per_block: int = 2_000_000) -> bool:
    """Whether two boxes' interiors meet: their open intervals meet in every dimension.

    A sweep along one dimension: after sorting by lower bound, box i can only meet the boxes after
    it that start before it ends; the dimension with the fewest such candidates is swept. The
    candidate pairs are checked in blocks, so memory stays bounded whatever the map's size (an
    all-pairs matrix of a 20,000-box map takes gigabytes)."""
    if len(lo) < 2 or lo.shape[1] == 0:
        return False

    def candidates(k):
        order = np.argsort(lo[:, k], kind="stable")
        ends = np.searchsorted(lo[order, k], hi[order, k], side="left")  # j < ends[i]: lo_j < hi_i
        return order, np.maximum(ends - np.arange(len(lo)) - 1, 0)

    order, counts = min((candidates(k) for k in range(lo.shape[1])), key=lambda c: int(c[1].sum()))
    lo, hi = lo[order], hi[order]
    start = 0
    while start < len(lo):
        stop = start + 1
        total = counts[start]
        while stop < len(lo) and total + counts[stop] <= pairs_per_block:
            total += counts[stop]
            stop += 1
        i = np.repeat(np.arange(start, stop), counts[start:stop])
        j = np.arange(len(i)) - np.repeat(np.cumsum(counts[start:stop]) - counts[start:stop], counts[start:stop])
        j += i + 1
        meet = np.ones(len(i), dtype=bool)
        for k in range(lo.shape[1]):
            meet &= np.maximum(lo[i, k], lo[j, k]) < np.minimum(hi[i, k], hi[j, k])
        if meet.any():
            return True
        start = stop
    return False


def test_the_overlap_check_agrees_with_all_pairs():
    rng = np.random.default_rng(7)
    for trial in range(200):
        count, n = int(rng.integers(1, 40)), int(rng.integers(1, 4))
        # Coarse grid coordinates, so that shared faces (not an overlap) and equal bounds are common.
        lo = rng.integers(0, 6, size=(count, n)).astype(float)
        hi = lo + rng.integers(0, 3, size=(count, n))
        meet = np.ones((count, count), dtype=bool)
        for k in range(n):
            meet &= np.maximum(lo[:, None, k], lo[None, :, k]) < np.minimum(hi[:, None, k], hi[None, :, k])
        np.fill_diagonal(meet, False)
        assert any_overlap(lo, hi, pairs_per_block=int(rng.integers(1, 50))) == meet.any(), trial


@pytest.mark.parametrize("kind", KINDS)
def test_map_classes_partition_the_search_box(kind):
    @settings(max_examples=examples_for(kind))
    @given(problem=small_problems(kind), budget=st.sampled_from([50, MAX_BOXES]))
    def check(problem, budget):
        result = solver.map_workspace(problem, max_boxes=budget, **EPS)
        assert result.kind == "map" and result.robot_kind == kind
        assert_partition(problem, result)

    check()


@pytest.mark.parametrize("kind", KINDS)
def test_total_orientation_classes_partition_the_search_box(kind):
    @settings(max_examples=max(examples_for(kind) // 2, 3))
    @given(problem=small_problems(kind))
    def check(problem):
        result = solver.total_orientation(problem, max_boxes=MAX_BOXES, **EPS)
        assert result.kind == "orient"
        assert_partition(problem, result)

    check()


# --- soundness against the reference -------------------------------------------------------------
def sample_in(rng, lo, hi, count):
    """``count`` boxes of (lo, hi), one uniform pose in each."""
    if not len(lo):
        return np.zeros((0, lo.shape[1]))
    idx = rng.choice(len(lo), size=min(count, len(lo)), replace=False)
    return lo[idx] + (hi[idx] - lo[idx]) * rng.uniform(size=(len(idx), lo.shape[1]))


@pytest.mark.parametrize("kind", KINDS)
def test_map_inside_poses_pass_and_outside_poses_fail_the_reference(kind):
    per_class = 4 if kind == "spatial" else 8

    @settings(max_examples=examples_for(kind))
    @given(problem=small_problems(kind), seed=S.seeds())
    def check(problem, seed):
        rng = np.random.default_rng(seed)
        result = solver.map_workspace(problem, max_boxes=MAX_BOXES, **EPS)
        geometries = list(ref.sample_geometries(problem, rng, 2))
        for x in sample_in(rng, *result.arrays("inside"), per_class):
            for a, b in geometries:
                margin = ref.point_test(problem, x, a, b).margin
                assert margin > -ref.BAND, f"inside pose {x.tolist()} is infeasible (margin {margin:.3g})"
        for x in sample_in(rng, *result.arrays("outside"), per_class):
            for a, b in geometries:
                margin = ref.point_test(problem, x, a, b).margin
                assert margin < ref.BAND, f"outside pose {x.tolist()} is feasible (margin {margin:.3g})"

    check()


@pytest.mark.parametrize("kind", KINDS)
def test_total_orientation_inside_holds_for_every_orientation_and_outside_for_some(kind):
    """Inside: sampled poses (any orientation of the range) are feasible. Outside: at a sampled
    position, some orientation of the range's dyadic grid is infeasible. An outside proof holds at
    one orientation: the midpoint of an orientation sub-box cut from the range by halving, on the
    grid of 2^(d+1) steps, d the halvings needed to reach eps_orientation, or (a position box at
    the resolution, piece by piece) one of the range's grid of 4 steps (`orientations_to_try`). The
    finer of the two grids holds both. Checked for kinds with at most one angle, where the grid is
    cheap (the core's tests check cube8's two angles)."""

    @settings(max_examples=max(examples_for(kind) // 2, 3))
    @given(problem=small_problems(kind), seed=S.seeds())
    def check(problem, seed):
        rng = np.random.default_rng(seed)
        result = solver.total_orientation(problem, max_boxes=MAX_BOXES, **EPS)
        for x in sample_in(rng, *result.arrays("inside"), 4):
            assert ref.point_test(problem, x).margin > -ref.BAND, x.tolist()
        if kind == "spatial":
            return
        angles = list(problem.orientation_indices)
        lo0, hi0 = search_box(problem)
        grid = [np.zeros(0)]
        for k in angles:
            width = hi0[k] - lo0[k]
            halvings = max(0, math.ceil(math.log2(width / EPS["eps_orientation"]))) if width > 0 else 0
            grid = [np.linspace(lo0[k], hi0[k], max(2 ** (halvings + 1), ORIENTATION_STEPS) + 1)]
        for x in sample_in(rng, *result.arrays("outside"), 3):
            margins = []
            for value in grid[0] if angles else [None]:
                y = x.copy()
                if value is not None:
                    y[angles[0]] = value
                margins.append(ref.point_test(problem, y).margin)
            assert min(margins) < ref.BAND, f"outside position {x.tolist()}: every orientation feasible"

    check()


# --- the boundary lies in undecided boxes ---------------------------------------------------------
def distance_to_boxes(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    if not len(lo):
        return math.inf
    gap = np.maximum(np.maximum(lo - x, x - hi), 0.0)
    return float(np.min(np.max(gap, axis=1)))


@pytest.mark.parametrize("kind", KINDS)
def test_where_the_reference_verdict_changes_along_a_segment_the_map_is_undecided(kind):
    @settings(max_examples=examples_for(kind))
    @given(problem=small_problems(kind), seed=S.seeds())
    def check(problem, seed):
        rng = np.random.default_rng(seed)
        result = solver.map_workspace(problem, max_boxes=MAX_BOXES, **EPS)
        inside, outside = result.arrays("inside"), result.arrays("outside")
        ulo, uhi = result.arrays("undecided")
        scale = float(np.max(np.array(problem.workspace.max) - np.array(problem.workspace.min), initial=1.0))
        for x_in, x_out in zip(sample_in(rng, *inside, 2), sample_in(rng, *outside, 2)):
            m_in, m_out = ref.point_test(problem, x_in).margin, ref.point_test(problem, x_out).margin
            if not (m_in >= ref.BAND and m_out <= -ref.BAND):
                continue  # within HiGHS's band: nothing to bracket
            s_in, s_out = ref.boundary_bracket(problem, x_in, x_out)
            crossing = x_in + 0.5 * (s_in + s_out) * (x_out - x_in)
            d = distance_to_boxes(crossing, ulo, uhi)
            assert d <= 1e-7 * max(scale, 1e-3), f"boundary pose {crossing.tolist()} is {d:.3g} from undecided boxes"

    check()


# --- the paper's maps -----------------------------------------------------------------------------
def box_containing(result: MapResult, x) -> str | None:
    for c in MAP_CLASSES:
        lo, hi = result.arrays(c)
        if len(lo) and np.any(np.all((lo <= x) & (x <= hi), axis=1)):
            return c
    return None


def fig7_problem():
    q = math.pi / 4
    return examples.planar(lp=0.2, hp=-0.2).with_workspace([-0.49, -0.49, q], [0.49, 0.49, q])


def fig8_problem():
    a = math.pi / 5
    return examples.planar(lp=0.2, hp=-0.2).with_workspace([-0.49, -0.49, -a], [0.49, 0.49, a])


def test_fig7_constant_orientation_map_is_produced_with_volumes_stated():
    """The paper's Fig. 7 (lp = 0.2, hp = -0.2, phi = pi/4) over the base square less 1 cm:
    measured inside 0.348 m^2, outside 0.560, undecided 0.052 of 0.9604 at eps 0.01."""
    problem = fig7_problem()
    result = solver.map_workspace(problem, eps=0.01)
    assert result.stats.status == "complete"
    assert_partition(problem, result)
    v = result.volumes
    assert v.total == pytest.approx(0.98**2)
    assert v.inside > 0.3 and v.outside > 0.45 and v.undecided < 0.1
    centre = [0.0, 0.0, math.pi / 4]
    assert box_containing(result, centre) == "inside"
    assert ref.point_test(problem, centre).feasible
    side = [0.45, 0.0, math.pi / 4]  # beside the frame, between two anchors: not feasible
    assert box_containing(result, side) == "outside"
    assert not ref.point_test(problem, side).feasible


def test_fig8_total_orientation_map_is_produced_with_volumes_stated():
    """The paper's Fig. 8 (phi in [-pi/5, pi/5]) at eps 0.05: measured inside 0.255 m^2, outside
    0.582, undecided 0.124 of 0.9604 (0.242 before position boxes at the resolution were proven
    outside at orientations of the range, piece by piece; 0.137 with pieces of a quarter)."""
    problem = fig8_problem()
    result = solver.total_orientation(problem, eps=0.05)
    assert result.stats.status == "complete"
    assert_partition(problem, result)
    v = result.volumes
    assert v.total == pytest.approx(0.98**2)
    assert v.inside > 0.2 and v.outside > 0.3
    assert v.undecided <= 0.15 * v.total  # issue 17's target (the paper leaves 60 %)
    assert box_containing(result, [0.0, 0.0, 0.0]) == "inside"
    # Inside for every orientation: the reference agrees along the whole range at the centre.
    for phi in np.linspace(-math.pi / 5, math.pi / 5, 9):
        assert ref.point_test(problem, [0.0, 0.0, phi]).feasible


# --- resume, cancel, progress ---------------------------------------------------------------------
def test_resuming_a_partial_map_gives_the_complete_map():
    problem = examples.planar(lp=0.2, hp=-0.1).with_workspace([-0.3, -0.3, 0.1], [0.3, 0.3, 0.1])
    whole = solver.map_workspace(problem, eps=0.02)
    part = solver.map_workspace(problem, eps=0.02, max_boxes=40)
    assert part.stats.status == "box_limit" and part.undecided
    assert_partition(problem, part)
    rest = solver.map_workspace(problem, eps=0.02, resume=part)
    assert rest.stats.status == "complete"
    assert_partition(problem, rest)
    for c in MAP_CLASSES:
        assert getattr(rest.volumes, c) == pytest.approx(getattr(whole.volumes, c), rel=1e-9, abs=1e-12)
        assert len(getattr(rest, c)) == len(getattr(whole, c))
    assert rest.stats.boxes >= whole.stats.boxes  # undecided boxes at eps are tested again
    # A complete map has nothing left: resuming returns it as it is.
    assert solver.map_workspace(problem, eps=0.02, resume=rest).volumes == rest.volumes


def test_resume_from_a_file_with_a_finer_eps_keeps_the_decided_boxes(tmp_path):
    problem = fig8_problem()
    coarse = solver.total_orientation(problem, eps=0.1)
    coarse.save(tmp_path / "coarse.json")
    finer = solver.total_orientation(problem, eps=0.05, resume=tmp_path / "coarse.json")
    assert_partition(problem, finer)
    assert finer.volumes.inside >= coarse.volumes.inside and finer.volumes.outside >= coarse.volumes.outside
    assert finer.volumes.undecided < coarse.volumes.undecided
    assert [b.min for b in finer.inside[: len(coarse.inside)]] == [b.min for b in coarse.inside]


def test_resume_rejects_a_result_of_the_other_kind_or_dimension():
    problem = fig7_problem()
    part = solver.map_workspace(problem, eps=0.05, max_boxes=5)
    with pytest.raises(OptionError, match="resume"):
        solver.total_orientation(problem, eps=0.05, resume=part)
    with pytest.raises(OptionError, match="resume"):
        solver.map_workspace(examples.point_mass(), eps=0.05, resume=part)
    with pytest.raises(OptionError, match="resume"):
        solver.map_workspace(problem, resume={"kind": "map"})


def test_cancel_stops_with_a_partition_and_progress_reports_the_decided_volume():
    problem = fig8_problem()
    reports = []
    result = solver.map_workspace(problem, eps=0.005, progress=reports.append, cancel=lambda: len(reports) >= 2)
    assert result.stats.status == "cancelled"
    assert_partition(problem, result)
    assert reports and all(0.0 <= p.volume_decided <= 1.0 for p in reports)


def test_bad_options_raise_option_errors():
    problem = fig7_problem()
    for options in ({"eps": -1.0}, {"max_boxes": 0}, {"time_limit": -2.0}, {"threads": -1}):
        with pytest.raises(OptionError):
            solver.map_workspace(problem, **options)


# --- files ----------------------------------------------------------------------------------------
def synthetic_map(count: int, n: int = 3) -> MapResult:
    rng = np.random.default_rng(count)
    lo = rng.uniform(-1, 1, size=(count, n))
    hi = lo + rng.uniform(0, 0.1, size=(count, n))
    third = count // 3
    return MapResult(
        kind="map",
        robot_kind="planar",
        inside=Boxes(lo[:third], hi[:third]),
        outside=Boxes(lo[third : 2 * third], hi[third : 2 * third]),
        undecided=Boxes(lo[2 * third :], hi[2 * third :]),
        volumes=Volumes(inside=1.0, outside=2.0, undecided=0.5, total=3.5),
        stats=Stats(boxes=count, lps=0, seconds=0.0, threads=1),
        eps_position=0.01,
        eps_orientation=0.02,
    )


def test_small_maps_save_as_one_json_document_and_load_back(tmp_path):
    result = solver.map_workspace(fig7_problem(), eps=0.05)
    files = result.save(tmp_path / "m.json")
    assert files == [tmp_path / "m.json"]
    doc = json.loads((tmp_path / "m.json").read_text())
    assert {"inside", "outside", "undecided", "volumes", "stats"} <= set(doc)
    assert doc["inside"] and set(doc["inside"][0]) == {"min", "max"}
    assert MapResult.load(tmp_path / "m.json") == result


def test_large_maps_save_a_summary_and_an_npz_beside_it_and_load_back(tmp_path):
    result = synthetic_map(BINARY_THRESHOLD + 3)
    files = result.save(tmp_path / "big.json")
    assert files == [tmp_path / "big.json", tmp_path / "big.npz"]
    doc = json.loads((tmp_path / "big.json").read_text())
    assert doc["boxes_file"] == "big.npz" and doc["inside"] == [] and doc["stats"]["inside"] == 0
    assert (tmp_path / "big.json").stat().st_size < 4000
    loaded = MapResult.load(tmp_path / "big.json")
    assert loaded.boxes_file is None
    assert loaded == result
    # Forced either way, the content is the same.
    small = synthetic_map(30)
    small.save(tmp_path / "s.json", binary=True)
    assert MapResult.load(tmp_path / "s.json") == small


def test_boxes_read_as_a_list_of_box_models_and_validate_from_one():
    lo = np.array([[0.0, 1.0, 2.0], [-1.0, -2.0, 0.5], [3.0, 3.0, 3.0]])
    boxes = Boxes(lo, lo + 0.25)
    assert len(boxes) == 3 and boxes.n == 3
    assert boxes[1] == Box(min=[-1.0, -2.0, 0.5], max=[-0.75, -1.75, 0.75])
    assert [b.min for b in boxes] == lo.tolist()
    assert isinstance(boxes[1:], Boxes) and boxes[1:][0] == boxes[1]
    with pytest.raises(ValueError):
        boxes.lo[0, 0] = 9.0  # read-only: a map's boxes are not edited in place
    # In a model field: from boxes or their dicts, and back to dicts.
    as_list = [b.model_dump() for b in boxes]
    for given_as in (list(boxes), as_list, boxes):
        m = MapResult(kind="map", inside=given_as, volumes=Volumes(inside=0, outside=0, undecided=0, total=0), stats=Stats(boxes=0, lps=0, seconds=0, threads=1))
        assert isinstance(m.inside, Boxes) and m.inside == boxes and m.inside == list(boxes)
        assert m.model_dump()["inside"] == as_list and m.n == 3
        assert MapResult.model_validate_json(m.model_dump_json()) == m
    # Resuming adds boxes; an empty list leaves them as they are.
    both = boxes + boxes[:1]
    assert len(both) == 4 and both[3] == boxes[0]
    assert Boxes() + boxes == boxes and boxes + [] == boxes
    with pytest.raises(ValueError, match="one dimension"):
        Boxes.of([Box(min=[0.0], max=[1.0]), Box(min=[0.0, 0.0], max=[1.0, 1.0])])
    with pytest.raises(ValueError, match="one shape"):
        Boxes(lo, lo[:, :2])
    # The documents' schema is unchanged: a list of boxes.
    schema = MapResult.model_json_schema()
    assert schema["properties"]["inside"]["type"] == "array"
    assert schema["properties"]["inside"]["items"] == {"$ref": "#/$defs/Box"}


def test_a_damaged_or_missing_box_file_is_an_option_error(tmp_path):
    synthetic_map(30).save(tmp_path / "s.json", binary=True)
    (tmp_path / "s.npz").write_bytes(b"not a zip")
    with pytest.raises(OptionError, match="s.npz"):
        MapResult.load(tmp_path / "s.json")
    (tmp_path / "s.npz").unlink()
    with pytest.raises(OptionError):
        MapResult.load(tmp_path / "s.json")
    with pytest.raises(OptionError):
        MapResult.load(tmp_path / "nothing.json")


# --- pictures -------------------------------------------------------------------------------------
def assert_picture(path: Path, colours_present=("#43a047", "#ffb300"), min_bytes: int = 20_000) -> None:
    import matplotlib.image as mpimg

    assert path.stat().st_size > min_bytes
    img = mpimg.imread(path)[:, :, :3]
    colours, counts = np.unique((img.reshape(-1, 3) * 255).round().astype(np.uint8), axis=0, return_counts=True)
    assert len(colours) > 20, "the picture has almost no colours"
    assert counts.max() < 0.9 * counts.sum(), "the picture is nearly one colour"
    # The class colours are there (green inside, amber undecided; 3-D pictures blend the amber).
    for hex_colour in colours_present:
        rgb = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])
        near = np.all(np.abs(colours.astype(int) - rgb) <= 40, axis=1)
        assert counts[near].sum() > 500, f"no {hex_colour} in the picture"


@pytest.fixture(scope="module")
def planar_result_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("planar")
    problem = fig7_problem()
    problem.save(folder / "problem.yaml")
    solver.map_workspace(problem, eps=0.02).save(folder / "map.json")
    return folder


@pytest.fixture(scope="module")
def spatial_result_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("spatial")
    problem = examples.cube8().with_workspace([-0.4, -0.4, -0.4, 0, 0, 0], [0.4, 0.4, 0.4, 0, 0, 0])
    problem.save(folder / "problem.yaml")
    solver.map_workspace(problem, eps=0.1).save(folder / "map.json")
    return folder


def run(*args: str | Path):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_wfw_plot_draws_a_planar_map_with_its_robot(planar_result_file):
    f = planar_result_file
    proc = run("plot", f / "map.json", "-o", f / "map.png", "--problem", f / "problem.yaml", "--dpi", "90")
    assert proc.exit_code == 0, proc.output
    assert_picture(f / "map.png")
    proc = run("plot", f / "map.json", "-o", f / "map.svg", "--problem", f / "problem.yaml", "--pose", "0.1,0,0.7")
    assert proc.exit_code == 0, proc.output
    assert (f / "map.svg").read_text().count("<path") > 100


def test_wfw_plot_draws_a_spatial_map_in_3d_and_as_a_page(spatial_result_file):
    f = spatial_result_file
    proc = run("plot", f / "map.json", "-o", f / "map.png", "--problem", f / "problem.yaml", "--dpi", "90")
    assert proc.exit_code == 0, proc.output
    assert_picture(f / "map.png", colours_present=("#43a047",))
    proc = run("plot", f / "map.json", "-o", f / "map.html", "--problem", f / "problem.yaml")
    assert proc.exit_code == 0, proc.output
    page = (f / "map.html").read_text()
    assert page.lstrip().lower().startswith(("<html", "<!doctype html"))
    try:
        import plotly  # noqa: F401
    except ImportError:  # the fallback: the SVG picture in a page
        assert "<svg" in page and page.count("<path") > 100
    else:  # interactive, self-contained: plotly.js inline, not fetched
        assert "<script" in page and "src=\"http" not in page
        assert "Mesh3d" in page or "mesh3d" in page
        assert len(page) > 1_000_000


def test_plot_draws_a_total_orientation_map_and_a_verification_result(tmp_path):
    problem = fig8_problem()
    fig = solver.plot(solver.total_orientation(problem, eps=0.1), problem, tmp_path / "orient.png", dpi=90)
    assert fig is not None
    assert_picture(tmp_path / "orient.png")
    verdict = solver.verify(examples.planar(lp=0.2, hp=0.2), eps=0.02)
    assert verdict.verdict == "false"
    solver.plot(verdict, examples.planar(lp=0.2, hp=0.2), tmp_path / "verify.png", dpi=90)
    assert (tmp_path / "verify.png").stat().st_size > 20_000


def test_wfw_plot_rejects_bad_input_with_status_2(planar_result_file, tmp_path):
    f = planar_result_file
    assert run("plot", f / "map.json", "-o", tmp_path / "x.gif").exit_code == 2
    assert run("plot", tmp_path / "missing.json", "-o", tmp_path / "x.png").exit_code == 2
    (tmp_path / "junk.json").write_text("{}")
    assert run("plot", tmp_path / "junk.json", "-o", tmp_path / "x.png").exit_code == 2
    bad_pose = run("plot", f / "map.json", "-o", tmp_path / "x.png", "--problem", f / "problem.yaml", "--pose", "1,2")
    assert bad_pose.exit_code == 2
    assert (
        run("plot", f / "map.json", "-o", tmp_path / "x.png", "--phi", "0.1", "--problem", f / "problem.yaml").exit_code
        == 0
    )


# --- command line ---------------------------------------------------------------------------------
def test_wfw_map_and_orient_print_the_result_document_and_exit_0(planar_result_file, tmp_path):
    f = planar_result_file
    for command in ("map", "orient"):
        proc = run(command, f / "problem.yaml", "--eps", "0.05", "--json")
        assert proc.exit_code == 0, proc.output
        doc = json.loads(proc.stdout)
        assert doc["kind"] == command
        assert {"inside", "outside", "undecided"} <= set(doc["volumes"])
        assert doc["stats"]["status"] == "complete"
        v = doc["volumes"]
        assert v["inside"] + v["outside"] + v["undecided"] == pytest.approx(v["total"])
        for name in MAP_CLASSES:
            for box in doc[name]:
                assert set(box) == {"min", "max"} and len(box["min"]) == 3


def test_wfw_map_output_then_resume_completes_the_map(planar_result_file, tmp_path):
    f = planar_result_file
    out = tmp_path / "part.json"
    proc = run("map", f / "problem.yaml", "--eps", "0.02", "--max-boxes", "30", "--output", out)
    assert proc.exit_code == 0, proc.output
    assert "partial map" in proc.stdout and f"--resume {out}" in proc.stdout
    proc = run("map", f / "problem.yaml", "--eps", "0.02", "--resume", out, "--json")
    assert proc.exit_code == 0, proc.output
    doc = json.loads(proc.stdout)
    assert doc["stats"]["status"] == "complete"
    whole = MapResult.load(f / "map.json")
    assert doc["volumes"]["inside"] == pytest.approx(whole.volumes.inside)


def test_wfw_map_and_orient_reject_bad_input_with_status_2(planar_result_file, tmp_path):
    f = planar_result_file
    assert run("map", tmp_path / "missing.yaml").exit_code == 2
    assert run("map", f / "problem.yaml", "--eps", "-1").exit_code == 2
    assert run("orient", f / "problem.yaml", "--resume", f / "map.json").exit_code == 2  # a map, not orient
    (tmp_path / "junk.json").write_text("[1, 2]")
    assert run("map", f / "problem.yaml", "--resume", tmp_path / "junk.json").exit_code == 2
    assert run("map", f / "problem.yaml", "--output", tmp_path / "no" / "dir.json").exit_code == 2
    assert run("map", f / "problem.yaml", "--output", tmp_path / "boxes.npz").exit_code == 2


def test_without_plotly_an_html_picture_is_the_svg_in_a_page(planar_result_file, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)  # import fails as if not installed
    f = planar_result_file
    assert solver.plot(f / "map.json", f / "problem.yaml", tmp_path / "map.html") is None
    page = (tmp_path / "map.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<svg" in page and page.count("<path") > 100


def test_the_interactive_figure_draws_inside_and_undecided_boxes_with_their_counts(planar_result_file, monkeypatch):
    pytest.importorskip("plotly")
    f = planar_result_file
    fig = solver.plot.interactive_figure(f / "map.json", f / "problem.yaml", view="3d")
    result = MapResult.load(f / "map.json")
    legends = sorted(t.name for t in fig.data if t.type == "mesh3d")
    assert [n.split(":")[0] for n in legends] == ["inside", "undecided"]  # outside hidden in 3-D, as in plot()
    for n in legends:
        c = n.split(":")[0]
        assert f"{len(getattr(result, c))} boxes" in n
    import sys

    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)  # as if plotly were not installed
    with pytest.raises(ModuleNotFoundError):
        solver.plot.interactive_figure(f / "map.json", f / "problem.yaml")


def test_solver_plot_is_callable_and_import_solver_does_not_import_matplotlib():
    import subprocess
    import sys

    code = "import sys, solver; print('matplotlib' in sys.modules, callable(solver.plot))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "True"]


def test_a_slice_on_a_bisection_plane_counts_each_part_of_it_once():
    # phi = 0 is the plane of the first bisection of [-pi/5, pi/5]: boxes on both sides touch it.
    import re

    from solver.plot import _Spec

    problem = examples.get("planar-hp0.1")
    res = solver.map_workspace(problem, eps=0.02)
    spec = _Spec.make(res, problem, "planar", None, 0.0, None, "2d", None, None)
    areas = [float(m) for m in re.findall(r"boxes, ([0-9.e+-]+) m", " ".join(spec.legend.values()))]
    assert len(areas) == 3
    assert sum(areas) == pytest.approx(0.4 * 0.4, rel=2e-3)  # the slice of the workspace, once (legend: 4 digits)
    for _, lo, hi in spec.groups:  # and no two drawn rectangles overlap
        assert len(lo) == len({(tuple(a), tuple(b)) for a, b in zip(lo.tolist(), hi.tolist())})
