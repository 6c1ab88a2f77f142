//! Wrench matrices: the float W(x) at one pose, and interval enclosures [W] and [W*] over a pose
//! box and the robot's tolerance box, with the cable-length ranges.
//!
//! Conventions (docs/model.md): l_i = a_i - p - R b_i, rho_i = |l_i|, d_i = l_i / rho_i,
//! column i of W is [d_i ; (R b_i) x d_i]; W* = W diag(rho) has columns [l_i ; (R b_i) x l_i], and
//! (R b) x (a - p - R b) = (R b) x (a - p) leaves one occurrence of p per moment entry.

use crate::interval::{sin_cos, I};
use crate::robot::{Kind, PoseBox, Robot, MAXM, MAXN};

/// An n x m interval matrix with the cable-length ranges of the same box.
#[derive(Clone, Copy, Debug)]
pub struct IMat {
    pub n: usize,
    pub m: usize,
    pub w: [[I; MAXM]; MAXN],
    pub rho: [I; MAXM],
}

impl IMat {
    pub fn zeros(n: usize, m: usize) -> IMat {
        IMat { n, m, w: [[I::ZERO; MAXM]; MAXN], rho: [I::ZERO; MAXM] }
    }
}

/// Both enclosures over one box: [W*] (no denominators) and [W] (unit cable directions).
#[derive(Clone, Copy, Debug)]
pub struct BoxMatrices {
    pub star: IMat,
    pub unit: IMat,
}

pub type V3 = [I; 3];

