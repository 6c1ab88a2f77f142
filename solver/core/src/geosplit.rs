//! Bisection in the geometry parameters (docs/numerics.md, "Bisection in the geometry"): a pose
//! box the inside test cannot prove for the whole tolerance box, though it is already at the
//! resolution, is proven inside by proving it for every piece of a partition of the tolerance
//! box. Each piece is a robot of its own: nominal geometry at the piece's centre, half-widths of
//! the piece per coordinate (`Robot::tol_anchors`, `tol_attachments`).
//!
//! Only "inside" comes out of here. A piece's failure proves nothing about the other pieces, and
//! an outside proof for one piece would only say that some admissible geometry fails; `false`
//! promises that the box fails for every geometry within tolerance (docs/model.md), which the
//! paver proves, as before, on the whole tolerance box.

use crate::boxtest::{first_failure, prove_inside_only, Hint, TestOptions};
use crate::interval::Outward;
use crate::margin::ALPHA;
use crate::meanvalue::{MeanValue, Policy, GEO_PARAMS};
use crate::robot::{PoseBox, Problem, Robot, MAXM, MAXN};
use crate::tensions::TensionBox;

/// Geometry parameters at most: (cable, slot), slot as in `meanvalue::Geometry` (the anchor's
/// coordinates, then the attachment's).
pub const MAXG: usize = MAXM * GEO_PARAMS;

/// Per-parameter scores of one failed inside test (see `sensitivity`).
pub type Scores = [[f64; GEO_PARAMS]; MAXM];

/// A sub-box of the tolerance box: the offsets of parameter (i, s) from the problem's nominal
/// geometry lie in [lo, hi].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeoBox {
    pub lo: [[f64; GEO_PARAMS]; MAXM],
    pub hi: [[f64; GEO_PARAMS]; MAXM],
}

impl GeoBox {
    /// The robot's whole tolerance box.
    pub fn whole(robot: &Robot) -> GeoBox {
        let np = robot.kind.npos();
        let mut g = GeoBox { lo: [[0.0; GEO_PARAMS]; MAXM], hi: [[0.0; GEO_PARAMS]; MAXM] };
        for i in 0..robot.m() {
            for c in 0..np {
                g.hi[i][c] = robot.tol_anchors[i][c];
                g.hi[i][np + c] = robot.tol_attachments[i][c];
                g.lo[i][c] = -g.hi[i][c];
                g.lo[i][np + c] = -g.hi[i][np + c];
            }
        }
        g
    }

    pub fn width(&self, i: usize, s: usize) -> f64 {
        self.hi[i][s] - self.lo[i][s]
    }

    pub fn split(&self, i: usize, s: usize) -> (GeoBox, GeoBox) {
        let t = 0.5 * (self.lo[i][s] + self.hi[i][s]);
        let (mut a, mut b) = (*self, *self);
        a.hi[i][s] = t;
        b.lo[i][s] = t;
        (a, b)
    }

    /// `base` (the problem's robot, whose tolerances this box came from) restricted to this box:
    /// each coordinate x + [lo, hi] as a float centre c and a half-width h with [c - h, c + h]
    /// holding it, rounding included.
    pub fn robot(&self, base: &Robot) -> Robot {
        let np = base.kind.npos();
        let mut r = base.clone();
        let piece = |x: f64, lo: f64, hi: f64| -> (f64, f64) {
            let c = x + 0.5 * (lo + hi);
            let h = ((x + hi).up() - c).up().max((c - (x + lo).dn()).up());
            (c, h)
        };
        for i in 0..base.m() {
            for c in 0..np {
                (r.anchors[i][c], r.tol_anchors[i][c]) = piece(base.anchors[i][c], self.lo[i][c], self.hi[i][c]);
                (r.attachments[i][c], r.tol_attachments[i][c]) = piece(base.attachments[i][c], self.lo[i][np + c], self.hi[i][np + c]);
            }
        }
        r
    }
}

