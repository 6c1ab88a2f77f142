//! The inside test: a box of poses is fully inside the WFW if [W] tau = [f] is strongly feasible
//! (the paper's Section IV), proven either in one shot (one interval solve for the whole box) or
//! by Rohn's theorem: all 2^n vertex systems W_y tau = f_y feasible, each one certified.
//!
//! Rohn's convention (the paper's (18) and (20); Fiedler et al. 2006, ch. 2): when y_i = +1, row i
//! of W_y is at the *lower* bounds of [W] and f_y,i at the *upper* bound of [f]. Here vertex bit i
//! set means y_i = +1. The mirrored convention is unsound; `flip_for_testing` exists only so that
//! the soundness tests can show that they catch it.

use std::cell::RefCell;

use crate::certify::{certify_basis, one_shot, roomiest_basis, Basis};
use crate::interval::{Outward, I};
use crate::lp::{Lp, LpStatus};
use crate::margin::{Guide, MarginLp, ALPHA};
use crate::meanvalue::{certify, correction, enclose, policy_weighted, robust_tensions, Correction, MeanValue, Policy};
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

/// The inside test with the mean-value form of W*: first all of [f] at once (an affine tension
/// policy in the pose and the wrench), then the hardest vertices one by one (tensions for that
/// vertex, affine in the pose), then parts of [f] at once, then the vertices no certified part
/// covers. Every vertex producible at every pose proves the box inside, by convexity of the
/// available wrench set.
///
/// `splittable`: the box can still be split (see `MANY_VERTICES`).
pub fn inside_mean_value(mv: &MeanValue, req: &Requirements, tb: &TensionBox, guide: &Guide, hint_vertex: Option<usize>, splittable: bool) -> InsideOutcome {
    let n = mv.a0.n;
    let mut out = InsideOutcome::default();
    let pol = &guide.pol;
    let cor = correction(mv, pol);
    out.form_unusable = cor.is_none();
    let margin: MarginCell = RefCell::new(None);
    // The kind of tensions and policy that proved the last vertex is tried first on the next one:
    // the same kind usually works for all vertices of a box. Which kinds are tried does not
    // depend on the order (a vertex is proven if any of them proves it), only what they cost
    // (cube8's total-orientation map at eps 0.1: 432 k single-wrench certificates -> 283 k with
    // the largest-margin tensions first after they worked; the frame's inner octant x, y, z <= 0
    // at eps 0.05: 1,386,002 -> 1,014,750 certificates with the reused weighted policy first after
    // it worked, the same boxes; its first 10,000 boxes 8.51 -> 7.44 G instructions).
    let mut last = Kind::Centred;
    // Likewise the last weighted policy that proved a vertex, with its correction (the dear part):
    // the next vertices, and the parts of [f] (`cover`), try it with their own largest-margin
    // tensions before making their own (the inner octant, its first 30,000 part tests: 98 % of
    // those tries succeed, 18.71 -> 17.15 G instructions).
    let weighted: WeightedCell = RefCell::new(None);
    let mut proves = |f: &[f64; MAXN], r: &[f64; MAXN]| -> bool {
        let centred = || cor.as_ref().is_some_and(|cor| certify(mv, cor, pol, f, r, tb, &pol.centred(mv, tb, f, ALPHA)));
        // The largest-margin tensions help single wrenches, rarely (measured: under 1 % of
        // successes) the whole wrench box at once.
        if r.iter().any(|&x| x > 0.0) {
            return centred();
        }
        // The centred tensions need no LP: first when they proved the last vertex.
        if last == Kind::Centred && centred() {
            return true;
        }
        // Tensions with the most room, and a policy that loads the cables with room.
        let Some(t) = margin.borrow_mut().get_or_insert_with(|| MarginLp::new(mv, tb)).as_mut().and_then(|lp| lp.solve(f)) else { return false };
        let order = match last {
            Kind::Weighted => [Kind::Weighted, Kind::Margin, Kind::Centred],
            _ => [Kind::Margin, Kind::Weighted, Kind::Centred],
        };
        for kind in order {
            let ok = match kind {
                Kind::Centred => last != Kind::Centred && centred(),
                Kind::Margin => cor.as_ref().is_some_and(|c| certify(mv, c, pol, f, r, tb, &t)),
                Kind::Weighted => weighted.borrow().as_ref().is_some_and(|(p2, c2)| certify(mv, c2, p2, f, r, tb, &t)),
            };
            if ok {
                last = kind;
                return true;
            }
        }
        let mut w = [0.0; MAXM];
        for j in 0..mv.a0.m {
            w[j] = (t[j] - tb.lo[j]).min(tb.hi[j] - t[j]).max(1e-12);
        }
        let Some(p2) = policy_weighted(mv, &w) else { return false };
        let Some(c2) = correction(mv, &p2) else { return false };
        let ok = certify(mv, &c2, &p2, f, r, tb, &t);
        if ok {
            *weighted.borrow_mut() = Some((p2, c2));
            last = Kind::Weighted;
            return true;
        }
        // With tolerances, last: tensions with room where the geometry moves them (`robust`); only
        // in boxes at the resolution, where splitting cannot help (elsewhere the LPs cost more
        // than the splits they save: cube8 s = 0.3 with +-1 mm, first 3,000 boxes, LPs 33 % of
        // the instructions).
        if splittable {
            return false;
        }
        let half = |c: &Correction, p: &Policy, t: &[f64; MAXM]| {
            enclose(mv, c, p, f, r, t, None).map(|enc| {
                let mut h = [0.0; MAXM];
                for j in 0..mv.a0.m {
                    h[j] = enc.tension[j].rad();
                }
                h
            })
        };
        if let Some((gp, cor)) = cor.as_ref().and_then(|c| c.geo.as_deref().map(|g| (g, c))) {
            if robust_tensions(mv, pol, gp, tb, f, &t, half(cor, pol, &t).as_ref()).is_some_and(|t2| certify(mv, cor, pol, f, r, tb, &t2)) {
                return true;
            }
        }
        // Then the policy weighted by their room, with tensions robust for it in turn.
        let Some(gp) = c2.geo.as_deref() else { return false };
        let Some(t2) = robust_tensions(mv, &p2, gp, tb, f, &t, half(&c2, &p2, &t).as_ref()) else { return false };
        if certify(mv, &c2, &p2, f, r, tb, &t2) {
            return true;
        }
        for j in 0..mv.a0.m {
            w[j] = (t2[j] - tb.lo[j]).min(tb.hi[j] - t2[j]).max(1e-12);
        }
        let Some(p3) = policy_weighted(mv, &w) else { return false };
        let Some(c3) = correction(mv, &p3) else { return false };
        let Some(t3) = c3.geo.as_deref().and_then(|gp| robust_tensions(mv, &p3, gp, tb, f, &t2, half(&c3, &p3, &t2).as_ref())) else { return false };
        let ok = certify(mv, &c3, &p3, f, r, tb, &t3);
        if ok {
            *weighted.borrow_mut() = Some((p3, c3));
            last = Kind::Weighted;
        }
        ok
    };
    let whole = WrenchBox::whole(req);
    let (fc, fr) = whole.centre_radius();
    if proves(&fc, &fr) {
        out.proven = true;
        return out;
    }
    let zero = [0.0; MAXN];
    let count = 1usize << n;
    let mut fy = [0.0; MAXN];
    let mut vertex = |y: usize, out: &mut InsideOutcome| -> bool {
        req.wrench_vertex(y, &mut fy);
        out.lps += 1;
        let ok = proves(&fy, &zero);
        if !ok {
            out.failed_vertex = Some(y);
        }
        ok
    };
    // Vertices hardest first (the parent's failed one, then least room for the centred tensions
    // at the box centre): a box that fails usually fails there, and early.
    let first = hint_vertex.filter(|&v| v < count && !req.vertex_is_duplicate(v));
    let mut order: Vec<(f64, usize)> = (0..count).filter(|&y| !req.vertex_is_duplicate(y) && Some(y) != first).map(|y| (guide.room[y], y)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut order = first.into_iter().chain(order.into_iter().map(|(_, y)| y));
    let mut covered = 0u64;
    for y in order.by_ref().take(2) {
        if !vertex(y, &mut out) {
            return out;
        }
        covered |= 1 << y;
    }
    // With many vertices, certifying them one by one is dear: parts of [f] are worth trying with
    // the largest-margin tensions at their centres too (cube8's total-orientation map at eps 0.1,
    // first 5,048 boxes: 4.17 -> 3.25 G instructions; planar hp -0.1 +8 %). They are tried in
    // boxes that can still be split too: splitting instead a box that the whole-box certificate
    // missed only through its pose terms cost far more boxes than it saved (spatial-8 at +-0.1 rad
    // verified fresh at 0.003125 m / 0.0125 rad: more than 1.5 M boxes, unknown -> 10,247, true;
    // cube8's frame map at eps 0.05: 500,234 -> 196,727 box tests; cube8 s = 0.3: 6,543 -> 4,459).
    let many = req.distinct_vertex_count() > MANY_VERTICES;
    // Then parts of [f] at once, halving the component that spreads the tensions most, and the
    // vertices no certified part covers (each part's corners that are corners of [f]).
    covered |= cover(mv, pol, tb, cor.as_ref(), req, &whole, many.then_some((&margin, &weighted)));
    for y in order {
        if (covered >> y) & 1 == 0 && !vertex(y, &mut out) {
            return out;
        }
    }
    out.proven = true;
    out
}

/// The box's margin LP, built when first needed (Some(None): its centre matrix has none).
type MarginCell = RefCell<Option<Option<MarginLp>>>;
/// The last weighted policy that proved a vertex, with its correction.
type WeightedCell = RefCell<Option<(Policy, Correction)>>;

/// The tensions and policy that proved a vertex: centred tensions, largest-margin ones, or those
/// with the last weighted policy (see `inside_mean_value`).
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Centred,
    Margin,
    Weighted,
}

