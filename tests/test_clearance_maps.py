"""The clearance layer of workspace maps (docs/model.md, "Cable interference", maps): boxes proven
violated are violated at sampled poses by an independent numpy computation, sampled poses clear by
more than rounding lie in no violated box, total-orientation maps claim a colliding orientation at
every position, the layer survives a save and a load, a resumed map ends with the layer of an
unsliced one (and a resumed verification with its verdict), ``wfw map`` prints the layer, the
picture has its legend entry, and a problem without clearance gives the map and checksum of the
rule before the layer existed."""

from __future__ import annotations

import numpy as np
import pytest
from commands import wfw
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


def _box_set(b) -> list:
    return sorted(map(tuple, np.concatenate([b.lo, b.hi], axis=1).tolist()))


@pytest.mark.parametrize("kind", ["map", "orient"])
@pytest.mark.parametrize("cut_at", [20, 300])
def test_a_resumed_map_has_the_layer_of_an_unsliced_one(problem, cmap, kind, cut_at):
    # The layer's undecided boxes are where a resumed map's pass goes on (every check tested
    # again there); with its violated boxes kept it ends with the unsliced map's layer, box for
    # box (a cut after 20 boxes stops the pass on its first level, after 300 deep in the tree).
    run = solver.map_workspace if kind == "map" else solver.total_orientation
    full = cmap if kind == "map" else run(problem, eps=0.04)
    cut = run(problem, eps=0.04, max_boxes=cut_at)
    assert cut.clearance.stats.status == "box_limit"
    assert len(cut.clearance_undecided) > len(full.clearance_undecided) or len(cut.clearance_violated) < len(full.clearance_violated)
    done = run(problem, eps=0.04, resume=cut)
    assert done.clearance.stats.status == "complete"
    for name in ("clearance_violated", "clearance_undecided"):
        assert _box_set(getattr(done, name)) == _box_set(getattr(full, name)), name
    for field in ("clear", "violated", "undecided", "total"):
        assert getattr(done.clearance.volumes, field) == pytest.approx(getattr(full.clearance.volumes, field))
    # Which pair a box is counted for is the first found violating it; in "orient" that depends on
    # the order its orientation parts are tested in, which a resumed map's start list changes.
    pairs = [(p.cable, p.other, p.boxes if kind == "map" else None) for p in done.clearance.pairs]
    assert pairs == [(p.cable, p.other, p.boxes if kind == "map" else None) for p in full.clearance.pairs]
    assert sum(p.boxes for p in done.clearance.pairs) == len(full.clearance_violated)
    assert done.clearance.stats.clear == full.clearance.stats.clear


def test_a_resumed_verification_has_the_verdict_of_an_unsliced_one():
    # Cut short in either pass, the resumed verification proves what one run proves: true for the
    # platform 30 mm away (63 clearance boxes), false for the crossing cables.
    base = examples.get("planar-hp-0.2")
    ws = ([-0.2, -0.2, -0.1], [0.2, 0.2, 0.1])
    for req, verdict in (({"platform": 0.03}, "true"), ({"cables": 0.005}, "false")):
        p = with_clearance(base, workspace=ws, **req)
        full = solver.verify(p, eps=0.01)
        assert full.verdict == verdict
        for cut_at in (3, 30, 100):
            r, runs = solver.verify(p, eps=0.01, max_boxes=cut_at), 1
            # Each pass goes on from its own undecided boxes: with both from all of them, every
            # resume doubled them (3 boxes a run: 387,808 after 15 runs).
            while r.verdict == "unknown" and runs < 40:
                assert len(r.undecided) <= 200, (req, cut_at, runs, len(r.undecided))
                r, runs = solver.verify(p, eps=0.01, max_boxes=cut_at, resume=r), runs + 1
            assert r.verdict == verdict and r.clearance.verdict == full.clearance.verdict, (req, cut_at)


def test_a_pending_state_is_refused_with_clearance(problem):
    # The service's checkpoints run from the paver's pending state, which does not hold the
    # clearance pass's boxes: refused, naming the option (such jobs are not sliced).
    from solver.api import Pending

    for run in (solver.verify, solver.map_workspace, solver.total_orientation):
        with pytest.raises(solver.OptionError, match="clearance requirement") as e:
            run(problem, eps=0.04, pending=Pending())
        assert e.value.field == "pending"


def test_wfw_map_prints_the_clearance_layer(problem, plain, cmap, tmp_path):
    f = tmp_path / "p.yaml"
    problem.save(f)
    out = wfw("map", f, "--eps", "0.04")
    assert out.returncode == 0, out.stderr
    v = cmap.clearance.volumes
    text = out.stdout
    assert "clearance (cables 0.01 m apart):" in text
    violated = f"  violated  {len(cmap.clearance_violated):>9,} boxes  volume {v.violated:.6g}"
    undecided = f"  undecided {len(cmap.clearance_undecided):>9,} boxes  volume {v.undecided:.6g}"
    assert violated in text and undecided in text and f"volume {v.clear:.6g}" in text
    for pair in cmap.clearance.pairs:
        assert f"  {pair.label()}: violated in {pair.boxes:,} boxes" in text
    assert "partial map" not in text
    # A pass stopped by the budget says so and how to go on; the resumed map prints the layer of
    # the whole run.
    out = wfw("map", f, "--eps", "0.04", "--max-boxes", "300", "-o", tmp_path / "cut.json")
    assert "pass status box_limit" in out.stdout and f"--resume {tmp_path / 'cut.json'}" in out.stdout
    out = wfw("map", f, "--eps", "0.04", "--resume", tmp_path / "cut.json")
    assert out.returncode == 0, out.stderr
    assert violated in out.stdout and undecided in out.stdout
    # A problem without clearance prints no layer.
    plain.save(tmp_path / "plain.yaml")
    out = wfw("map", tmp_path / "plain.yaml", "--eps", "0.04")
    assert out.returncode == 0 and "clearance" not in out.stdout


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
