//! The residual's linear terms and products of two parameters, bounded row by row.

use super::enclosure::NPAR;
use super::{dot_gamma, MeanValue, MidRad};
use crate::interval::{gamma, sum_up};
use crate::robot::{MAXM, MAXN};

/// The certificate's parameters (the policy's pose and wrench terms dtau_q with radii r_q),
/// parameter-major in W >= np lanes, for vectorisation: built once per enclosure, for
/// `residual_bounds` and `product_image` alike. R >= m rows, one per cable: the robot's m where
/// the certificate has it as a constant (`certify`), for it zeroes the lanes for every vertex:
/// with MAXM rows, and dtau's MAXM columns, the cube8 frame's first 3,000 boxes 1,319 -> 1,279 M
/// instructions, Fig. 8 at eps 0.05 184.0 -> 181.8 M.
pub(super) struct Lanes<const W: usize, const R: usize = MAXM> {
    pub dt: [[f64; W]; R],
    pub adt: [[f64; W]; R],
    pub radv: [f64; W],
    /// sum_q |dtau_q,j| r_q for each cable j (in floats, q in order).
    pub spread: [f64; R],
    pub np: usize,
    /// `dot_gamma(m)`, and the `sum_up` factor h of `product_image`'s sums of nonnegative
    /// products: h covers the rounding of every product and sum on the way (depth below
    /// m + np + kx + 8; `residual_bounds` takes its own).
    pub g: f64,
    pub h: f64,
}

impl<const W: usize, const R: usize> Lanes<W, R> {
    pub const ZERO: Lanes<W, R> = Lanes { dt: [[0.0; W]; R], adt: [[0.0; W]; R], radv: [0.0; W], spread: [0.0; R], np: 0, g: 0.0, h: 0.0 };

    /// Filled in place (the lanes are 1.6 KB: returned by value they were copied on every call).
    #[inline(always)]
    pub fn fill(&mut self, mv: &MeanValue, dtau: &[[f64; R]; NPAR], rad: &[f64; NPAR], np: usize) {
        let m = mv.a0.m;
        (self.np, self.g, self.h) = (np, dot_gamma(m), gamma(m + np + mv.k + 8));
        for q in 0..np {
            for j in 0..m {
                self.dt[j][q] = dtau[q][j];
                self.adt[j][q] = dtau[q][j].abs();
            }
        }
        self.radv[..np].copy_from_slice(&rad[..np]);
        for j in 0..m {
            let mut s = 0.0f64;
            for q in 0..np {
                s += self.adt[j][q] * rad[q];
            }
            self.spread[j] = s;
        }
    }
}

