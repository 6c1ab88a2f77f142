"""Cable interference (docs/model.md, "Cable interference"): the clearance point test against an
independent numpy computation, verification verdicts with clearance (a crossing is never
``true``, boxes proven clear are clear at sampled poses and geometries within tolerance), the
problem fields' validation and fingerprints, and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from commands import wfw

import solver
from solver import Problem, ProblemError, examples
from solver.clearance import CLEARANCE_REFINE, run_pass, summary

# --- an independent reference: closest distances in numpy -----------------------------------------


def seg_seg(p0, p1, q0, q1) -> float:
    """Distance between segments [p0, p1] and [q0, q1] (Ericson, Real-Time Collision Detection,
    5.1.9), in numpy."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    if a <= 1e-300 and e <= 1e-300:
        return float(np.linalg.norm(r))
    if a <= 1e-300:
        s, t = 0.0, np.clip(f / e, 0, 1)
    else:
        c = d1 @ r
        if e <= 1e-300:
            s, t = np.clip(-c / a, 0, 1), 0.0
        else:
            b = d1 @ d2
            den = a * e - b * b
            s = np.clip((b * f - c * e) / den, 0, 1) if den > 1e-300 else 0.0
            t = (b * s + f) / e
            if t < 0:
                s, t = np.clip(-c / a, 0, 1), 0.0
            elif t > 1:
                s, t = np.clip((b - c) / a, 0, 1), 1.0
    return float(np.linalg.norm(p0 + d1 * s - (q0 + d2 * t)))


def point_triangle(x, a, b, c) -> float:
    """Distance from point x to triangle abc (a degenerate one counts as its edges)."""
    n = np.cross(b - a, c - a)
    edges = min(seg_seg(x, x, a, b), seg_seg(x, x, b, c), seg_seg(x, x, c, a))
    nn = n @ n
    if nn <= 1e-24:
        return edges
    y = x - ((x - a) @ n) / nn * n
    inside = all(np.cross(v1 - v0, y - v0) @ n >= 0 for v0, v1 in ((a, b), (b, c), (c, a)))
    return float(abs((x - a) @ n) / math.sqrt(nn)) if inside else edges


def seg_triangle(p0, p1, a, b, c) -> float:
    """Distance between a segment and a triangle in R^3: 0 if the segment pierces it, else the
    least of the endpoint-triangle and segment-edge distances."""
    n = np.cross(b - a, c - a)
    s0, s1 = (p0 - a) @ n, (p1 - a) @ n
    if s0 * s1 <= 0 and s0 != s1 and n @ n > 1e-24:
        y = p0 + (s0 / (s0 - s1)) * (p1 - p0)
        if all(np.cross(v1 - v0, y - v0) @ n >= 0 for v0, v1 in ((a, b), (b, c), (c, a))):
            return 0.0
    return min(
        point_triangle(p0, a, b, c),
        point_triangle(p1, a, b, c),
        seg_seg(p0, p1, a, b),
        seg_seg(p0, p1, b, c),
        seg_seg(p0, p1, c, a),
    )


def rotation(kind: str, x) -> np.ndarray:
    if kind == "planar":
        c, s = math.cos(x[2]), math.sin(x[2])
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    if kind == "spatial":
        a, b, g = x[3], x[4], x[5]
        rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
        rz = np.array([[math.cos(g), -math.sin(g), 0], [math.sin(g), math.cos(g), 0], [0, 0, 1]])
        return rx @ ry @ rz
    return np.eye(3)


def pad(v) -> np.ndarray:
    return np.array(list(v) + [0.0] * (3 - len(v)), dtype=float)