// Always: left to itself the compiler kept it a call (from the mean-value form, the matrices),
// its 48-byte result through memory. cube8's frame octant at eps 0.05: 7,635 -> 7,574 M
// instructions.
#[inline(always)]
pub fn cross(a: &V3, b: &V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// a x e_c, exactly (no arithmetic: a permutation of a's components with signs).
#[inline]
pub fn cross_unit(a: &V3, c: usize) -> V3 {
    match c {
        0 => [I::ZERO, a[2], -a[1]],
        1 => [-a[2], I::ZERO, a[0]],
        _ => [a[1], -a[0], I::ZERO],
    }
}

/// Rotation of the 2-vector (vx, vy) by an angle interval t with enclosures c = cos t, s = sin t.
/// Two enclosures intersected: the natural one, and the mean-value form about the midpoint angle
/// (x'(t) = x'(tm) - (t - tm) y'(t)), which is O(w^2) tight for thin angles.
#[inline]
fn rotate2(vx: I, vy: I, t: I, trig: &Trig) -> (I, I) {
    let (s, c) = (trig.s, trig.c);
    let nx = c * vx - s * vy;
    let ny = s * vx + c * vy;
    if t.lo == t.hi {
        return (nx, ny);
    }
    let (sm, cm) = (trig.sm, trig.cm);
    let dt = t - I::point(trig.tm);
    let mx = (cm * vx - sm * vy) - dt * ny;
    let my = (sm * vx + cm * vy) + dt * nx;
    (nx.meet(mx), ny.meet(my))
}

/// Enclosure of R b over the box's orientation range, b with its tolerance.
pub fn rotated_attachment(kind: Kind, bx: &V3, pose: &PoseBox, trig: &[Trig; 3]) -> V3 {
    match kind {
        Kind::Point2 | Kind::Point3 => [I::ZERO; 3],
        Kind::Planar => {
            let t = I::new(pose.lo[2], pose.hi[2]);
            let (x, y) = rotate2(bx[0], bx[1], t, &trig[0]);
            [x, y, I::ZERO]
        }
        Kind::Spatial => {
            // R = Rx(phi) Ry(theta) Rz(psi): apply Rz, then Ry, then Rx.
            let tphi = I::new(pose.lo[3], pose.hi[3]);
            let tth = I::new(pose.lo[4], pose.hi[4]);
            let tpsi = I::new(pose.lo[5], pose.hi[5]);
            let (vx, vy) = rotate2(bx[0], bx[1], tpsi, &trig[2]);
            let vz = bx[2];
            // Ry: x' = c x + s z, z' = -s x + c z, i.e. a rotation of (z, x) by theta.
            let (wz, wx) = rotate2(vz, vx, tth, &trig[1]);
            let wy = vy;
            // Rx: rotation of (y, z) by phi.
            let (uy, uz) = rotate2(wy, wz, tphi, &trig[0]);
            [wx, uy, uz]
        }
    }
}

/// sin and cos of one angle over a box, and at its midpoint (for the mean-value rotation).
#[derive(Clone, Copy, Debug)]
pub struct Trig {
    pub s: I,
    pub c: I,
    pub tm: f64,
    pub sm: I,
    pub cm: I,
}

/// Trig of the box's angles in order (planar: phi; spatial: phi, theta, psi).
pub fn trig_of(kind: Kind, pose: &PoseBox) -> [Trig; 3] {
    let zero = Trig { s: I::ZERO, c: I::ONE, tm: 0.0, sm: I::ZERO, cm: I::ONE };
    let mut t = [zero; 3];
    let first = match kind {
        Kind::Planar => 2,
        Kind::Spatial => 3,
        _ => return t,
    };
    for (j, k) in (first..kind.n()).enumerate() {
        let a = I::new(pose.lo[k], pose.hi[k]);
        let (s, c) = sin_cos(a);
        let tm = a.mid();
        let (sm, cm) = if a.lo == a.hi { (s, c) } else { sin_cos(I::point(tm)) };
        t[j] = Trig { s, c, tm, sm, cm };
    }
    t
}

/// Exact range of l_k / |l| over the box l in L (one component against the others): the function
/// x / sqrt(x^2 + s) increases with x and, for fixed sign of x, is monotone in s >= 0.
pub(crate) fn unit_component(x: I, others: I) -> I {
    let eval = |x: f64, s: f64| -> I {
        if x == 0.0 {
            return I::ZERO;
        }
        let xi = I::point(x);
        let den = (xi.sqr() + I::point(s)).sqrt();
        xi / den
    };
    let lo = eval(x.lo, if x.lo >= 0.0 { others.hi } else { others.lo }).lo;
    let hi = eval(x.hi, if x.hi > 0.0 { others.lo } else { others.hi }).hi;
    I::new(lo.max(-1.0), hi.min(1.0))
}

/// What the matrices of one box share: its angles' trig and each cable's R b over the box's
/// orientations, b within the attachment tolerance. The mean-value form of the same box uses them
/// too, and its centre matrix (and a total-orientation map's thin outside box) those of
/// `at_mid_orientation`.
///
/// With them, each cable's a and b within their tolerances (or nominal, as rb): the same for
/// every box of the robot, computed where the memo (`rotations`) computes rb, instead of for
/// every matrix (Fig. 7's map 115.8 -> 113.6 M instructions, Fig. 8 at eps 0.05 181.8 -> 179.0 M).
#[derive(Clone, Copy, Debug)]
pub struct Rotated {
    pub trig: [Trig; 3],
    pub rb: [V3; MAXM],
    pub a: [V3; MAXM],
    pub b: [V3; MAXM],
}

impl Rotated {
    pub fn of(robot: &Robot, pose: &PoseBox) -> Rotated {
        Rotated::with(robot, pose, trig_of(robot.kind, pose), true)
    }

    /// `tolerant`: a and b within their tolerances, else the nominal ones.
    fn with(robot: &Robot, pose: &PoseBox, trig: [Trig; 3], tolerant: bool) -> Rotated {
        let kind = robot.kind;
        let mut rot = Rotated { trig, rb: [[I::ZERO; 3]; MAXM], a: [[I::ZERO; 3]; MAXM], b: [[I::ZERO; 3]; MAXM] };
        for i in 0..robot.m() {
            let (ta, tb) = if tolerant { (robot.tol_anchors[i], robot.tol_attachments[i]) } else { ([0.0; 3], [0.0; 3]) };
            for k in 0..kind.npos() {
                rot.a[i][k] = I::around(robot.anchors[i][k], ta[k]);
                rot.b[i][k] = I::around(robot.attachments[i][k], tb[k]);
            }
            rot.rb[i] = rotated_attachment(kind, &rot.b[i], pose, &trig);
        }
        rot
    }

    /// The same at the midpoint orientation of `pose` (the box these rotations are of), for any
    /// box with that orientation (its centre, or all its positions at that orientation): the
    /// midpoint trig is already at hand (`Trig::sm`, `cm`).
    pub fn at_mid_orientation(&self, robot: &Robot, pose: &PoseBox) -> Rotated {
        let kind = robot.kind;
        let first = match kind {
            Kind::Planar => 2,
            Kind::Spatial => 3,
            _ => return *self,
        };
        let thin = pose.fixed_at_mid_from(first);
        let mut trig = self.trig;
        for (j, k) in (first..kind.n()).enumerate() {
            let t = trig[j];
            // trig_of took tm as the box's midpoint angle, the angle `thin` has: its sin and cos
            // are sm, cm. Should the two ever differ, the trig is evaluated afresh.
            trig[j] = if thin.lo[k] == t.tm { Trig { s: t.sm, c: t.cm, ..t } } else { trig_of(kind, &thin)[j] };
        }
        Rotated::with(robot, &thin, trig, true)
    }
}

/// [W*] and [W] for a pose box and the robot's tolerance box.
pub fn box_matrices(robot: &Robot, pose: &PoseBox) -> BoxMatrices {
    let rot = Rotated::of(robot, pose);
    let star = star_matrix_rotated(robot, pose, &rot);
    let unit = unit_matrix(robot, &star, &rot);
    BoxMatrices { star, unit }
}

/// [W*] alone (its `rho` holds the cable lengths too): what the mean-value form needs.
pub fn star_matrix(robot: &Robot, pose: &PoseBox) -> IMat {
    star_matrix_rotated(robot, pose, &Rotated::of(robot, pose))
}

/// [W*] from the box's rotations (`Rotated::of` the same box).
pub fn star_matrix_rotated(robot: &Robot, pose: &PoseBox, rot: &Rotated) -> IMat {
    matrices(robot, pose, rot)
}

/// [W*] for the nominal geometry (the tolerances ignored).
pub fn nominal_star_matrix(robot: &Robot, pose: &PoseBox) -> IMat {
    let rot = Rotated::with(robot, pose, trig_of(robot.kind, pose), false);
    matrices(robot, pose, &rot)
}

/// [W*] for the geometry of `rot`: the anchors and attachments within their tolerances, or the
/// nominal ones (`Rotated::with`).
fn matrices(robot: &Robot, pose: &PoseBox, rot: &Rotated) -> IMat {
    // One copy per kind, its shape (np, the moment rows, the zero third coordinate of a planar
    // robot's l and its square) constants: the same operations and bits, fewer instructions
    // (with `unit_matrix` alike, Fig. 8 at eps 0.05: 188.1 -> 186.5 M; Fig. 7 120.7 -> 119.2 M).
    match robot.kind {
        Kind::Planar => matrices_of(Kind::Planar, robot, pose, rot),
        Kind::Spatial => matrices_of(Kind::Spatial, robot, pose, rot),
        kind => matrices_of(kind, robot, pose, rot),
    }
}

#[inline(always)]
fn matrices_of(kind: Kind, robot: &Robot, pose: &PoseBox, rot: &Rotated) -> IMat {
    let n = kind.n();
    let m = robot.m();
    let np = kind.npos();
    let mut star = IMat::zeros(n, m);
    let trig = &rot.trig;
    let mut p: V3 = [I::ZERO; 3];
    for k in 0..np {
        p[k] = I::new(pose.lo[k], pose.hi[k]);
    }
    for i in 0..m {
        let (ai, bi) = (rot.a[i], rot.b[i]);
        let rb = rot.rb[i];
        let mut q: V3 = [I::ZERO; 3];
        let mut l: V3 = [I::ZERO; 3];
        for k in 0..np {
            q[k] = ai[k] - p[k];
            l[k] = q[k] - rb[k];
        }
        let sq: [I; 3] = [l[0].sqr(), l[1].sqr(), l[2].sqr()];
        let rho = (sq[0] + sq[1] + sq[2]).sqrt();
        star.rho[i] = rho;
        for k in 0..np {
            star.w[k][i] = l[k];
        }
        match kind {
            Kind::Point2 | Kind::Point3 => {}
            Kind::Planar => {
                // (Rb) x (a - p), two algebraic forms intersected.
                let m1 = rb[0] * q[1] - rb[1] * q[0];
                let (s, c) = (trig[0].s, trig[0].c);
                let k1 = bi[0] * q[1] - bi[1] * q[0];
                let k2 = bi[0] * q[0] + bi[1] * q[1];
                star.w[2][i] = m1.meet(c * k1 - s * k2);
            }
            Kind::Spatial => {
                let ms = cross(&rb, &q);
                for k in 0..3 {
                    star.w[3 + k][i] = ms[k];
                }
            }
        }
    }
    star
}

/// [W] from [W*] of the same box and its rotations: column i is l_i / rho_i and (R b_i) x d_i,
/// each as two enclosures intersected (componentwise exact ranges of l / |l| over the box of l,
/// and the quotients by rho where rho > 0).
pub fn unit_matrix(robot: &Robot, star: &IMat, rot: &Rotated) -> IMat {
    // One copy per kind, as `matrices`.
    match robot.kind {
        Kind::Planar => unit_matrix_of(Kind::Planar, star, rot),
        Kind::Spatial => unit_matrix_of(Kind::Spatial, star, rot),
        kind => unit_matrix_of(kind, star, rot),
    }
}

#[inline(always)]
fn unit_matrix_of(kind: Kind, star: &IMat, rot: &Rotated) -> IMat {
    let np = kind.npos();
    let mut unit = IMat::zeros(star.n, star.m);
    for i in 0..star.m {
        let rb = rot.rb[i];
        let rho = star.rho[i];
        unit.rho[i] = rho;
        let mut l: V3 = [I::ZERO; 3];
        for k in 0..np {
            l[k] = star.w[k][i];
        }
        let sq: [I; 3] = [l[0].sqr(), l[1].sqr(), l[2].sqr()];
        let mut d: V3 = [I::ZERO; 3];
        for k in 0..np {
            let others = (0..np).filter(|&j| j != k).fold(I::ZERO, |acc, j| acc + sq[j]);
            d[k] = unit_component(l[k], others);
            if rho.lo > 0.0 {
                d[k] = d[k].meet(l[k] / rho);
            }
            unit.w[k][i] = d[k];
        }
        let moment = |mu: I, ms: I| if rho.lo > 0.0 { mu.meet(ms / rho) } else { mu };
        match kind {
            Kind::Point2 | Kind::Point3 => {}
            Kind::Planar => unit.w[2][i] = moment(rb[0] * d[1] - rb[1] * d[0], star.w[2][i]),
            Kind::Spatial => {
                let mu = cross(&rb, &d);
                for k in 0..3 {
                    unit.w[3 + k][i] = moment(mu[k], star.w[3 + k][i]);
                }
            }
        }
    }
    unit
}

/// The float wrench matrix W(x) (n x m, row-major in `w[row][col]`) and the cable lengths at one
/// pose for the nominal geometry. Used by the point test, which is a float computation.
/// (Inlined: called, its 0.9 KB result was copied out for every point test; Fig. 8 at eps
/// 0.05: 203.6 -> 203.3 M instructions.)
#[inline(always)]
pub fn point_matrix(robot: &Robot, x: &[f64]) -> ([[f64; MAXM]; MAXN], [f64; MAXM]) {
    let kind = robot.kind;
    let m = robot.m();
    let np = kind.npos();
    let mut w = [[0.0; MAXM]; MAXN];
    let mut rho = [0.0; MAXM];
    let r = rotation(kind, x);
    for i in 0..m {
        let a = robot.anchors[i];
        let b = robot.attachments[i];
        let mut rb = [0.0; 3];
        if matches!(kind, Kind::Planar | Kind::Spatial) {
            for row in 0..3 {
                rb[row] = r[row][0] * b[0] + r[row][1] * b[1] + r[row][2] * b[2];
            }
        }
        let mut l = [0.0; 3];
        for k in 0..np {
            l[k] = a[k] - x[k] - rb[k];
        }
        let len = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt();
        rho[i] = len;
        let inv = if len > 0.0 { 1.0 / len } else { 0.0 };
        let d = [l[0] * inv, l[1] * inv, l[2] * inv];
        for k in 0..np {
            w[k][i] = d[k];
        }
        match kind {
            Kind::Planar => w[2][i] = rb[0] * d[1] - rb[1] * d[0],
            Kind::Spatial => {
                w[3][i] = rb[1] * d[2] - rb[2] * d[1];
                w[4][i] = rb[2] * d[0] - rb[0] * d[2];
                w[5][i] = rb[0] * d[1] - rb[1] * d[0];
            }
            _ => {}
        }
    }
    (w, rho)
}

/// Rotation matrix of the pose (identity for point kinds; planar: about z by phi).
pub fn rotation(kind: Kind, x: &[f64]) -> [[f64; 3]; 3] {
    match kind {
        Kind::Point2 | Kind::Point3 => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        Kind::Planar => {
            let (s, c) = x[2].sin_cos();
            [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        }
        Kind::Spatial => {
            let (s1, c1) = x[3].sin_cos();
            let (s2, c2) = x[4].sin_cos();
            let (s3, c3) = x[5].sin_cos();
            let rx = [[1.0, 0.0, 0.0], [0.0, c1, -s1], [0.0, s1, c1]];
            let ry = [[c2, 0.0, s2], [0.0, 1.0, 0.0], [-s2, 0.0, c2]];
            let rz = [[c3, -s3, 0.0], [s3, c3, 0.0], [0.0, 0.0, 1.0]];
            matmul3(&matmul3(&rx, &ry), &rz)
        }
    }
}

fn matmul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    /// a x e_c by permutation is the exact product: inside the interval cross product with the
    /// unit vector (which rounds outward), and its bounds are a's own.
    #[test]
    fn cross_with_a_unit_vector_is_exact() {
        let a = [I::new(-0.3, 0.7), I::new(0.1, 0.2), I::new(-2.0, -1.5)];
        for c in 0..3 {
            let mut e = [I::ZERO; 3];
            e[c] = I::ONE;
            let general = cross(&a, &e);
            let exact = cross_unit(&a, c);
            for r in 0..3 {
                assert!(general[r].lo <= exact[r].lo && exact[r].hi <= general[r].hi, "c {c} row {r}");
                let expected = match (c, r) {
                    (0, 1) | (2, 0) => a[3 - c - r],
                    (0, 2) | (1, 0) | (2, 1) => -a[3 - c - r],
                    (1, 2) => a[0],
                    _ => I::ZERO,
                };
                assert_eq!(exact[r], expected, "c {c} row {r}");
            }
        }
    }
}