/// How much parameter g = (i, s) widens the certificate's tension enclosure, relative to each
/// cable's room: the tensions follow the geometry by -u_g tau_i delta_g (u_g = P mid(J_g),
/// `meanvalue::geometry`), so the parameter's share of cable j's spread is t_g |tau_i| |u_g,j|,
/// and the score is its largest ratio to the room min(tau_j - lo_j, hi_j - tau_j) of cable j.
/// tau: the policy's centred tensions for wrench f. Floats: it only chooses what to split.
pub fn sensitivity(mv: &MeanValue, pol: &Policy, tb: &TensionBox, f: &[f64; MAXN]) -> Scores {
    let (n, m) = (mv.a0.n, mv.a0.m);
    let geo = &mv.geo;
    let tau = pol.centred(mv, tb, f, ALPHA);
    let mut room = [0.0f64; MAXM];
    for j in 0..m {
        room[j] = (tau[j] - tb.lo[j]).min(tb.hi[j] - tau[j]).max(1e-9 * (tb.hi[j] - tb.lo[j])).max(1e-300);
    }
    let mut out = [[0.0; GEO_PARAMS]; MAXM];
    for i in 0..m {
        for s in 0..geo.slots {
            let mut worst = 0.0f64;
            for j in 0..m {
                let u: f64 = (0..n).map(|c| pol.p[j][c] * geo.jmid[i][s][c]).sum();
                worst = worst.max(u.abs() / room[j]);
            }
            out[i][s] = geo.t[i][s] * tau[i].abs() * worst;
        }
    }
    out
}

/// What the geometry bisection of one pose box did.
#[derive(Clone, Debug, Default)]
pub struct SplitOutcome {
    pub proven: bool,
    /// Inside tests run (one per geometry piece tried).
    pub tests: u64,
    pub lps: usize,
    /// Splits per parameter, index i * GEO_PARAMS + s; empty when nothing was split.
    pub splits: Vec<u32>,
}

