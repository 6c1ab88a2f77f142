"""The clearance layer of workspace maps (docs/model.md, "Cable interference", maps): boxes proven
violated are violated at sampled poses by an independent numpy computation, sampled poses clear by
more than rounding lie in no violated box, total-orientation maps claim a colliding orientation at
every position, the layer survives a save and a load, the picture has its legend entry, and a
problem without clearance gives the map and checksum of the rule before the layer existed."""

from __future__ import annotations

import numpy as np
import pytest
from test_clearance import reference_distances, with_clearance

import solver
from solver import examples
from solver.identity import RESULT_FORMAT, digest
from solver.results import MAP_CLASSES, MapResult

# Planar hp = -0.1 has cables 1 and 4 (and 2 and 3) crossed at small orientations; they uncross
# towards +-1.2 rad: the map has violated, clear and undecided parts.
WORKSPACE = ([-0.1, -0.1, -1.2], [0.1, 0.1, 1.2])
NEED = 0.01


@pytest.fixture(scope="module")
def problem():
    return with_clearance(
        examples.get("planar-hp-0.1"), workspace=WORKSPACE, cables=NEED
    )


@pytest.fixture(scope="module")
def plain():
    return examples.get("planar-hp-0.1").with_workspace(*WORKSPACE)


@pytest.fixture(scope="module")
def cmap(problem):
    return solver.map_workspace(problem, eps=0.04)


def shortfall(problem, x) -> float:
    """The most any check falls short of its requirement at pose x (negative: all clear)."""
    return max(NEED - d for _, _, d in reference_distances(problem, list(x)))


def test_violated_boxes_are_violated_and_clear_poses_are_in_none(problem, cmap):
    lo, hi = cmap.arrays("clearance_violated")
    assert len(lo) > 10 and len(cmap.clearance_undecided) > 0
    rng = np.random.default_rng(3)
    for k in rng.choice(len(lo), size=150):
        x = lo[k] + (hi[k] - lo[k]) * rng.random(3)
        assert shortfall(problem, x) > 0, (lo[k], hi[k], x)
    w = problem.workspace
    clear_seen = 0
    for _ in range(400):
        x = np.array(w.min) + (np.array(w.max) - np.array(w.min)) * rng.random(3)
        if shortfall(problem, x) < -1e-9:
            clear_seen += 1
            assert not np.any(np.all((lo <= x) & (x <= hi), axis=1)), x
    assert clear_seen > 20
    v = cmap.clearance.volumes
    assert v.clear + v.violated + v.undecided == pytest.approx(v.total)
    assert v.total == pytest.approx(cmap.volumes.total)
    assert sum(p.boxes for p in cmap.clearance.pairs) == len(lo)
    assert {(p.cable, p.other) for p in cmap.clearance.pairs} <= {(0, 3), (1, 2)}


def test_total_orientation_claims_a_colliding_orientation_at_every_position(problem):
    o = solver.total_orientation(problem, eps=0.04)
    lo, hi = o.arrays("clearance_violated")
    assert len(lo) > 0
    assert np.all(lo[:, 2] == WORKSPACE[0][2]) and np.all(hi[:, 2] == WORKSPACE[1][2])
    # Orientation sub-boxes are at least eps / 2 = 0.02 rad wide: a grid of 0.012 rad meets each.
    phis = np.linspace(WORKSPACE[0][2], WORKSPACE[1][2], 201)
    rng = np.random.default_rng(4)
    for k in rng.choice(len(lo), size=40):
        xy = lo[k, :2] + (hi[k, :2] - lo[k, :2]) * rng.random(2)
        assert any(shortfall(problem, [*xy, phi]) > 0 for phi in phis), (
            lo[k],
            hi[k],
            xy,
        )
    v = o.clearance.volumes
    assert v.clear + v.violated + v.undecided == pytest.approx(v.total)


@pytest.mark.parametrize("binary", [False, True])
def test_the_layer_survives_save_and_load(problem, cmap, tmp_path, binary):
    files = cmap.save(tmp_path / "map.json", binary=binary)
    assert len(files) == (2 if binary else 1)
    back = MapResult.load(tmp_path / "map.json")
    back.check_answers(problem)
    assert back.checksum == cmap.checksum
    assert back.clearance == cmap.clearance
    assert back.clearance_violated == cmap.clearance_violated
    assert back.clearance_undecided == cmap.clearance_undecided


def test_a_resumed_map_keeps_the_layer(problem, cmap):
    cut = solver.map_workspace(problem, eps=0.04, max_boxes=300)
    assert cut.clearance.stats.status == "box_limit"
    done = solver.map_workspace(problem, eps=0.04, resume=cut)
    assert done.clearance.stats.status == "complete"
    assert done.clearance.volumes.violated == pytest.approx(
        cmap.clearance.volumes.violated
    )
    assert done.clearance.volumes.undecided == pytest.approx(
        cmap.clearance.volumes.undecided
    )
    assert len(done.clearance_violated) == len(cmap.clearance_violated)


def test_the_picture_has_the_legend_entry(problem, cmap, tmp_path):
    for kw in ({}, {"view": "3d"}):
        fig = solver.plot(cmap, problem, tmp_path / "map.png", **kw)
        texts = [
            t.get_text()
            for ax in fig.axes
            if ax.get_legend()
            for t in ax.get_legend().get_texts()
        ]
        assert any(t.startswith("cables collide") for t in texts), texts
    assert (tmp_path / "map.png").stat().st_size > 0


def old_checksum(m: MapResult) -> str:
    """The checksum rule before maps had a clearance layer (solver.results.Traceable)."""
    data = m.model_dump(
        mode="json",
        exclude={
            "checksum",
            "boxes_file",
            "clearance",
            "clearance_violated",
            "clearance_undecided",
            *MAP_CLASSES,
        },
    )
    data["boxes"], arrays = {}, []
    for name in MAP_CLASSES:
        b = getattr(m, name)
        data["boxes"][name] = list(b.lo.shape) if len(b) else [0]
        if len(b):
            arrays += [
                np.ascontiguousarray(a + 0.0, dtype="<f8").tobytes()
                for a in (b.lo, b.hi)
            ]
    return digest(
        {"format": RESULT_FORMAT, "type": "MapResult", "content": data}, *arrays
    )


def test_without_clearance_the_map_and_checksum_are_as_before(plain, cmap, tmp_path):
    for m in (
        solver.map_workspace(plain, eps=0.04),
        solver.total_orientation(plain, eps=0.04),
    ):
        assert (
            m.clearance is None
            and not len(m.clearance_violated)
            and not len(m.clearance_undecided)
        )
        assert m.checksum == old_checksum(m)
        m.save(tmp_path / "plain.json", binary=True)
        with np.load(tmp_path / "plain.npz") as z:
            assert sorted(z.files) == sorted(
                f"{c}_{e}" for c in MAP_CLASSES for e in ("min", "max")
            )
        assert MapResult.load(tmp_path / "plain.json").checksum == m.checksum
    # The wrench classes do not depend on the clearance requirements.
    m = solver.map_workspace(plain, eps=0.04)
    for c in MAP_CLASSES:
        assert getattr(m, c) == getattr(cmap, c)
    assert m.volumes == cmap.volumes
