//! One box, one three-valued answer: inside, outside or undecided, with hints for its children.
//!
//! Order of work, cheapest and most likely first:
//! 1. the parent's outside proof g, re-checked on this box's matrices (O(nm));
//! 2. the inside test (one-shot certificate, then Rohn's 2^n certified vertex systems);
//! 3. the exact point test at the box midpoint: if the midpoint is feasible the box cannot be
//!    outside, so nothing more is tried; if it is not, its Farkas multipliers and then the
//!    Oettli-Prager LP are tried as outside proofs. In `hunt` mode (verification), a box whose
//!    midpoint fails also tries to prove small boxes around the midpoint outside: one such proof
//!    settles a verification as `false`.
//!
//! (Maps run 3 before 2; see `test_box`.) In a total-orientation map the outside proofs are for
//! the box at its mid-orientation (`TestOptions::outside_from`): one orientation that fails at
//! every position of the box is what a position box needs to be outside.
//!
//! Every verdict rests on an interval certificate (`certify`, `outside::proves_outside`); the float
//! point test only decides which certificate to look for.

use crate::certify::Basis;
use crate::inside::{inside, inside_mean_value, InsideOptions, InsideOutcome};
use crate::lp::LpStatus;
use crate::margin::Guide;
use crate::meanvalue::{mean_value_rotated, MeanValue};
use crate::outside::{op_lp_proof, point_candidates, proves_outside, vertex_for};
use crate::point::{gray, NullSpace};
use crate::robot::{PoseBox, Problem, MAXM, MAXN};
use crate::rotations;
use crate::tensions::TensionBox;
use crate::wrench::{box_matrices, point_matrix, star_matrix_rotated, unit_matrix, IMat};
use std::cell::OnceCell;

/// What a parent hands its children.
#[derive(Clone, Copy, Debug, Default)]
pub struct Hint {
    pub basis: Option<Basis>,
    pub vertex: Option<usize>,
    pub g: Option<[f64; MAXN]>,
    /// Last bisected coordinate (for round-robin).
    pub last_dim: Option<usize>,
    /// The box's midpoint is known to fail the point test (at `vertex`): skip the inside test.
    pub midpoint_fails: bool,
    /// The box's midpoint is known to pass the point test at every vertex of [f]: a box that is
    /// not proven inside is undecided, no outside proof to look for.
    pub midpoint_passes: bool,
    pub depth: u32,
    /// The last midpoints of ancestors that passed (resp. failed) the point test, in maps: a box
    /// holding one of each is neither inside nor outside (see `test_box`).
    pub passed_at: Option<[f64; MAXN]>,
    pub failed_at: Option<[f64; MAXN]>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Class {
    Inside,
    /// Proven outside by direction g (vertex `vertex` of [f] cannot be produced).
    Outside {
        g: [f64; MAXN],
        vertex: usize,
    },
    Undecided,
}

/// A proven-outside box found around a failing point (verification's witness).
#[derive(Clone, Copy, Debug)]
pub struct Witness {
    pub bx: PoseBox,
    pub pose: [f64; MAXN],
    pub vertex: usize,
    pub g: [f64; MAXN],
}

#[derive(Clone, Copy, Debug)]
pub struct BoxOutcome {
    pub class: Class,
    pub hint: Hint,
    pub lps: usize,
    pub witness: Option<Witness>,
    /// Boxes tested to reach this outcome (more than one for a total-orientation test).
    pub boxes: u64,
    /// The midpoint failed the point test, so the box (most likely: the test is in floats) holds
    /// a pose that misses a wrench and cannot be proven inside. Steers the search, proves nothing.
    pub midpoint_fails: bool,
}

pub struct TestOptions {
    pub one_shot: bool,
    pub flip_for_testing: bool,
    /// Look for a small outside box around a failing midpoint.
    pub hunt: bool,
    /// Inside tests to run: the mean-value certificate, then Rohn on the hull.
    pub mean_value: bool,
    pub hull_rohn: bool,
    /// Resolution: a box wider than it somewhere can still be split.
    pub eps: [f64; MAXN],
    /// Outside proofs for the box with its coordinates from this one on fixed at their midpoints
    /// (total-orientation maps: one orientation, every position of the box). Such a proof is what
    /// a position box needs, and the thinner box is easier to prove. None: the whole box.
    pub outside_from: Option<usize>,
    /// The run, for the memo of rotations (`rotations::new_run`; 0: none).
    pub run: u64,
}

/// Try the outside proof g on [W*] and then, built only if needed, on the unit-vector form.
fn proves<'a>(g: &[f64; MAXN], star: &IMat, unit: &impl Fn() -> &'a IMat, p: &Problem) -> bool {
    proves_outside(g, star, &TensionBox::star_outside(&p.req, star), &p.req) || proves_outside(g, unit(), &TensionBox::plain(&p.req), &p.req)
}

