//! The inside test: a box of poses is fully inside the WFW if [W] tau = [f] is strongly feasible
//! (the paper's Section IV), proven either in one shot (one interval solve for the whole box) or
//! by Rohn's theorem: all 2^n vertex systems W_y tau = f_y feasible, each one certified.
//!
//! Rohn's convention (the paper's (18) and (20); Fiedler et al. 2006, ch. 2): when y_i = +1, row i
//! of W_y is at the *lower* bounds of [W] and f_y,i at the *upper* bound of [f]. Here vertex bit i
//! set means y_i = +1. The mirrored convention is unsound; `flip_for_testing` exists only so that
//! the soundness tests can show that they catch it.

use crate::certify::{certify_basis, one_shot, roomiest_basis, Basis};
use crate::interval::I;
use crate::lp::{Lp, LpStatus};
use crate::meanvalue::{certify, correction, policy, policy_weighted, MarginLp, MeanValue};
use crate::point::gray;
use crate::robot::{Requirements, MAXM, MAXN};
use crate::tensions::TensionBox;
use crate::wrench::IMat;

/// Relative shrink of the tension bounds in the float LP, so that its solution has room for the
/// interval certificate.
const LP_SHRINK: f64 = 1e-7;

#[derive(Clone, Copy, Debug, Default)]
pub struct InsideOutcome {
    pub proven: bool,
    /// The vertex whose system could not be certified (tried first in the children).
    pub failed_vertex: Option<usize>,
    pub basis: Option<Basis>,
    pub lps: usize,
    /// The mean-value form's correction does not contract over this box (too large for it).
    pub form_unusable: bool,
}

pub fn wrench_box(req: &Requirements) -> [I; MAXN] {
    let mut f = [I::ZERO; MAXN];
    for i in 0..req.f_min.len() {
        f[i] = I::new(req.f_min[i], req.f_max[i]);
    }
    f
}

/// Vertex matrix W_y and vertex wrench f_y of Rohn's theorem.
pub fn vertex_system(a: &IMat, req: &Requirements, y: usize, flip: bool, w: &mut [[f64; MAXM]; MAXN], f: &mut [f64; MAXN]) {
    for i in 0..a.n {
        let plus = ((y >> i) & 1 == 1) != flip;
        f[i] = if (y >> i) & 1 == 1 { req.f_max[i] } else { req.f_min[i] };
        for j in 0..a.m {
            w[i][j] = if plus { a.w[i][j].lo } else { a.w[i][j].hi };
        }
    }
}

pub struct InsideOptions {
    pub one_shot: bool,
    pub flip_for_testing: bool,
}

/// The inside test on one interval matrix with its (inner) tension box.
pub fn inside(a: &IMat, req: &Requirements, tb: &TensionBox, hint_basis: Option<Basis>, hint_vertex: Option<usize>, opt: &InsideOptions) -> InsideOutcome {
    let n = a.n;
    let m = a.m;
    let f = wrench_box(req);
    let mut out = InsideOutcome::default();
    if opt.one_shot {
        let os = one_shot(a, &f, tb, hint_basis);
        out.basis = os.basis;
        if os.proven {
            out.proven = true;
            return out;
        }
    }
    // Shrunk bounds for the LP.
    let mut lp = Lp::new(n, m);
    for j in 0..m {
        let w = tb.hi[j] - tb.lo[j];
        lp.xl[j] = tb.lo[j] + LP_SHRINK * w;
        lp.xu[j] = tb.hi[j] - LP_SHRINK * w;
    }
    let mut wy = [[0.0; MAXM]; MAXN];
    let mut fy = [0.0; MAXN];
    let count = 1usize << n;
    let first = hint_vertex.filter(|&v| v < count);
    let order = first.into_iter().chain((0..count).map(gray).filter(|&y| Some(y) != first));
    for y in order {
        vertex_system(a, req, y, opt.flip_for_testing, &mut wy, &mut fy);
        // Row scaling for the LP's tolerances (the certificate uses the unscaled system).
        for r in 0..n {
            let mx = (0..m).fold(0.0f64, |acc, j| acc.max(wy[r][j].abs()));
            let s = if mx > 0.0 { 1.0 / mx } else { 1.0 };
            for j in 0..m {
                lp.set(r, j, wy[r][j] * s);
            }
            lp.rl[r] = fy[r] * s;
            lp.ru[r] = fy[r] * s;
        }
        out.lps += 1;
        let ok = lp.solve() == LpStatus::Optimal && certify_vertex(&wy, &fy, n, m, lp.x(), tb);
        if !ok {
            out.failed_vertex = Some(y);
            return out;
        }
    }
    out.proven = true;
    out
}

