//! Certified clearance: lower bounds of the distance between two cables, and between a cable and
//! the platform body, over a pose box and the tolerance box; and the exact test at one pose.
//!
//! The rule (docs/model.md, "Cable interference"): every pair of cable segments B_i-A_i keeps at
//! least `cables` apart, every cable keeps `platform` away from the platform body (a convex
//! polytope fixed to the platform). A pair that shares an anchor or an attachment (nominally equal
//! coordinates) is checked on the parts of both cables farther than `exempt_cables` from the shared
//! end; a cable and an explicit body on the part farther than `exempt_platform` from its
//! attachment. The default body is the hull of the other attachments (those not equal to the
//! cable's own), with no part exempt.
//!
//! Proof of clearance (docs/numerics.md): for a direction n, every point x of a set X and y of Y
//! satisfy |y - x| >= (n.y - n.x) / |n|, so dist(X, Y) >= (min_Y n.y - max_X n.x) / |n|. For convex
//! hulls of points both extremes are reached at the points, and n.v is linear in them: the
//! interval enclosures of the points over the box give a sound bound, rounded outward. n is a
//! float guess (from `minnorm`; any n is sound): a caller's hint if given, then the best
//! direction for the whole box (`box_direction`), then the closest-point direction at the box
//! centre. Proof of a violation: a convex combination of X's points and one of Y's whose distance
//! is below the requirement, in interval arithmetic, and both parts certainly nonempty.

use crate::interval::{Outward, I};
use crate::minnorm::{min_norm, MAXP};
use crate::robot::{PoseBox, Robot, MAXM, MAXN};
use crate::wrench::{rotated_attachment, trig_of, unit_component, V3};

/// Most vertices of an explicit platform body.
pub const MAX_BODY: usize = 32;
/// Most checks: every pair of 16 cables and every cable against the body.
pub const MAX_CHECKS: usize = MAXM * (MAXM - 1) / 2 + MAXM;

/// The clearance requirements, as given (validated in Python).
#[derive(Clone, Debug, Default)]
pub struct Spec {
    pub cables: Option<f64>,
    pub platform: Option<f64>,
    pub exempt_cables: f64,
    pub exempt_platform: f64,
    /// The body's vertices in the platform frame (exact); None: the other attachments.
    pub body: Option<Vec<[f64; 3]>>,
}

/// What cable `i` is checked against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Other {
    Cable(usize),
    Body,
}

/// One check: cable i (its part beyond `r` from the ends marked in `cut_i`: attachment, anchor)
/// against cable j (likewise) or the body, at least `need` apart.
#[derive(Clone, Copy, Debug)]
pub struct Check {
    pub i: usize,
    pub other: Other,
    cut_i: (bool, bool),
    cut_j: (bool, bool),
    r: f64,
    pub need: f64,
    /// Default body: the attachments forming it (bit k: attachment k).
    attach_mask: u32,
}

/// The checks of one robot, built once per run.
#[derive(Clone, Debug)]
pub struct Clearance {
    pub checks: Vec<Check>,
    body: Vec<[f64; 3]>,
    explicit_body: bool,
}

impl Clearance {
    pub fn new(robot: &Robot, spec: &Spec) -> Clearance {
        let m = robot.m();
        let mut checks = vec![];
        if let Some(need) = spec.cables {
            for i in 0..m {
                for j in i + 1..m {
                    let sa = robot.anchors[i] == robot.anchors[j];
                    let sb = robot.attachments[i] == robot.attachments[j];
                    let cut = (sb, sa);
                    checks.push(Check { i, other: Other::Cable(j), cut_i: cut, cut_j: cut, r: spec.exempt_cables, need, attach_mask: 0 });
                }
            }
        }
        let explicit_body = spec.body.is_some();
        if let Some(need) = spec.platform {
            for i in 0..m {
                let mask = if explicit_body { 0 } else { (0..m).filter(|&k| robot.attachments[k] != robot.attachments[i]).fold(0u32, |a, k| a | 1 << k) };
                if explicit_body || mask != 0 {
                    checks.push(Check {
                        i,
                        other: Other::Body,
                        cut_i: (explicit_body, false),
                        cut_j: (false, false),
                        r: spec.exempt_platform,
                        need,
                        attach_mask: mask,
                    });
                }
            }
        }
        let body = spec.body.clone().unwrap_or_default();
        Clearance { checks, body: body[..body.len().min(MAX_BODY)].to_vec(), explicit_body }
    }
}

