//! The branch-and-prune driver (the paper's Fig. 4 and Fig. 5), on all cores.
//!
//! Boxes wait on a stack (depth first: a verification meets its first failure early and memory
//! stays small). Each round pops a batch of a fixed size, tests its boxes in parallel (rayon) and
//! then, sequentially and in batch order, records the outcomes and pushes the children. The batch
//! size does not depend on the number of threads, so neither does any result.
//! Between rounds the driver checks the budget, the time limit and the caller's stop request, and
//! reports progress.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use rayon::prelude::*;

use crate::boxtest::{first_failure, hunt, outside_at_orientation, test_box, BoxOutcome, Class, Hint, TestOptions, Witness};
use crate::geosplit::{prove_inside_by_geometry, SplitOutcome, MAXG};
use crate::robot::{PoseBox, Problem, MAXN};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bisection {
    /// The paper's rule: coordinates in turn.
    RoundRobin,
    /// The coordinate with the largest width relative to its resolution.
    LargestScaled,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Fig. 5: is the whole start set inside? Stops at the first box proven outside.
    Verify,
    /// Fig. 4: classify the whole start set into inside, outside and undecided boxes.
    Map,
    /// Fig. 6, the total-orientation WFW: position boxes (bisected in position only) for which
    /// every orientation of the range is feasible (inside), or some orientation is certainly not
    /// at every position (outside). Each is decided by a Fig. 5 run over the orientation part.
    Orient,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Complete,
    TimeLimit,
    BoxLimit,
    Cancelled,
}

#[derive(Clone, Debug)]
pub struct Config {
    pub eps: [f64; MAXN],
    pub max_boxes: Option<u64>,
    /// A budget of [`work`] (status `BoxLimit`): a shard of solver/distributed.py stops after
    /// about the same CPU time whatever its boxes cost. Checked between rounds like `max_boxes`
    /// and, in total-orientation maps, within a position box's orientation search too, before each
    /// part test: each box of a round gets an equal share of what is left, and a box whose search
    /// uses up its share stops there and stays pending with its parts still to prove (see
    /// [`Pending`]), so a run overshoots its budget by at most a part test per box of its last round.
    pub max_work: Option<u64>,
    pub time_limit: Option<f64>,
    pub threads: usize,
    pub bisection: Bisection,
    pub mode: Mode,
    pub one_shot: bool,
    pub mean_value: bool,
    pub hull_rohn: bool,
    pub flip_for_testing: bool,
    /// Verification only: point-test the corners and the centre of each start box first.
    pub check_corners: bool,
    pub batch: usize,
    /// Seconds between progress reports.
    pub report_every: f64,
    /// Verification with tolerances: geometry splits allowed per pose box that is undecided at
    /// the resolution (`geosplit`; 0: none).
    pub geometry_splits: u32,
}

impl Config {
    pub fn new(eps: [f64; MAXN], mode: Mode) -> Config {
        Config {
            eps,
            max_boxes: None,
            max_work: None,
            time_limit: None,
            threads: 0,
            bisection: Bisection::LargestScaled,
            mode,
            one_shot: true,
            mean_value: true,
            hull_rohn: true,
            flip_for_testing: false,
            check_corners: true,
            // A round waits for its slowest box. A total-orientation test takes from one to
            // hundreds of part tests, so its rounds are made longer: cube8's frame octant on two
            // threads, medians of 8 interleaved runs, 0.858 s with 128, 0.788 s with 512; Fig. 8
            // at eps 0.005 0.371 -> 0.356 s. Fig. 7's map is slower with 512 (25.2 -> 27.2 ms).
            batch: if mode == Mode::Orient { 512 } else { 128 },
            report_every: 0.1,
            geometry_splits: DEFAULT_GEOMETRY_SPLITS,
        }
    }
}

/// Box tests' share of [`work`], in LPs.
pub const BOX_WORK: u64 = 4;

/// A deterministic measure of a run's CPU time: its LPs plus `BOX_WORK` per box test. A box test
/// takes from no LP to dozens: cube8's frame at eps 0.05, 110 shards of a split tree over
/// 20 ms of CPU each, CPU seconds against box tests correlate at 0.85 (CPU per test 26 to 367 us),
/// against LPs at 0.97 (4.3 to 19.6 us per LP, the dearest being shards of few LPs per box test),
/// against this at 0.99 (3.8 to 10.3 us per unit; 2 or 6 per box test: 4.1 to 11.8, 3.4 to 9.4).
pub fn work(lps: u64, boxes: u64) -> u64 {
    lps + BOX_WORK * boxes
}

/// The default budget of geometry splits per pose box (each split adds two inside tests). cube8
/// s = 0.3 with +-1 mm at eps 0.01, 334 boxes undecided without: 16 splits prove 178 of them, 64
/// prove 216, 256 prove 248 (docs/numerics.md, "Bisection in the geometry"); with 64 the run took
/// 3.1 times as long (13.5 -> 41.4 s, loaded machine), planar hp = -0.1 with 3 mm 17 times.
pub const DEFAULT_GEOMETRY_SPLITS: u32 = 16;