/// Certify one real vertex system from the LP's tensions.
fn certify_vertex(wy: &[[f64; MAXM]; MAXN], fy: &[f64; MAXN], n: usize, m: usize, x: &[f64], tb: &TensionBox) -> bool {
    let Some(basis) = roomiest_basis(wy, n, m, x, tb) else { return false };
    let mut a = IMat::zeros(n, m);
    let mut f = [I::ZERO; MAXN];
    for r in 0..n {
        f[r] = I::point(fy[r]);
        for j in 0..m {
            a.w[r][j] = I::point(wy[r][j]);
        }
    }
    let mut tau = [0.0; MAXM];
    tau[..m].copy_from_slice(&x[..m]);
    certify_basis(&a, &f, tb, &tau, basis)
}

/// Tension levels tried by the mean-value certificate, as fractions of each tension range.
const ALPHAS: [f64; 2] = [0.5, 0.15];

/// The inside test with the mean-value form of W*: first all of [f] at once (an affine tension
/// policy in the pose and the wrench), then vertex by vertex (tensions for that vertex, affine in
/// the pose); every vertex producible at every pose proves the box inside, by convexity of the
/// available wrench set.
pub fn inside_mean_value(mv: &MeanValue, req: &Requirements, tb: &TensionBox, hint_vertex: Option<usize>) -> InsideOutcome {
    let n = mv.a0.n;
    let mut out = InsideOutcome::default();
    let Some(pol) = policy(mv, tb) else {
        out.form_unusable = true;
        return out;
    };
    let cor = correction(mv, &pol);
    out.form_unusable = cor.is_none();
    let mut fc = [0.0; MAXN];
    let mut fr = [0.0; MAXN];
    for i in 0..n {
        fc[i] = 0.5 * (req.f_min[i] + req.f_max[i]);
        fr[i] = (0.5 * (req.f_max[i] - req.f_min[i])).next_up();
    }
    let mut margin: Option<MarginLp> = None;
    let mut proves = |f: &[f64; MAXN], r: &[f64; MAXN]| -> bool {
        let whole_box = r.iter().any(|&x| x > 0.0);
        if let Some(cor) = &cor {
            // The lower tension level and the largest-margin tensions help single wrenches,
            // rarely (measured: under 1 % of successes) the whole wrench box at once.
            let alphas = if whole_box { &ALPHAS[..1] } else { &ALPHAS[..] };
            if alphas.iter().any(|&a| certify(mv, cor, &pol, f, r, tb, &pol.centred(mv, tb, f, a))) {
                return true;
            }
        }
        if whole_box {
            return false;
        }
        // Tensions with the most room, and a policy that loads the cables with room.
        let Some(t) = margin.get_or_insert_with(|| MarginLp::new(mv, tb)).solve(f) else { return false };
        if cor.as_ref().is_some_and(|c| certify(mv, c, &pol, f, r, tb, &t)) {
            return true;
        }
        let mut w = [0.0; MAXM];
        for j in 0..mv.a0.m {
            w[j] = (t[j] - tb.lo[j]).min(tb.hi[j] - t[j]).max(1e-12);
        }
        let Some(p2) = policy_weighted(mv, &w) else { return false };
        correction(mv, &p2).is_some_and(|c2| certify(mv, &c2, &p2, f, r, tb, &t))
    };
    if proves(&fc, &fr) {
        out.proven = true;
        return out;
    }
    let zero = [0.0; MAXN];
    let count = 1usize << n;
    let first = hint_vertex.filter(|&v| v < count);
    let order = first.into_iter().chain((0..count).map(gray).filter(|&y| Some(y) != first));
    let mut fy = [0.0; MAXN];
    for y in order {
        if req.vertex_is_duplicate(y) {
            continue;
        }
        req.wrench_vertex(y, &mut fy);
        out.lps += 1;
        if !proves(&fy, &zero) {
            out.failed_vertex = Some(y);
            return out;
        }
    }
    out.proven = true;
    out
}
