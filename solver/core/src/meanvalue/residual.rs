//! The residual's linear terms and products of two parameters, bounded row by row.

use super::enclosure::NPAR;
use super::{dot_gamma, MeanValue, MidRad};
use crate::interval::{gamma, sum_up};
use crate::robot::{MAXM, MAXN};

/// Bounds, row by row, of the residual's linear and product terms (see `enclose`), with W >= np
/// lanes per parameter loop.
///
/// The bounds are nonnegative: summed in floats and inflated once (`sum_up`, g = h), h covering the
/// rounding of every product and sum on the way (depth below m + np + kx + 8). The dot products
/// inside them carry their own error term (`MidRad`): g |c0| for the constant, err . |x| for the
/// rest. Parameter-major copies of fixed width, for vectorisation.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn residual_bounds<const W: usize>(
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
    let h = gamma(m + np + kx + 8);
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
        acc[r] = sum_up(sum, h);
    }
    acc
}