/// Bounds, row by row, of the residual's linear and product terms (see `enclose`).
///
/// The bounds are nonnegative: summed in floats and inflated once (`sum_up`). The dot products
/// inside them carry their own error term (`MidRad`): g |c0| for the constant, err . |x| for the
/// rest. The pose's linear terms are those of `lin` (D_k as the policy's dtv took them: at the
/// nominal geometry with tolerances, see `enclose`), the products' those of the whole [D_k].
///
/// Only the signed dot products (mid . dtau_q) need a lane per parameter q: the error terms are
/// nonnegative, so their sum over the parameters factors exactly, sum_q r_q err . |dtau_q| =
/// err . s with s_j = sum_q r_q |dtau_q,j| (`Lanes::spread`), and over the products likewise
/// sum_k r_k sum_q r_q err_k . |dtau_q| = (sum_k r_k err_k) . s (the frame's inner octant at eps
/// 0.05, its first 10,000 boxes: 7.30 -> 7.17 G instructions, the same boxes).
///
/// Rounding: every nonnegative elementary term (an error entry times |tau_j| or |dtau_q,j|, and
/// radii) is rounded at most np + 1 times (through s and a product), m + 2 (a pose term's dot
/// product with |tau|) or kx + np + 1 (through sum_k r_k err_k and s) before it joins the row's
/// sums, then once per later addition: at most m + kx + 1 into the error sum `a`, np + kx + m
/// after it. So at most 2 (m + np + kx) + 3 roundings: `sum_up` with h = gamma(2 (m + np + kx)
/// + 8) bounds their exact sum.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn residual_bounds<const W: usize, const R: usize, const N: usize, const M: usize>(
    mv: &MeanValue,
    a0: &MidRad,
    lin: &[MidRad; MAXN],
    tau: &[f64; MAXM],
    lanes: &Lanes<W, R>,
    dtv: &[[f64; MAXN]; MAXN],
    fidx: &[usize; NPAR],
    products: bool,
) -> [f64; MAXN] {
    let n = if N > 0 { N } else { mv.a0.n };
    let m = if M > 0 { M } else { mv.a0.m };
    let kx = mv.k;
    let Lanes { dt, radv, spread, np, g, .. } = lanes;
    let (np, g) = (*np, *g);
    let h = gamma(2 * (m + np + kx) + 8);
    let mut acc = [0.0f64; MAXN];
    for r in 0..n {
        // Linear terms, all parameters at once: |e_r [wrench q] - D_q tau~ [pose q] - A0 dtau_q|
        // (the midpoints cancel by the policy's construction).
        let mut s = [0.0f64; W];
        for j in 0..m {
            let am = a0.mid[r][j];
            for q in 0..W {
                s[q] -= am * dt[j][q];
            }
        }
        let mut a = 0.0f64;
        for j in 0..m {
            a += a0.err[r][j] * spread[j];
        }
        for q in 0..kx {
            s[q] += dtv[q][r];
            let mut e = 0.0f64;
            for j in 0..m {
                e += lin[q].err[r][j] * tau[j].abs();
            }
            a += e * radv[q];
        }
        for q in kx..np {
            if fidx[q] == r {
                s[q] += 1.0;
                a += g * radv[q];
            }
        }
        // (Plain loops, not iterator sums: these must inline into the AVX2 copy.)
        let mut sum = a;
        for q in 0..np {
            sum += s[q].abs() * radv[q];
        }
        // Products of pose coordinate k and parameter q: |D_k dtau_q| r_k r_q (unless
        // `product_image` takes them).
        if products {
            let mut err = [0.0f64; MAXM];
            for k in 0..kx {
                let d = &mv.df[k];
                let mut s = [0.0f64; W];
                for j in 0..m {
                    let dm = d.mid[r][j];
                    for q in 0..W {
                        s[q] += dm * dt[j][q];
                    }
                    err[j] += radv[k] * d.err[r][j];
                }
                let mut t = 0.0f64;
                for q in 0..np {
                    t += s[q].abs() * radv[q];
                }
                sum += radv[k] * t;
            }
            for j in 0..m {
                sum += err[j] * spread[j];
            }
        }
        acc[r] = sum_up(sum, h);
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanvalue::testkit::*;

    /// The bound of `residual_bounds` before its error terms were factored: a lane per parameter,
    /// its |signed part| plus its error term, times its radius (the products likewise, per pose
    /// coordinate). Exact arithmetic gives both the same value.
    fn per_parameter<const W: usize>(mv: &MeanValue, tau: &[f64; MAXM], lanes: &Lanes<W>, dtv: &[[f64; MAXN]; MAXN], fidx: &[usize; NPAR]) -> [f64; MAXN] {
        let (n, m, kx, np, g) = (mv.a0.n, mv.a0.m, mv.k, lanes.np, lanes.g);
        let mut acc = [0.0; MAXN];
        for r in 0..n {
            let mut sum = 0.0;
            for q in 0..np {
                let mut s: f64 = -(0..m).map(|j| mv.a0f.mid[r][j] * lanes.dt[j][q]).sum::<f64>();
                let mut a: f64 = (0..m).map(|j| mv.a0f.err[r][j] * lanes.adt[j][q]).sum();
                if q < kx {
                    s += dtv[q][r];
                    a += (0..m).map(|j| mv.df[q].err[r][j] * tau[j].abs()).sum::<f64>();
                } else if fidx[q] == r {
                    s += 1.0;
                    a += g;
                }
                sum += (s.abs() + a) * lanes.radv[q];
            }
            for k in 0..kx {
                let d = &mv.df[k];
                for q in 0..np {
                    let s: f64 = (0..m).map(|j| d.mid[r][j] * lanes.dt[j][q]).sum();
                    let a: f64 = (0..m).map(|j| d.err[r][j] * lanes.adt[j][q]).sum();
                    sum += lanes.radv[k] * (s.abs() + a) * lanes.radv[q];
                }
            }
            acc[r] = sum;
        }
        acc
    }

    /// The factored bound against the per-parameter one on cube8 and planar boxes with random
    /// parameter responses: at least it (up to rounding, which the factored one's inflation
    /// covers) and not looser than rounding. Dropping a term (an error term, the pose's linear
    /// one, a wrench's unit, the products' errors) or a radius would fail here.
    #[test]
    fn factored_bound_is_the_per_parameter_bound() {
        let mut seed = 17u64;
        let mut compared = 0;
        for p in [cube8(0.3, 0.0), cube8(0.2, 0.0), planar(0.2, -0.2, 0.0)] {
            let (n, m) = (p.robot.n(), p.robot.m());
            for _ in 0..60 {
                let (bx, _, _) = random_box(&p, Width::Random(0.1), &mut seed);
                let Some((_, mv, _, _)) = policy_on(&p, &bx) else { continue };
                let kx = mv.k;
                let mut tau = [0.0; MAXM];
                for t in tau.iter_mut().take(m) {
                    *t = 10.0 + 90.0 * rnd(&mut seed);
                }
                let mut dtv = [[0.0; MAXN]; MAXN];
                for row in dtv.iter_mut().take(kx) {
                    for x in row.iter_mut().take(n) {
                        *x = 50.0 * (rnd(&mut seed) - 0.5);
                    }
                }
                // kx pose parameters, then wrench components on random rows.
                let np = kx + 1 + (rnd(&mut seed) * (NPAR - kx - 1) as f64) as usize;
                let (mut dtau, mut rad, mut fidx) = ([[0.0; MAXM]; NPAR], [0.0; NPAR], [0usize; NPAR]);
                for q in 0..np {
                    for j in 0..m {
                        dtau[q][j] = 20.0 * (rnd(&mut seed) - 0.5);
                    }
                    rad[q] = if q < kx { mv.r[q] } else { 5.0 * rnd(&mut seed) };
                    fidx[q] = (rnd(&mut seed) * n as f64) as usize;
                }
                let mut lanes = Lanes::<NPAR>::ZERO;
                lanes.fill(&mv, &dtau, &rad, np);
                let got = residual_bounds::<NPAR, MAXM, 0, 0>(&mv, &mv.a0f, &mv.df, &tau, &lanes, &dtv, &fidx, true);
                let want = per_parameter(&mv, &tau, &lanes, &dtv, &fidx);
                for r in 0..n {
                    assert!(got[r] >= want[r] * (1.0 - 1e-13), "row {r}: {} below the per-parameter bound {}", got[r], want[r]);
                    assert!(got[r] <= want[r] * (1.0 + 1e-12) + 1e-290, "row {r}: {} looser than {}", got[r], want[r]);
                    compared += 1;
                }
            }
        }
        assert!(compared > 500, "only {compared} rows compared");
    }
}