/// Outside proof for a box from candidate directions and, failing those, the Oettli-Prager LP.
/// (The first step of hull consistency, directions +-e_i, ran between the two until it was
/// measured: it proved 2 of 1,570 boxes tried in Fig. 7's map, boxes the LP proves too, for 7 %
/// of the map's instructions.)
fn prove_outside<'a>(
    star: &IMat,
    unit: &impl Fn() -> &'a IMat,
    p: &Problem,
    candidates: &[[f64; MAXN]],
    vertex: usize,
    with_lp: bool,
    lps: &mut usize,
) -> Option<[f64; MAXN]> {
    for g in candidates {
        if proves(g, star, unit, p) {
            return Some(*g);
        }
    }
    if !with_lp {
        return None;
    }
    let tb = TensionBox::star_outside(&p.req, star);
    let (g, k) = op_lp_proof(star, &tb, &p.req, vertex);
    *lps += k;
    g
}

/// The point test at x for the vertices of [f], hinted vertex first, except those in `known`
/// (bit y: vertex y is known to be feasible at x); on the first failure, the vertex and the Farkas
/// candidates of its LP.
pub fn first_failure(p: &Problem, x: &[f64], first: Option<usize>, only_first: bool, known: u64, lps: &mut usize) -> Option<(usize, [[f64; MAXN]; 2])> {
    match (p.robot.n(), p.robot.m()) {
        (3, 4) => first_failure_in::<3, 4>(p, x, first, only_first, known, lps),
        (6, 7) => first_failure_in::<6, 7>(p, x, first, only_first, known, lps),
        (6, 8) => first_failure_in::<6, 8>(p, x, first, only_first, known, lps),
        _ => first_failure_in::<MAXN, MAXM>(p, x, first, only_first, known, lps),
    }
}

/// `first_failure` with the closed form sized N x M (`NullSpace`).
#[inline(always)]
fn first_failure_in<const N: usize, const M: usize>(
    p: &Problem,
    x: &[f64],
    first: Option<usize>,
    only_first: bool,
    known: u64,
    lps: &mut usize,
) -> Option<(usize, [[f64; MAXN]; 2])> {
    let n = p.robot.n();
    let m = p.robot.m();
    let (mut w, _) = point_matrix(&p.robot, x);
    let scale = crate::point::scale_rows(&mut w, n, m);
    // Built when first needed: the closed form below may settle every vertex.
    let mut lp_cell = None;
    // One or two null directions (planar robots with four cables, spatial ones with seven or
    // eight): clear cases in closed form, the LP for the others.
    let closed = NullSpace::<N, M>::new(&w, n, m);
    let room = 1e-6 * p.req.tau_max.iter().fold(1.0f64, |a, t| a.max(t.abs()));
    let mut fs = [0.0; MAXN];
    let count = p.req.vertex_count();
    let first = first.filter(|&v| v < count);
    let rest = if only_first && first.is_some() { 0 } else { count };
    let order = first.into_iter().chain((0..rest).map(gray).filter(|&y| Some(y) != first));
    let mut f = [0.0; MAXN];
    for y in order {
        if p.req.vertex_is_duplicate(y) || (y < 64 && (known >> y) & 1 == 1) {
            continue;
        }
        p.req.wrench_vertex(y, &mut f);
        for r in 0..n {
            fs[r] = f[r] * scale[r];
        }
        if closed.as_ref().is_some_and(|o| o.clearly_feasible(&fs[..n], &p.req.tau_min, &p.req.tau_max, room)) {
            continue;
        }
        let lp = lp_cell.get_or_insert_with(|| crate::point::equality_lp_reused(&w, n, m, &p.req));
        for r in 0..n {
            lp.rl[r] = fs[r];
            lp.ru[r] = fs[r];
        }
        *lps += 1;
        match lp.solve() {
            LpStatus::Optimal => {}
            LpStatus::Infeasible => {
                let cands = point_candidates(&lp.y, &scale, n);
                if let Some(lp) = lp_cell {
                    crate::point::give_back(lp);
                }
                return Some((y, cands));
            }
            // Undetermined at this point: not a failure we can build on.
            _ => {}
        }
    }
    if let Some(lp) = lp_cell {
        crate::point::give_back(lp);
    }
    None
}

