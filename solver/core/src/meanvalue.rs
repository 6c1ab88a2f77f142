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
//! Derivatives (DESIGN.md conventions, l = a - p - Rb, M = (Rb) x (a - p)):
//!   position:  dl/dp_k = -e_k,  dM/dp_k = -(Rb) x e_k;
//!   angle j:   d(Rb)/dtheta_j = w_j x (Rb) with w_phi = e_x, w_theta = Rx e_y, w_psi = Rx Ry e_z
//!              (planar: w = e_z), so dl/dtheta_j = -(w_j x Rb), dM/dtheta_j = (w_j x Rb) x (a - p).

use crate::interval::{mag_affine, sin_cos, I};
use crate::linalg::{invert, krawczyk_error, FMat};
use crate::robot::{Kind, PoseBox, Robot, MAXM, MAXN};
use crate::tensions::TensionBox;
use crate::wrench::{box_matrices, rotated_attachment, trig_of, IMat};

/// W*(x) in [A0] + sum_k [D_k] dx_k, dx_k in [-r_k, r_k], over the free coordinates of a box.
pub struct MeanValue {
    pub a0: IMat,
    pub k: usize,
    pub d: [IMat; MAXN],
    pub r: [f64; MAXN],
}

type V3 = [I; 3];

#[inline]
fn cross(a: &V3, b: &V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// The mean-value form of W* over the box (rho in `a0` is the range over the whole box).
pub fn mean_value(robot: &Robot, bx: &PoseBox, whole: &IMat) -> MeanValue {
    let kind = robot.kind;
    let n = kind.n();
    let m = robot.m();
    let np = kind.npos();
    let centre = PoseBox::point(&bx.mid()[..n]);
    let mut a0 = box_matrices(robot, &centre).star;
    a0.rho = whole.rho;
    let mut mv = MeanValue { a0, k: 0, d: [IMat::zeros(n, m); MAXN], r: [0.0; MAXN] };
    // Which coordinates vary, and their half-widths (rounded up).
    let mut coords = [0usize; MAXN];
    let mid = bx.mid();
    for c in 0..n {
        if bx.width(c) > 0.0 {
            coords[mv.k] = c;
            mv.r[mv.k] = (bx.hi[c] - mid[c]).max(mid[c] - bx.lo[c]).next_up();
            mv.k += 1;
        }
    }
    if mv.k == 0 {
        return mv;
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
            let (s1, c1) = sin_cos(I::new(bx.lo[3], bx.hi[3]));
            let (s2, c2) = sin_cos(I::new(bx.lo[4], bx.hi[4]));
            omega[0] = [I::ONE, I::ZERO, I::ZERO];
            omega[1] = [I::ZERO, c1, s1];
            omega[2] = [s2, -(s1 * c2), c1 * c2];
        }
        _ => {}
    }
    let ta = robot.tol_anchor;
    let trig = trig_of(kind, bx);
    for i in 0..m {
        let mut q: V3 = [I::ZERO; 3];
        for c in 0..np {
            q[c] = I::around(robot.anchors[i][c], ta) - p[c];
        }
        let mut bi: V3 = [I::ZERO; 3];
        for c in 0..np {
            bi[c] = I::around(robot.attachments[i][c], robot.tol_attach);
        }
        let rb = rotated_attachment(kind, &bi, bx, &trig);
        for (slot, &c) in coords[..mv.k].iter().enumerate() {
            let col = &mut mv.d[slot];
            if c < np {
                // dl/dp_c = -e_c
                for row in 0..np {
                    col.w[row][i] = if row == c { I::point(-1.0) } else { I::ZERO };
                }
                match kind {
                    Kind::Planar => {
                        // M = Rb_x q_y - Rb_y q_x
                        col.w[2][i] = if c == 0 { rb[1] } else { -rb[0] };
                    }
                    Kind::Spatial => {
                        let mut e: V3 = [I::ZERO; 3];
                        e[c] = I::ONE;
                        let t = cross(&rb, &e);
                        for row in 0..3 {
                            col.w[3 + row][i] = -t[row];
                        }
                    }
                    _ => {}
                }
            } else {
                let j = c - np;
                let v = cross(&omega[j], &rb);
                for row in 0..np {
                    col.w[row][i] = -v[row];
                }
                match kind {
                    Kind::Planar => col.w[2][i] = v[0] * q[1] - v[1] * q[0],
                    Kind::Spatial => {
                        let t = cross(&v, &q);
                        for row in 0..3 {
                            col.w[3 + row][i] = t[row];
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    mv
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
            g[r][s] = (0..m).map(|j| mv.a0.w[r][j].mid() * h[j] * mv.a0.w[s][j].mid()).sum();
        }
    }
    let gi = invert(&g, n)?;
    let mut p = [[0.0; MAXN]; MAXM];
    for j in 0..m {
        for c in 0..n {
            p[j][c] = h[j] * (0..n).map(|r| mv.a0.w[r][j].mid() * gi[r][c]).sum::<f64>();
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
            res[r] = f[r] - (0..m).map(|j| mv.a0.w[r][j].mid() * c[j]).sum::<f64>();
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

/// The correction operator of the policy over the box: C = I - W(x) P for every pose and
/// geometry, enclosed as (I - [A0] P) - sum_k ([D_k] P) [-r_k, r_k], and q = ||C||_inf.
pub struct Correction {
    pub c: [[I; MAXN]; MAXN],
    pub q: f64,
}

pub fn correction(mv: &MeanValue, pol: &Policy) -> Option<Correction> {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let mut c = [[I::ZERO; MAXN]; MAXN];
    let mut q = 0.0f64;
    for i in 0..n {
        let mut rowsum = 0.0f64;
        for col in 0..n {
            let mut s = if i == col { I::ONE } else { I::ZERO };
            for j in 0..m {
                s = s - mv.a0.w[i][j].scale(pol.p[j][col]);
            }
            for k in 0..mv.k {
                let mut g = I::ZERO;
                for j in 0..m {
                    g = g + mv.d[k].w[i][j].scale(pol.p[j][col]);
                }
                let mg = (g.mag() * mv.r[k]).next_up();
                s = s + I::new(-mg, mg);
            }
            c[i][col] = s;
            rowsum = (rowsum + s.mag()).next_up();
        }
        q = q.max(rowsum);
    }
    if q < 1.0 {
        Some(Correction { c, q })
    } else {
        None
    }
}

/// Prove that for every pose of the box, every geometry within tolerance and every f in
/// f_c +- f_r, the tensions
///     tau = tau~ + sum_k dtau_k dx_k + sum_i dtau_i df_i + P e
/// lie in the tension box, where the first terms are the policy's first-order response and the
/// correction e solves (W(x) P) e = f - W(x) (tau~ + ...) exactly (so that W(x) tau = f). The
/// residual is enclosed with the parameters kept apart, and e with Krawczyk's operator on the
/// well-conditioned W(x) P ~ I.
pub fn certify(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let kx = mv.k;
    // Parameters: kx pose coordinates, then the wrench components with positive radius.
    let mut rad = [0.0; 2 * MAXN];
    let mut dtau = [[0.0; MAXM]; 2 * MAXN];
    let mut fidx = [0usize; 2 * MAXN];
    let mut np = 0;
    for k in 0..kx {
        // dtau_k = -P mid(D_k) tau~
        let mut v = [0.0; MAXN];
        for r in 0..n {
            v[r] = -(0..m).map(|j| mv.d[k].w[r][j].mid() * tau[j]).sum::<f64>();
        }
        pol.apply(m, n, &v, &mut dtau[np]);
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
    let mut lin = [0.0f64; MAXM];
    for j in 0..m {
        let mut s = 0.0f64;
        for q in 0..np {
            s = (s + (dtau[q][j].abs() * rad[q]).next_up()).next_up();
        }
        lin[j] = s;
    }
    // Residual r = f - W tau_policy: centre term, linear terms, products of two parameters.
    let mut z = [I::ZERO; MAXN];
    let mut acc = [0.0f64; MAXN];
    for r in 0..n {
        let mut s = I::point(f_c[r]);
        for j in 0..m {
            s = s - mv.a0.w[r][j].scale(tau[j]);
        }
        z[r] = s;
    }
    for q in 0..np {
        for r in 0..n {
            // |e_i - D_q tau~ - A0 dtau_q| (the midpoints cancel by the policy's construction)
            let c0 = if q >= kx && fidx[q] == r { 1.0 } else { 0.0 };
            let d_terms = (0..if q < kx { m } else { 0 }).map(|j| (mv.d[q].w[r][j], tau[j]));
            let a_terms = (0..m).map(|j| (mv.a0.w[r][j], dtau[q][j]));
            let g = mag_affine(c0, d_terms.chain(a_terms));
            acc[r] = (acc[r] + (g * rad[q]).next_up()).next_up();
        }
    }
    for k in 0..kx {
        for q in 0..np {
            let rr = (rad[k] * rad[q]).next_up();
            for r in 0..n {
                let g = mag_affine(0.0, (0..m).map(|j| (mv.d[k].w[r][j], dtau[q][j])));
                acc[r] = (acc[r] + (g * rr).next_up()).next_up();
            }
        }
    }
    for r in 0..n {
        z[r] = z[r] + I::new(-acc[r], acc[r]);
    }
    let Some(e) = krawczyk_error(&z, &cor.c, cor.q, n) else { return false };
    (0..m).all(|j| {
        let mut x = I::point(tau[j]) + I::new(-lin[j], lin[j]);
        for c in 0..n {
            x = x + e[c].scale(pol.p[j][c]);
        }
        tb.lo[j] <= x.lo && x.hi <= tb.hi[j]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::{cube8, planar};
    use crate::interval::I;

    fn rnd(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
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
                                s = s + mv.d[slot].w[r][j] * I::point(x[k] - xc[k]);
                            }
                            let v = wx.w[r][j];
                            assert!(s.lo <= v.hi + 1e-12 && v.lo - 1e-12 <= s.hi, "entry {r},{j}: {v:?} not in {s:?}");
                        }
                    }
                }
            }
        }
    }
}

/// Tensions for wrench f at the centre matrix with the largest relative margin to the tension
/// bounds (an LP: maximise t with tau_j in [lo_j + t h_j, hi_j - t h_j], h the half-ranges);
/// None when no tensions with positive margin exist.
pub fn max_margin(mv: &MeanValue, tb: &TensionBox, f: &[f64; MAXN]) -> Option<[f64; MAXM]> {
    use crate::lp::{Lp, LpStatus};
    let n = mv.a0.n;
    let m = mv.a0.m;
    let mut lp = Lp::new(n + 2 * m, m + 1);
    for r in 0..n {
        let mx = (0..m).fold(0.0f64, |a, j| a.max(mv.a0.w[r][j].mid().abs()));
        let sc = if mx > 0.0 { 1.0 / mx } else { 1.0 };
        for j in 0..m {
            lp.set(r, j, mv.a0.w[r][j].mid() * sc);
        }
        lp.rl[r] = f[r] * sc;
        lp.ru[r] = f[r] * sc;
    }
    for j in 0..m {
        let h = 0.5 * (tb.hi[j] - tb.lo[j]);
        // (tau_j - lo_j) / h - t >= 0  and  (hi_j - tau_j) / h - t >= 0, rows scaled by 1/h
        lp.set(n + j, j, 1.0 / h);
        lp.set(n + j, m, -1.0);
        lp.rl[n + j] = tb.lo[j] / h;
        lp.ru[n + j] = f64::INFINITY;
        lp.set(n + m + j, j, 1.0 / h);
        lp.set(n + m + j, m, 1.0);
        lp.rl[n + m + j] = f64::NEG_INFINITY;
        lp.ru[n + m + j] = tb.hi[j] / h;
        lp.xl[j] = tb.lo[j];
        lp.xu[j] = tb.hi[j];
    }
    lp.xl[m] = 0.0;
    lp.xu[m] = 1.0;
    lp.c[m] = -1.0;
    if lp.solve() != LpStatus::Optimal || !(lp.x()[m] > 1e-9) {
        return None;
    }
    let mut t = [0.0; MAXM];
    t[..m].copy_from_slice(&lp.x()[..m]);
    Some(t)
}
