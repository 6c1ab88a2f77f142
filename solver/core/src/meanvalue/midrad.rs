//! Interval matrices as floats (midpoints and error radii) and the bound of a dot product with
//! them: the error model every float bound of the certificate is built on.

use crate::interval::{gamma, sum_up, Outward, I};
use crate::robot::{MAXM, MAXN};
use crate::wrench::IMat;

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
    gamma(2 * m + 6)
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
    pub(super) fn set(&mut self, r: usize, j: usize, x: I, m: usize) {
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
    sum_up(s.abs() + a + g * c0.abs(), g)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
