//! Tensions for the certificate that leave room where the geometry moves them (a float guide: no
//! verdict rests on it, the certificate checks whatever it proposes).
//!
//! The largest-margin tensions (`margin::MarginLp`) give every cable room in proportion to its
//! range, but with tolerances the certificate's tensions spread by lin_j + lin_geo_j around tau~
//! (the pose's and the geometry's first-order terms, `enclose`), and lin_geo_j = sum_i u[j][i]
//! tau~_i is linear in tau~. So: maximise t subject to A0 tau~ = f and
//!     lo_j + t s_j + sum_i u[j][i] tau~_i <= tau~_j <= hi_j - t s_j - sum_i u[j][i] tau~_i,
//! s_j the pose's spread at the first tensions (kept constant: it is |P D tau~|, not linear) plus
//! what the certificate added beyond the first-order terms there (from its enclosure `half`), and
//! t >= 1 means the first tensions' spreads fit in the tension box. Measured on cube8 s = 0.3 with
//! +-1 mm: the boxes left undecided at the resolution are the ones where a cable near its lower
//! bound carries a large geometry spread (see the report of issue 17).

use crate::lp::{Lp, LpStatus};
use crate::meanvalue::{GeoPolicy, MeanValue, Policy};
use crate::robot::{MAXM, MAXN};
use crate::tensions::TensionBox;

/// Tensions for wrench f as above, from the first tensions `t1` and, when known, the half-widths
/// of their tension enclosure; None when the LP gives no answer or no positive t.
pub fn robust_tensions(
    mv: &MeanValue,
    pol: &Policy,
    gp: &GeoPolicy,
    tb: &TensionBox,
    f: &[f64; MAXN],
    t1: &[f64; MAXM],
    half: Option<&[f64; MAXM]>,
) -> Option<[f64; MAXM]> {
    let (n, m) = (mv.a0.n, mv.a0.m);
    // s_j = sum_k r_k |P (mid D_k) t1|_j: the pose's first-order spread (`enclose`'s lin).
    let mut s = [0.0f64; MAXM];
    // (D_k as `enclose` takes it for these terms: at the nominal geometry.)
    let dlin = &mv.geo.dnom;
    for k in 0..mv.k {
        let mut dtv = [0.0f64; MAXN];
        for (r, x) in dtv.iter_mut().enumerate().take(n) {
            *x = -(0..m).map(|j| dlin[k].mid[r][j] * t1[j]).sum::<f64>();
        }
        for j in 0..m {
            s[j] += mv.r[k] * (0..n).map(|c| pol.p[j][c] * dtv[c]).sum::<f64>().abs();
        }
    }
    if let Some(half) = half {
        let lin_geo = gp.lin_geo(m, t1);
        for j in 0..m {
            s[j] = s[j].max(half[j] - lin_geo[j]);
        }
    }
    // Columns: tau (m), t. Rows: A0 tau = f (n), then the lower and upper rows of each cable.
    let a = if mv.geo.active { &mv.geo.a0nomf.mid } else { &mv.a0f.mid };
    let mut lp = Lp::new(n + 2 * m, m + 1);
    for r in 0..n {
        for j in 0..m {
            lp.set(r, j, a[r][j]);
        }
        lp.rl[r] = f[r];
        lp.ru[r] = f[r];
    }
    for j in 0..m {
        let (lo, hi) = (n + j, n + m + j);
        for i in 0..m {
            lp.set(lo, i, -gp.u[j][i]);
            lp.set(hi, i, gp.u[j][i]);
        }
        lp.set(lo, j, 1.0 - gp.u[j][j]);
        lp.set(hi, j, 1.0 + gp.u[j][j]);
        lp.set(lo, m, -s[j]);
        lp.set(hi, m, s[j]);
        lp.rl[lo] = tb.lo[j];
        lp.ru[lo] = f64::INFINITY;
        lp.rl[hi] = f64::NEG_INFINITY;
        lp.ru[hi] = tb.hi[j];
        lp.xl[j] = tb.lo[j];
        lp.xu[j] = tb.hi[j];
    }
    lp.xl[m] = 0.0;
    lp.xu[m] = 1e6;
    lp.c[m] = -1.0;
    if lp.solve() != LpStatus::Optimal || !(lp.x()[m] > 0.0) {
        return None;
    }
    let mut tau = [0.0; MAXM];
    tau[..m].copy_from_slice(&lp.x()[..m]);
    Some(tau)
}