/// Enclosures of the anchors, the attachment points and the body's vertices (base frame) over a
/// pose box and a tolerance box. Points fixed to the platform are kept relative to P (R b_i, R v),
/// so that a difference of two of them, where p cancels, is not widened by the box's positions.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    p: V3,
    a: [V3; MAXM],
    /// R b_i, and p + R b_i.
    rb: [V3; MAXM],
    b: [V3; MAXM],
    body: [V3; MAX_BODY],
    nbody: usize,
}

fn add(u: &V3, v: &V3) -> V3 {
    [u[0] + v[0], u[1] + v[1], u[2] + v[2]]
}

fn sub(u: &V3, v: &V3) -> V3 {
    [u[0] - v[0], u[1] - v[1], u[2] - v[2]]
}

impl Frame {
    /// Over `bx`, anchors and attachments within their tolerances (per cable and coordinate,
    /// `Robot::tol_anchors`, `tol_attachments`) or, without `tolerance`, at their nominal values.
    pub fn new(robot: &Robot, clr: &Clearance, bx: &PoseBox, tolerance: bool) -> Frame {
        let kind = robot.kind;
        let np = kind.npos();
        let trig = trig_of(kind, bx);
        let mut p: V3 = [I::ZERO; 3];
        for k in 0..np {
            p[k] = I::new(bx.lo[k], bx.hi[k]);
        }
        let rotate = |v: &[f64; 3], tol: &[f64; 3]| -> V3 {
            let mut vi: V3 = [I::ZERO; 3];
            for k in 0..np {
                vi[k] = I::around(v[k], tol[k]);
            }
            rotated_attachment(kind, &vi, bx, &trig)
        };
        let none = [0.0; 3];
        let z = [[I::ZERO; 3]; MAXM];
        let mut f = Frame { p, a: z, rb: z, b: z, body: [[I::ZERO; 3]; MAX_BODY], nbody: 0 };
        for i in 0..robot.m() {
            let (ta, tb) = if tolerance { (&robot.tol_anchors[i], &robot.tol_attachments[i]) } else { (&none, &none) };
            for k in 0..np {
                f.a[i][k] = I::around(robot.anchors[i][k], ta[k]);
            }
            f.rb[i] = rotate(&robot.attachments[i], tb);
            f.b[i] = add(&p, &f.rb[i]);
        }
        if clr.explicit_body {
            f.nbody = clr.body.len();
            for (k, v) in clr.body.iter().enumerate() {
                f.body[k] = rotate(v, &none);
            }
        }
        f
    }
}

/// A point of a side: `q`, plus p when it moves with the platform.
#[derive(Clone, Copy, Debug)]
struct Pt {
    q: V3,
    moves: bool,
}

impl Pt {
    fn at(&self, p: &V3, c: usize) -> f64 {
        if self.moves {
            (self.q[c] + p[c]).mid()
        } else {
            self.q[c].mid()
        }
    }
}

/// The points whose hull is each side of a check, and whether each part is certainly nonempty.
struct Sides {
    p: V3,
    x: [Pt; 2],
    y: [Pt; MAX_BODY],
    ny: usize,
    nonempty: bool,
}

