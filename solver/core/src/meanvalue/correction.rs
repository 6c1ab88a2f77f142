//! The correction operator C = I - W(x) P(x) over the box, bounded entry by entry, and the
//! pose-dependent right inverse P(x) it is built on.

use super::{dot_bound, dot_gamma, GeoPolicy, MeanValue, Policy};
use crate::interval::{sum_up, Outward};
use crate::linalg::FMat;
use crate::robot::{MAXM, MAXN};
use crate::wide::avx2_dispatch;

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
    inverse_update_in(mv, pol, k, mv.a0.n, mv.a0.m)
}

/// `inverse_update` with the robot's n and m given (constants in `correction_in`'s copies).
#[inline(always)]
fn inverse_update_in(mv: &MeanValue, pol: &Policy, k: usize, n: usize, m: usize) -> ([[f64; MAXN]; MAXN], [[f64; MAXN]; MAXM]) {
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
    /// The correction operator C = I - W(x) P(x) bounded over the box (see `correction_in`).
    pub fn correction(mv: &MeanValue, pol: &Policy) -> Option<Correction> = correction_of
}

/// `correction_in` with n and m as constants for cube8 (6 x 8) and the planar robots (3 x 4), as
/// in `enclosure_fixed`.
#[inline(always)]
fn correction_of(mv: &MeanValue, pol: &Policy) -> Option<Correction> {
    match (mv.a0.n, mv.a0.m) {
        (6, 8) => correction_in::<6, 8>(mv, pol),
        (3, 4) => correction_in::<3, 4>(mv, pol),
        _ => correction_in::<0, 0>(mv, pol),
    }
}

/// The correction for a robot of N rows and M cables (0: any, read from the form).
#[inline(always)]
pub(super) fn correction_in<const N: usize, const M: usize>(mv: &MeanValue, pol: &Policy) -> Option<Correction> {
    let n = if N > 0 { N } else { mv.a0.n };
    let m = if M > 0 { M } else { mv.a0.m };
    let g = dot_gamma(m);
    // With tolerances the geometry is a parameter (`geometry`): the centre matrix is the nominal
    // one, and the geometry's terms are added below.
    let a0 = if mv.geo.active { &mv.geo.a0nomf } else { &mv.a0f };
    // Sums of nonnegative float products, bounded by `sum_up` with g = dot_gamma(m) =
    // gamma(2m + 6): more than the roundings of any of their terms (at most 9 in gs, s1, s2 and
    // rd; n + m + 1 <= m + 7 in the second-order sums of the entries).
    let up = |x: f64| sum_up(x, g);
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
        let (dp, gk) = inverse_update_in(mv, pol, k, n, m);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanvalue::testkit::*;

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
                let (bx, lo, hi) = random_box(&p, Width::Random(0.1), &mut seed);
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
}
