//! The clearance pass: branch and prune over the workspace for the clearance checks alone, with
//! the paver's machinery (its configuration, bisection rule, thread pool, batches and budget).
//!
//! A separate pass rather than one more test in the paver's box test: a check proven for a box is
//! proven for all its sub-boxes, so each box carries the checks still open and its children test
//! only those; most pairs are proven on the first few boxes, and the pass is a small tree beside
//! the wrench tree. The verdicts are combined in Python (`solver.clearance`): true only if both
//! passes prove every box, false if either finds a witness.
//!
//! As in the paver, a batch's boxes are tested in parallel and recorded in batch order, with a
//! batch size that does not depend on the thread count: results do not either.

use std::time::Instant;

use rayon::prelude::*;

use crate::clearance::{BoxVerdict, Clearance, Frame, PointDistance, MAX_CHECKS};
use crate::paver::{choose_dim, thread_pool, Config, Mode, Progress, Status};
use crate::robot::{PoseBox, Problem, MAXN};

/// The checks still open for a box (bit k: check k).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Open([u64; 3]);

const _: () = assert!(MAX_CHECKS <= 192);

impl Open {
    pub fn all(k: usize) -> Open {
        let mut o = [0u64; 3];
        for c in 0..k {
            o[c / 64] |= 1 << (c % 64);
        }
        Open(o)
    }
    fn has(&self, c: usize) -> bool {
        (self.0[c / 64] >> (c % 64)) & 1 == 1
    }
    fn clear(&mut self, c: usize) {
        self.0[c / 64] &= !(1 << (c % 64));
    }
    fn is_empty(&self) -> bool {
        self.0 == [0; 3]
    }
}