/// Enclosures of l / |l| over the box of l (each component's exact range, `unit_component`, met
/// with the quotient by the length's enclosure) and of |l|.
fn unit(l: &V3) -> (V3, I) {
    let sq = [l[0].sqr(), l[1].sqr(), l[2].sqr()];
    let len = (sq[0] + sq[1] + sq[2]).sqrt();
    let mut u = [I::UNIT; 3];
    for k in 0..3 {
        u[k] = unit_component(l[k], sq[(k + 1) % 3] + sq[(k + 2) % 3]);
        if len.lo > 0.0 {
            u[k] = u[k].meet(l[k] / len);
        }
    }
    (u, len)
}

/// The part of cable i beyond `r` from the ends marked (attachment, anchor), and whether it is
/// certainly nonempty. When it may be empty its "ends" may not lie on the cable, which costs
/// nothing for a clearance proof (an empty part needs none) but forbids a violation.
fn piece(f: &Frame, i: usize, cut: (bool, bool), r: f64) -> ([Pt; 2], bool) {
    let (rb, a) = (f.rb[i], f.a[i]);
    if !cut.0 && !cut.1 {
        return ([Pt { q: rb, moves: true }, Pt { q: a, moves: false }], true);
    }
    let (u, len) = unit(&sub(&a, &f.b[i]));
    let ru = [u[0].scale(r), u[1].scale(r), u[2].scale(r)];
    let p0 = if cut.0 { add(&rb, &ru) } else { rb };
    let p1 = if cut.1 { sub(&a, &ru) } else { a };
    let cuts = cut.0 as u32 + cut.1 as u32;
    ([Pt { q: p0, moves: true }, Pt { q: p1, moves: false }], len.lo >= (r * cuts as f64).up())
}

impl Clearance {
    fn sides(&self, c: &Check, f: &Frame) -> Sides {
        let (x, ok_i) = piece(f, c.i, c.cut_i, c.r);
        let mut s = Sides { p: f.p, x, y: [Pt { q: [I::ZERO; 3], moves: false }; MAX_BODY], ny: 0, nonempty: ok_i };
        match c.other {
            Other::Cable(j) => {
                let (y, ok_j) = piece(f, j, c.cut_j, c.r);
                s.y[..2].copy_from_slice(&y);
                s.ny = 2;
                s.nonempty &= ok_j;
            }
            Other::Body if self.explicit_body => {
                for k in 0..f.nbody {
                    s.y[k] = Pt { q: f.body[k], moves: true };
                }
                s.ny = f.nbody;
            }
            Other::Body => {
                for k in (0..MAXM).filter(|&k| (c.attach_mask >> k) & 1 == 1) {
                    s.y[s.ny] = Pt { q: f.rb[k], moves: true };
                    s.ny += 1;
                }
            }
        }
        s
    }
}

fn dot_i(n: &[f64; 3], v: &V3) -> I {
    v[0].scale(n[0]) + v[1].scale(n[1]) + v[2].scale(n[2])
}

/// A lower bound of dist(hull X, hull Y) from direction n (pointing from X to Y); None when n
/// separates nothing. The gap min_Y n.y - max_X n.x is the least n.(y - x) over pairs of points,
/// each difference evaluated with p cancelled where both move.
fn separation(n: &[f64; 3], s: &Sides) -> Option<f64> {
    let np = dot_i(n, &s.p);
    let dx = [dot_i(n, &s.x[0].q), dot_i(n, &s.x[1].q)];
    let mut gap = f64::INFINITY;
    for y in &s.y[..s.ny] {
        let dy = dot_i(n, &y.q);
        for (x, dxa) in s.x.iter().zip(&dx) {
            let d = match (y.moves, x.moves) {
                (true, false) => dy - *dxa + np,
                (false, true) => dy - *dxa - np,
                _ => dy - *dxa,
            };
            gap = gap.min(d.lo);
        }
    }
    let norm = (I::point(n[0]).sqr() + I::point(n[1]).sqr() + I::point(n[2]).sqr()).sqrt().hi;
    (gap > 0.0 && norm > 0.0).then(|| (gap / norm).dn())
}