def reference_distances(problem: Problem, x, anchors=None, attachments=None) -> list[tuple[int, int | None, float]]:
    """Every check of docs/model.md's rule at pose x for the given geometry (default: nominal):
    (cable, other or None, distance), pairs first; sharing is decided on the nominal geometry."""
    nominal_a = [pad(a) for a in problem.robot.anchors]
    nominal_b = [pad(b) for b in (problem.robot.attachments or [[0.0] * problem.space_dim] * problem.m)]
    A = [pad(a) for a in anchors] if anchors is not None else nominal_a
    b = [pad(v) for v in attachments] if attachments is not None else nominal_b
    R = rotation(problem.kind, x)
    p = pad(x[: problem.space_dim])
    B = [p + R @ v for v in b]
    c = problem.clearance
    out = []

    def piece(i, cut_b, cut_a, r):
        u = (A[i] - B[i]) / np.linalg.norm(A[i] - B[i])
        return (B[i] + r * u if cut_b else B[i]), (A[i] - r * u if cut_a else A[i])

    if c.cables is not None:
        for i in range(problem.m):
            for j in range(i + 1, problem.m):
                sa = np.array_equal(nominal_a[i], nominal_a[j])
                sb = np.array_equal(nominal_b[i], nominal_b[j])
                r = c.exempt_cables
                out.append((i, j, seg_seg(*piece(i, sb, sa, r), *piece(j, sb, sa, r))))
    if c.platform is not None:
        assert problem.platform is None, "the reference handles the default body"
        for i in range(problem.m):
            others = [B[k] for k in range(problem.m) if not np.array_equal(nominal_b[k], nominal_b[i])]
            distinct = []
            for v, k in zip(others, [k for k in range(problem.m) if not np.array_equal(nominal_b[k], nominal_b[i])]):
                if not any(np.array_equal(nominal_b[k], nominal_b[q]) for q in distinct):
                    distinct.append(k)
            verts = [B[k] for k in distinct]
            assert len(verts) == 3, "the reference's bodies are triangles"
            out.append((i, None, seg_triangle(B[i], A[i], *verts)))
    return out


def with_clearance(problem: Problem, workspace=None, **clearance) -> Problem:
    d = problem.to_dict()
    d["clearance"] = clearance
    if workspace is not None:
        d["workspace"] = {"min": list(workspace[0]), "max": list(workspace[1])}
    return Problem.from_dict(d)


# --- the point test --------------------------------------------------------------------------------


def test_crossing_cables_are_found_at_the_pose_with_distance_zero():
    # Planar hp = -0.1 crosses cables 1 and 4 (0 and 3) near the platform; at the home pose
    # they meet at (0.136..., 0) where the lines (0.1, -0.05)-(0.5, 0.5) and (0.1, 0.05)-(0.5, -0.5) cross.
    p = with_clearance(examples.get("planar-hp-0.1"), cables=0.005)
    r = solver.clearance_check(p, [0.0, 0.0, 0.0])
    assert r.violated and not r.clear
    c = r.closest_cables
    assert (c.cable, c.other) == (0, 3) and c.upper < 1e-12 and c.violated
    # Both lines reach y = 0 after 0.05 / 0.55 of their rise, at x = 0.1 + 0.4 * 0.05 / 0.55.
    assert c.points[0] == pytest.approx([0.1 + 0.4 * 0.05 / 0.55, 0.0, 0.0], abs=1e-12)
    # The verifier's witness: that pair, at a pose where numpy finds them closer than required.
    v = solver.verify(p, eps=0.01)
    assert v.verdict == "false" and v.witness is None
    w = v.clearance.witness
    assert (w.cable, w.other) == (0, 3) and w.upper < 0.005
    ref = {(i, j): d for i, j, d in reference_distances(p, w.pose)}
    assert ref[(0, 3)] < 0.005 and ref[(0, 3)] == pytest.approx(w.distance, abs=1e-12)


@pytest.mark.parametrize("name", ["planar-hp0.2", "planar-hp-0.1", "cube8-s0.3"])
def test_point_distances_match_numpy_at_random_poses(name):
    base = examples.get(name)
    kw = {"cables": 0.01} if name.startswith("planar-hp-") else {"cables": 0.01, "platform": 0.01}
    p = with_clearance(base, **kw)
    rng = np.random.default_rng(3)
    lo, hi = np.array(p.workspace.min), np.array(p.workspace.max)
    for _ in range(30):
        x = (lo + (hi - lo) * rng.random(p.n)).tolist()
        got = solver.clearance_check(p, x).distances
        ref = reference_distances(p, x)
        assert [(d.cable, d.other) for d in got] == [(i, j) for i, j, _ in ref]
        for d, (_, _, want) in zip(got, ref):
            assert d.distance == pytest.approx(want, abs=1e-9)
            assert d.lower <= want + 1e-12 and want <= d.upper + 1e-12
            assert d.violated == (d.upper < d.required)


