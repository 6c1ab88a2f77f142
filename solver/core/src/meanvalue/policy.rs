//! The policy: the weighted right inverse of the centre matrix through which tensions follow a
//! change of the wrench or of the matrix.

use super::MeanValue;
use crate::interval::sum_of;
use crate::linalg::{invert, FMat};
use crate::robot::{MAXM, MAXN};
use crate::tensions::TensionBox;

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
    #[inline(always)]
    pub(super) fn apply<const L: usize>(&self, m: usize, n: usize, v: &[f64; MAXN], out: &mut [f64; L]) {
        for j in 0..m {
            out[j] += sum_of(n, |c| self.p[j][c] * v[c]);
        }
    }
}