/// The direction n that makes `separation`'s bound largest, up to rounding: its gap is the least
/// n.d over the corners d of the difference boxes of point pairs (y - x, with p added, subtracted
/// or cancelled as there), and the maximum of that least value over unit n is the distance of the
/// hull of those corners from the origin, reached at its minimum-norm point. The centre's
/// closest-point direction ignores how the points sweep over the box: on the planar hp = -0.2
/// robot turning +-0.1 rad (cable 1 passes 0.11 m from the platform at the centre, 0.05 m at
/// worst), the centre's directions prove 5 mm from the platform on 103 boxes, this one on the
/// first. When the corners are more than `min_norm` takes (MAXP), the pairs whose
/// points both move or both stay (no p in the difference, narrower boxes) count by their
/// midpoints, and when that is still too many every pair does. A float guess: soundness rests on
/// `separation`.
fn box_direction(s: &Sides) -> [f64; 3] {
    let mut boxes = [([I::ZERO; 3], false); MAXP];
    let mut nb = 0;
    for y in &s.y[..s.ny] {
        for x in &s.x {
            let mut d = sub(&y.q, &x.q);
            match (y.moves, x.moves) {
                (true, false) => d = add(&d, &s.p),
                (false, true) => d = sub(&d, &s.p),
                _ => {}
            }
            if nb < MAXP {
                boxes[nb] = (d, y.moves != x.moves);
                nb += 1;
            }
        }
    }
    let corners = |d: &V3| 1usize << d.iter().filter(|v| v.hi > v.lo).count();
    let all: usize = boxes[..nb].iter().map(|(d, _)| corners(d)).sum();
    let wide: usize = boxes[..nb].iter().map(|(d, w)| if *w { corners(d) } else { 1 }).sum();
    let mut pts = [[0.0; 3]; MAXP];
    let mut np = 0;
    for (d, w) in &boxes[..nb] {
        let each = all <= MAXP || (*w && wide <= MAXP);
        if !each {
            pts[np] = [d[0].mid(), d[1].mid(), d[2].mid()];
            np += 1;
            continue;
        }
        // Corner c takes coordinate k at its upper end when bit k is set; a thin coordinate has
        // one end, so the corners differing only there are skipped.
        for c in 0..8usize {
            if (0..3).any(|k| (c >> k) & 1 == 1 && d[k].hi <= d[k].lo) {
                continue;
            }
            pts[np] = [0, 1, 2].map(|k| if (c >> k) & 1 == 1 { d[k].hi } else { d[k].lo });
            np += 1;
        }
    }
    min_norm(&pts[..np]).x
}

/// An upper bound of the distance from a convex combination of X's points (weights wx) to one
/// of Y's (weights wy), valid for every value within the enclosures. Each combination is
/// C p + Q (C the share of the weight on points that move); their difference (C_y - C_x) p +
/// (Q_y - Q_x) holds p once.
fn combination_distance(s: &Sides, wx: &[f64; 2], wy: &[f64]) -> f64 {
    let combine = |pts: &[Pt], w: &[f64]| -> (I, V3) {
        let total = w.iter().fold(I::ZERO, |a, &x| a + I::point(x));
        let mut moving = I::ZERO;
        let mut out = [I::ZERO; 3];
        for (p, &wk) in pts.iter().zip(w) {
            if wk > 0.0 {
                for c in 0..3 {
                    out[c] = out[c] + p.q[c].scale(wk);
                }
                if p.moves {
                    moving = moving + I::point(wk);
                }
            }
        }
        (moving / total, [out[0] / total, out[1] / total, out[2] / total])
    };
    let (cx, qx) = combine(&s.x, wx);
    let (cy, qy) = combine(&s.y[..s.ny], wy);
    let k = cy - cx;
    let d = [k * s.p[0] + (qy[0] - qx[0]), k * s.p[1] + (qy[1] - qx[1]), k * s.p[2] + (qy[2] - qx[2])];
    (d[0].sqr() + d[1].sqr() + d[2].sqr()).sqrt().hi
}