# --- verification ------------------------------------------------------------------------------------


def test_a_box_holding_a_crossing_is_never_true():
    # cube8's cables 2 and 6 cross at every centred pose of zero orientation; planar hp = -0.1's
    # cables 1 and 4 at every pose. Boxes of many sizes around such poses: never true.
    rng = np.random.default_rng(5)
    for name in ("cube8-s0.3", "planar-hp-0.1"):
        base = examples.get(name)
        n = base.n
        for _ in range(12):
            h = 10 ** rng.uniform(-6, -1.5, n)
            h[-1] = 0.0 if name.startswith("cube8") else h[-1]
            c = np.zeros(n)
            c[: base.space_dim] = rng.uniform(-0.01, 0.01, base.space_dim) if name.startswith("planar") else 0.0
            p = with_clearance(base, workspace=(c - h, c + h), cables=10 ** rng.uniform(-5, -2))
            r = solver.verify(p, eps=float(rng.choice([0.001, 0.01, 0.1])))
            assert r.verdict != "true", (name, h)


def test_boxes_proven_clear_are_clear_at_sampled_poses_and_geometries():
    # Tolerances move each end by up to sqrt(3) tol: cube8's cables 2 and 6, 10.8 mm apart at
    # some poses of its workspace, are then not provably 5 mm apart; 1 mm leaves room.
    tol = 0.001
    for base, eps in ((examples.cube8(0.3, tolerance=tol), 0.06), (examples.planar(hp=0.2, tolerance=tol), 0.02)):
        p = with_clearance(base, cables=0.005, platform=0.005)
        eps_vec = [eps] * p.n
        r = run_pass(p, eps_vec, mode="map", max_boxes=5_000)
        clear = r["clear"]
        assert len(clear) >= 2
        rng = np.random.default_rng(11)
        space = p.space_dim
        for k in rng.choice(len(clear), size=200):
            lo, hi = clear[k]
            x = lo + (hi - lo) * rng.random(p.n)
            a = [np.array(v) + rng.uniform(-tol, tol, space) for v in p.robot.anchors]
            b = [np.array(v) + rng.uniform(-tol, tol, space) for v in p.robot.attachments]
            for i, j, d in reference_distances(p, x.tolist(), a, b):
                need = p.clearance.cables if j is not None else p.clearance.platform
                assert d >= need, (i, j, x, d)


def test_verdicts_combine_soundly():
    # Wrench-infeasible: false with the wrench witness; the clearance pass is not needed then.
    p = with_clearance(examples.get("planar-hp0.2"), cables=0.005, platform=0.005)
    r = solver.verify(p, eps=0.01)
    assert r.verdict == "false" and r.witness is not None and r.clearance is None
    assert summary(run_pass(p, [0.01] * 3)).verdict == "true"
    # Wrench-feasible (the paper's hp = -0.2) and clear of the platform on a smaller turn: true.
    base = examples.get("planar-hp-0.2")
    ws = (np.array([-0.2, -0.2, -0.1]), np.array([0.2, 0.2, 0.1]))
    p = with_clearance(base, workspace=ws, platform=0.005)
    r = solver.verify(p, eps=0.01)
    assert r.verdict == "true" and r.clearance.verdict == "true" and r.clearance.stats.boxes > 0
    # A clearance pass cut short leaves the verdict unknown, with its boxes among the undecided
    # (the whole turn proves 5 mm on its first box; 30 mm takes 63 boxes at eps 0.01).
    p = with_clearance(base, workspace=ws, platform=0.03)
    r = solver.verify(p, eps=0.001, max_boxes=3)
    assert r.verdict == "unknown" and len(r.undecided) >= r.clearance.stats.undecided > 0
    # The same result document round-trips and its checksum holds.
    again = solver.load_result(json.loads(r.model_dump_json()))
    again.check_answers(p)