/// Above this many vertices of [f], certifying them one by one is dear (see their use).
pub const MANY_VERTICES: usize = 16;

/// Certificate attempts spent on parts of [f] before the remaining vertices go one by one.
const SPLIT_BUDGET: usize = 8;

/// A part of the wrench box [f] from bisections, with which of its bounds are bounds of [f].
#[derive(Clone, Copy)]
struct WrenchBox {
    lo: [f64; MAXN],
    hi: [f64; MAXN],
    /// Bit i: lo_i = f_min,i (resp. hi_i = f_max,i).
    at_min: u32,
    at_max: u32,
    n: usize,
}

impl WrenchBox {
    fn whole(req: &Requirements) -> WrenchBox {
        let n = req.f_min.len();
        let mut b = WrenchBox { lo: [0.0; MAXN], hi: [0.0; MAXN], at_min: (1 << n) - 1, at_max: (1 << n) - 1, n };
        b.lo[..n].copy_from_slice(&req.f_min);
        b.hi[..n].copy_from_slice(&req.f_max);
        b
    }
    /// Centre and radius with c +- r enclosing [lo, hi] (radius rounded up from both ends).
    fn centre_radius(&self) -> ([f64; MAXN], [f64; MAXN]) {
        let mut c = [0.0; MAXN];
        let mut r = [0.0; MAXN];
        for i in 0..self.n {
            c[i] = 0.5 * (self.lo[i] + self.hi[i]);
            r[i] = (self.hi[i] - c[i]).up().max((c[i] - self.lo[i]).up()).max(0.0);
        }
        (c, r)
    }
    fn halves(&self, i: usize) -> (WrenchBox, WrenchBox) {
        let t = 0.5 * (self.lo[i] + self.hi[i]);
        let (mut a, mut b) = (*self, *self);
        a.hi[i] = t;
        a.at_max &= !(1 << i);
        b.lo[i] = t;
        b.at_min &= !(1 << i);
        (a, b)
    }
    /// The vertices of [f] that are corners of this part.
    fn vertex_mask(&self, count: usize) -> u64 {
        (0..count.min(64))
            .filter(|&y| (0..self.n).all(|i| if (y >> i) & 1 == 1 { (self.at_max >> i) & 1 == 1 } else { (self.at_min >> i) & 1 == 1 }))
            .fold(0, |m, y| m | 1 << y)
    }
}