#[derive(Clone, Copy, Debug, Default)]
pub struct Progress {
    pub boxes: u64,
    pub inside: u64,
    pub outside: u64,
    pub undecided: u64,
    pub pending: u64,
    pub volume_decided: f64,
    pub seconds: f64,
}

#[derive(Clone, Debug)]
pub struct PaveResult {
    pub status: Status,
    /// Boxes proven inside (Map mode only; Verify keeps counts and volumes).
    pub inside: Vec<PoseBox>,
    pub outside: Vec<PoseBox>,
    /// Boxes left undecided at the resolution, then any still pending when the run stopped.
    pub undecided: Vec<PoseBox>,
    pub witness: Option<Witness>,
    pub boxes: u64,
    pub lps: u64,
    pub bisections: u64,
    pub n_inside: u64,
    pub n_outside: u64,
    pub seconds: f64,
    pub threads: usize,
    pub volume_inside: f64,
    pub volume_outside: f64,
    pub volume_undecided: f64,
    pub volume_total: f64,
    /// Geometry splits per parameter (index i * GEO_PARAMS + s, `geosplit`), over the whole run;
    /// empty when there were none.
    pub geometry_splits: Vec<u64>,
    /// Pose boxes proven inside by bisecting the geometry.
    pub geometry_proven: u64,
}

/// Which coordinate to cut among those allowed by `mask` (bit k: coordinate k), or None when
/// every allowed width is within its resolution.
pub fn choose_dim(b: &PoseBox, eps: &[f64; MAXN], rule: Bisection, last: Option<usize>, mask: u32) -> Option<usize> {
    let n = b.n;
    let splittable = |k: usize| (mask >> k) & 1 == 1 && b.width(k) > eps[k];
    match rule {
        Bisection::RoundRobin => {
            let start = last.map_or(0, |l| l + 1);
            (0..n).map(|i| (start + i) % n).find(|&k| splittable(k))
        }
        Bisection::LargestScaled => {
            let mut best = None;
            let mut score = 0.0;
            for k in 0..n {
                if splittable(k) {
                    let s = b.width(k) / eps[k];
                    if s > score {
                        score = s;
                        best = Some(k);
                    }
                }
            }
            best
        }
    }
}

/// Witness search at the corners and centre of a start box (the paper's Section VII remark).
fn corner_witness(p: &Problem, b: &PoseBox, lps: &mut usize) -> Option<Witness> {
    let n = b.n;
    for x in std::iter::once(b.mid()).chain(b.corners_from(0)) {
        if let Some((v, cands)) = first_failure(p, &x[..n], None, false, 0, lps) {
            if let Some(w) = hunt(p, b, &x, v, &cands, lps) {
                return Some(w);
            }
        }
    }
    None
}

/// The worker pool for a thread count (0: all cores), built once and kept: starting threads costs
/// more than a short verification (planar hp = 0.1: 0.3 ms of work, 0.2 to 3 ms to start a pool).
pub fn thread_pool(threads: usize) -> Arc<rayon::ThreadPool> {
    static POOLS: Mutex<Vec<(usize, Arc<rayon::ThreadPool>)>> = Mutex::new(Vec::new());
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, pool)) = pools.iter().find(|(t, _)| *t == threads) {
        return pool.clone();
    }
    let pool = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool"));
    pools.push((threads, pool.clone()));
    pool
}

/// `f` of each item in order: on the pool, or on the calling thread where handing the round to
/// the pool cannot pay (a pool of one thread, a round of one item). The outcomes are the same
/// either way: each depends on its item alone. A round handed to the pool and back costs tens of
/// microseconds on a loaded 2-core machine (an empty round of 128 items: 21 to 58 us, one
/// thread or two), about as much as ten box tests of Fig. 7's map (5 us each on average).
fn map_round<T: Sync, R: Send>(pool: &rayon::ThreadPool, items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    if pool.current_num_threads() == 1 || items.len() <= 1 {
        items.iter().map(f).collect()
    } else {
        pool.install(|| items.par_iter().map(f).collect())
    }
}

/// Orientation sub-boxes of a position box still to prove, with their hints.
pub type Parts = Vec<(PoseBox, Hint)>;

/// A box waiting on the stack: its hint and, in total-orientation maps, its parent's unresolved
/// parts (None: the whole orientation range). Both halves of a box share them, and each cuts
/// them down to its own positions when tested, in parallel (cutting them here, for each half,
/// was 4 % of Fig. 8's map at eps 0.05, all in the sequential step between rounds).
/// The flag: the box's own orientation search was stopped by the work budget (or the time limit)
/// after at least one part test. Its parts are then the parts still to prove, at its positions, next first, as its
/// search left them (midpoints scanned), and its hint is its first part test's (the one its
/// halves get), its `last_dim` its parent's: the search goes on exactly where it stopped.
pub type Pending = (PoseBox, Hint, Option<Arc<Parts>>, bool);