def top_pair(s: float) -> Problem:
    """A point mass hung from anchors (-s, 1) and (s, 1) (two more below): the top cables leave P
    at an angle that shrinks as P goes down, and only their parts beyond 20 mm of P are checked
    (tests/test_synthesis_clearance.py's spec); at s = 0.32 m they keep 10 mm just barely."""
    return Problem.from_dict(
        {
            "robot": {"kind": "point2", "anchors": [[-s, 1.0], [s, 1.0], [-1.0, -1.0], [1.0, -1.0]]},
            "tensions": {"min": 0.5, "max": 40.0},
            "wrenches": {"min": [-2, -20], "max": [2, -10]},
            "workspace": {"min": [-0.2, -0.2], "max": [0.2, 0.2]},
            "clearance": {"cables": 0.01},
        }
    )


def test_a_verification_bisects_clearance_boxes_below_its_resolution():
    # At s = 0.32 the clearance pass proves every box, bisecting below eps = 0.1 (the map's pass
    # at that resolution cannot); everywhere the verdict claims, numpy distances agree.
    p = top_pair(0.32)
    assert len(run_pass(p, [0.1, 0.1], mode="map")["undecided"]) > 0
    r = solver.verify(p, eps_position=0.1)
    assert r.verdict == "true" and r.clearance.verdict == "true"
    rng = np.random.default_rng(5)
    poses = [np.array([x, y]) for x in np.linspace(-0.2, 0.2, 41) for y in np.linspace(-0.2, 0.2, 41)]
    poses += [rng.uniform(-0.2, 0.2, 2) for _ in range(2000)]
    least = min(d for x in poses for i, j, d in reference_distances(p, x.tolist()) if (i, j) == (0, 1))
    assert 0.01 <= least < 0.0102
    # Closer: boxes are left undecided, none wider than eps / CLEARANCE_REFINE, some that wide.
    r = solver.verify(top_pair(0.319), eps_position=0.1)
    assert r.verdict == "unknown" and r.clearance.verdict == "unknown"
    boxes = r.undecided[len(r.undecided) - r.clearance.stats.undecided :]
    widths = [max(hi - lo for lo, hi in zip(b.min, b.max)) for b in boxes]
    assert max(widths) <= 0.1 / CLEARANCE_REFINE and max(widths) > 0.05 / CLEARANCE_REFINE
    # One resolution for every coordinate, the finest given: a coarser y changes nothing.
    boxes = run_pass(top_pair(0.319), [0.1, 0.4])["undecided"]
    assert len(boxes) > 0 and max(hi[k] - lo[k] for lo, hi in boxes for k in range(2)) <= 0.1 / CLEARANCE_REFINE


# --- problem files -------------------------------------------------------------------------------


def _errors(data: dict) -> list[tuple[str, str]]:
    with pytest.raises(ProblemError) as e:
        Problem.from_dict(data)
    return [(x["loc"], x["msg"]) for x in e.value.errors]


def test_validation_names_the_field():
    planar = examples.get("planar-hp0.2").to_dict()
    point = examples.get("point-mass").to_dict()
    errs = _errors({**planar, "clearance": {}})
    assert errs[0][0] == "clearance.cables" and "cables or platform" in errs[0][1]
    errs = _errors({**planar, "clearance": {"cables": -0.01}})
    assert errs[0][0] == "clearance.cables" and "greater than 0" in errs[0][1]
    errs = _errors({**planar, "clearance": {"cables": 0.01, "gap": 1}})
    assert errs[0][0] == "clearance.gap" and "allowed: cables, platform, exempt" in errs[0][1]
    errs = _errors({**point, "clearance": {"platform": 0.01}})
    assert errs[0][0] == "clearance.platform" and "no platform body" in errs[0][1]
    errs = _errors({**planar, "clearance": {"cables": 0.01}, "platform": {"vertices": [[0, 0]]}})
    assert errs[0][0] == "platform" and "clearance.platform" in errs[0][1]
    errs = _errors({**planar, "clearance": {"platform": 0.01}, "platform": {"vertices": [[0, 0, 0]]}})
    assert errs[0] == ("platform.vertices[0]", "expected 2 coordinates for kind planar, got 3")
    errs = _errors({**planar, "clearance": {"platform": 0.01}, "platform": {"vertices": []}})
    assert errs[0][0] == "platform.vertices"