/// The closest points of one check at the centre (floats), as weights of each side's points.
#[derive(Clone, Copy, Debug)]
pub struct Closest {
    /// Direction from X's closest point to Y's (its norm is the float distance).
    pub n: [f64; 3],
    wx: [f64; 2],
    wy: [f64; MAX_BODY],
    pub points: [[f64; 3]; 2],
}

fn closest(s: &Sides) -> Closest {
    let mut d = [[0.0; 3]; MAXP];
    let ny = s.ny.min(MAXP / 2);
    for a in 0..2 {
        for k in 0..ny {
            for c in 0..3 {
                d[a * ny + k][c] = s.y[k].at(&s.p, c) - s.x[a].at(&s.p, c);
            }
        }
    }
    let r = min_norm(&d[..2 * ny]);
    let mut cl = Closest { n: r.x, wx: [0.0; 2], wy: [0.0; MAX_BODY], points: [[0.0; 3]; 2] };
    for a in 0..2 {
        for k in 0..ny {
            let w = r.w[a * ny + k];
            cl.wx[a] += w;
            cl.wy[k] += w;
        }
    }
    for c in 0..3 {
        let sx: f64 = cl.wx[0] + cl.wx[1];
        let sy: f64 = cl.wy[..ny].iter().sum();
        cl.points[0][c] = (cl.wx[0] * s.x[0].at(&s.p, c) + cl.wx[1] * s.x[1].at(&s.p, c)) / sx;
        cl.points[1][c] = (0..ny).map(|k| cl.wy[k] * s.y[k].at(&s.p, c)).sum::<f64>() / sy;
    }
    cl
}

/// One check at one pose (nominal geometry).
#[derive(Clone, Copy, Debug)]
pub struct PointDistance {
    /// The float distance of the closest points found.
    pub distance: f64,
    /// Certified bounds of the true distance (lower 0 when nothing was certified).
    pub lower: f64,
    pub upper: f64,
    /// The parts checked are certainly empty (the cable is shorter than the exempt part): no
    /// requirement at this pose.
    pub exempt: bool,
    /// Certainly below the requirement: `upper < need` and both parts certainly nonempty.
    pub violated: bool,
    pub points: [[f64; 3]; 2],
}

/// What one box test says about one check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxVerdict {
    /// Proven at least `need` apart over the whole box and tolerance box.
    Clear,
    /// Proven closer than `need` at every pose of the box, for every geometry within tolerance.
    Violated,
    Undecided,
}

impl Clearance {
    /// The check at the pose of frame `f` (thin intervals: a point pose, nominal geometry).
    pub fn at_point(&self, c: &Check, f: &Frame) -> PointDistance {
        let s = self.sides(c, f);
        let cl = closest(&s);
        self.at_point_with(c, f, &s, &cl)
    }

    /// `at_point` from the sides at the pose and their closest points, already at hand.
    fn at_point_with(&self, c: &Check, f: &Frame, s: &Sides, cl: &Closest) -> PointDistance {
        let maybe_empty = s.x.iter().chain(&s.y[..s.ny]).any(|v| v.q.iter().any(|x| !x.lo.is_finite() || !x.hi.is_finite()));
        let distance = (cl.n[0] * cl.n[0] + cl.n[1] * cl.n[1] + cl.n[2] * cl.n[2]).sqrt();
        let lower = separation(&cl.n, s).unwrap_or(0.0);
        let upper = combination_distance(s, &cl.wx, &cl.wy[..s.ny]);
        // Certainly empty: the cable is shorter than the parts cut off (then nothing is required).
        let exempt = !s.nonempty && self.certainly_empty(c, f);
        PointDistance { distance, lower, upper, exempt, violated: s.nonempty && !maybe_empty && upper < c.need, points: cl.points }
    }

