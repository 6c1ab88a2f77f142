//! A first-order (mean-value) form of W* over a pose box, and the parametric inside certificate
//! built on it.
//!
//! Every entry of W*(x, u) is smooth in the pose x, so for each geometry u within tolerance
//!     W*(x, u) = W*(x_c, u) + sum_k D_k(xi) (x_k - x_c,k),   D_k = dW*/dx_k,
//! with xi in the box. [A0] = W*(x_c, [u]) and [D_k] = dW*/dx_k([x], [u]) enclose these. Unlike the
//! interval hull [W*], the form keeps the fact that all entries move with the *same* dx, so an
//! interval solve with it (Krawczyk's operator with the parameters kept apart: Rump 1994, Popova,
//! Skalna 2018) loses O(w^2) instead of O(w).
//!
//! Derivatives (docs/model.md conventions, l = a - p - Rb, M = (Rb) x (a - p)):
//!   position:  dl/dp_k = -e_k,  dM/dp_k = -(Rb) x e_k;
//!   angle j:   d(Rb)/dtheta_j = w_j x (Rb) with w_phi = e_x, w_theta = Rx e_y, w_psi = Rx Ry e_z
//!              (planar: w = e_z), so dl/dtheta_j = -(w_j x Rb), dM/dtheta_j = (w_j x Rb) x (a - p).

use std::cell::RefCell;
use std::ops::Deref;

use crate::interval::{Outward, I};
use crate::linalg::{invert, krawczyk_error, FMat};
use crate::robot::{Kind, PoseBox, Robot, MAXM, MAXN};
use crate::tensions::TensionBox;
use crate::wide::avx2_dispatch;
#[cfg(test)]
use crate::wrench::box_matrices;
use crate::wrench::{cross, cross_unit, star_matrix_rotated, IMat, Rotated, V3};

/// W*(x) in [A0] + sum_k [D_k] dx_k, dx_k in [-r_k, r_k], over the free coordinates of a box.
/// Beside the intervals, their midpoints and error radii in floats (`MidRad`), for the bounds of
/// the certificate.
pub struct MeanValue {
    pub a0: IMat,
    pub k: usize,
    pub r: [f64; MAXN],
    pub a0f: MidRad,
    /// [D_k] as midpoints and error radii.
    pub df: [MidRad; MAXN],
    /// With tolerances: how the centre matrix depends on each cable's geometry.
    pub geo: Geometry,
}

mod geometry;
mod robust;
pub use geometry::{GeoPolicy, Geometry, GEO_PARAMS};
pub use robust::robust_tensions;

/// An interval matrix as floats: `mid` and `err = rad + gamma |mid|` with gamma = `dot_gamma(m)`.
///
/// Error model: for float vectors x and any A in [A], row r,
///     |c0 - A_r . x| <= bound(c0 - mid_r . x, err_r . |x|, c0)   (see `dot_bound`),
/// with both dot products evaluated in floats in any order, up to 2m + 2 terms: the radii cover
/// A - mid, and gamma |mid| covers the rounding of the float dot product mid_r . x.
#[derive(Clone, Copy)]
pub struct MidRad {
    pub mid: [[f64; MAXM]; MAXN],
    pub err: [[f64; MAXM]; MAXN],
}

/// gamma for dot products of up to 2m + 2 terms: 2 gamma_(2m+2), comfortably.
#[inline]
pub(crate) fn dot_gamma(m: usize) -> f64 {
    (2 * m + 6) as f64 * f64::EPSILON
}

impl MidRad {
    pub(crate) const ZERO: MidRad = MidRad { mid: [[0.0; MAXM]; MAXN], err: [[0.0; MAXM]; MAXN] };

    pub(crate) fn fill(&mut self, a: &IMat) {
        for r in 0..a.n {
            for j in 0..a.m {
                self.set(r, j, a.w[r][j], a.m);
            }
        }
    }

    #[inline]
    fn set(&mut self, r: usize, j: usize, x: I, m: usize) {
        let mid = x.mid();
        self.mid[r][j] = mid;
        // An exact zero has no error (and a bound of a few ulps of 0 would only feed subnormal
        // products, which cost a hundred cycles each).
        let rad = x.rad();
        self.err[r][j] = if rad == 0.0 && mid == 0.0 { 0.0 } else { (rad + dot_gamma(m) * mid.abs()).up() };
    }
}

/// Upper bound of |c0 - A_r . x| from the float sums s = c0 - mid_r . x and a = err_r . |x|: the
/// float error of s is below gamma (|c0| + |mid_r| . |x|), which a already holds but for |c0|,
/// and the final factor covers the rounding of a and of this sum (underflow: the last term).
#[inline]
pub(crate) fn dot_bound(s: f64, a: f64, c0: f64, g: f64) -> f64 {
    ((s.abs() + a + g * c0.abs()) * (1.0 + g)).up() + 1e-300
}

/// The mean-value form of W* over the box (rho in `a0` is the range over the whole box). Filled
/// in place, in a form kept from an earlier box of this thread: the form is large (about 12 KB),
/// and zeroing or moving a new one for every box costs more than filling it.
pub fn mean_value(robot: &Robot, bx: &PoseBox, whole: &IMat) -> PooledMeanValue {
    let rot = Rotated::of(robot, bx);
    mean_value_rotated(robot, bx, whole, &rot, &rot.at_mid_orientation(robot, bx))
}

/// The same from the box's rotations (`Rotated::of` the box, which [W*] was built from too) and
/// those at its midpoint orientation (`Rotated::at_mid_orientation`), for the centre matrix.
pub fn mean_value_rotated(robot: &Robot, bx: &PoseBox, whole: &IMat, rot: &Rotated, mid: &Rotated) -> PooledMeanValue {
    let mut mv = POOL.with(|pool| pool.borrow_mut().pop()).unwrap_or_else(|| {
        Box::new(MeanValue { a0: IMat::zeros(MAXN, MAXM), k: 0, r: [0.0; MAXN], a0f: MidRad::ZERO, df: [MidRad::ZERO; MAXN], geo: Geometry::none() })
    });
    mv.fill(robot, bx, whole, rot, mid);
    PooledMeanValue(Some(mv))
}

thread_local! {
    static POOL: RefCell<Vec<Box<MeanValue>>> = const { RefCell::new(Vec::new()) };
}

/// A mean-value form on loan from its thread's pool, returned when dropped. Only the entries of
/// the robot's n x m and of the k varying coordinates are meaningful: `fill` writes them all.
pub struct PooledMeanValue(Option<Box<MeanValue>>);

impl Deref for PooledMeanValue {
    type Target = MeanValue;
    fn deref(&self) -> &MeanValue {
        self.0.as_deref().expect("a form on loan")
    }
}

impl Drop for PooledMeanValue {
    fn drop(&mut self) {
        if let Some(mv) = self.0.take() {
            // At thread exit the pool may be gone: the form is then simply freed.
            let _ = POOL.try_with(|pool| pool.borrow_mut().push(mv));
        }
    }
}