def test_fingerprints_keep_old_problems_and_resolve_defaults():
    base = examples.get("cube8-s0.3")
    assert "clearance" not in base.canonical() and "platform" not in base.canonical()
    assert Problem.from_dict(base.to_dict()).fingerprint() == base.fingerprint()
    a = with_clearance(base, cables=0.01)
    assert a.fingerprint() != base.fingerprint()
    assert with_clearance(base, cables=0.01, exempt=0.02).fingerprint() == a.fingerprint()
    assert with_clearance(base, cables=0.01, exempt=0.03).fingerprint() != a.fingerprint()
    # Saving and loading keeps the fields (and so the fingerprint).
    assert Problem.loads(a.dumps("yaml")).fingerprint() == a.fingerprint()


def test_an_explicit_body_is_checked_beyond_the_exempt_radius():
    # A square plate under the planar platform of hp = 0.2: each cable leaves its own corner, so
    # only its part beyond `exempt` counts; at the home pose that part is clear of the plate.
    d = examples.get("planar-hp0.2").to_dict()
    d["clearance"] = {"platform": 0.005, "exempt": 0.02}
    d["platform"] = {"vertices": [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]}
    p = Problem.from_dict(d)
    r = solver.clearance_check(p, [0.0, 0.0, 0.0])
    assert r.clear and len(r.distances) == 4
    # Cable 1 runs from (0.1, 0.1) towards (0.5, 0.5), away from the plate along its diagonal:
    # its part beyond 2 cm starts 2 cm from the plate's corner, the closest point of the plate.
    assert r.distances[0].distance == pytest.approx(0.02, rel=1e-9)
    # Half a turn: cable 1 leaves (-0.1, -0.1) towards (0.5, 0.5), across the plate.
    r = solver.clearance_check(p, [0.0, 0.0, math.pi])
    assert r.violated and r.distances[0].violated and r.distances[0].upper < 1e-12


# --- the command line ------------------------------------------------------------------------------


def test_wfw_check_prints_the_closest_pair(tmp_path):
    p = with_clearance(examples.get("planar-hp-0.1"), cables=0.005)
    f = tmp_path / "p.yaml"
    p.save(f)
    out = wfw("check", f, "--pose", "0,0,0")
    assert out.returncode == 1, out.stderr
    assert "closest cables: cables 1 and 4" in out.stdout and "NO, certainly closer than the required 0.005 m" in out.stdout
    out = wfw("check", f, "--pose", "0,0,0", "--json")
    data = json.loads(out.stdout)
    assert data["clearance"]["closest_cables"]["cable"] == 0 and data["clearance"]["violated"]
    out = wfw("verify", f, "--eps", "0.01")
    assert out.returncode == 1
    assert "clearance witness:" in out.stdout and "cables 1 and 4 are" in out.stdout


@pytest.mark.parametrize("fmt", ["caspr", "wirex"])
def test_export_then_import_keeps_the_clearance(tmp_path, fmt):
    from solver.formats import caspr, wirex

    d = examples.get("planar-hp0.2").to_dict()
    d["clearance"] = {"cables": 0.01, "platform": 0.005, "exempt": 0.03}
    d["platform"] = {"vertices": [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]}
    p = Problem.from_dict(d)
    if fmt == "caspr":
        caspr.write(p, tmp_path / "r")
        back = caspr.read(tmp_path / "r_bodies.xml")
    else:
        wirex.write(p, tmp_path / "r.wcrfx")
        back = wirex.read(tmp_path / "r.wcrfx")
    assert back.fingerprint() == p.fingerprint()
    assert back.clearance == p.clearance and back.platform == p.platform