/// Certify parts of [f] depth first (each half of a failed part in turn, within `SPLIT_BUDGET`
/// attempts); the mask of the vertices of [f] covered by certified parts. Given `extra` (the
/// margin LP and the last weighted policy), a part is tried with the largest-margin tensions at
/// its centre, with the fixed policy and then the weighted one, before the centred tensions.
///
/// That order: the centred tensions prove few parts there (the frame's inner octant at eps 0.05:
/// 1,704 of 132,929), and the LP is solved for most parts anyway (983,006 certificates against
/// 1,014,750 centred first, the same boxes). The weighted policy: 509,389 certificates, 700,061
/// -> 276,818 single vertices, its first 10,000 boxes 7.17 -> 5.05 G instructions; the octant
/// 38,494 -> 38,495 box tests, the whole frame 196,727 -> 196,715, the same map (a part the
/// weighted policy proves spares its vertices, and what they would have tried, the later ones).
#[allow(clippy::too_many_arguments)]
fn cover(
    mv: &MeanValue,
    pol: &Policy,
    tb: &TensionBox,
    cor: Option<&Correction>,
    req: &Requirements,
    whole: &WrenchBox,
    extra: Option<(&MarginCell, &WeightedCell)>,
) -> u64 {
    let Some(cor) = cor else { return 0 };
    let count = req.vertex_count();
    let m = mv.a0.m;
    // Tension spread per unit of wrench component i, relative to each cable's room.
    let spread = |i: usize| (0..m).map(|j| pol.p[j][i].abs() / (tb.hi[j] - tb.lo[j])).sum::<f64>();
    let mut stack = vec![*whole];
    let mut covered = 0u64;
    let mut spent = 0;
    while let Some(b) = stack.pop() {
        let (_, r) = b.centre_radius();
        let Some(i) = (0..b.n).filter(|&i| r[i] > 0.0).max_by(|&a, &c| (r[a] * spread(a)).total_cmp(&(r[c] * spread(c)))) else { continue };
        let (lo, hi) = b.halves(i);
        for h in [hi, lo] {
            if spent >= SPLIT_BUDGET {
                return covered;
            }
            let mask = h.vertex_mask(count);
            if mask & !covered == 0 {
                continue;
            }
            spent += 1;
            let (c, r) = h.centre_radius();
            let with_margin = || {
                extra.is_some_and(|(lp, weighted)| {
                    lp.borrow_mut().get_or_insert_with(|| MarginLp::new(mv, tb)).as_mut().and_then(|lp| lp.solve(&c)).is_some_and(|t| {
                        certify(mv, cor, pol, &c, &r, tb, &t) || weighted.borrow().as_ref().is_some_and(|(p2, c2)| certify(mv, c2, p2, &c, &r, tb, &t))
                    })
                })
            };
            if with_margin() || certify(mv, cor, pol, &c, &r, tb, &pol.centred(mv, tb, &c, ALPHA)) {
                covered |= mask;
            } else {
                stack.push(h);
            }
        }
    }
    covered
}
