//! Tension boxes for the two forms of the wrench matrix (the paper's Section VII).
//!
//! With W* = W diag(rho) and tau = rho tau*, a pose box is inside if [W*] tau* = [f] is strongly
//! feasible with tau*_i in [tau_min_i / rho_lo_i, tau_max_i / rho_hi_i] (rounded inward: a smaller
//! box is harder to satisfy, so rounding inward is the safe side), and outside if no tau* in
//! [tau_min_i / rho_hi_i, tau_max_i / rho_lo_i] (rounded outward) works.

use crate::interval::I;
use crate::robot::{Requirements, MAXM};
use crate::wrench::IMat;

#[derive(Clone, Copy, Debug)]
pub struct TensionBox {
    pub m: usize,
    pub lo: [f64; MAXM],
    pub hi: [f64; MAXM],
}

impl TensionBox {
    pub fn plain(req: &Requirements) -> TensionBox {
        let m = req.tau_min.len();
        let mut t = TensionBox { m, lo: [0.0; MAXM], hi: [0.0; MAXM] };
        t.lo[..m].copy_from_slice(&req.tau_min);
        t.hi[..m].copy_from_slice(&req.tau_max);
        t
    }

    /// Inner box for the inside test with [W*]; None when rho may vanish or the box is empty
    /// (the paper's condition (33)).
    pub fn star_inside(req: &Requirements, w: &IMat) -> Option<TensionBox> {
        let m = w.m;
        let mut t = TensionBox { m, lo: [0.0; MAXM], hi: [0.0; MAXM] };
        for j in 0..m {
            let r = w.rho[j];
            if !(r.lo > 0.0) {
                return None;
            }
            t.lo[j] = (I::point(req.tau_min[j]) / I::point(r.lo)).hi;
            t.hi[j] = (I::point(req.tau_max[j]) / I::point(r.hi)).lo;
            if !(t.lo[j] < t.hi[j]) {
                return None;
            }
        }
        Some(t)
    }

    /// Outer box for the outside test with [W*] (upper bound infinite where rho may vanish).
    pub fn star_outside(req: &Requirements, w: &IMat) -> TensionBox {
        let m = w.m;
        let mut t = TensionBox { m, lo: [0.0; MAXM], hi: [0.0; MAXM] };
        for j in 0..m {
            let r = w.rho[j];
            t.lo[j] = (I::point(req.tau_min[j]) / I::point(r.hi)).lo.max(0.0);
            t.hi[j] = if r.lo > 0.0 { (I::point(req.tau_max[j]) / I::point(r.lo)).hi } else { f64::INFINITY };
        }
        t
    }
}