/// Classify one box.
///
/// A failing midpoint rules out inside (the box holds a pose that misses a wrench) and a feasible
/// one rules out outside, so at most one of the two expensive tests is needed once the midpoint
/// test has run. Maps meet many outside boxes: they run it first. A verification mostly meets
/// boxes that are inside but not yet proven: it tries the inside test first, then checks the
/// midpoint at the vertex the inside test failed on, all vertices only every third level. The
/// orientation parts of a total-orientation map are mostly inside too: the inside test first,
/// then every vertex at the midpoint (a failure there ends the position box's test). Measured
/// against the midpoint first: Fig. 8 at eps 0.005 3 % fewer instructions (16 % fewer LPs), the
/// same boxes; the cube8 frame's octant at eps 0.05 the same instructions, outside volume 0.0578
/// -> 0.0610 m^3 (the inside test's failed vertex picks the Farkas candidates).
pub fn test_box(p: &Problem, bx: &PoseBox, hint: &Hint, opt: &TestOptions) -> BoxOutcome {
    let mut lps = 0usize;
    // [W*] serves the inside test; both forms (the unit-vector one costs more) only the outside
    // proofs and the fallback inside test: built when first needed.
    let rot = rotations::of(&p.robot, bx, opt.run);
    let mid_rot = OnceCell::new();
    let mid_rot = || mid_rot.get_or_init(|| rotations::at_mid_orientation(&p.robot, bx, &rot, opt.run));
    let star = star_matrix_rotated(&p.robot, bx, &rot);
    let unit_cell = OnceCell::new();
    let unit = || unit_cell.get_or_init(|| unit_matrix(&p.robot, &star, &rot));
    // The box the outside proofs are for, and its matrices (the same as the box's when whole).
    let thin = opt.outside_from.map(|from| bx.fixed_at_mid_from(from)).filter(|t| t != bx);
    let (thin_star, thin_unit) = (OnceCell::new(), OnceCell::new());
    let out_star = || thin.as_ref().map_or(&star, |t| thin_star.get_or_init(|| star_matrix_rotated(&p.robot, t, mid_rot())));
    let out_unit = || if thin.is_some() { thin_unit.get_or_init(|| unit_matrix(&p.robot, out_star(), mid_rot())) } else { unit() };
    let mut child = Hint { depth: hint.depth + 1, last_dim: hint.last_dim, passed_at: hint.passed_at, failed_at: hint.failed_at, ..Hint::default() };
    if let Some(g) = hint.g {
        if proves(&g, out_star(), &out_unit, p) {
            return BoxOutcome {
                class: Class::Outside { g, vertex: vertex_for(&g, &p.req) },
                hint: child,
                lps,
                witness: None,
                boxes: 1,
                midpoint_fails: false,
            };
        }
    }
    let mid = bx.mid();
    let n = p.robot.n();
    let mut failure = None;
    let midpoint_first = (!opt.hunt && opt.outside_from.is_none()) || hint.midpoint_fails;
    if midpoint_first {
        failure = first_failure(p, &mid[..n], hint.vertex, false, 0, &mut lps);
        // A map's box holding a pose that passes and one that fails is neither inside nor
        // outside, so no proof is tried. Both children of a box hold its midpoint (on the face
        // between them), and often an older ancestor's. Floats only steer here: a wrong point
        // test costs a split, never a verdict. Fig. 7's map: the same boxes, 12 % fewer
        // instructions (235.4 -> 206.9 M).
        if opt.outside_from.is_none() {
            let held = |x: &Option<[f64; MAXN]>| x.as_ref().is_some_and(|x| bx.contains(x));
            let mixed = match &failure {
                None => {
                    child.passed_at = Some(mid);
                    held(&hint.failed_at)
                }
                Some((v, cands)) => {
                    child.failed_at = Some(mid);
                    child.vertex = Some(*v);
                    child.g = Some(cands[0]);
                    held(&hint.passed_at)
                }
            };
            if mixed {
                return BoxOutcome { class: Class::Undecided, hint: child, lps, witness: None, boxes: 1, midpoint_fails: failure.is_some() };
            }
        }
    }
    if !midpoint_first || failure.is_none() {
        // The mean-value form and its guide serve the inside test (and the vertices they spare
        // the midpoint test after it), so a box whose midpoint failed first never builds them.
        // Built before that midpoint test, they spared it no LP in the paper's cases or cube8's
        // (`NullSpace`'s closed form clears the same vertices; floats only steer there), and cost
        // Fig. 7's map 14 % of its instructions: 187.0 -> 160.1 M; Fig. 8 at eps 0.05 273.7 ->
        // 266.3 M, at eps 0.005 3,530 -> 3,440 M; the cube8 frame's first 3,000 boxes 2,241 ->
        // 2,172 M; the same boxes and LPs.
        let tb_inside = TensionBox::star_inside(&p.req, &star);
        let mv = (opt.mean_value && tb_inside.is_some()).then(|| mean_value_rotated(&p.robot, bx, &star, &rot, mid_rot()));
        let guide = match (&mv, &tb_inside) {
            (Some(mv), Some(tb)) => Guide::new(mv, tb, &p.req),
            _ => None,
        };
        let known = |which: u64| guide.as_ref().map_or(0, |g| g.feasible_at_centre(which));
        let ins = inside_test(p, bx, hint, opt, &star, &unit, tb_inside.as_ref(), mv.as_deref(), guide.as_ref());
        lps += ins.lps;
        child.basis = ins.basis;
        child.vertex = ins.failed_vertex;
        if ins.proven {
            return BoxOutcome { class: Class::Inside, hint: child, lps, witness: None, boxes: 1, midpoint_fails: false };
        }
        if midpoint_first || hint.midpoint_passes {
            return BoxOutcome { class: Class::Undecided, hint: child, lps, witness: None, boxes: 1, midpoint_fails: false };
        }
        let only_first = opt.hunt && hint.depth % 3 != 0;
        let first = ins.failed_vertex.or(hint.vertex);
        let which = match (only_first, first) {
            (true, Some(v)) if v < 64 => 1 << v,
            _ => u64::MAX,
        };
        failure = first_failure(p, &mid[..n], first, only_first, known(which), &mut lps);
    }
    let Some((v, cands)) = failure else {
        return BoxOutcome { class: Class::Undecided, hint: child, lps, witness: None, boxes: 1, midpoint_fails: false };
    };
    child.vertex = Some(v);
    child.g = Some(cands[0]);
    // The Oettli-Prager LP after the candidates: always for a wrench box of many vertices, where
    // it often succeeds (cube8's frame octant: 552 proofs in 3,772 LPs; without it between
    // levels, 27,045 -> 30,101 box tests); else only where the box cannot be split, its children's
    // candidates being cheaper (Fig. 7's map: 10 proofs in 1,542 LPs, 12 % of its instructions;
    // at the last level only, 255.8 -> 236.2 M instructions and the same volumes).
    let out_box = thin.as_ref().unwrap_or(bx);
    let last_chance = (0..bx.n).all(|k| out_box.width(k) <= opt.eps[k]);
    let with_lp = last_chance || p.req.distinct_vertex_count() > crate::inside::MANY_VERTICES;
    if let Some(g) = prove_outside(out_star(), &out_unit, p, &cands, v, with_lp, &mut lps) {
        return BoxOutcome { class: Class::Outside { g, vertex: vertex_for(&g, &p.req) }, hint: child, lps, witness: None, boxes: 1, midpoint_fails: false };
    }
    let mut witness = None;
    if opt.hunt {
        witness = hunt(p, bx, &mid, v, &cands, &mut lps);
    }
    BoxOutcome { class: Class::Undecided, hint: child, lps, witness, boxes: 1, midpoint_fails: true }
}