pub fn pave(p: &Problem, start: Vec<PoseBox>, cfg: &Config, progress: &mut dyn FnMut(&Progress) -> bool) -> PaveResult {
    let start = start.into_iter().map(|b| (b, Hint::default(), None, false)).collect();
    pave_pending(p, start, cfg, progress, false).0
}

/// [`pave`] from boxes that carry what their parents handed them (hints, unresolved orientation
/// parts), and, with `keep_pending`, handing back the boxes still pending when the run stopped
/// (next first) instead of counting them undecided. A run cut into pieces this way classifies
/// every box as one uninterrupted run does: a box's outcome depends only on the box and what its
/// parent handed it, never on the order or the batches (docs/distributed.md).
pub fn pave_pending(
    p: &Problem,
    start: Vec<Pending>,
    cfg: &Config,
    progress: &mut dyn FnMut(&Progress) -> bool,
    keep_pending: bool,
) -> (PaveResult, Vec<Pending>) {
    let t0 = Instant::now();
    let pool = thread_pool(cfg.threads);
    let threads = pool.current_num_threads();
    // Total-orientation maps measure position space; the others the whole pose box.
    let npos = p.robot.kind.npos();
    let vol = |b: &PoseBox| -> f64 {
        if cfg.mode == Mode::Orient {
            (0..npos).map(|k| b.width(k)).filter(|w| *w > 0.0).product()
        } else {
            b.volume()
        }
    };
    let volume_total: f64 = start.iter().map(|(b, ..)| vol(b)).sum();
    let mut res = PaveResult {
        status: Status::Complete,
        inside: vec![],
        outside: vec![],
        undecided: vec![],
        witness: None,
        boxes: 0,
        lps: 0,
        bisections: 0,
        n_inside: 0,
        n_outside: 0,
        seconds: 0.0,
        threads,
        volume_inside: 0.0,
        volume_outside: 0.0,
        volume_undecided: 0.0,
        volume_total,
        geometry_splits: vec![],
        geometry_proven: 0,
    };
    let verify = cfg.mode == Mode::Verify;
    if verify && cfg.check_corners {
        let found = map_round(&pool, &start, |(b, ..)| {
            let mut lps = 0;
            (corner_witness(p, b, &mut lps), lps)
        });
        for (w, lps) in found {
            res.lps += lps as u64;
            if res.witness.is_none() {
                res.witness = w;
            }
        }
        if res.witness.is_some() {
            res.seconds = t0.elapsed().as_secs_f64();
            return (res, vec![]);
        }
    }
    let npos = npos as u32;
    let all: u32 = (1 << p.robot.n()) - 1;
    let outer_mask = if cfg.mode == Mode::Orient { (1 << npos) - 1 } else { all };
    let inner_mask = all & !((1 << npos) - 1);
    let opt = TestOptions {
        one_shot: cfg.one_shot,
        flip_for_testing: cfg.flip_for_testing,
        hunt: verify,
        mean_value: cfg.mean_value,
        hull_rohn: cfg.hull_rohn,
        eps: cfg.eps,
        outside_from: (cfg.mode == Mode::Orient).then_some(npos as usize),
        run: crate::rotations::new_run(),
    };
    let deadline = cfg.time_limit.map(|t| t0 + std::time::Duration::from_secs_f64(t));
    let split_geometry = verify && cfg.geometry_splits > 0 && p.robot.has_tolerance();
    let mut stack: Vec<Pending> = start.into_iter().rev().collect();
    let mut last_report = 0.0f64;
    let report = |res: &PaveResult, pending: &[Pending], secs: f64| Progress {
        boxes: res.boxes,
        inside: res.n_inside,
        outside: res.n_outside,
        undecided: res.undecided.len() as u64,
        pending: pending.len() as u64,
        volume_decided: if volume_total > 0.0 { ((res.volume_inside + res.volume_outside) / volume_total).min(1.0) } else { 0.0 },
        seconds: secs,
    };
    while !stack.is_empty() {
        let secs = t0.elapsed().as_secs_f64();
        if cfg.time_limit.is_some_and(|t| secs >= t) {
            res.status = Status::TimeLimit;
            break;
        }
        let mut take = cfg.batch.min(stack.len());
        if let Some(maxb) = cfg.max_boxes {
            if res.boxes >= maxb {
                res.status = Status::BoxLimit;
                break;
            }
            take = take.min((maxb - res.boxes) as usize);
        }
        // Each box of the round gets an equal share of the work left (at least one unit): the
        // shares, so where a search stops, do not depend on the threads.
        let mut share = None;
        if let Some(w) = cfg.max_work {
            let done = work(res.lps, res.boxes);
            if done >= w {
                res.status = Status::BoxLimit;
                break;
            }
            share = Some((w - done).div_ceil(take as u64));
        }
        if secs - last_report >= cfg.report_every {
            last_report = secs;
            if progress(&report(&res, &stack, secs)) {
                res.status = Status::Cancelled;
                break;
            }
        }
        let batch: Vec<Pending> = stack.split_off(stack.len() - take);
        let outcomes: Vec<(BoxOutcome, Parts, Option<SplitOutcome>, bool)> = map_round(&pool, &batch, |(b, h, parts, searching)| {
            if cfg.mode == Mode::Orient {
                let parts = parts.as_deref().map_or(&[][..], |v| &v[..]);
                let (o, parts, stopped) = orientation_test(p, b, h, parts, *searching, &opt, cfg, inner_mask, deadline, share);
                return (o, parts, None, stopped);
            }
            let mut o = test_box(p, b, h, &opt);
            // Undecided at the resolution, with no failing midpoint to show that it holds
            // an infeasible pose: the geometry is bisected instead of the pose.
            let at_eps = || choose_dim(b, &cfg.eps, cfg.bisection, h.last_dim, outer_mask).is_none();
            if split_geometry && o.class == Class::Undecided && !o.midpoint_fails && o.witness.is_none() && at_eps() {
                let s = prove_inside_by_geometry(p, b, &o.hint, &opt, cfg.geometry_splits);
                if s.proven {
                    o.class = Class::Inside;
                }
                return (o, vec![], Some(s), false);
            }
            (o, vec![], None, false)
        });
        let mut children: Vec<Pending> = Vec::with_capacity(2 * batch.len());
        for ((b, h, ..), (o, parts, split, stopped)) in batch.iter().zip(outcomes) {
            res.boxes += o.boxes;
            res.lps += o.lps as u64;
            if stopped {
                // Back on the stack where its halves would go, to go on with its parts.
                children.push((*b, Hint { last_dim: h.last_dim, ..o.hint }, Some(Arc::new(parts)), true));
                continue;
            }
            if let Some(s) = split {
                res.boxes += s.tests;
                res.lps += s.lps as u64;
                res.geometry_proven += s.proven as u64;
                if !s.splits.is_empty() {
                    res.geometry_splits.resize(MAXG, 0);
                    for (total, k) in res.geometry_splits.iter_mut().zip(&s.splits) {
                        *total += *k as u64;
                    }
                }
            }
            match o.class {
                Class::Inside => {
                    res.n_inside += 1;
                    res.volume_inside += vol(b);
                    if !verify {
                        res.inside.push(*b);
                    }
                }
                Class::Outside { g, vertex } => {
                    res.n_outside += 1;
                    res.volume_outside += vol(b);
                    res.outside.push(*b);
                    if verify && res.witness.is_none() {
                        res.witness = Some(Witness { bx: *b, pose: b.mid(), vertex, g });
                    }
                }
                Class::Undecided => {
                    if verify && res.witness.is_none() {
                        if let Some(w) = o.witness {
                            res.witness = Some(w);
                        }
                    }
                    match choose_dim(b, &cfg.eps, cfg.bisection, h.last_dim, outer_mask) {
                        None => {
                            res.volume_undecided += vol(b);
                            res.undecided.push(*b);
                        }
                        Some(k) => {
                            res.bisections += 1;
                            let t = 0.5 * (b.lo[k] + b.hi[k]);
                            let (l, r) = b.split(k, t);
                            let mut hint = o.hint;
                            hint.last_dim = Some(k);
                            // Orientation parts left unresolved here, for both halves (parts
                            // proven inside for this box are inside for both).
                            let parts = (!parts.is_empty()).then(|| Arc::new(parts));
                            // The right half goes below the left one: left is processed first.
                            children.push((r, hint, parts.clone(), false));
                            children.push((l, hint, parts, false));
                        }
                    }
                }
            }
        }
        if verify && res.witness.is_some() {
            break;
        }
        stack.extend(children);
    }
    let mut kept = vec![];
    if res.witness.is_none() {
        if keep_pending {
            kept = stack.into_iter().rev().collect();
        } else {
            for (b, ..) in stack.into_iter().rev() {
                res.volume_undecided += vol(&b);
                res.undecided.push(b);
            }
        }
    }
    res.seconds = t0.elapsed().as_secs_f64();
    let secs = res.seconds;
    progress(&report(&res, &[], secs));
    (res, kept)
}

