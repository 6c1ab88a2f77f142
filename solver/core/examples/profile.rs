//! Run one verification for profiling (one thread unless THREADS is set; BATCH sets the batch
//! size, MAX_BOXES a box budget), e.g. under `valgrind --tool=callgrind`:
//!     cargo build --release --example profile && valgrind --tool=callgrind target/release/examples/profile cube8 0.2 0.05 [rohn|no-rohn] [largest|round-robin]
//! The cube8 frame's total-orientation map: `profile cube8frame 0 EPS` (cube8octant, cube8inner:
//! octants of it), with MAX_BOXES for a shorter run.
//! (TOL sets the tolerance of anchors and attachments, e.g. TOL=0.001; GEOMETRY_SPLITS the
//! budget of geometry splits per pose box.)
//! The maps of the paper's Fig. 7 and Fig. 8 (planar lp 0.2, hp -0.2): `profile fig7 0 EPS`,
//! `profile fig8 0 EPS`.
//! The clearance pass (issue 18): `profile clearance HP EPS [wrench|pass|both]` verifies the planar
//! robot with hp = HP turning by +-0.1 rad (bench/bench_clearance.py's planar-hp-0.2-phi0.1 with HP
//! -0.2) against its platform body (5 mm; CABLES=0.005 adds the cable pairs, PHI=0.63 turns by +-0.63 rad): the wrench paver,
//! the clearance pass, or both (default), so that their instruction counts compare;
//! `profile clearance-cube8 S EPS [wrench|pass|both]` the same on cube8 (its workspace; TOL too).
use wfw_core::clearance::{Clearance, Spec};
use wfw_core::clearance_pave;
use wfw_core::examples::{cube8, planar};
use wfw_core::paver::{pave, Bisection, Config, Mode};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("planar");
    let s: f64 = args.get(2).and_then(|x| x.parse().ok()).unwrap_or(-0.1);
    let eps: f64 = args.get(3).and_then(|x| x.parse().ok()).unwrap_or(0.01);
    // TOL: the tolerance of anchors and attachments (m), 0 unless set.
    let tol: f64 = std::env::var("TOL").ok().and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let mut p = if which.starts_with("cube8") || which == "clearance-cube8" {
        cube8(s, tol)
    } else {
        planar(0.2, if which.starts_with("fig") { -0.2 } else { s }, tol)
    };
    // "cube8frame": the total-orientation map over the whole frame (the second argument is
    // unused there: MAX_BOXES sets a budget, so that counts are the same on every run);
    // "cube8octant": over its octant x, y, z >= 0 (about a twentieth of the work, for
    // comparisons); "cube8inner": over the octant x, y, z <= 0, which holds more of the inside
    // region (540 inside boxes against 142; a fifth of the work).
    let mode = match which {
        "cube8frame" | "cube8octant" | "cube8inner" | "fig8" => Mode::Orient,
        "fig7" => Mode::Map,
        _ => Mode::Verify,
    };
    if which == "cube8frame" || which == "cube8octant" || which == "cube8inner" {
        let a = std::f64::consts::PI / 12.0;
        let (lo, hi) = match which {
            "cube8frame" => (-0.5, 0.5),
            "cube8octant" => (0.0, 0.5),
            _ => (-0.5, 0.0),
        };
        p.workspace = wfw_core::robot::PoseBox::new(&[lo, lo, lo, -a, -a, 0.0], &[hi, hi, hi, a, a, 0.0]);
    }
    if which == "fig7" || which == "fig8" {
        let a = if which == "fig7" { std::f64::consts::PI / 4.0 } else { std::f64::consts::PI / 5.0 };
        p.workspace = wfw_core::robot::PoseBox::new(&[-0.49, -0.49, if which == "fig7" { a } else { -a }], &[0.49, 0.49, a]);
    }
    if which == "clearance" {
        // PHI: the orientation range (+-rad), 0.1 unless set.
        let t: f64 = std::env::var("PHI").ok().and_then(|v| v.parse().ok()).unwrap_or(0.1);
        p.workspace = wfw_core::robot::PoseBox::new(&[-0.2, -0.2, -t], &[0.2, 0.2, t]);
    }
    let mut cfg = Config::new([eps; 6], mode);
    cfg.threads = std::env::var("THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    cfg.max_boxes = std::env::var("MAX_BOXES").ok().and_then(|v| v.parse().ok());
    if let Some(b) = std::env::var("BATCH").ok().and_then(|v| v.parse().ok()) {
        cfg.batch = b;
    }
    // GEOMETRY_SPLITS: the budget of geometry splits per pose box (with TOL; 0: none).
    if let Some(k) = std::env::var("GEOMETRY_SPLITS").ok().and_then(|v| v.parse().ok()) {
        cfg.geometry_splits = k;
    }
    cfg.hull_rohn = args.get(4).map(String::as_str) != Some("no-rohn");
    if let Some(rule) = args.get(5) {
        cfg.bisection = match rule.as_str() {
            "round-robin" => Bisection::RoundRobin,
            _ => Bisection::LargestScaled,
        };
    }
    if which.starts_with("clearance") {
        let part = args.get(4).map(String::as_str).unwrap_or("both");
        if part != "pass" {
            let r = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
            println!("wrench: witness {} undecided {} boxes {} lps {}", r.witness.is_some(), r.undecided.len(), r.boxes, r.lps);
        }
        if part != "wrench" {
            let need = 0.005;
            let cables = std::env::var("CABLES").ok().and_then(|v| v.parse().ok());
            let spec = Spec { cables, platform: Some(need), exempt_cables: 2.0 * cables.unwrap_or(0.0), exempt_platform: 2.0 * need, body: None };
            let clr = Clearance::new(&p.robot, &spec);
            let reps: usize = std::env::var("REPS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
            for _ in 0..reps {
                let r = clearance_pave::pave(&p, &clr, vec![p.workspace], &cfg, &mut |_| false);
                println!("clearance: witness {} undecided {} boxes {} clear {}", r.witness.is_some(), r.undecided.len(), r.boxes, r.n_clear);
            }
        }
        return;
    }
    let r = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
    println!("witness {} undecided {} boxes {} lps {} seconds {:.4}", r.witness.is_some(), r.undecided.len(), r.boxes, r.lps, r.seconds);
    if !r.geometry_splits.is_empty() {
        println!("geometry splits {} boxes proven by them {}", r.geometry_splits.iter().sum::<u64>(), r.geometry_proven);
    }
    if mode != Mode::Verify {
        println!("inside {} outside {} volumes {:.4} / {:.4} / {:.4}", r.n_inside, r.n_outside, r.volume_inside, r.volume_outside, r.volume_undecided);
    }
}
