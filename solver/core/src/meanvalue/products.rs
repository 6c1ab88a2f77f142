//! With tolerances: the residual's products of a pose move and a parameter, bounded in the rows
//! and through the policy in the tensions.

use super::residual::Lanes;
use super::{dot_bound, MeanValue, Policy};
use crate::interval::sum_up;
use crate::robot::{MAXM, MAXN};

/// The products of pose coordinate k and parameter q in the residual, -sum_k sum_q dx_k p_q D_k
/// dtau_q, bounded row by row (|D_k dtau_q| r_k r_q, as `residual_bounds` does) and through the
/// policy: |P_j . D_k dtau_q| for every D_k in [D_k] is at most |fl(P_j . y)| + |P_j| . (g |y| +
/// err . |dtau_q|) (y = mid(D_k) dtau_q in floats, within err . |dtau_q| of D_k dtau_q, `MidRad`)
/// up to `dot_bound`'s factor; the sums over k and q of nonnegative terms are inflated once, as
/// in `residual_bounds`. (cube8 s = 0.3 with +-1 mm: the image is about half of |P| times the rows.)
#[inline(always)]
pub(super) fn product_image<const W: usize, const R: usize>(mv: &MeanValue, pol: &Policy, lanes: &Lanes<W, R>) -> ([f64; MAXN], [f64; MAXM]) {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let kx = mv.k;
    let Lanes { dt, adt, radv, np, g, h, .. } = lanes;
    let (np, g, h) = (*np, *g, *h);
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
            rows[r] += radv[k] * t;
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
            image[j] += radv[k] * t;
        }
    }
    for x in rows.iter_mut().take(n) {
        *x = sum_up(*x, h);
    }
    for x in image.iter_mut().take(m) {
        *x = sum_up(*x, h);
    }
    (rows, image)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanvalue::enclosure::NPAR;
    use crate::meanvalue::testkit::*;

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
                let (bx, lo, hi) = random_box(&p, Width::Fraction(0.05), &mut seed);
                let Some((_, mv, tb, pol)) = policy_on(&p, &bx) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let (fc, fr) = wrench_of_trial(&p, trial, &mut seed);
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &fc, &fr, &tau0, None) else { continue };
                let mut rad = [0.0; NPAR];
                for q in 0..enc.np {
                    rad[q] = if q < mv.k { mv.r[q] } else { fr[enc.fidx[q]] };
                }
                let mut lanes = Lanes::<NPAR>::ZERO;
                lanes.fill(&mv, &enc.dtau, &rad, enc.np);
                let (rows, image) = product_image(&mv, &pol, &lanes);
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
}