/// The 2^d boxes made by halving `b` in each of the d coordinates of `cut` (bit k: coordinate k),
/// lower halves first.
fn halves(b: &PoseBox, cut: u32) -> Vec<PoseBox> {
    let mut out = vec![*b];
    for k in (0..b.n).filter(|&k| (cut >> k) & 1 == 1) {
        let t = 0.5 * (b.lo[k] + b.hi[k]);
        out = out
            .iter()
            .flat_map(|c| {
                let (l, r) = c.split(k, t);
                [l, r]
            })
            .collect();
    }
    out
}

/// Before proving parts inside, the point test at each pending part's midpoint, next part first:
/// the first that fails goes to the top of the stack, marked. Its position box cannot be inside,
/// and its thin outside proof may settle the box at once; otherwise the parts proven before
/// reaching it would have been proven for nothing. All vertices of [f] when it has few (a few
/// LPs, or none: `NullSpace`), else only the vertex each part's parent failed on.
/// Measured: Fig. 8 at eps 0.005 85,253 -> 35,979 box tests, outside 0.553 -> 0.603 m^2;
/// cube8's frame octant 11.66 -> 10.63 G instructions.
fn scan_midpoints(p: &Problem, stack: &mut Parts, lps: &mut usize) {
    if stack.len() < 2 {
        return;
    }
    let n = p.robot.n();
    let few = p.req.distinct_vertex_count() <= crate::inside::MANY_VERTICES;
    for idx in (0..stack.len()).rev() {
        let (b, h) = stack[idx];
        if !few && h.vertex.is_none() {
            continue;
        }
        if let Some((v, _)) = first_failure(p, &b.mid()[..n], h.vertex, !few, 0, lps) {
            let (b, mut h) = stack.remove(idx);
            h.vertex = Some(v);
            h.midpoint_fails = true;
            stack.push((b, h));
            return;
        }
        // Every vertex passed: the part's own test need not check its midpoint again (Fig. 8 at
        // eps 0.05: 222.3 -> 220.2 M instructions; at eps 0.005 3.27 -> 3.24 G).
        stack[idx].1.midpoint_passes = few;
    }
}