/// The inside test alone, for a geometry piece of `geosplit` (its robot is not the run's: no memo
/// of rotations), and on failure the geometry parameters' scores (`geosplit::sensitivity`) at the
/// vertex that failed (the wrench box's centre when none did).
pub fn prove_inside_only(p: &Problem, bx: &PoseBox, hint: &Hint, opt: &TestOptions) -> (InsideOutcome, Option<crate::geosplit::Scores>) {
    let rot = rotations::of(&p.robot, bx, 0);
    let mid_rot = rotations::at_mid_orientation(&p.robot, bx, &rot, 0);
    let star = star_matrix_rotated(&p.robot, bx, &rot);
    let unit_cell = OnceCell::new();
    let unit = || unit_cell.get_or_init(|| unit_matrix(&p.robot, &star, &rot));
    let tb = TensionBox::star_inside(&p.req, &star);
    let mv = (opt.mean_value && tb.is_some()).then(|| mean_value_rotated(&p.robot, bx, &star, &rot, &mid_rot));
    let guide = match (&mv, &tb) {
        (Some(mv), Some(tb)) => Guide::new(mv, tb, &p.req),
        _ => None,
    };
    let o = inside_test(p, bx, hint, opt, &star, &unit, tb.as_ref(), mv.as_deref(), guide.as_ref());
    if o.proven {
        return (o, None);
    }
    let scores = match (&mv, &guide, &tb) {
        (Some(mv), Some(guide), Some(tb)) if mv.geo.active => {
            let n = p.robot.n();
            let mut f = [0.0; MAXN];
            match o.failed_vertex {
                Some(y) => p.req.wrench_vertex(y, &mut f),
                None => {
                    for i in 0..n {
                        f[i] = 0.5 * (p.req.f_min[i] + p.req.f_max[i]);
                    }
                }
            }
            Some(crate::geosplit::sensitivity(mv, &guide.pol, tb, &f))
        }
        _ => None,
    };
    (o, scores)
}

