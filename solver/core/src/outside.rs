//! The outside test: a box of poses is fully outside the WFW if some vertex f_y of [f] is
//! produced by no W in [W] and no tau in the (outer) tension box (the paper's (26) and (34)).
//!
//! Proof: a direction g in wrench space with  sup_f in [f] g.f  >  sup { g.(W tau) },  i.e.
//!     sum_i max(g_i f_lo_i, g_i f_hi_i)  >  S(g) = sum_j max(l_j s_j, u_j s_j),
//!     s_j = sum_i max(g_i W_lo_ij, g_i W_hi_ij),
//! valid because tau >= 0 makes g.(W tau) <= sum_j tau_j s_j. The left side is rounded down and
//! S(g) up, so the float evaluation of the check is itself a proof. A g that proves a box proves
//! every sub-box (their [W] are narrower), so children try their parent's g first.
//!
//! Candidates for g come from the Farkas multipliers of infeasible float LPs: the point test at
//! the box midpoint, or the Oettli-Prager LP  W_lo tau <= f_y <= W_hi tau, tau in [l, u], whose
//! feasibility is exactly "[W] tau = f_y has a solution" (rows of [W] vary independently).

use crate::interval::{Outward, I};
use crate::lp::{Lp, LpStatus};
use crate::robot::{Requirements, MAXN};
use crate::tensions::TensionBox;
use crate::wrench::IMat;

/// True when g proves that no W in [a] and no tau in tb produce any... of the wrench box's
/// vertices maximising g.f: the box is then fully outside.
pub fn proves_outside(g: &[f64; MAXN], a: &IMat, tb: &TensionBox, req: &Requirements) -> bool {
    let n = a.n;
    let m = a.m;
    if g[..n].iter().all(|&x| x == 0.0) || g[..n].iter().any(|x| !x.is_finite()) {
        return false;
    }
    // Left: support of [f] in direction g, rounded down. Products of two floats: `I::times` is
    // the interval product of the two points, bit for bit, without its min and max of four
    // (Fig. 7's map: proves_outside 8.4 -> 7.1 M instructions).
    let mut left = I::ZERO;
    for i in 0..n {
        let a1 = I::times(g[i], req.f_min[i]);
        let a2 = I::times(g[i], req.f_max[i]);
        left = left + if a1.lo > a2.lo { a1 } else { a2 };
    }
    // Right: S(g) rounded up.
    let mut right = 0.0f64;
    for j in 0..m {
        let mut s = 0.0f64;
        for i in 0..n {
            let w = a.w[i][j];
            let p1 = I::times(g[i], w.lo).hi;
            let p2 = I::times(g[i], w.hi).hi;
            s = (s + p1.max(p2)).up();
        }
        let term = if s > 0.0 {
            if tb.hi[j].is_finite() {
                I::times(tb.hi[j], s).hi
            } else {
                return false;
            }
        } else if s < 0.0 {
            I::times(tb.lo[j], s).hi
        } else {
            0.0
        };
        right = (right + term).up();
    }
    left.lo > right
}

/// The vertex of [f] that maximises g.f (the one g proves unreachable).
pub fn vertex_for(g: &[f64; MAXN], req: &Requirements) -> usize {
    let mut y = 0;
    for i in 0..req.f_min.len() {
        if g[i] > 0.0 {
            y |= 1 << i;
        }
    }
    y
}

/// Oettli-Prager LP for vertex f_y; when infeasible, the Farkas candidates it suggests that pass
/// the check. Returns (proof, lps solved).
pub fn op_lp_proof(a: &IMat, tb: &TensionBox, req: &Requirements, y: usize) -> (Option<[f64; MAXN]>, usize) {
    let n = a.n;
    let m = a.m;
    let mut lp = Lp::new(2 * n, m);
    let mut scale = [1.0; MAXN];
    for i in 0..n {
        let mx = (0..m).fold(0.0f64, |acc, j| acc.max(a.w[i][j].mag()));
        scale[i] = if mx > 0.0 { 1.0 / mx } else { 1.0 };
        let v = if (y >> i) & 1 == 1 { req.f_max[i] } else { req.f_min[i] };
        for j in 0..m {
            lp.set(i, j, a.w[i][j].lo * scale[i]);
            lp.set(n + i, j, a.w[i][j].hi * scale[i]);
        }
        lp.rl[i] = f64::NEG_INFINITY;
        lp.ru[i] = v * scale[i];
        lp.rl[n + i] = v * scale[i];
        lp.ru[n + i] = f64::INFINITY;
    }
    lp.xl[..m].copy_from_slice(&tb.lo[..m]);
    lp.xu[..m].copy_from_slice(&tb.hi[..m]);
    if lp.solve() != LpStatus::Infeasible {
        return (None, 1);
    }
    // The phase-1 multipliers are y = c_B B^-1 with cost +1 on a basic above its upper bound and
    // -1 below its lower one (`Lp::y`), so y_r < 0 where row r wants a larger upper bound and
    // y_r > 0 where it wants a smaller lower one. Row i (A_lo tau <= f_i) wanting more room
    // means f_i is below the wrenches the tensions reach, a proof direction with g_i < 0; row
    // n + i (A_hi tau >= f_i) likewise means f_i above them, g_i > 0. Both have the sign of
    // their multiplier: g_i = y_i + y_(n+i), on the unscaled rows. (`proves_outside` checks the
    // candidate; a candidate that fails only leaves the box undecided.)
    let mut g = [0.0; MAXN];
    for i in 0..n {
        g[i] = (lp.y[i] + lp.y[n + i]) * scale[i];
    }
    (proves_outside(&g, a, tb, req).then_some(g), 1)
}

/// Candidate from an infeasible equality LP at a point (rows scaled by `scale`): the phase-1
/// multipliers, in both signs, mapped back to unscaled rows.
pub fn point_candidates(y: &[f64], scale: &[f64; MAXN], n: usize) -> [[f64; MAXN]; 2] {
    let mut g = [[0.0; MAXN]; 2];
    for i in 0..n {
        g[0][i] = y[i] * scale[i];
        g[1][i] = -y[i] * scale[i];
    }
    g
}