/// FullyInside of the paper's Fig. 6: a Fig. 5 run over the orientation part of a pose box, the
/// position part kept whole. Inside when every orientation sub-box is proven inside; outside as
/// soon as one sub-box (whole in position) is proven outside at one orientation; undecided at the
/// first sub-box that cannot be split further or whose midpoint fails. Sub-boxes are halved in
/// every orientation coordinate at once, whatever the bisection rule (which applies to
/// positions). `parts`, when not empty, are the orientation sub-boxes still to prove (the
/// parent's unresolved ones, at the parent's positions; with `searching`, this box's own, where
/// its search stopped: see [`Pending`]); an undecided outcome returns those left, the failed one
/// first, for the children. With a `budget` of [`work`], a search that has used it up stops
/// before its next part test (after one at least), and so does one past the `deadline`: the
/// outcome is then undecided and its hint the first part test's, the parts those still to prove,
/// next first, and the flag is set.
#[allow(clippy::too_many_arguments)]
fn orientation_test(
    p: &Problem,
    bx: &PoseBox,
    hint: &Hint,
    parts: &[(PoseBox, Hint)],
    searching: bool,
    opt: &TestOptions,
    cfg: &Config,
    mask: u32,
    deadline: Option<Instant>,
    budget: Option<u64>,
) -> (BoxOutcome, Parts, bool) {
    let npos = p.robot.kind.npos();
    let mut lps = 0;
    let mut first_hint = None;
    let mut stack: Parts = if searching {
        first_hint = Some(*hint);
        parts.iter().rev().copied().collect()
    } else if parts.is_empty() {
        vec![(*bx, *hint)]
    } else {
        // The parent's parts cut down to this box's positions (a midpoint failure or pass known
        // for a part was at the parent's positions).
        parts.iter().rev().map(|(ob, oh)| (ob.with_position_of(bx, npos), Hint { midpoint_fails: false, midpoint_passes: false, ..*oh })).collect()
    };
    if !searching {
        scan_midpoints(p, &mut stack, &mut lps);
    }
    let mut boxes = 0;
    let undecided = |b: PoseBox, h: Hint, mut rest: Parts, first_hint: Option<Hint>, lps, boxes| {
        rest.reverse();
        rest.insert(0, (b, h));
        (BoxOutcome { class: Class::Undecided, hint: first_hint.unwrap_or(*hint), lps, witness: None, boxes, midpoint_fails: false }, rest)
    };
    while let Some((b, h)) = stack.pop() {
        // A long inner run must not overshoot the time limit either: past it, the search stops
        // the same way, and the run, past its time limit too, ends with the box pending.
        let spent = budget.is_some_and(|w| work(lps as u64, boxes) >= w);
        if boxes > 0 && (spent || boxes % 64 == 63 && deadline.is_some_and(|d| Instant::now() >= d)) {
            let (o, rest) = undecided(b, h, stack, first_hint, lps, boxes);
            return (o, rest, true);
        }
        boxes += 1;
        let o = test_box(p, &b, &h, opt);
        lps += o.lps;
        let child = *first_hint.get_or_insert(o.hint);
        match o.class {
            Class::Inside => {}
            Class::Outside { .. } => return (BoxOutcome { class: o.class, hint: child, lps, witness: None, boxes, midpoint_fails: false }, vec![], false),
            // The part's midpoint misses a wrench, so the position box cannot be inside; its outside
            // proof (at the part's mid-orientation) failed. Going down into the part would only
            // prove more of its sub-boxes inside: the position box is split instead.
            Class::Undecided if o.midpoint_fails => {
                // The orientations where a position box fails are mostly at the ends of the
                // range, not at a part's middle: one orientation of the range (corners first)
                // that fails at every position of the box, or of each of its pieces, makes the
                // position box outside.
                let at_eps = (0..npos).all(|k| bx.width(k) <= cfg.eps[k]);
                // A position box that can still be split is left to its halves (trying here too
                // cost Fig. 8 13 % more instructions for the same map).
                let proof = if at_eps {
                    let orients = orientations_to_try(bx, npos, ORIENTATION_STEPS);
                    outside_somewhere(p, bx, npos, o.hint.vertex, &orients, &mut 0, outside_depth(npos), opt.run, &mut lps)
                } else {
                    None
                };
                if let Some((g, vertex)) = proof {
                    return (BoxOutcome { class: Class::Outside { g, vertex }, hint: child, lps, witness: None, boxes, midpoint_fails: false }, vec![], false);
                }
                let (o, rest) = undecided(b, o.hint, stack, first_hint, lps, boxes);
                return (o, rest, false);
            }
            Class::Undecided => {
                // Every orientation coordinate still wider than its resolution is halved at once:
                // parts mostly pass only at the resolution, so the levels in between mostly fail
                // (cube8's frame map: 657,114 -> 535,593 box tests, the same volumes).
                let cut = (0..b.n).filter(|&k| (mask >> k) & 1 == 1 && b.width(k) > cfg.eps[k]).fold(0u32, |c, k| c | 1 << k);
                if cut == 0 {
                    let (o, rest) = undecided(b, o.hint, stack, first_hint, lps, boxes);
                    return (o, rest, false);
                }
                let hh = o.hint;
                let pieces = halves(&b, cut);
                stack.extend(pieces.into_iter().rev().map(|piece| (piece, hh)));
            }
        }
    }
    (BoxOutcome { class: Class::Inside, hint: first_hint.unwrap_or(*hint), lps, witness: None, boxes, midpoint_fails: false }, vec![], false)
}