impl MeanValue {
    fn fill(&mut self, robot: &Robot, bx: &PoseBox, whole: &IMat, rot: &Rotated, mid: &Rotated) {
        let mv = self;
        let kind = robot.kind;
        let n = kind.n();
        let m = robot.m();
        let np = kind.npos();
        let centre = PoseBox::point(&bx.mid()[..n]);
        mv.k = 0;
        mv.r = [0.0; MAXN];
        mv.a0 = star_matrix_rotated(robot, &centre, mid);
        mv.a0.rho = whole.rho;
        mv.a0f.fill(&mv.a0);
        mv.geo.fill(robot, &centre);
        // Which coordinates vary, and their half-widths (rounded up).
        let mut coords = [0usize; MAXN];
        let mid = bx.mid();
        for c in 0..n {
            if bx.width(c) > 0.0 {
                coords[mv.k] = c;
                mv.r[mv.k] = (bx.hi[c] - mid[c]).max(mid[c] - bx.lo[c]).up();
                mv.k += 1;
            }
        }
        if mv.k == 0 {
            return;
        }
        let mut p: V3 = [I::ZERO; 3];
        for c in 0..np {
            p[c] = I::new(bx.lo[c], bx.hi[c]);
        }
        // Angular velocity axes over the box.
        let mut omega: [V3; 3] = [[I::ZERO; 3]; 3];
        match kind {
            Kind::Planar => omega[0] = [I::ZERO, I::ZERO, I::ONE],
            Kind::Spatial => {
                // trig[0], trig[1]: phi and theta over the box.
                let (s1, c1) = (rot.trig[0].s, rot.trig[0].c);
                let (s2, c2) = (rot.trig[1].s, rot.trig[1].c);
                omega[0] = [I::ONE, I::ZERO, I::ZERO];
                omega[1] = [I::ZERO, c1, s1];
                omega[2] = [s2, -(s1 * c2), c1 * c2];
            }
            _ => {}
        }
        for i in 0..m {
            let mut q: V3 = [I::ZERO; 3];
            for c in 0..np {
                q[c] = I::around(robot.anchors[i][c], robot.tol_anchors[i][c]) - p[c];
            }
            let rb = rot.rb[i];
            for (slot, &c) in coords[..mv.k].iter().enumerate() {
                let col = &mut mv.df[slot];
                if c < np {
                    // dl/dp_c = -e_c
                    for row in 0..np {
                        col.set(row, i, if row == c { I::point(-1.0) } else { I::ZERO }, m);
                    }
                    match kind {
                        Kind::Planar => {
                            // M = Rb_x q_y - Rb_y q_x
                            col.set(2, i, if c == 0 { rb[1] } else { -rb[0] }, m);
                        }
                        Kind::Spatial => {
                            let t = cross_unit(&rb, c);
                            for row in 0..3 {
                                col.set(3 + row, i, -t[row], m);
                            }
                        }
                        _ => {}
                    }
                } else {
                    let j = c - np;
                    let v = cross(&omega[j], &rb);
                    for row in 0..np {
                        col.set(row, i, -v[row], m);
                    }
                    match kind {
                        Kind::Planar => col.set(2, i, v[0] * q[1] - v[1] * q[0], m),
                        Kind::Spatial => {
                            let t = cross(&v, &q);
                            for row in 0..3 {
                                col.set(3 + row, i, t[row], m);
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}

/// The weighted right inverse P = H A^T (A H A^T)^-1 of the centre matrix (H = squared tension
/// half-ranges): tensions follow a change df of the wrench (or dA tau of the matrix) by P df,
/// shared among all cables in proportion to their ranges.
pub struct Policy {
    pub p: [[f64; MAXN]; MAXM],
}

pub fn policy(mv: &MeanValue, tb: &TensionBox) -> Option<Policy> {
    let mut h = [0.0; MAXM];
    for j in 0..mv.a0.m {
        h[j] = 0.5 * (tb.hi[j] - tb.lo[j]);
    }
    policy_weighted(mv, &h)
}

/// The same with weights w_j (H = diag(w^2)): a cable with little room takes little of a change.
pub fn policy_weighted(mv: &MeanValue, w: &[f64; MAXM]) -> Option<Policy> {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let mut g: FMat = [[0.0; MAXN]; MAXN];
    let mut h = [0.0; MAXM];
    for j in 0..m {
        h[j] = w[j] * w[j];
    }
    for r in 0..n {
        for s in 0..n {
            g[r][s] = (0..m).map(|j| mv.a0f.mid[r][j] * h[j] * mv.a0f.mid[s][j]).sum();
        }
    }
    let gi = invert(&g, n)?;
    let mut p = [[0.0; MAXN]; MAXM];
    for j in 0..m {
        for c in 0..n {
            p[j][c] = h[j] * (0..n).map(|r| mv.a0f.mid[r][j] * gi[r][c]).sum::<f64>();
        }
    }
    Some(Policy { p })
}

impl Policy {
    /// Tensions for wrench f nearest (in the policy's norm) to the point at fraction `alpha` of
    /// each tension range: c + P (f - A c). Low tension levels keep the pose sensitivity
    /// (dW tau) small; the middle keeps the most room.
    pub fn centred(&self, mv: &MeanValue, tb: &TensionBox, f: &[f64; MAXN], alpha: f64) -> [f64; MAXM] {
        let n = mv.a0.n;
        let m = mv.a0.m;
        let mut c = [0.0; MAXM];
        for j in 0..m {
            c[j] = tb.lo[j] + alpha * (tb.hi[j] - tb.lo[j]);
        }
        let mut res = [0.0; MAXN];
        for r in 0..n {
            res[r] = f[r] - (0..m).map(|j| mv.a0f.mid[r][j] * c[j]).sum::<f64>();
        }
        self.apply(m, n, &res, &mut c);
        c
    }
    fn apply(&self, m: usize, n: usize, v: &[f64; MAXN], out: &mut [f64; MAXM]) {
        for j in 0..m {
            out[j] += (0..n).map(|c| self.p[j][c] * v[c]).sum::<f64>();
        }
    }
}

/// The correction operator over the box. The correction e is applied through the pose-dependent
/// right inverse P(x) = P - sum_k G_k dx_k, G_k = P mid(D_k) P (the first-order update of
/// W(x)^-1), so that C = I - W(x) P(x) is second order in the box width instead of first order:
///     C in (I - [A0] P) - sum_k ([D_k] P - [A0] G_k) dx_k + (sum_k [D_k] dx_k)(sum_k G_k dx_k),
/// and q = ||C||_inf. `gs` = sum_k r_k |G_k| bounds |P(x) - P| for the tension enclosure.
pub struct Correction {
    /// Bounds of |C_ij| over the box.
    pub cmag: FMat,
    pub q: f64,
    pub gs: [[f64; MAXN]; MAXM],
    /// With tolerances: the geometry's terms for this policy (boxed: 2 KB that most corrections,
    /// returned by value, would carry for nothing).
    pub geo: Option<Box<GeoPolicy>>,
}

/// dp_k = mid(D_k) P and G_k = P dp_k, in floats (G_k defines P(x); it need not be exact).
#[inline(always)]
pub fn inverse_update(mv: &MeanValue, pol: &Policy, k: usize) -> ([[f64; MAXN]; MAXN], [[f64; MAXN]; MAXM]) {
    let n = mv.a0.n;
    let m = mv.a0.m;
    // Column-major inner loops of fixed width (the columns past n are zero): vectorised.
    let mut dp = [[0.0f64; MAXN]; MAXN];
    for r in 0..n {
        for j in 0..m {
            let d = mv.df[k].mid[r][j];
            for col in 0..MAXN {
                dp[r][col] += d * pol.p[j][col];
            }
        }
    }
    let mut gk = [[0.0f64; MAXN]; MAXM];
    for j in 0..m {
        for r in 0..n {
            let pr = pol.p[j][r];
            for col in 0..MAXN {
                gk[j][col] += pr * dp[r][col];
            }
        }
    }
    (dp, gk)
}

avx2_dispatch! {
    /// The correction operator C = I - W(x) P(x) bounded over the box (see `correction_of`).
    pub fn correction(mv: &MeanValue, pol: &Policy) -> Option<Correction> = correction_of
}

#[inline(always)]
fn correction_of(mv: &MeanValue, pol: &Policy) -> Option<Correction> {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let g = dot_gamma(m);
    // With tolerances the geometry is a parameter (`geometry`): the centre matrix is the nominal
    // one, and the geometry's terms are added below.
    let a0 = if mv.geo.active { &mv.geo.a0nomf } else { &mv.a0f };
    // Sums of nonnegative float products are within (1 + g) of the exact ones.
    let up = |x: f64| (x * (1.0 + g)).up() + 1e-300;
    // C = centre +- rad. rad gathers the deviation of I - [A0] P from centre, the first-order terms ([D_k] P - [A0] G_k) r_k. For the second-order term
    // (sum_k [D_k] dx_k)(sum_q G_q dx_q), with G_q = P dp_q and dp_q = mid(D_q) P in floats:
    // |[D_k] G_q| <= (|dp_k| + err_k) |dp_q| + rad(D_k) |G_q|, err_k = g |mid(D_k)| |P|,
    // so it is bounded by s1 s2 + rd gs with s1 = sum_k r_k (|dp_k| + err_k), s2 = sum_q r_q |dp_q|,
    // rd = sum_k r_k err(D_k) and gs = sum_q r_q |G_q|.
    // Inner loops over the columns, of fixed width (the columns past n are zero): vectorised.
    let mut pabs = [[0.0f64; MAXN]; MAXM];
    for j in 0..m {
        for col in 0..MAXN {
            pabs[j][col] = pol.p[j][col].abs();
        }
    }
    let mut centre = [[0.0f64; MAXN]; MAXN];
    let mut rad = [[0.0f64; MAXN]; MAXN];
    for i in 0..n {
        let mut a = [0.0f64; MAXN];
        centre[i][i] = 1.0;
        for j in 0..m {
            let (am, ae) = (a0.mid[i][j], a0.err[i][j]);
            for col in 0..MAXN {
                centre[i][col] -= am * pol.p[j][col];
                a[col] += ae * pabs[j][col];
            }
        }
        // Every I - A0 P, A0 in [A0], is within dot_bound(0, a, c0) of the centre.
        for col in 0..n {
            rad[i][col] = dot_bound(0.0, a[col], if i == col { 1.0 } else { 0.0 }, g);
        }
    }
    let mut gs = [[0.0f64; MAXN]; MAXM];
    let mut s1 = [[0.0f64; MAXN]; MAXN];
    let mut s2 = [[0.0f64; MAXN]; MAXN];
    let mut rd = [[0.0f64; MAXM]; MAXN];
    for k in 0..mv.k {
        let d = &mv.df[k];
        let rk = mv.r[k];
        let (dp, gk) = inverse_update(mv, pol, k);
        let mut gabs = [[0.0f64; MAXN]; MAXM];
        for j in 0..m {
            for col in 0..MAXN {
                gabs[j][col] = gk[j][col].abs();
                gs[j][col] += rk * gabs[j][col];
            }
        }
        for r in 0..n {
            // |mid(D_k)| |P| (the rounding of dp), and the terms of ([D_k] P - [A0] G_k).
            let mut a = [0.0f64; MAXN];
            let mut s = [0.0f64; MAXN];
            let mut e = [0.0f64; MAXN];
            for j in 0..m {
                let (dm, de, am, ae) = (d.mid[r][j], d.err[r][j], a0.mid[r][j], a0.err[r][j]);
                for col in 0..MAXN {
                    a[col] += dm.abs() * pabs[j][col];
                    s[col] += dm * pol.p[j][col] - am * gk[j][col];
                    e[col] += de * pabs[j][col] + ae * gabs[j][col];
                }
                rd[r][j] += rk * de;
            }
            for col in 0..n {
                s1[r][col] += rk * (dp[r][col].abs() + g * a[col]);
                s2[r][col] += rk * dp[r][col].abs();
                rad[r][col] = (rad[r][col] + (dot_bound(s[col], e[col], 0.0, g) * rk).up()).up();
            }
        }
    }
    for row in gs.iter_mut().take(m) {
        for x in row.iter_mut().take(n) {
            *x = up(*x);
        }
    }
    for i in 0..n {
        for r in 0..n {
            s1[i][r] = up(s1[i][r]);
            s2[i][r] = up(s2[i][r]);
        }
        for j in 0..m {
            rd[i][j] = up(rd[i][j]);
        }
    }
    let geo = mv.geo.active.then(|| Box::new(GeoPolicy::new(mv, pol)));
    let extra = geo.as_ref().map(|gp| gp.correction_bound(mv, pol, &gs));
    let mut cmag: FMat = [[0.0; MAXN]; MAXN];
    let mut q = 0.0f64;
    for i in 0..n {
        let mut rowsum = 0.0f64;
        for col in 0..n {
            let a: f64 = (0..n).map(|r| s1[i][r] * s2[r][col]).sum::<f64>() + (0..m).map(|j| rd[i][j] * gs[j][col]).sum::<f64>();
            let mut r = (rad[i][col] + up(a)).up();
            if let Some(x) = &extra {
                r = (r + x[i][col]).up();
            }
            cmag[i][col] = (centre[i][col].abs() + r).up();
            rowsum = (rowsum + cmag[i][col]).up();
        }
        q = q.max(rowsum);
    }
    if q < 1.0 {
        Some(Correction { cmag, q, gs, geo })
    } else {
        None
    }
}

/// Most parameters of the certificate: pose coordinates and wrench components.
const NPAR: usize = 2 * MAXN;

/// Prove that for every pose of the box, every geometry within tolerance and every f in
/// f_c +- f_r, the tensions
///     tau = tau~ + sum_k dtau_k dx_k + sum_i dtau_i df_i + P(x) e
/// lie in the tension box, where the first terms are the policy's first-order response and the
/// correction e solves (W(x) P(x)) e = f - W(x) (tau~ + ...) exactly (so that W(x) tau = f). The
/// residual is enclosed with the parameters kept apart, and e with Krawczyk's operator on the
/// well-conditioned W(x) P(x) ~ I.
///
/// (Dispatched as a whole, not through `enclose`: only a yes or no leaves the kernel, instead of
/// a 2 KB enclosure copied out for every call.)
pub fn certify(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool {
    certify_in(mv, cor, pol, f_c, f_r, tb, tau)
}

avx2_dispatch! {
    fn certify_in(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool = certify_of
}

#[inline(always)]
fn certify_of(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool {
    enclosure(mv, cor, pol, f_c, f_r, tau, Some(tb)).is_some_and(|enc| (0..mv.a0.m).all(|j| tb.lo[j] <= enc.tension[j].lo && enc.tension[j].hi <= tb.hi[j]))
}

/// What the certificate encloses, for all poses of the box and all f in f_c +- f_r: the
/// correction e and the tensions; with the policy's parameters (dtau_q for parameter q: the
/// first kx are pose coordinates, the others wrench components `fidx`).
pub struct Enclosure {
    /// The residual f - W*(x) tau_policy (with tolerances: of every geometry within them).
    pub z: [I; MAXN],
    pub e: [I; MAXN],
    pub tension: [I; MAXM],
    pub dtau: [[f64; MAXM]; NPAR],
    pub fidx: [usize; NPAR],
    pub np: usize,
}

avx2_dispatch! {
    /// The enclosures behind `certify`; None when Krawczyk's operator does not contract, or,
    /// given `reject`, as soon as the first-order response alone leaves that tension box.
    pub fn enclose(
        mv: &MeanValue,
        cor: &Correction,
        pol: &Policy,
        f_c: &[f64; MAXN],
        f_r: &[f64; MAXN],
        tau: &[f64; MAXM],
        reject: Option<&TensionBox>,
    ) -> Option<Enclosure> = enclosure
}

#[inline(always)]
fn enclosure(
    mv: &MeanValue,
    cor: &Correction,
    pol: &Policy,
    f_c: &[f64; MAXN],
    f_r: &[f64; MAXN],
    tau: &[f64; MAXM],
    reject: Option<&TensionBox>,
) -> Option<Enclosure> {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let kx = mv.k;
    // Parameters: kx pose coordinates, then the wrench components with positive radius.
    let mut rad = [0.0; NPAR];
    let mut dtau = [[0.0; MAXM]; NPAR];
    let mut fidx = [0usize; NPAR];
    let mut np = 0;
    // dtv_k = -mid(D_k) tau~ (in floats) and dtau_k = P dtv_k.
    let mut dtv = [[0.0; MAXN]; MAXN];
    for k in 0..kx {
        for r in 0..n {
            dtv[k][r] = -(0..m).map(|j| mv.df[k].mid[r][j] * tau[j]).sum::<f64>();
        }
        pol.apply(m, n, &dtv[k], &mut dtau[np]);
        rad[np] = mv.r[k];
        np += 1;
    }
    for i in 0..n {
        if f_r[i] > 0.0 {
            for j in 0..m {
                dtau[np][j] = pol.p[j][i];
            }
            rad[np] = f_r[i];
            fidx[np] = i;
            np += 1;
        }
    }
    // Sums of nonnegative products are summed in floats and inflated once, as in
    // `krawczyk_error`: within (1 + gk) of the exact sum for up to k - 2 products.
    let inflate = |sum: f64, terms: usize| (sum * (1.0 + (terms + 2) as f64 * f64::EPSILON)).up();
    let mut lin = [0.0f64; MAXM];
    for j in 0..m {
        lin[j] = inflate((0..np).map(|q| dtau[q][j].abs() * rad[q]).sum::<f64>(), np);
        // The first-order response alone leaves the tension box: nothing more can help.
        if reject.is_some_and(|tb| tau[j] - lin[j] < tb.lo[j] || tau[j] + lin[j] > tb.hi[j]) {
            return None;
        }
    }
    // Residual r = f - W tau_policy: centre term, linear terms, products of two parameters. The
    // centre term f_c - [A0] tau~ in midpoint-radius form: within `dot_bound(0, ...)` of the
    // float f_c - mid(A0) tau~ (see `MidRad`). With tolerances [A0] is the nominal centre matrix
    // and the geometry's terms (`GeoPolicy::residual_bound`) are added.
    let g = dot_gamma(m);
    let gp = cor.geo.as_deref().filter(|_| mv.geo.active);
    let a0 = if gp.is_some() { &mv.geo.a0nomf } else { &mv.a0f };
    let mut z = [I::ZERO; MAXN];
    for r in 0..n {
        let s = f_c[r] - (0..m).map(|j| a0.mid[r][j] * tau[j]).sum::<f64>();
        let d = dot_bound(0.0, (0..m).map(|j| a0.err[r][j] * tau[j].abs()).sum::<f64>(), f_c[r], g);
        z[r] = I::new((s - d).dn(), (s + d).up());
    }
    // Single wrenches have only pose parameters (at most MAXN): a narrower kernel for them.
    // With tolerances the products of two parameters join z2 (below), through their image.
    let products = gp.is_none();
    let acc = if np <= MAXN {
        residual_bounds::<MAXN>(mv, a0, tau, &dtau, &dtv, &rad, &fidx, np, products)
    } else {
        residual_bounds::<NPAR>(mv, a0, tau, &dtau, &dtv, &rad, &fidx, np, products)
    };
    for r in 0..n {
        z[r] = z[r] + I::new(-acc[r], acc[r]);
    }
    // With tolerances the residual's products of moves z2 (the columns' move times the tensions'
    // move, the pose's move of the matrix times the geometry's of the tensions, and the pose's
    // times the policy's pose and wrench terms) are kept out of z: their image in the tensions
    // is bounded through P Gamma, P D_k u_g and P D_k dtau_q (`GeoPolicy::image_bound`,
    // `product_image`), not through |P| |z2|.
    let mut lin_geo = [0.0f64; MAXM];
    let mut zs = [0.0f64; MAXN];
    let mut image = [0.0f64; MAXM];
    let mut ew = [0.0f64; MAXN];
    if let Some(gp) = gp {
        lin_geo = gp.lin_geo(m, tau);
        let res = gp.residual_bound(mv, tau);
        for r in 0..n {
            z[r] = z[r] + I::new(-res[r], res[r]);
        }
        let mut d = [0.0f64; MAXM];
        for j in 0..m {
            d[j] = (lin[j] + lin_geo[j]).up();
        }
        zs = gp.moved_bound(mv, tau, &d);
        let mut pz = gp.moved_image(m, tau, &d);
        let (rows, img) = if np <= MAXN { product_image::<MAXN>(mv, pol, &dtau, &rad, np) } else { product_image::<NPAR>(mv, pol, &dtau, &rad, np) };
        for r in 0..n {
            zs[r] = (zs[r] + rows[r]).up();
        }
        for j in 0..m {
            pz[j] = (pz[j] + img[j]).up();
        }
        (image, ew) = gp.image_bound(n, m, pol, &cor.gs, &cor.cmag, cor.q, &pz, &zs);
    }
    let e1 = krawczyk_error(&z, &cor.cmag, cor.q, n)?;
    // tau_policy + P(x) e, with |P(x) - P| <= gs and e in em +- er: the float tau~ + P em, within
    // (n + 2) eps (|tau~| + |P| |em|) of the exact one, plus a radius of nonnegative terms. With
    // tolerances e = e1 + (W P(x, delta))^-1 z2 (e1 from z without z2): the policy's geometry
    // response adds lin_geo, P(x, delta) - P(x) gg |e1|, and z2's image.
    let (mut em, mut er) = ([0.0; MAXN], [0.0; MAXN]);
    for c in 0..n {
        (em[c], er[c]) = (e1[c].mid(), e1[c].rad());
    }
    let gc = (n + 2) as f64 * f64::EPSILON;
    let mut tension = [I::ZERO; MAXM];
    for j in 0..m {
        let t = tau[j] + (0..n).map(|c| pol.p[j][c] * em[c]).sum::<f64>();
        let spread = (0..n).map(|c| cor.gs[j][c] * e1[c].mag() + pol.p[j][c].abs() * (er[c] + gc * em[c].abs())).sum::<f64>();
        let mut r = inflate(lin[j] + spread + gc * tau[j].abs(), 3 * n + 3);
        if let Some(gp) = gp {
            r = (r + lin_geo[j]).up();
            for c in 0..n {
                r = (r + (gp.gg[j][c] * e1[c].mag()).up()).up();
            }
            r = (r + image[j]).up();
        }
        tension[j] = I::new((t - r).dn(), (t + r).up());
    }
    // The residual and the correction with z2's share, for what they claim: every residual and
    // every exact correction.
    let mut e = e1;
    if gp.is_some() {
        for c in 0..n {
            z[c] = z[c] + I::new(-zs[c], zs[c]);
            e[c] = e[c] + I::new(-ew[c], ew[c]);
        }
    }
    Some(Enclosure { z, e, tension, dtau, fidx, np })
}

/// Bounds, row by row, of the residual's linear and product terms (see `enclose`), with W >= np
/// lanes per parameter loop.
///
/// The bounds are nonnegative: summed in floats and inflated once by (1 + h), h covering the
/// rounding of every product and sum on the way (depth below m + np + kx + 8). The dot products
/// inside them carry their own error term (`MidRad`): g |c0| for the constant, err . |x| for the
/// rest. Parameter-major copies of fixed width, for vectorisation.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn residual_bounds<const W: usize>(
    mv: &MeanValue,
    a0: &MidRad,
    tau: &[f64; MAXM],
    dtau: &[[f64; MAXM]; NPAR],
    dtv: &[[f64; MAXN]; MAXN],
    rad: &[f64; NPAR],
    fidx: &[usize; NPAR],
    np: usize,
    products: bool,
) -> [f64; MAXN] {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let kx = mv.k;
    let g = dot_gamma(m);
    let h = (m + np + kx + 8) as f64 * f64::EPSILON;
    let mut dt = [[0.0f64; W]; MAXM];
    let mut adt = [[0.0f64; W]; MAXM];
    for q in 0..np {
        for j in 0..m {
            dt[j][q] = dtau[q][j];
            adt[j][q] = dtau[q][j].abs();
        }
    }
    let mut radv = [0.0f64; W];
    radv[..np].copy_from_slice(&rad[..np]);
    let mut acc = [0.0f64; MAXN];
    for r in 0..n {
        // Linear terms, all parameters at once: |e_r [wrench q] - D_q tau~ [pose q] - A0 dtau_q|
        // (the midpoints cancel by the policy's construction).
        let mut s = [0.0f64; W];
        let mut a = [0.0f64; W];
        for j in 0..m {
            let (am, ae) = (a0.mid[r][j], a0.err[r][j]);
            for q in 0..W {
                s[q] -= am * dt[j][q];
                a[q] += ae * adt[j][q];
            }
        }
        for q in 0..kx {
            s[q] += dtv[q][r];
            for j in 0..m {
                a[q] += mv.df[q].err[r][j] * tau[j].abs();
            }
        }
        for q in kx..np {
            if fidx[q] == r {
                s[q] += 1.0;
                a[q] += g;
            }
        }
        // (Plain loops, not iterator sums: these must inline into the AVX2 copy.)
        let mut sum = 0.0f64;
        for q in 0..np {
            sum += (s[q].abs() + a[q]) * radv[q];
        }
        // Products of pose coordinate k and parameter q: |D_k dtau_q| r_k r_q (unless
        // `product_image` takes them).
        for k in (0..kx).filter(|_| products) {
            let d = &mv.df[k];
            let mut s = [0.0f64; W];
            let mut a = [0.0f64; W];
            for j in 0..m {
                let (dm, de) = (d.mid[r][j], d.err[r][j]);
                for q in 0..W {
                    s[q] += dm * dt[j][q];
                    a[q] += de * adt[j][q];
                }
            }
            let mut t = 0.0f64;
            for q in 0..np {
                t += (s[q].abs() + a[q]) * radv[q];
            }
            sum += rad[k] * t;
        }
        acc[r] = (sum * (1.0 + h)).up() + 1e-300;
    }
    acc
}

/// The products of pose coordinate k and parameter q in the residual, -sum_k sum_q dx_k p_q D_k
/// dtau_q, bounded row by row (|D_k dtau_q| r_k r_q, as `residual_bounds` does) and through the
/// policy: |P_j . D_k dtau_q| for every D_k in [D_k] is at most |fl(P_j . y)| + |P_j| . (g |y| +
/// err . |dtau_q|) (y = mid(D_k) dtau_q in floats, within err . |dtau_q| of D_k dtau_q, `MidRad`)
/// up to `dot_bound`'s factor; the sums over k and q of nonnegative terms are inflated once, as
/// in `residual_bounds`. (cube8 s = 0.3 with +-1 mm: the image is about half of |P| times the rows.)
#[inline(always)]
fn product_image<const W: usize>(mv: &MeanValue, pol: &Policy, dtau: &[[f64; MAXM]; NPAR], rad: &[f64; NPAR], np: usize) -> ([f64; MAXN], [f64; MAXM]) {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let kx = mv.k;
    let g = dot_gamma(m);
    let h = (m + np + kx + 8) as f64 * f64::EPSILON;
    let mut dt = [[0.0f64; W]; MAXM];
    let mut adt = [[0.0f64; W]; MAXM];
    for q in 0..np {
        for j in 0..m {
            dt[j][q] = dtau[q][j];
            adt[j][q] = dtau[q][j].abs();
        }
    }
    let mut radv = [0.0f64; W];
    radv[..np].copy_from_slice(&rad[..np]);
    let mut rows = [0.0f64; MAXN];
    let mut image = [0.0f64; MAXM];
    for k in 0..kx {
        let d = &mv.df[k];
        let mut s = [[0.0f64; W]; MAXN];
        let mut a = [[0.0f64; W]; MAXN];
        for r in 0..n {
            for j in 0..m {
                let (dm, de) = (d.mid[r][j], d.err[r][j]);
                for q in 0..W {
                    s[r][q] += dm * dt[j][q];
                    a[r][q] += de * adt[j][q];
                }
            }
            let mut t = 0.0f64;
            for q in 0..np {
                t += (s[r][q].abs() + a[r][q]) * radv[q];
            }
            rows[r] += rad[k] * t;
        }
        for j in 0..m {
            let mut py = [0.0f64; W];
            let mut pa = [0.0f64; W];
            for r in 0..n {
                let (pj, pja) = (pol.p[j][r], pol.p[j][r].abs());
                for q in 0..W {
                    py[q] += pj * s[r][q];
                    pa[q] += pja * (g * s[r][q].abs() + a[r][q]);
                }
            }
            let mut t = 0.0f64;
            for q in 0..np {
                t += dot_bound(py[q], pa[q], 0.0, g) * radv[q];
            }
            image[j] += rad[k] * t;
        }
    }
    for x in rows.iter_mut().take(n) {
        *x = (*x * (1.0 + h)).up() + 1e-300;
    }
    for x in image.iter_mut().take(m) {
        *x = (*x * (1.0 + h)).up() + 1e-300;
    }
    (rows, image)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::{cube8, planar};
    use crate::interval::I;

    /// dot_bound over MidRad bounds |c0 - a . x| for every a in the intervals, and not loosely.
    #[test]
    fn dot_bound_bounds_every_choice_in_the_intervals() {
        let a = [I::new(0.1, 0.3), I::new(-2.0, -1.5), I::new(1e-3, 1e-3)];
        let x = [3.0, -0.7, 1e5];
        let mut row = IMat::zeros(1, 3);
        row.w[0][..3].copy_from_slice(&a);
        let mut mr = MidRad::ZERO;
        mr.fill(&row);
        let s = 1.0 - (0..3).map(|j| mr.mid[0][j] * x[j]).sum::<f64>();
        let e: f64 = (0..3).map(|j| mr.err[0][j] * x[j].abs()).sum();
        let b = dot_bound(s, e, 1.0, dot_gamma(3));
        for i in 0..=4 {
            for j in 0..=4 {
                let a0 = a[0].lo + a[0].width() * i as f64 / 4.0;
                let a1 = a[1].lo + a[1].width() * j as f64 / 4.0;
                let v = 1.0 - (a0 * x[0] + a1 * x[1] + a[2].lo * x[2]);
                assert!(v.abs() <= b);
            }
        }
        assert!(b < 1.0 + 0.9 + 1.4 + 100.0 + 1e-9);
    }

    fn rnd(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The certificate's claim itself, at sampled poses (corners included, where the second-order
    /// terms peak) and wrenches: the exact correction e(x) = (W(x) P(x))^-1 (f - W(x) tau_pol(x))
    /// lies in the enclosure of e, and tau_pol(x) + P(x) e(x) in that of the tensions.
    /// A form filled in place over one left by a larger robot (the thread's pool) gives the same
    /// enclosures, bit for bit, as one filled on a fresh thread.
    #[test]
    fn pooled_forms_keep_nothing_from_earlier_boxes() {
        let p = planar(0.2, -0.2, 0.001);
        let n = p.robot.n();
        let bx = PoseBox::new(&[0.05, -0.02, 0.1][..n], &[0.07, 0.0, 0.13][..n]);
        let enclosure_bits = |p: &crate::robot::Problem, bx: &PoseBox| {
            let whole = box_matrices(&p.robot, bx).star;
            let mv = mean_value(&p.robot, bx, &whole);
            let tb = TensionBox::star_inside(&p.req, &whole).unwrap();
            let pol = policy(&mv, &tb).unwrap();
            let cor = correction(&mv, &pol).unwrap();
            let mut f = [0.0; MAXN];
            p.req.wrench_vertex(5, &mut f);
            let enc = enclose(&mv, &cor, &pol, &f, &[0.0; MAXN], &pol.centred(&mv, &tb, &f, 0.5), None).unwrap();
            enc.e.iter().chain(&enc.tension).flat_map(|i| [i.lo.to_bits(), i.hi.to_bits()]).collect::<Vec<_>>()
        };
        let fresh = {
            let (p, bx) = (p.clone(), bx);
            std::thread::spawn(move || enclosure_bits(&p, &bx)).join().unwrap()
        };
        // Leave a cube8 form (n = 6, m = 8, five varying coordinates) in this thread's pool first.
        let c = cube8(0.3, 0.002);
        drop(mean_value(&c.robot, &c.workspace, &box_matrices(&c.robot, &c.workspace).star));
        assert_eq!(enclosure_bits(&p, &bx), fresh);
    }

    /// The AVX2 copies of the kernels (chosen at run time where the CPU has AVX2) give the same
    /// bits as the baseline ones, called here directly.
    #[test]
    fn wide_kernels_match_the_baseline_bit_for_bit() {
        let mut seed = 5u64;
        let mut compared = 0;
        for p in [planar(0.2, -0.2, 0.001), cube8(0.3, 0.002)] {
            let n = p.robot.n();
            for trial in 0..60 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.05 * rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(pol) = policy(&mv, &tb) else { continue };
                let (Some(a), Some(b)) = (correction(&mv, &pol), correction_of(&mv, &pol)) else {
                    assert_eq!(correction(&mv, &pol).is_some(), correction_of(&mv, &pol).is_some());
                    continue;
                };
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(a.q.to_bits(), b.q.to_bits());
                assert_eq!(bits(a.cmag.as_flattened()), bits(b.cmag.as_flattened()));
                assert_eq!(bits(a.gs.as_flattened()), bits(b.gs.as_flattened()));
                let mut fc = [0.0; MAXN];
                let mut fr = [0.0; MAXN];
                if trial % 2 == 1 {
                    p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut fc);
                } else {
                    for i in 0..n {
                        fc[i] = 0.5 * (p.req.f_min[i] + p.req.f_max[i]);
                        fr[i] = 0.5 * (p.req.f_max[i] - p.req.f_min[i]);
                    }
                }
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let (x, y) = (enclose(&mv, &a, &pol, &fc, &fr, &tau0, None), enclosure(&mv, &a, &pol, &fc, &fr, &tau0, None));
                assert_eq!(x.is_some(), y.is_some());
                if let (Some(x), Some(y)) = (x, y) {
                    let ends = |e: &[I]| e.iter().flat_map(|i| [i.lo.to_bits(), i.hi.to_bits()]).collect::<Vec<_>>();
                    assert_eq!(ends(&x.e), ends(&y.e));
                    assert_eq!(ends(&x.tension), ends(&y.tension));
                    compared += 1;
                }
            }
        }
        assert!(compared > 20, "only {compared} enclosures compared");
    }

    #[test]
    fn enclosure_holds_at_sampled_poses_and_wrenches() {
        let mut seed = 11u64;
        let mut checked = 0;
        // With tolerances, each sample also draws a geometry within them (the extreme offsets
        // first): the enclosures must hold for every geometry.
        for p in [
            planar(0.2, -0.2, 0.0),
            planar(0.3, 0.1, 0.0),
            cube8(0.3, 0.0),
            cube8(0.2, 0.0),
            planar(0.2, -0.2, 0.002),
            planar(0.2, -0.1, 0.001),
            cube8(0.3, 0.002),
            cube8(0.2, 0.003),
        ] {
            let n = p.robot.n();
            let m = p.robot.m();
            for trial in 0..150 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.1 * rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(pol) = policy(&mv, &tb) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                // Odd trials: one wrench vertex; even ones: the whole wrench box.
                let mut fc = [0.0; MAXN];
                let mut fr = [0.0; MAXN];
                if trial % 2 == 1 {
                    p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut fc);
                } else {
                    for i in 0..n {
                        fc[i] = 0.5 * (p.req.f_min[i] + p.req.f_max[i]);
                        fr[i] = 0.5 * (p.req.f_max[i] - p.req.f_min[i]);
                    }
                }
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &fc, &fr, &tau0, None) else { continue };
                for sample in 0..12 {
                    // Corners first, then interior points; wrenches likewise.
                    let corner = sample < 6;
                    let mut x = [0.0; 6];
                    let mut f = fc;
                    for k in 0..n {
                        let t = if corner { (rnd(&mut seed) < 0.5) as u8 as f64 } else { rnd(&mut seed) };
                        x[k] = lo[k] + t * (hi[k] - lo[k]);
                        if fr[k] > 0.0 {
                            let t = if corner { (rnd(&mut seed) < 0.5) as u8 as f64 } else { rnd(&mut seed) };
                            f[k] = fc[k] - fr[k] + 2.0 * t * fr[k];
                        }
                    }
                    let geometry = sampled_geometry(&p.robot, corner, &mut seed);
                    let (e, tensions, _) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &fc);
                    for c in 0..n {
                        let tol = 1e-9 * (1.0 + enc.e[c].mag());
                        assert!(enc.e[c].lo - tol <= e[c] && e[c] <= enc.e[c].hi + tol, "e[{c}] = {} not in {:?}", e[c], enc.e[c]);
                    }
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-9 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 2000, "only {checked} samples checked");
    }

    /// `product_image` against the exact products it bounds: at sampled poses x (corners first)
    /// and geometries (corners first), with Delta = sum_q dtau_q p_q the policy's pose and wrench
    /// terms, (W*(x, delta) - W*(x_c, delta)) Delta = sum_k D_k dx_k Delta for matrices D_k of the
    /// mean-value form, so its rows lie within `rows` and its image P (.) within `image`. Large
    /// boxes (a tenth of the workspace), where the products are not small: a dropped term or one
    /// with its sign flipped fails here (the image is visible in most samples).
    #[test]
    fn product_image_bounds_the_pose_products() {
        let mut seed = 29u64;
        let (mut checked, mut visible) = (0, 0);
        for p in [cube8(0.3, 0.002), cube8(0.2, 0.0), planar(0.2, -0.1, 0.002), planar(0.3, 0.1, 0.0)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for trial in 0..60 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.05 * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(pol) = policy(&mv, &tb) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let mut fc = [0.0; MAXN];
                let mut fr = [0.0; MAXN];
                if trial % 2 == 1 {
                    p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut fc);
                } else {
                    for i in 0..n {
                        fc[i] = 0.5 * (p.req.f_min[i] + p.req.f_max[i]);
                        fr[i] = 0.5 * (p.req.f_max[i] - p.req.f_min[i]);
                    }
                }
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &fc, &fr, &tau0, None) else { continue };
                let mut rad = [0.0; NPAR];
                for q in 0..enc.np {
                    rad[q] = if q < mv.k { mv.r[q] } else { fr[enc.fidx[q]] };
                }
                let (rows, image) = product_image::<NPAR>(&mv, &pol, &enc.dtau, &rad, enc.np);
                let xc = bx.mid();
                let coords: Vec<usize> = (0..n).filter(|&k| bx.width(k) > 0.0).collect();
                for sample in 0..12 {
                    let corner = sample < 6;
                    let pick = |seed: &mut u64| if corner { (rnd(seed) < 0.5) as u8 as f64 } else { rnd(seed) };
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = lo[k] + pick(&mut seed) * (hi[k] - lo[k]);
                    }
                    let mut delta_tau = [0.0; MAXM];
                    for q in 0..enc.np {
                        let pq = if q < mv.k { x[coords[q]] - xc[coords[q]] } else { (2.0 * pick(&mut seed) - 1.0) * fr[enc.fidx[q]] };
                        for j in 0..m {
                            delta_tau[j] += enc.dtau[q][j] * pq;
                        }
                    }
                    let (geometry, _) = sampled_geometry(&p.robot, corner, &mut seed);
                    let wx = box_matrices(&geometry, &PoseBox::point(&x[..n])).star;
                    let wc = box_matrices(&geometry, &PoseBox::point(&xc[..n])).star;
                    let mut prod = [0.0; MAXN];
                    for r in 0..n {
                        prod[r] = (0..m).map(|j| (wx.w[r][j].mid() - wc.w[r][j].mid()) * delta_tau[j]).sum();
                        let tol = 1e-12 * (1.0 + (0..m).map(|j| wx.w[r][j].mid().abs() * delta_tau[j].abs()).sum::<f64>());
                        assert!(prod[r].abs() <= rows[r] + tol, "row {r}: product {} beyond {}", prod[r], rows[r]);
                    }
                    for j in 0..m {
                        let img: f64 = (0..n).map(|r| pol.p[j][r] * prod[r]).sum();
                        let tol = 1e-12 * (1.0 + (0..n).map(|r| (pol.p[j][r] * prod[r]).abs()).sum::<f64>());
                        assert!(img.abs() <= image[j] + tol, "tension {j}: image {img} beyond {}", image[j]);
                        visible += (img.abs() > 1e3 * tol) as usize;
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 5000, "only {checked} checked");
        assert!(visible * 2 > checked, "the image was visible in only {visible} of {checked}");
    }

    /// The enclosure with tolerances takes the pose products through `product_image`: at every
    /// corner of large pose boxes (a fifth of the workspace, where the products of two pose
    /// moves are as large as the enclosure's other second-order terms) and a tolerance too small
    /// to matter, the exact tensions of the certificate's policy lie in the enclosure. (Dropping
    /// the image from the enclosure is not seen here: the other second-order bounds leave that
    /// much slack at these corners. `product_image_bounds_the_pose_products` checks the bound.)
    #[test]
    fn enclosure_holds_at_every_corner_of_large_boxes() {
        let mut seed = 37u64;
        let mut checked = 0;
        for p in [cube8(0.3, 1e-7), cube8(0.2, 1e-7), planar(0.2, -0.1, 1e-7), planar(0.3, 0.1, 1e-7)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..80 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.1 * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(pol) = policy(&mv, &tb) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let mut f = [0.0; MAXN];
                p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut f);
                let tau0 = pol.centred(&mv, &tb, &f, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &f, &[0.0; MAXN], &tau0, None) else { continue };
                for corner in 0..1usize << n {
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = if (corner >> k) & 1 == 1 { hi[k] } else { lo[k] };
                    }
                    let geometry = (p.robot.exact(), [[0.0; GEO_PARAMS]; MAXM]);
                    let (_, tensions, _) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &f);
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-10 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 2000, "only {checked} corners checked");
    }

    /// A geometry within the robot's tolerances (as a robot without them), with its offsets by
    /// `Geometry` slot: each coordinate at an extreme offset when `corner`, anywhere within
    /// tolerance otherwise.
    fn sampled_geometry(robot: &Robot, corner: bool, seed: &mut u64) -> (Robot, [[f64; GEO_PARAMS]; MAXM]) {
        let mut g = robot.exact();
        let np = robot.kind.npos();
        let mut delta = [[0.0; GEO_PARAMS]; MAXM];
        let mut offset = |t: f64| {
            if corner {
                if rnd(seed) < 0.5 {
                    -t
                } else {
                    t
                }
            } else {
                (2.0 * rnd(seed) - 1.0) * t
            }
        };
        for i in 0..robot.m() {
            for c in 0..np {
                delta[i][c] = offset(robot.tol_anchors[i][c]);
                delta[i][np + c] = offset(robot.tol_attachments[i][c]);
                g.anchors[i][c] += delta[i][c];
                g.attachments[i][c] += delta[i][np + c];
            }
        }
        (g, delta)
    }

    /// The policy's geometry response u_g = P mid(J_g), as `GeoPolicy` computes it.
    fn geometry_response(mv: &MeanValue, pol: &Policy, i: usize, slot: usize) -> [f64; MAXM] {
        let mut u = [0.0; MAXM];
        for j in 0..mv.a0.m {
            u[j] = (0..mv.a0.n).map(|c| pol.p[j][c] * mv.geo.jmid[i][slot][c]).sum();
        }
        u
    }

    /// P(x, delta) = P - sum_k G_k dx_k - sum_g u_g P_i delta_g, and the policy's tensions'
    /// geometry part -sum_g u_g tau~_i delta_g (zero without tolerances).
    fn moved_policy(
        mv: &MeanValue,
        pol: &Policy,
        bx: &PoseBox,
        x: &[f64; 6],
        delta: &[[f64; GEO_PARAMS]; MAXM],
        tau0: &[f64; MAXM],
    ) -> ([[f64; MAXN]; MAXM], [f64; MAXM]) {
        let (n, m) = (mv.a0.n, mv.a0.m);
        let xc = bx.mid();
        let coords: Vec<usize> = (0..n).filter(|&k| bx.width(k) > 0.0).collect();
        let mut px = pol.p;
        for (slot, &k) in coords.iter().enumerate() {
            let g = inverse_update(mv, pol, slot).1;
            for j in 0..m {
                for c in 0..n {
                    px[j][c] -= g[j][c] * (x[k] - xc[k]);
                }
            }
        }
        let mut dt = [0.0; MAXM];
        if mv.geo.active {
            for i in 0..m {
                for slot in 0..mv.geo.slots {
                    let u = geometry_response(mv, pol, i, slot);
                    for j in 0..m {
                        dt[j] -= u[j] * tau0[i] * delta[i][slot];
                        for c in 0..n {
                            px[j][c] -= u[j] * pol.p[i][c] * delta[i][slot];
                        }
                    }
                }
            }
        }
        (px, dt)
    }

    /// The exact correction e and tensions the certificate describes, at pose x of box `bx`,
    /// wrench f (the certificate's centre f_c) and the given geometry: the policy's first-order
    /// tensions, and e solving (W(x) P(x)) e = f - W(x) tau_policy, in floats.
    #[allow(clippy::too_many_arguments)]
    fn exact_tensions(
        mv: &MeanValue,
        pol: &Policy,
        enc: &Enclosure,
        bx: &PoseBox,
        tau0: &[f64; MAXM],
        geometry: &(Robot, [[f64; GEO_PARAMS]; MAXM]),
        x: &[f64; 6],
        f: &[f64; MAXN],
        fc: &[f64; MAXN],
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = mv.a0.n;
        let m = mv.a0.m;
        let w = box_matrices(&geometry.0, &PoseBox::point(&x[..n])).star;
        let xc = bx.mid();
        let coords: Vec<usize> = (0..n).filter(|&k| bx.width(k) > 0.0).collect();
        let (px, dt) = moved_policy(mv, pol, bx, x, &geometry.1, tau0);
        let mut tp = *tau0;
        for j in 0..m {
            tp[j] += dt[j];
        }
        for (slot, &k) in coords.iter().enumerate() {
            let dx = x[k] - xc[k];
            for j in 0..m {
                tp[j] += enc.dtau[slot][j] * dx;
            }
        }
        for q in mv.k..enc.np {
            let df = f[enc.fidx[q]] - fc[enc.fidx[q]];
            for j in 0..m {
                tp[j] += enc.dtau[q][j] * df;
            }
        }
        let mut mm: FMat = [[0.0; MAXN]; MAXN];
        let mut z = [0.0; MAXN];
        for r in 0..n {
            z[r] = f[r] - (0..m).map(|j| w.w[r][j].mid() * tp[j]).sum::<f64>();
            for c in 0..n {
                mm[r][c] = (0..m).map(|j| w.w[r][j].mid() * px[j][c]).sum();
            }
        }
        let inv = invert(&mm, n).unwrap();
        let e: Vec<f64> = (0..n).map(|r| (0..n).map(|c| inv[r][c] * z[c]).sum()).collect();
        let t = (0..m).map(|j| tp[j] + (0..n).map(|c| px[j][c] * e[c]).sum::<f64>()).collect();
        (e, t, z[..n].to_vec())
    }

    /// The geometry terms are exact: at the box centre, column i of W* for the geometry moved by
    /// delta (within tolerance) lies in A0_nom,i + J_i delta + Q_i, for random and extreme delta.
    #[test]
    fn geometry_terms_give_the_moved_columns() {
        let mut seed = 31u64;
        let mut checked = 0;
        for p in [planar(0.2, -0.1, 0.002), planar(0.3, 0.1, 0.003), cube8(0.3, 0.002), cube8(0.2, 0.003)] {
            let n = p.robot.n();
            let m = p.robot.m();
            let np = p.robot.kind.npos();
            for _ in 0..30 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - 0.01;
                    hi[k] = c + 0.01;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let geo = &mv.geo;
                assert!(geo.active && geo.slots == 2 * np);
                let centre = PoseBox::point(&bx.mid()[..n]);
                // The policy's geometry terms, for this box's policy.
                let response = TensionBox::star_inside(&p.req, &whole).and_then(|tb| policy(&mv, &tb)).map(|pol| {
                    let gp = GeoPolicy::new(&mv, &pol);
                    (pol, gp)
                });
                for sample in 0..10 {
                    let mut g = p.robot.exact();
                    let mut delta = [[0.0; GEO_PARAMS]; MAXM];
                    for i in 0..m {
                        for c in 0..np {
                            let draw = |seed: &mut u64, t: f64| {
                                if sample < 5 {
                                    if rnd(seed) < 0.5 {
                                        -t
                                    } else {
                                        t
                                    }
                                } else {
                                    (2.0 * rnd(seed) - 1.0) * t
                                }
                            };
                            delta[i][c] = draw(&mut seed, p.robot.tol_anchors[i][c]);
                            delta[i][np + c] = draw(&mut seed, p.robot.tol_attachments[i][c]);
                            g.anchors[i][c] += delta[i][c];
                            g.attachments[i][c] += delta[i][np + c];
                        }
                    }
                    let moved = box_matrices(&g, &centre).star;
                    for i in 0..m {
                        for r in 0..n {
                            let mut x = geo.a0nom.w[r][i] + geo.q[i][r];
                            for slot in 0..geo.slots {
                                x = x + geo.jac[i][slot][r].scale(delta[i][slot]);
                            }
                            let w = moved.w[r][i].mid();
                            let tol = 1e-12 * (1.0 + w.abs());
                            assert!(x.lo - tol <= w && w <= x.hi + tol, "cable {i} row {r}: {w} not in {x:?}");
                            // And the spread bounds the move.
                            assert!((w - geo.a0nom.w[r][i].mid()).abs() <= geo.spread[r][i] + tol);
                        }
                        if let Some((pol, gp)) = &response {
                            // u bounds the policy's linear response, and that response is P's
                            // image of the column's move up to the second-order |P| |q|.
                            for j in 0..m {
                                let lin: f64 = (0..geo.slots).map(|slot| geometry_response(&mv, pol, i, slot)[j] * delta[i][slot]).sum();
                                assert!(lin.abs() <= gp.u[j][i] * (1.0 + 1e-9) + 1e-15, "cable {i} tension {j}: {lin} beyond {}", gp.u[j][i]);
                                let t: f64 = (0..n).map(|c| pol.p[j][c] * (moved.w[c][i].mid() - geo.a0nom.w[c][i].mid())).sum();
                                let q2: f64 = (0..n).map(|c| pol.p[j][c].abs() * geo.q[i][c].mag()).sum();
                                assert!((t - lin).abs() <= q2 + 1e-9 * (1.0 + t.abs()), "cable {i} tension {j}: first order {lin} vs {t}");
                            }
                        }
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "only {checked} geometries checked");
    }

    /// Small boxes, where the tolerances dominate: the tension enclosure with the geometry kept to
    /// first order holds at sampled geometries (extreme offsets, then interior ones), poses and
    /// wrench vertices, and it is tighter than with the geometry collapsed into the widths of
    /// [A0] (the reason for it).
    #[test]
    fn geometry_wise_tensions_hold_for_sampled_geometries() {
        let mut seed = 21u64;
        let (mut checked, mut tighter, mut compared) = (0, 0, 0);
        for p in [planar(0.2, -0.1, 0.003), planar(0.3, 0.1, 0.002), cube8(0.3, 0.003), cube8(0.2, 0.002)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..40 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - 1e-4;
                    hi[k] = c + 1e-4;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(pol) = policy(&mv, &tb) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let mut f = [0.0; MAXN];
                p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut f);
                let tau0 = pol.centred(&mv, &tb, &f, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &f, &[0.0; MAXN], &tau0, None) else { continue };
                // The enclosure the geometry-free form gives for the same box, for comparison.
                let plain = {
                    let mut form = mean_value(&p.robot, &bx, &whole);
                    form.0.as_mut().unwrap().geo.active = false;
                    correction(&form, &pol).and_then(|c| enclose(&form, &c, &pol, &f, &[0.0; MAXN], &tau0, None).map(|e| e.tension))
                };
                if let Some(plain) = plain {
                    for j in 0..m {
                        compared += 1;
                        tighter += (enc.tension[j].width() < 0.9 * plain[j].width()) as usize;
                    }
                }
                for sample in 0..20 {
                    let corner = sample < 12;
                    let geometry = sampled_geometry(&p.robot, corner, &mut seed);
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = lo[k] + rnd(&mut seed) * (hi[k] - lo[k]);
                    }
                    let (_, tensions, _) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &f);
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-9 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1500, "only {checked} samples checked");
        assert!(tighter * 2 > compared, "the geometry-wise enclosure was tighter for only {tighter} of {compared} tensions");
    }

    /// |C| must bound I - W*(x, delta) P(x, delta) at sampled poses and geometries (corners of
    /// both first), and q bound its row sums: the correction's whole claim, first- and
    /// second-order terms included; |P(x) - P| <= gs, and with tolerances |P(x, delta) - P| <= gs + gg.
    #[test]
    fn correction_encloses_sampled_operators() {
        let mut seed = 7u64;
        let mut checked = 0;
        for p in [planar(0.2, -0.2, 0.0), planar(0.3, 0.1, 0.002), cube8(0.3, 0.0), cube8(0.2, 0.001), cube8(0.3, 0.003)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..200 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.1 * rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else {
                    continue;
                };
                let Some(pol) = policy(&mv, &tb) else {
                    continue;
                };
                let Some(cor) = correction(&mv, &pol) else {
                    continue;
                };
                let tau0 = [0.0; MAXM];
                for sample in 0..10 {
                    let corner = sample < 5;
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        let t = if corner { (rnd(&mut seed) < 0.5) as u8 as f64 } else { rnd(&mut seed) };
                        x[k] = lo[k] + t * (hi[k] - lo[k]);
                    }
                    let (geometry, delta) = sampled_geometry(&p.robot, corner, &mut seed);
                    let wx = box_matrices(&geometry, &PoseBox::point(&x[..n])).star;
                    let (px, _) = moved_policy(&mv, &pol, &bx, &x, &delta, &tau0);
                    for j in 0..m {
                        for c in 0..n {
                            let bound = cor.gs[j][c] + cor.geo.as_ref().map_or(0.0, |g| g.gg[j][c]);
                            assert!((px[j][c] - pol.p[j][c]).abs() <= bound * (1.0 + 1e-12) + 1e-300, "|P(x, delta) - P| exceeds its bound at {j},{c}");
                        }
                    }
                    for i in 0..n {
                        let mut rowsum = 0.0;
                        for c in 0..n {
                            let mut v = if i == c { 1.0 } else { 0.0 };
                            for j in 0..m {
                                v -= wx.w[i][j].mid() * px[j][c];
                            }
                            let e = cor.cmag[i][c];
                            assert!(v.abs() <= e + 1e-12, "|C[{i}][{c}]| <= {e} misses {v}");
                            rowsum += v.abs();
                        }
                        assert!(rowsum <= cor.q + 1e-12);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "only {checked} operators checked");
    }

    /// W*(x) - W*(x_c) must lie in sum_k [D_k] (x_k - x_c,k) for the actual dx: this checks the
    /// derivative enclosures themselves, not only the box hull.
    #[test]
    fn mean_value_form_encloses_sampled_matrices() {
        let mut seed = 99u64;
        for p in [planar(0.2, -0.2, 0.0), planar(0.3, 0.1, 0.0), cube8(0.3, 0.0)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..200 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.2 * rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let xc = bx.mid();
                let wc = box_matrices(&p.robot, &PoseBox::point(&xc[..n])).star;
                for _ in 0..10 {
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = lo[k] + rnd(&mut seed) * (hi[k] - lo[k]);
                    }
                    let wx = box_matrices(&p.robot, &PoseBox::point(&x[..n])).star;
                    let mut coords = vec![];
                    for k in 0..n {
                        if bx.width(k) > 0.0 {
                            coords.push(k);
                        }
                    }
                    for r in 0..n {
                        for j in 0..m {
                            let mut s = wc.w[r][j];
                            for (slot, &k) in coords.iter().enumerate() {
                                let (mid, err) = (mv.df[slot].mid[r][j], mv.df[slot].err[r][j]);
                                s = s + I::new(mid - err, mid + err) * I::point(x[k] - xc[k]);
                            }
                            let v = wx.w[r][j];
                            assert!(s.lo <= v.hi + 1e-12 && v.lo - 1e-12 <= s.hi, "entry {r},{j}: {v:?} not in {s:?}");
                        }
                    }
                }
            }
        }
    }

    /// Tolerances of 5 to 20 mm, where the geometry's second-order terms (Q, the pose-geometry and
    /// geometry-geometry products) are as large as the first-order ones are at 1 mm: the exact
    /// residual f - W*(x, delta) tau_pol(x, f, delta) lies in the enclosure z, the exact correction
    /// in e and the tensions in theirs, at corners of the pose box, of the tolerance box and of
    /// [f] first. (The tests at 1 to 3 mm cannot see a dropped second-order term; this one does.)
    #[test]
    fn second_order_geometry_terms_hold_at_large_tolerances() {
        let mut seed = 41u64;
        let mut checked = 0;
        for p in [cube8(0.3, 0.01), cube8(0.2, 0.02), cube8(0.4, 0.005), planar(0.2, -0.2, 0.01), planar(0.2, 0.1, 0.02)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for trial in 0..120 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.02 * rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(pol) = policy(&mv, &tb) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let mut fc = [0.0; MAXN];
                let mut fr = [0.0; MAXN];
                if trial % 2 == 1 {
                    p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut fc);
                } else {
                    for i in 0..n {
                        fc[i] = 0.5 * (p.req.f_min[i] + p.req.f_max[i]);
                        fr[i] = 0.5 * (p.req.f_max[i] - p.req.f_min[i]);
                    }
                }
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &fc, &fr, &tau0, None) else { continue };
                for sample in 0..16 {
                    let corner = sample < 10;
                    let mut x = [0.0; 6];
                    let mut f = fc;
                    for k in 0..n {
                        let t = if corner { (rnd(&mut seed) < 0.5) as u8 as f64 } else { rnd(&mut seed) };
                        x[k] = lo[k] + t * (hi[k] - lo[k]);
                        if fr[k] > 0.0 {
                            let t = if corner { (rnd(&mut seed) < 0.5) as u8 as f64 } else { rnd(&mut seed) };
                            f[k] = fc[k] - fr[k] + 2.0 * t * fr[k];
                        }
                    }
                    let geometry = sampled_geometry(&p.robot, corner, &mut seed);
                    let (e, tensions, z) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &fc);
                    for c in 0..n {
                        let tol = 1e-10 * (1.0 + z[c].abs());
                        assert!(enc.z[c].lo - tol <= z[c] && z[c] <= enc.z[c].hi + tol, "residual {c}: {} not in {:?}", z[c], enc.z[c]);
                        let tol = 1e-9 * (1.0 + enc.e[c].mag());
                        assert!(enc.e[c].lo - tol <= e[c] && e[c] <= enc.e[c].hi + tol, "e[{c}] = {} not in {:?}", e[c], enc.e[c]);
                    }
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-9 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 2000, "only {checked} samples checked");
    }
}