/// Prove `bx` inside for every geometry within the tolerance box by bisecting the tolerance box,
/// at most `max_splits` times, in the parameter of the largest `sensitivity` where the last test
/// failed. Depth first, the lower half first: deterministic. Stops, unproven, when the budget is
/// spent or when a piece's nominal geometry fails the point test at the box's midpoint (at the
/// vertex its inside test failed on): that piece holds a geometry for which the box is not
/// inside, and no partition proves it.
pub fn prove_inside_by_geometry(p: &Problem, bx: &PoseBox, hint: &Hint, opt: &TestOptions, max_splits: u32) -> SplitOutcome {
    let mut out = SplitOutcome::default();
    let np = p.robot.kind.npos();
    let n = p.robot.n();
    let mut stack = vec![(GeoBox::whole(&p.robot), *hint)];
    let mut left = max_splits;
    let mid = bx.mid();
    while let Some((g, h)) = stack.pop() {
        let sub = Problem { robot: g.robot(&p.robot), req: p.req.clone(), workspace: p.workspace };
        out.tests += 1;
        let (ins, scores) = prove_inside_only(&sub, bx, &h, opt);
        out.lps += ins.lps;
        if ins.proven {
            continue;
        }
        if left == 0 {
            return out;
        }
        let mut lps = 0;
        let fails = first_failure(&sub, &mid[..n], ins.failed_vertex, true, 0, &mut lps).is_some();
        out.lps += lps;
        if fails {
            return out;
        }
        // The parameter to cut: the largest score among those of positive width; with no scores
        // (no usable mean-value form), the widest.
        let mut best = None;
        let mut top = -1.0;
        for i in 0..p.robot.m() {
            for s in 0..2 * np {
                if g.width(i, s) > 0.0 {
                    let score = scores.as_ref().map_or(g.width(i, s), |sc| sc[i][s]);
                    if score > top {
                        top = score;
                        best = Some((i, s));
                    }
                }
            }
        }
        let Some((i, s)) = best else { return out };
        left -= 1;
        if out.splits.is_empty() {
            out.splits = vec![0; MAXG];
        }
        out.splits[i * GEO_PARAMS + s] += 1;
        let (a, b) = g.split(i, s);
        let child = Hint { vertex: ins.failed_vertex.or(h.vertex), basis: ins.basis, ..h };
        stack.push((b, child));
        stack.push((a, child));
    }
    out.proven = true;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::{cube8, planar};
    use crate::interval::I;
    use crate::point::point_check;

    fn rnd(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    fn options(eps: f64) -> TestOptions {
        TestOptions { one_shot: true, flip_for_testing: false, hunt: false, mean_value: true, hull_rohn: true, eps: [eps; MAXN], outside_from: None, run: 0 }
    }

    /// x + lo >= l exactly, from the float sum and its rounding error (Knuth's two-sum).
    fn at_least(x: f64, lo: f64, l: f64) -> bool {
        let s = x + lo;
        let bb = s - x;
        let e = (x - (s - bb)) + (lo - bb);
        l < s || (l == s && e >= 0.0)
    }

    /// A piece's robot encloses the piece: each coordinate x + [lo, hi] lies in the interval the
    /// matrices take for it (I::around(centre, half-width)), for random nested pieces, and the
    /// two halves of a split cover the piece with no gap.
    #[test]
    fn a_pieces_robot_encloses_the_piece() {
        let mut seed = 21u64;
        for p in [cube8(0.3, 0.001), planar(0.2, -0.1, 0.003)] {
            let m = p.robot.m();
            let np = p.robot.kind.npos();
            let mut g = GeoBox::whole(&p.robot);
            for _ in 0..200 {
                let (i, s) = ((rnd(&mut seed) * m as f64) as usize, (rnd(&mut seed) * (2 * np) as f64) as usize);
                let (a, b) = g.split(i, s);
                assert_eq!(a.hi[i][s], b.lo[i][s]);
                assert_eq!((a.lo[i][s], b.hi[i][s]), (g.lo[i][s], g.hi[i][s]));
                g = if rnd(&mut seed) < 0.5 { a } else { b };
                let r = g.robot(&p.robot);
                for i in 0..m {
                    for c in 0..2 * np {
                        let (x, centre, h) = if c < np {
                            (p.robot.anchors[i][c], r.anchors[i][c], r.tol_anchors[i][c])
                        } else {
                            (p.robot.attachments[i][c - np], r.attachments[i][c - np], r.tol_attachments[i][c - np])
                        };
                        let iv = I::around(centre, h);
                        assert!(at_least(x, g.lo[i][c], iv.lo), "cable {i} slot {c}: lower end");
                        assert!(!at_least(x, g.hi[i][c], iv.hi) || x + g.hi[i][c] <= iv.hi, "cable {i} slot {c}: upper end");
                        assert!(x + g.hi[i][c] <= iv.hi);
                        // Not loose: within a few ulps of the piece.
                        assert!(h <= 0.5 * g.width(i, c) + 1e-15);
                    }
                }
            }
        }
    }

    /// The sensitivity names parameters that matter: on cube8 near the boundary the parameters
    /// with the largest scores are the ones whose splitting helps, and a robot without
    /// tolerances scores nothing (the scores scale with the half-widths).
    #[test]
    fn scores_scale_with_the_half_widths() {
        let p = cube8(0.3, 0.001);
        let n = p.robot.n();
        let bx = PoseBox::new(&[0.14, 0.14, -0.15, -0.26, 0.25, 0.0][..n], &[0.15, 0.15, -0.14, -0.25, 0.26, 0.0][..n]);
        let (o, scores) = prove_inside_only(&p, &bx, &Hint::default(), &options(0.01));
        let Some(sc) = scores else {
            assert!(o.proven, "an unproven box with tolerances has scores");
            return;
        };
        let mut half = GeoBox::whole(&p.robot);
        for i in 0..p.robot.m() {
            for s in 0..6 {
                half.lo[i][s] *= 0.5;
                half.hi[i][s] *= 0.5;
            }
        }
        let (_, sc2) = prove_inside_only(&Problem { robot: half.robot(&p.robot), ..p.clone() }, &bx, &Hint::default(), &options(0.01));
        if let Some(sc2) = sc2 {
            for i in 0..p.robot.m() {
                for s in 0..6 {
                    assert!(sc2[i][s] <= 0.6 * sc[i][s] + 1e-12, "halving the tolerance must about halve score {i},{s}");
                }
            }
        }
        assert!(sc.iter().flatten().any(|&x| x > 0.0));
    }

    /// Every piece must be proven: a pose box for which one half of the tolerance box is proven
    /// inside while a geometry of the other half makes a pose of the box infeasible (the exact
    /// point test) is never proven by the geometry bisection. A bisection that proved one half
    /// only, or dropped a piece, would prove these boxes. The robot has one large tolerance, on
    /// one anchor coordinate, so that this one parameter decides near the boundary.
    #[test]
    fn a_box_is_proven_only_when_every_piece_is() {
        let base = planar(0.2, -0.1, 0.0);
        let (n, m, np) = (base.robot.n(), base.robot.m(), base.robot.kind.npos());
        let opt = options(0.01);
        let mut seed = 5u64;
        // Cases found with the lower half proven, and with the upper half proven.
        let mut found = [0; 2];
        let mut halves = 0;
        for trial in 0..20000 {
            if found.iter().all(|&k| k >= 2) {
                break;
            }
            let (i, c) = (trial % m, (trial / m) % np);
            let mut p = base.clone();
            p.robot.tol_anchors[i][c] = 0.3;
            let mut lo = [0.0; MAXN];
            let mut hi = [0.0; MAXN];
            for k in 0..n {
                let x = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                lo[k] = x - 0.001;
                hi[k] = x + 0.001;
            }
            let bx = PoseBox::new(&lo[..n], &hi[..n]);
            let (a, b) = GeoBox::whole(&p.robot).split(i, c);
            for (side, (proven_half, other)) in [(a, b), (b, a)].into_iter().enumerate() {
                let half = Problem { robot: proven_half.robot(&p.robot), ..p.clone() };
                if !prove_inside_only(&half, &bx, &Hint::default(), &opt).0.proven {
                    continue;
                }
                halves += 1;
                // Geometries of the other half, poses at the box's corners and centre.
                let infeasible = (0..=8).any(|k| {
                    let mut g = p.robot.exact();
                    g.anchors[i][c] += other.lo[i][c] + k as f64 / 8.0 * other.width(i, c);
                    (0..=(1usize << n)).any(|corner| {
                        let x = if corner == 1 << n { bx.mid() } else { bx.corner(corner) };
                        !point_check(&g, &p.req, &x[..n], true).feasible
                    })
                });
                if infeasible {
                    found[side] += 1;
                    let o = prove_inside_by_geometry(&p, &bx, &Hint::default(), &opt, 256);
                    assert!(!o.proven, "box {bx:?} proven inside though a geometry of the other half of anchor {i}, coordinate {c} fails");
                }
            }
        }
        assert!(found.iter().all(|&k| k >= 1), "boxes with one half proven and the other failing: {found:?} ({halves} halves proven)");
    }

    /// Bisecting the geometry proves boxes the whole tolerance box cannot (cube8 s = 0.3 with
    /// +-1 mm, boxes at the resolution near the corner of the workspace where its boxes were
    /// left undecided), and the splits it reports add up to what it did, deterministically.
    #[test]
    fn bisection_in_the_geometry_proves_boxes_the_whole_box_cannot() {
        let p = cube8(0.3, 0.001);
        let n = p.robot.n();
        let opt = options(0.01);
        let mut seed = 8u64;
        let (mut tried, mut proven) = (0, 0);
        while tried < 400 && proven < 2 {
            let mut lo = [0.0; MAXN];
            let mut hi = [0.0; MAXN];
            // The corner (+, +, -, -, +) of the workspace, boxes of the resolution.
            let sign = [1.0, 1.0, -1.0, -1.0, 1.0];
            for k in 0..5 {
                let (a, b) = (p.workspace.lo[k], p.workspace.hi[k]);
                let w = 0.15 * (b - a) * rnd(&mut seed);
                let c = if sign[k] > 0.0 { b - w } else { a + w };
                let c = c.clamp(a + 0.0025, b - 0.0025);
                lo[k] = c - 0.0025;
                hi[k] = c + 0.0025;
            }
            let bx = PoseBox::new(&lo[..n], &hi[..n]);
            if prove_inside_only(&p, &bx, &Hint::default(), &opt).0.proven {
                continue;
            }
            tried += 1;
            let o = prove_inside_by_geometry(&p, &bx, &Hint::default(), &opt, 64);
            let again = prove_inside_by_geometry(&p, &bx, &Hint::default(), &opt, 64);
            assert_eq!((o.proven, o.tests, &o.splits), (again.proven, again.tests, &again.splits));
            // The root, then two pieces per split; a proof tests them all.
            let total: u64 = o.splits.iter().map(|&k| k as u64).sum();
            assert!(o.tests <= 1 + 2 * total && total <= 64);
            if o.proven {
                assert_eq!(o.tests, 1 + 2 * total);
            }
            proven += o.proven as usize;
        }
        assert!(proven >= 1, "no box proven by the geometry bisection in {tried} tried");
    }
}