/// A pose where a check is certainly below its requirement (nominal geometry).
#[derive(Clone, Copy, Debug)]
pub struct ClearanceWitness {
    pub check: usize,
    pub pose: [f64; MAXN],
    pub at: PointDistance,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxClass {
    Clear,
    /// Check `check` is below its requirement at every pose of the box (maps).
    Violated {
        check: usize,
    },
    Undecided,
}

#[derive(Clone, Copy, Debug)]
pub struct BoxOutcome {
    pub class: BoxClass,
    pub open: Open,
    pub witness: Option<ClearanceWitness>,
}

/// Test the open checks of one box. A witness is looked for at the centre in verification.
pub fn test_box(p: &Problem, clr: &Clearance, bx: &PoseBox, open: Open, verify: bool) -> BoxOutcome {
    let n = p.robot.n();
    let fb = Frame::new(&p.robot, clr, bx, true);
    let mid = bx.mid();
    // The centre's frame only for checks the box's own directions do not prove clear.
    let fc = std::cell::OnceCell::new();
    let centre = || fc.get_or_init(|| Frame::new(&p.robot, clr, &PoseBox::point(&mid[..n]), false));
    let mut left = open;
    let mut witness = None;
    let mut violated = None;
    for (k, c) in clr.checks.iter().enumerate() {
        if !open.has(k) {
            continue;
        }
        let (v, _, point) = clr.test(c, &fb, &centre, None);
        match v {
            BoxVerdict::Clear => left.clear(k),
            BoxVerdict::Violated => {
                violated.get_or_insert(k);
            }
            BoxVerdict::Undecided => {}
        }
        if verify && witness.is_none() {
            if let Some(at) = point.filter(|d| d.violated) {
                witness = Some(ClearanceWitness { check: k, pose: mid, at });
            }
        }
    }
    let class = match violated {
        Some(check) if !verify => BoxClass::Violated { check },
        _ if left.is_empty() => BoxClass::Clear,
        _ => BoxClass::Undecided,
    };
    BoxOutcome { class, open: left, witness }
}

#[derive(Clone, Debug, Default)]
pub struct ClearanceResult {
    pub status: Option<Status>,
    /// Boxes proven clear (maps only) and proven violated (maps only, with their check).
    pub clear: Vec<PoseBox>,
    pub violated: Vec<(PoseBox, usize)>,
    pub undecided: Vec<PoseBox>,
    pub witness: Option<ClearanceWitness>,
    pub boxes: u64,
    pub bisections: u64,
    pub n_clear: u64,
    pub n_violated: u64,
    pub seconds: f64,
    pub threads: usize,
    pub volume_clear: f64,
    pub volume_violated: f64,
    pub volume_undecided: f64,
    pub volume_total: f64,
}

/// Batches of at most this many boxes are tested on the calling thread.
const SEQUENTIAL: usize = 8;

/// The first violation at the centre or a corner of a start box, in order (the paver's
/// `check_corners`): interference is often at the workspace's extremes, which the pass would
/// reach only after many boxes (cube8 s = 0.3 against its platform: 12,415 boxes).
/// Only the checks not proven clear over the start box are looked at (a check proven clear is
/// violated nowhere in it): the same witness as looking at all, at a fraction of the cost.
fn start_corners(p: &Problem, clr: &Clearance, stack: &[(PoseBox, Open, Option<usize>)]) -> Option<ClearanceWitness> {
    let n = p.robot.n();
    for (b, _, _) in stack.iter().rev() {
        let fb = Frame::new(&p.robot, clr, b, true);
        let open: Vec<usize> = (0..clr.checks.len()).filter(|&k| clr.prove_clear(&clr.checks[k], &fb, None).is_none()).collect();
        if open.is_empty() {
            continue;
        }
        for x in std::iter::once(b.mid()).chain(b.corners_from(0)) {
            let f = Frame::new(&p.robot, clr, &PoseBox::point(&x[..n]), false);
            for &k in &open {
                let at = clr.at_point(&clr.checks[k], &f);
                if at.violated {
                    return Some(ClearanceWitness { check: k, pose: x, at });
                }
            }
        }
    }
    None
}

/// The clearance pass over `start` (Verify: stops at the first witness; Map: classifies).
pub fn pave(p: &Problem, clr: &Clearance, start: Vec<PoseBox>, cfg: &Config, progress: &mut dyn FnMut(&Progress) -> bool) -> ClearanceResult {
    let t0 = Instant::now();
    let pool = thread_pool(cfg.threads);
    let verify = cfg.mode == Mode::Verify;
    let volume_total = start.iter().map(|b| b.volume()).sum();
    let mut res = ClearanceResult { threads: pool.current_num_threads(), volume_total, ..ClearanceResult::default() };
    let all = Open::all(clr.checks.len());
    let mut stack: Vec<(PoseBox, Open, Option<usize>)> = start.into_iter().rev().map(|b| (b, all, None)).collect();
    let mut last_report = 0.0f64;
    let mask: u32 = (1 << p.robot.n()) - 1;
    let report = |res: &ClearanceResult, pending: usize, secs: f64| Progress {
        boxes: res.boxes,
        inside: res.n_clear,
        outside: res.n_violated,
        undecided: res.undecided.len() as u64,
        pending: pending as u64,
        volume_decided: if volume_total > 0.0 { ((res.volume_clear + res.volume_violated) / volume_total).min(1.0) } else { 0.0 },
        seconds: secs,
    };
    let mut status = Status::Complete;
    if verify && cfg.check_corners {
        res.witness = start_corners(p, clr, &stack);
    }
    while res.witness.is_none() && !stack.is_empty() {
        let secs = t0.elapsed().as_secs_f64();
        if cfg.time_limit.is_some_and(|t| secs >= t) {
            status = Status::TimeLimit;
            break;
        }
        let mut take = cfg.batch.min(stack.len());
        if let Some(maxb) = cfg.max_boxes {
            if res.boxes >= maxb {
                status = Status::BoxLimit;
                break;
            }
            take = take.min((maxb - res.boxes) as usize);
        }
        if secs - last_report >= cfg.report_every {
            last_report = secs;
            if progress(&report(&res, stack.len(), secs)) {
                status = Status::Cancelled;
                break;
            }
        }
        let batch = stack.split_off(stack.len() - take);
        let test = |(b, open, _): &(PoseBox, Open, Option<usize>)| test_box(p, clr, b, *open, verify);
        // A few boxes are tested here: handing them to the pool costs more than testing them
        // (a tree of 103 boxes took 0.8 ms, most of it in the pool's rounds). The same outcomes.
        let outcomes: Vec<BoxOutcome> =
            if take <= SEQUENTIAL { batch.iter().map(test).collect() } else { pool.install(|| batch.par_iter().map(test).collect()) };
        let mut children = vec![];
        for ((b, _, last), o) in batch.iter().zip(outcomes) {
            res.boxes += 1;
            match o.class {
                BoxClass::Clear => {
                    res.n_clear += 1;
                    res.volume_clear += b.volume();
                    if !verify {
                        res.clear.push(*b);
                    }
                }
                BoxClass::Violated { check } => {
                    res.n_violated += 1;
                    res.volume_violated += b.volume();
                    res.violated.push((*b, check));
                }
                BoxClass::Undecided => {
                    if verify && res.witness.is_none() {
                        res.witness = o.witness;
                    }
                    match choose_dim(b, &cfg.eps, cfg.bisection, *last, mask) {
                        None => {
                            res.volume_undecided += b.volume();
                            res.undecided.push(*b);
                        }
                        Some(k) => {
                            res.bisections += 1;
                            let (l, r) = b.split(k, 0.5 * (b.lo[k] + b.hi[k]));
                            children.push((r, o.open, Some(k)));
                            children.push((l, o.open, Some(k)));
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
    if res.witness.is_none() {
        for (b, _, _) in stack.into_iter().rev() {
            res.volume_undecided += b.volume();
            res.undecided.push(b);
        }
    } else {
        res.undecided.clear();
    }
    res.status = Some(status);
    res.seconds = t0.elapsed().as_secs_f64();
    progress(&report(&res, 0, res.seconds));
    res
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clearance::{Other, Spec};
    use crate::examples::{cube8, planar};

    fn spec(cables: f64) -> Spec {
        Spec { cables: Some(cables), platform: Some(cables), exempt_cables: 2.0 * cables, exempt_platform: 2.0 * cables, body: None }
    }

    #[test]
    fn planar_crossing_gives_a_witness_and_cube8_is_clear() {
        let p = planar(0.2, -0.1, 0.0);
        let clr = Clearance::new(&p.robot, &spec(0.005));
        let cfg = Config::new([0.01; MAXN], Mode::Verify);
        let r = pave(&p, &clr, vec![p.workspace], &cfg, &mut |_| false);
        let w = r.witness.expect("crossing cables");
        let c = clr.checks[w.check];
        assert!(w.at.violated && w.at.upper < 0.005);
        assert!(matches!((c.i, c.other), (0, Other::Cable(3)) | (1, Other::Cable(2))), "{c:?}");
        // Verdicts do not depend on the thread count.
        let mut cfg1 = cfg.clone();
        cfg1.threads = 1;
        let r1 = pave(&p, &clr, vec![p.workspace], &cfg1, &mut |_| false);
        assert_eq!(r1.witness.unwrap().pose, w.pose);

        // cube8's cables 2 and 6 (1 and 5 here) cross at the home pose, by its symmetry.
        let p = cube8(0.3, 0.001);
        let clr = Clearance::new(&p.robot, &spec(0.01));
        let r = pave(&p, &clr, vec![p.workspace], &Config::new([0.05; MAXN], Mode::Verify), &mut |_| false);
        let w = r.witness.expect("cube8's crossing");
        assert!(w.at.upper < 1e-9, "{w:?}");
        // The paper's planar robot with hp = 0.2: its cables and platform are clear everywhere.
        let p = planar(0.2, 0.2, 0.001);
        let clr = Clearance::new(&p.robot, &spec(0.005));
        let r = pave(&p, &clr, vec![p.workspace], &Config::new([0.01; MAXN], Mode::Verify), &mut |_| false);
        println!("planar hp 0.2 clearance: boxes {} undecided {} secs {:.4}", r.boxes, r.undecided.len(), r.seconds);
        assert!(r.witness.is_none() && r.undecided.is_empty() && r.status == Some(Status::Complete));
    }

    /// A box is clear only when every check was proven on it or on a box holding it: poses and
    /// geometries sampled in the clear boxes of a map where some checks are proven on the first
    /// box and others never (planar hp = -0.1: cables 1 and 4, and 2 and 3, cross at small
    /// orientations and part towards +-1.2 rad; the other four pairs are proven on the first boxes)
    /// keep every pair apart, by a distance computed here by sampling. Fails if a box inherits a
    /// check's proof it does not have (e.g. all checks closed once one is).
    #[test]
    fn clear_boxes_hold_every_check_that_was_pruned() {
        use crate::clearance::tests::seg_dist;
        let tol = 0.001;
        let p = planar(0.2, -0.1, tol);
        let need = 0.01;
        let spec = Spec { cables: Some(need), platform: None, exempt_cables: 0.02, exempt_platform: 0.0, body: None };
        let clr = Clearance::new(&p.robot, &spec);
        let ws = PoseBox::new(&[-0.1, -0.1, -1.2], &[0.1, 0.1, 1.2]);
        let r = pave(&p, &clr, vec![ws], &Config::new([0.04; MAXN], Mode::Map), &mut |_| false);
        assert!(r.n_clear > 20 && r.n_violated > 20, "clear {} violated {}", r.n_clear, r.n_violated);
        let mut seed = 99u64;
        let mut rnd = || crate::testrng::uniform(&mut seed);
        for k in 0..r.clear.len() * 4 {
            let b = r.clear[k % r.clear.len()];
            let x: Vec<f64> = (0..3).map(|d| b.lo[d] + (b.hi[d] - b.lo[d]) * rnd()).collect();
            let (c, s) = (x[2].cos(), x[2].sin());
            let mut ends = vec![];
            for i in 0..4 {
                let mut a = p.robot.anchors[i];
                let mut q = p.robot.attachments[i];
                for d in 0..2 {
                    a[d] += (2.0 * rnd() - 1.0) * tol;
                    q[d] += (2.0 * rnd() - 1.0) * tol;
                }
                let bi = [x[0] + c * q[0] - s * q[1], x[1] + s * q[0] + c * q[1], 0.0];
                ends.push((bi, a));
            }
            for i in 0..4 {
                for j in i + 1..4 {
                    let d = seg_dist(ends[i].0, ends[i].1, ends[j].0, ends[j].1);
                    assert!(d >= need, "cables {i} {j} at {x:?} in clear box {b:?}: {d}");
                }
            }
        }
    }

    #[test]
    fn maps_classify_violated_boxes() {
        // cube8 at the centre position: cables 2 and 6 cross at zero orientation (their attachments'
        // difference is parallel to their anchors'), and part as the platform turns.
        let p = cube8(0.3, 0.0);
        let clr = Clearance::new(&p.robot, &spec(0.01));
        let bx = PoseBox::new(&[0.0, 0.0, 0.0, -0.2, -0.2, 0.0], &[0.0, 0.0, 0.0, 0.2, 0.2, 0.0]);
        let r = pave(&p, &clr, vec![bx], &Config::new([0.005; MAXN], Mode::Map), &mut |_| false);
        println!("map: clear {} violated {} undecided {}", r.n_clear, r.n_violated, r.undecided.len());
        assert!(r.n_violated > 0 && r.n_clear > 0);
        let total = r.volume_clear + r.volume_violated + r.volume_undecided;
        assert!((total - r.volume_total).abs() < 1e-9 * r.volume_total);
    }
}