/// The inside test: the mean-value certificate first (no LP; it wins wherever its correction
/// contracts), Rohn on the hull (2^n certified LPs) where it does not (large boxes), or always
/// when a test asks for the deliberately broken Rohn convention.
#[allow(clippy::too_many_arguments)]
fn inside_test<'a>(
    p: &Problem,
    bx: &PoseBox,
    hint: &Hint,
    opt: &TestOptions,
    star: &IMat,
    unit: &impl Fn() -> &'a IMat,
    tb: Option<&TensionBox>,
    mv: Option<&MeanValue>,
    guide: Option<&Guide>,
) -> InsideOutcome {
    let iopt = InsideOptions { one_shot: opt.one_shot, flip_for_testing: opt.flip_for_testing };
    let Some(tb) = tb else {
        return inside(unit(), &p.req, &TensionBox::plain(&p.req), hint.basis, hint.vertex, &iopt);
    };
    let mut o = InsideOutcome::default();
    if let Some(mv) = mv {
        let splittable = (0..bx.n).any(|k| bx.width(k) > opt.eps[k]);
        o = match guide {
            Some(guide) => inside_mean_value(mv, &p.req, tb, guide, hint.vertex, splittable),
            None => InsideOutcome { form_unusable: true, ..InsideOutcome::default() },
        };
    }
    if !o.proven && opt.hull_rohn && (o.form_unusable || !opt.mean_value || opt.flip_for_testing) {
        let h = inside(star, &p.req, tb, hint.basis, o.failed_vertex.or(hint.vertex), &iopt);
        o = InsideOutcome { lps: o.lps + h.lps, failed_vertex: h.failed_vertex.or(o.failed_vertex), basis: h.basis.or(o.basis), ..h };
    }
    o
}

/// An outside proof for the position part of `bx` at one orientation `o` (coordinates `npos..`):
/// the box with its orientation fixed at `o`, tested at its centre for `vertex` only (the wrench
/// that failed nearby: one LP where a full point test takes one per vertex) or, without one, for
/// every vertex; on a failure, proven with its candidates and the Oettli-Prager LP. Proven, every
/// position of the box misses a wrench at orientation `o`: a total-orientation map's position box
/// is then outside, `o` being in the orientation range. `run`: the run, for the memo of rotations
/// (the orientations tried recur across boxes).
pub fn outside_at_orientation(
    p: &Problem,
    bx: &PoseBox,
    npos: usize,
    o: &[f64; MAXN],
    vertex: Option<usize>,
    run: u64,
    lps: &mut usize,
) -> Option<([f64; MAXN], usize)> {
    let mut at = *bx;
    for k in npos..bx.n {
        at.lo[k] = o[k];
        at.hi[k] = o[k];
    }
    let (v, cands) = first_failure(p, &at.mid()[..bx.n], vertex, vertex.is_some(), 0, lps)?;
    // The unit-vector form only if the candidates fail on [W*].
    let rot = rotations::of(&p.robot, &at, run);
    let star = star_matrix_rotated(&p.robot, &at, &rot);
    let unit = OnceCell::new();
    let g = prove_outside(&star, &|| unit.get_or_init(|| unit_matrix(&p.robot, &star, &rot)), p, &cands, v, true, lps)?;
    Some((g, vertex_for(&g, &p.req)))
}

/// Small boxes around a failing point, shrinking by 8 each time: the first one proven outside.
pub fn hunt(p: &Problem, bx: &PoseBox, x: &[f64; MAXN], v: usize, cands: &[[f64; MAXN]], lps: &mut usize) -> Option<Witness> {
    let n = bx.n;
    let mut h = [0.0; MAXN];
    for k in 0..n {
        h[k] = bx.width(k) / 16.0;
    }
    for _ in 0..7 {
        let small = bx.around(&x[..n], &h[..n]);
        let mats = box_matrices(&p.robot, &small);
        if let Some(g) = prove_outside(&mats.star, &|| &mats.unit, p, cands, v, true, lps) {
            return Some(Witness { bx: small, pose: *x, vertex: vertex_for(&g, &p.req), g });
        }
        for hk in h.iter_mut().take(n) {
            *hk /= 8.0;
        }
    }
    None
}
