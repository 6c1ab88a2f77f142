//! The residual's linear terms and products of two parameters, bounded row by row.

use super::enclosure::NPAR;
use super::{dot_gamma, MeanValue, MidRad};
use crate::interval::{gamma, sum_up};
use crate::robot::{MAXM, MAXN};

/// The certificate's parameters (the policy's pose and wrench terms dtau_q with radii r_q),
/// parameter-major in W >= np lanes, for vectorisation: built once per enclosure, for
/// `residual_bounds` and `product_image` alike.
pub(super) struct Lanes<const W: usize> {
    pub dt: [[f64; W]; MAXM],
    pub adt: [[f64; W]; MAXM],
    pub radv: [f64; W],
    pub np: usize,
    /// `dot_gamma(m)`, and the `sum_up` factor h of the sums of nonnegative products: h covers
    /// the rounding of every product and sum on the way (depth below m + np + kx + 8).
    pub g: f64,
    pub h: f64,
}

impl<const W: usize> Lanes<W> {
    pub const ZERO: Lanes<W> = Lanes { dt: [[0.0; W]; MAXM], adt: [[0.0; W]; MAXM], radv: [0.0; W], np: 0, g: 0.0, h: 0.0 };

    /// Filled in place (the lanes are 1.6 KB: returned by value they were copied on every call).
    #[inline(always)]
    pub fn fill(&mut self, mv: &MeanValue, dtau: &[[f64; MAXM]; NPAR], rad: &[f64; NPAR], np: usize) {
        let m = mv.a0.m;
        (self.np, self.g, self.h) = (np, dot_gamma(m), gamma(m + np + mv.k + 8));
        for q in 0..np {
            for j in 0..m {
                self.dt[j][q] = dtau[q][j];
                self.adt[j][q] = dtau[q][j].abs();
            }
        }
        self.radv[..np].copy_from_slice(&rad[..np]);
    }
}

/// Bounds, row by row, of the residual's linear and product terms (see `enclose`).
///
/// The bounds are nonnegative: summed in floats and inflated once (`sum_up` with `Lanes::h`).
/// The dot products inside them carry their own error term (`MidRad`): g |c0| for the constant,
/// err . |x| for the rest. The pose's linear terms are those of `lin` (D_k as the policy's dtv
/// took them: at the nominal geometry with tolerances, see `enclose`), the products'
/// those of the whole [D_k].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn residual_bounds<const W: usize>(
    mv: &MeanValue,
    a0: &MidRad,
    lin: &[MidRad; MAXN],
    tau: &[f64; MAXM],
    lanes: &Lanes<W>,
    dtv: &[[f64; MAXN]; MAXN],
    fidx: &[usize; NPAR],
    products: bool,
) -> [f64; MAXN] {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let kx = mv.k;
    let Lanes { dt, adt, radv, np, g, h } = lanes;
    let (np, g, h) = (*np, *g, *h);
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
                a[q] += lin[q].err[r][j] * tau[j].abs();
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
            sum += radv[k] * t;
        }
        acc[r] = sum_up(sum, h);
    }
    acc
}