/// How many pieces a position box at the resolution may be cut into (halving it in every position
/// coordinate at once, depth first) to prove it outside, the orientation that fails differing
/// across the box: 64, three halvings for planar robots, two for spatial ones. Fig. 8 at eps 0.05:
/// undecided 25.2 % of the frame without pieces, 14.3 % with 16 pieces, 12.9 % with 64 (5 % more
/// instructions than 16); the cube8 frame at eps 0.05, with the orientations of
/// ORIENTATION_STEPS: 19.5 % with 64 pieces, 17.9 % with 512, which took 51 % more instructions
/// (the octant x, y, z >= 0: 12.0 -> 18.2 G).
const OUTSIDE_PIECES: u32 = 64;

/// The halvings that cut a position box into at most OUTSIDE_PIECES pieces.
fn outside_depth(npos: usize) -> u32 {
    OUTSIDE_PIECES.ilog2() / npos as u32
}

/// Orientations tried by [`outside_somewhere`]: the corners of the range first (where failures
/// mostly are), then each free orientation coordinate at ORIENTATION_STEPS + 1 evenly spaced values,
/// ends included. With two free angles the failing orientation of a piece is often on an edge of
/// the range: the cube8 frame at eps 0.05 (halved twice), undecided 20.85 % with the corners alone,
/// 20.2 % with 2 steps, 19.5 % with 4 (the octant x, y, z >= 0: 9.42 -> 12.04 G instructions, 64 pieces);
/// Fig. 8 (one angle) gains nothing, for 2 % more instructions.
const ORIENTATION_STEPS: usize = 4;

/// The orientations of `bx`'s range to try, `steps` per free coordinate (corners first), each at
/// the box's centre position.
fn orientations_to_try(bx: &PoseBox, npos: usize, steps: usize) -> Vec<[f64; MAXN]> {
    let mut out = bx.corners_from(npos);
    let free: Vec<usize> = (npos..bx.n).filter(|&k| bx.width(k) > 0.0).collect();
    for c in 0..(steps + 1).pow(free.len() as u32) {
        let mut x = bx.mid();
        let (mut r, mut end) = (c, true);
        for &k in &free {
            let i = r % (steps + 1);
            r /= steps + 1;
            end &= i == 0 || i == steps;
            x[k] = if i == steps { bx.hi[k] } else { bx.lo[k] + bx.width(k) * i as f64 / steps as f64 };
        }
        if !end {
            out.push(x);
        }
    }
    out
}