    fn certainly_empty(&self, c: &Check, f: &Frame) -> bool {
        let short = |i: usize, cut: (bool, bool)| {
            let l = [f.a[i][0] - f.b[i][0], f.a[i][1] - f.b[i][1], f.a[i][2] - f.b[i][2]];
            let len = (l[0].sqr() + l[1].sqr() + l[2].sqr()).sqrt();
            let cuts = cut.0 as u32 + cut.1 as u32;
            cuts > 0 && len.hi < (c.r * cuts as f64).dn()
        };
        short(c.i, c.cut_i) || matches!(c.other, Other::Cable(j) if short(j, c.cut_j))
    }

    /// A direction proving check `c` clear over the box `fb` encloses (with tolerances), if one
    /// is found: `hint` first, then the box's own (`box_direction`).
    pub fn prove_clear(&self, c: &Check, fb: &Frame, hint: Option<[f64; 3]>) -> Option<[f64; 3]> {
        let sb = self.sides(c, fb);
        self.clear_with(c, &sb, hint)
    }

    fn clear_with(&self, c: &Check, sb: &Sides, hint: Option<[f64; 3]>) -> Option<[f64; 3]> {
        let proves = |n: &[f64; 3]| separation(n, sb).is_some_and(|d| d >= c.need);
        if let Some(n) = hint.filter(|n| proves(n)) {
            return Some(n);
        }
        let n = box_direction(sb);
        proves(&n).then_some(n)
    }

    /// Check `c` over a box: `fb` encloses it (with tolerances), `centre()` is its centre
    /// (nominal), built only when the box is not proven clear without it. `hint`: a direction to
    /// try first. Returns the verdict, the direction that proved it (Clear) and the check at the
    /// centre (None when proven clear).
    pub fn test<'f>(
        &self,
        c: &Check,
        fb: &Frame,
        centre: &dyn Fn() -> &'f Frame,
        hint: Option<[f64; 3]>,
    ) -> (BoxVerdict, Option<[f64; 3]>, Option<PointDistance>) {
        let sb = self.sides(c, fb);
        if let Some(n) = self.clear_with(c, &sb, hint) {
            return (BoxVerdict::Clear, Some(n), None);
        }
        let fc = centre();
        let sc = self.sides(c, fc);
        let cl = closest(&sc);
        if separation(&cl.n, &sb).is_some_and(|d| d >= c.need) {
            return (BoxVerdict::Clear, Some(cl.n), None);
        }
        let point = self.at_point_with(c, fc, &sc, &cl);
        let verdict = if sb.nonempty && combination_distance(&sb, &cl.wx, &cl.wy[..sb.ny]) < c.need { BoxVerdict::Violated } else { BoxVerdict::Undecided };
        (verdict, None, Some(point))
    }
}