/// Proves the position box `bx` outside: at one of the orientations `orients` (a part's
/// midpoint, where the outside proofs of `test_box` are made, is within half a part of where the
/// failures are at best), or, with `depth` left, each of its halves in every position coordinate
/// by the same rule: the halves cover the box, so an orientation that fails at every position of
/// each (not the same for all) makes the box outside. `vertex`: the wrench that failed nearby,
/// tried alone at each orientation. Returns the first piece's proof; `first` is the index of the
/// orientation to try first (the one that proved the last piece: neighbours mostly fail alike).
#[allow(clippy::too_many_arguments)]
fn outside_somewhere(
    p: &Problem,
    bx: &PoseBox,
    npos: usize,
    vertex: Option<usize>,
    orients: &[[f64; MAXN]],
    first: &mut usize,
    depth: u32,
    run: u64,
    lps: &mut usize,
) -> Option<([f64; MAXN], usize)> {
    for i in std::iter::once(*first).chain((0..orients.len()).filter(|&i| i != *first)) {
        if let Some(proof) = outside_at_orientation(p, bx, npos, &orients[i], vertex, run, lps) {
            *first = i;
            return Some(proof);
        }
    }
    if depth == 0 {
        return None;
    }
    let mut proof = None;
    for half in halves(bx, (1u32 << npos) - 1) {
        let piece = outside_somewhere(p, &half, npos, vertex, orients, first, depth - 1, run, lps)?;
        proof.get_or_insert(piece);
    }
    proof
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Position boxes proven outside at the orientations of `orientations_to_try` (whole, or piece
    /// by piece) over a layer of boxes of side `side`: at sampled positions of each, one of those
    /// orientations fails the point test. Returns how many boxes were proven outside, and how
    /// many of them needed an orientation inside the range (not a corner) somewhere.
    fn outside_proofs_fail_at_every_sampled_position(p: &Problem, npos: usize, lo: [f64; 3], side: f64, count: usize) -> (usize, usize) {
        let (mut proven, mut inner, mut lps) = (0, 0, 0);
        let mut seed = 7u64;
        let mut uniform = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let ws = p.workspace;
        let orients = orientations_to_try(&ws, npos, ORIENTATION_STEPS);
        let corners = ws.corners_from(npos).len();
        for i in 0..count {
            for j in 0..count {
                let mut bx = ws;
                for (k, c) in [(0, i), (1, j)] {
                    bx.lo[k] = lo[k] + side * c as f64;
                    bx.hi[k] = bx.lo[k] + side;
                }
                if npos == 3 {
                    bx.lo[2] = lo[2];
                    bx.hi[2] = lo[2] + side;
                }
                let Some(_) = outside_somewhere(p, &bx, npos, None, &orients, &mut 0, outside_depth(npos), 0, &mut lps) else { continue };
                assert!(!(0..npos).all(|k| bx.lo[k] <= 0.0 && 0.0 <= bx.hi[k]), "the box around the centre was proven outside");
                proven += 1;
                let mut needs_inner = false;
                for _ in 0..20 {
                    let mut x = bx.mid();
                    for (k, xk) in x.iter_mut().enumerate().take(npos) {
                        *xk = bx.lo[k] + bx.width(k) * uniform();
                    }
                    let fails = |o: &[f64; MAXN]| {
                        let mut y = x;
                        y[npos..bx.n].copy_from_slice(&o[npos..bx.n]);
                        !crate::point::point_check(&p.robot, &p.req, &y[..bx.n], true).feasible
                    };
                    let at = orients.iter().position(fails);
                    assert!(at.is_some(), "position {:?} of a box proven outside is feasible at every orientation tried", &x[..npos]);
                    needs_inner |= at.unwrap() >= corners;
                }
                inner += needs_inner as usize;
            }
        }
        (proven, inner)
    }

    /// Fig. 8's robot, boxes of 0.03 m over the frame; the box around the centre, feasible at
    /// every orientation, is never proven outside.
    #[test]
    fn planar_outside_proofs_at_orientations_of_the_range_fail_somewhere_at_every_position() {
        let mut p = crate::examples::planar(0.2, -0.2, 0.0);
        let a = std::f64::consts::PI / 5.0;
        p.workspace = PoseBox::new(&[-0.49, -0.49, -a], &[0.49, 0.49, a]);
        let (proven, _) = outside_proofs_fail_at_every_sampled_position(&p, 2, [-0.49, -0.49, 0.0], 0.03, 32);
        assert!(proven > 100, "only {proven} boxes proven outside");
    }

    /// cube8's frame (two free angles, so orientations between the corners of the range are
    /// tried): boxes of 1/32 m in the layer z in [0.25, 0.28125]; some boxes need such an
    /// orientation, which is what makes the inner orientations worth trying.
    #[test]
    fn spatial_outside_proofs_at_orientations_of_the_range_fail_somewhere_at_every_position() {
        let mut p = crate::examples::cube8(1.0, 0.0);
        let a = std::f64::consts::PI / 12.0;
        p.workspace = PoseBox::new(&[-0.5, -0.5, -0.5, -a, -a, 0.0], &[0.5, 0.5, 0.5, a, a, 0.0]);
        let (proven, inner) = outside_proofs_fail_at_every_sampled_position(&p, 3, [-0.5, -0.5, 0.25], 1.0 / 32.0, 32);
        assert!(proven > 100 && inner > 0, "{proven} boxes proven outside, {inner} at an inner orientation");
    }

    /// The orientations tried lie in the range: its corners first, then the grid of
    /// ORIENTATION_STEPS + 1 values per free coordinate, each pose once; positions at the box's
    /// centre.
    #[test]
    fn orientations_to_try_are_the_range_grid_corners_first() {
        let b = PoseBox::new(&[0.0, 0.0, 0.0, -0.3, -0.2, 0.1], &[1.0, 1.0, 1.0, 0.3, 0.2, 0.1]);
        let o = orientations_to_try(&b, 3, 4);
        assert_eq!(o.len(), 25);
        for (i, x) in o.iter().enumerate() {
            assert!((0..3).all(|k| x[k] == 0.5) && x[5] == 0.1);
            assert!((3..5).all(|k| b.lo[k] <= x[k] && x[k] <= b.hi[k]));
            assert_eq!(i < 4, (3..5).all(|k| x[k] == b.lo[k] || x[k] == b.hi[k]), "{i}: {:?}", &x[3..5]);
            assert!(o[i + 1..].iter().all(|y| y != x));
        }
        assert!(o.iter().any(|x| (x[3] - 0.15).abs() < 1e-15 && x[4] == 0.0));
    }

    /// A total-orientation map cut by a budget of work, in rounds of one position box and of four,
    /// every slice's pending state run again: searches stopped midway go on where they stopped,
    /// so the slices test the boxes and parts of one uncut run, with its LPs and box tests.
    #[test]
    fn a_map_cut_by_its_work_budget_mid_search_is_the_uncut_map() {
        let mut p = crate::examples::cube8(1.0, 0.0);
        let a = std::f64::consts::PI / 12.0;
        p.workspace = PoseBox::new(&[0.0, 0.0, 0.0, -a, -a, 0.0], &[0.5, 0.5, 0.5, a, a, 0.0]);
        let mut cfg = Config::new([0.1; MAXN], Mode::Orient);
        cfg.threads = 1;
        let whole = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
        let sorted = |mut v: Vec<PoseBox>| {
            v.sort_by(|x, y| x.lo.partial_cmp(&y.lo).unwrap().then(x.hi.partial_cmp(&y.hi).unwrap()));
            v
        };
        for batch in [1, 4] {
            cfg.batch = batch;
            cfg.max_work = Some(2000);
            let mut todo: Vec<Pending> = vec![(p.workspace, Hint::default(), None, false)];
            let (mut boxes, mut lps, mut stopped) = (0, 0, 0);
            let (mut inside, mut outside, mut undecided) = (vec![], vec![], vec![]);
            while !todo.is_empty() {
                let (r, kept) = pave_pending(&p, std::mem::take(&mut todo), &cfg, &mut |_| false, true);
                // Each box of a round overshoots its share by a part test at most.
                assert!(r.status == Status::Complete || work(r.lps, r.boxes) < 2000 + 500 * batch as u64, "rounds of {batch}: {} units", work(r.lps, r.boxes));
                (boxes, lps) = (boxes + r.boxes, lps + r.lps);
                stopped += kept.iter().filter(|k| k.3).count();
                inside.extend(r.inside);
                outside.extend(r.outside);
                undecided.extend(r.undecided);
                todo = kept;
            }
            assert!(stopped > 0, "rounds of {batch}: no search stopped midway");
            assert_eq!((boxes, lps), (whole.boxes, whole.lps), "rounds of {batch}");
            assert_eq!(sorted(inside), sorted(whole.inside.clone()));
            assert_eq!(sorted(outside), sorted(whole.outside.clone()));
            assert_eq!(sorted(undecided), sorted(whole.undecided.clone()));
        }
    }

    /// Halving in several coordinates at once partitions the box: 2^d pieces, each of half the
    /// width in the cut coordinates and the whole width elsewhere, whose volumes add up and whose
    /// midpoints are all distinct, lower halves first.
    #[test]
    fn halves_partition_the_box() {
        let b = PoseBox::new(&[0.0, -1.0, 0.2, -0.5, 0.1], &[1.0, 1.0, 0.2, 0.5, 0.9]);
        for cut in [0b00001u32, 0b11000, 0b11011] {
            let pieces = halves(&b, cut);
            assert_eq!(pieces.len(), 1 << cut.count_ones());
            let total: f64 = pieces.iter().map(|c| c.volume()).sum();
            assert!((total - b.volume()).abs() < 1e-12);
            for c in &pieces {
                for k in 0..b.n {
                    let w = if (cut >> k) & 1 == 1 { 0.5 * b.width(k) } else { b.width(k) };
                    assert!((c.width(k) - w).abs() < 1e-15, "cut {cut:b}, coordinate {k}");
                    assert!(b.lo[k] <= c.lo[k] && c.hi[k] <= b.hi[k]);
                }
            }
            for (i, c) in pieces.iter().enumerate() {
                assert!(pieces[i + 1..].iter().all(|d| d.mid() != c.mid()), "cut {cut:b}: two pieces alike");
            }
            assert_eq!(pieces[0].lo, b.lo);
        }
    }
}