/// Every check at one pose x (nominal geometry), with the pose's frame.
pub fn at_pose(robot: &Robot, clr: &Clearance, x: &[f64]) -> Vec<PointDistance> {
    let bx = PoseBox::point(&x[..robot.n().min(MAXN)]);
    let f = Frame::new(robot, clr, &bx, false);
    clr.checks.iter().map(|c| clr.at_point(c, &f)).collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::examples::{cube8, planar};

    fn spec(cables: f64, platform: Option<f64>) -> Spec {
        Spec { cables: Some(cables), platform, exempt_cables: 2.0 * cables, exempt_platform: 2.0 * platform.unwrap_or(0.0), body: None }
    }

    /// Float distance between segments by dense sampling of one and projection onto the other.
    pub(crate) fn seg_dist(p0: [f64; 3], p1: [f64; 3], q0: [f64; 3], q1: [f64; 3]) -> f64 {
        let mut best = f64::INFINITY;
        let d = [q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]];
        let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        for k in 0..=4000 {
            let s = k as f64 / 4000.0;
            let x = [p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1]), p0[2] + s * (p1[2] - p0[2])];
            let t = if dd > 0.0 { (((x[0] - q0[0]) * d[0] + (x[1] - q0[1]) * d[1] + (x[2] - q0[2]) * d[2]) / dd).clamp(0.0, 1.0) } else { 0.0 };
            let y = [q0[0] + t * d[0], q0[1] + t * d[1], q0[2] + t * d[2]];
            best = best.min(((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt());
        }
        best
    }

    /// Planar hp = -0.1: cables 1 and 4 (0 and 3 here) cross at the centre pose; the point test
    /// says so with distance 0, and a box holding the pose is never proven clear.
    #[test]
    fn crossing_cables_are_found_and_never_proven_clear() {
        let p = planar(0.2, -0.1, 0.0);
        let clr = Clearance::new(&p.robot, &spec(0.005, None));
        let d = at_pose(&p.robot, &clr, &[0.0, 0.0, 0.0]);
        let k = clr.checks.iter().position(|c| c.i == 0 && c.other == Other::Cable(3)).unwrap();
        assert!(d[k].violated && d[k].upper < 1e-12, "{:?}", d[k]);
        let bx = PoseBox::new(&[-0.001, -0.001, -0.001], &[0.001, 0.001, 0.001]);
        let fb = Frame::new(&p.robot, &clr, &bx, false);
        let fc = Frame::new(&p.robot, &clr, &PoseBox::point(&bx.mid()[..3]), false);
        let (v, _, _) = clr.test(&clr.checks[k], &fb, &|| &fc, None);
        assert_eq!(v, BoxVerdict::Violated);
        // hp = +0.1: the same cables do not cross; their distance matches sampling.
        let p = planar(0.2, 0.1, 0.0);
        let d = at_pose(&p.robot, &clr, &[0.0, 0.0, 0.0]);
        let c = &clr.checks[k];
        let (a0, b0) = (p.robot.anchors[c.i], p.robot.attachments[c.i]);
        let (a3, b3) = (p.robot.anchors[3], p.robot.attachments[3]);
        let want = seg_dist(b0, a0, b3, a3);
        assert!((d[k].distance - want).abs() < 1e-6 && d[k].lower <= want + 1e-9 && d[k].upper >= want - 1e-4);
    }

    /// Boxes proven clear are clear at sampled poses and geometries within tolerance.
    #[test]
    fn proven_clear_boxes_are_clear_at_samples() {
        let p = cube8(0.3, 0.002);
        let clr = Clearance::new(&p.robot, &spec(0.01, Some(0.01)));
        let mut seed = 7u64;
        let mut rnd = || crate::testrng::uniform(&mut seed);
        let mut proven = 0;
        for _ in 0..40 {
            let mut lo = [0.0; 6];
            let mut hi = [0.0; 6];
            for k in 0..6 {
                let (a, b) = (p.workspace.lo[k], p.workspace.hi[k]);
                let w = (b - a) * 0.2 * rnd();
                lo[k] = a + (b - a - w) * rnd();
                hi[k] = lo[k] + w;
            }
            let bx = PoseBox::new(&lo, &hi);
            let fb = Frame::new(&p.robot, &clr, &bx, true);
            let fc = Frame::new(&p.robot, &clr, &PoseBox::point(&bx.mid()[..6]), false);
            for c in &clr.checks {
                let (v, _, _) = clr.test(c, &fb, &|| &fc, None);
                if v != BoxVerdict::Clear {
                    continue;
                }
                proven += 1;
                for _ in 0..20 {
                    let mut x = [0.0; 6];
                    for k in 0..6 {
                        x[k] = lo[k] + (hi[k] - lo[k]) * rnd();
                    }
                    let mut r = p.robot.clone();
                    for v in r.anchors.iter_mut().chain(r.attachments.iter_mut()) {
                        for k in 0..3 {
                            v[k] += (2.0 * rnd() - 1.0) * 0.002;
                        }
                    }
                    let f = Frame::new(&r, &Clearance::new(&r, &spec(0.01, Some(0.01))), &PoseBox::point(&x), false);
                    let d = clr.at_point(c, &f);
                    assert!(d.distance >= c.need - 1e-9, "check {c:?} at {x:?}: {}", d.distance);
                }
            }
        }
        assert!(proven > 100, "{proven}");
    }
}
