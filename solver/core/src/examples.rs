//! The paper's robots, for the core's own tests and profiling (Python has its own, richer,
//! `solver.examples`; these mirror the ones the tests and benchmarks need).

use crate::robot::{Kind, PoseBox, Problem, Requirements, Robot};

pub fn planar(lp: f64, hp: f64, tol: f64) -> Problem {
    let a = [[0.5, 0.5, 0.0], [-0.5, 0.5, 0.0], [-0.5, -0.5, 0.0], [0.5, -0.5, 0.0]];
    let b = [[lp / 2.0, hp / 2.0, 0.0], [-lp / 2.0, hp / 2.0, 0.0], [-lp / 2.0, -hp / 2.0, 0.0], [lp / 2.0, -hp / 2.0, 0.0]];
    let t = std::f64::consts::PI / 5.0;
    Problem {
        robot: Robot::new(Kind::Planar, a.to_vec(), b.to_vec(), tol, tol),
        req: Requirements { tau_min: vec![1.0; 4], tau_max: vec![50.0; 4], f_min: vec![-10.0, -10.0, -0.5], f_max: vec![10.0, 10.0, 0.5] },
        workspace: PoseBox::new(&[-0.2, -0.2, -t], &[0.2, 0.2, t]),
    }
}

pub fn cube8(s: f64, tol: f64) -> Problem {
    let k = 0.2 / (2.0 * 2f64.sqrt());
    let a =
        [[-0.5, -0.5, 0.5], [-0.5, 0.5, -0.5], [-0.5, -0.5, -0.5], [0.5, 0.5, -0.5], [0.5, -0.5, -0.5], [0.5, 0.5, 0.5], [-0.5, 0.5, 0.5], [0.5, -0.5, 0.5]];
    let bb =
        [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0], [-1.0, -1.0, 1.0]];
    let b: Vec<[f64; 3]> = bb.iter().map(|v| [k * v[0], k * v[1], k * v[2]]).collect();
    let t = std::f64::consts::PI / 12.0;
    let h = s / 2.0;
    Problem {
        robot: Robot::new(Kind::Spatial, a.to_vec(), b, tol, tol),
        req: Requirements {
            tau_min: vec![1.0; 8],
            tau_max: vec![540.0; 8],
            f_min: vec![-10.0, -10.0, -10.0, -0.5, -0.5, -0.5],
            f_max: vec![10.0, 10.0, 10.0, 0.5, 0.5, 0.5],
        },
        workspace: PoseBox::new(&[-h, -h, -h, -t, -t, 0.0], &[h, h, h, t, t, 0.0]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paver::{pave, Config, Mode};

    fn eps(p: &Problem, e: f64) -> [f64; 6] {
        let mut x = [e; 6];
        for k in 0..p.robot.n() {
            x[k] = e;
        }
        x
    }

    #[test]
    fn planar_outcomes_of_the_paper() {
        for (hp, expect_true) in [(0.2, false), (0.1, false), (0.0, false), (-0.1, true), (-0.2, true)] {
            let p = planar(0.2, hp, 0.0);
            let cfg = Config::new(eps(&p, 0.01), Mode::Verify);
            let r = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
            println!("hp {hp}: witness {:?} undecided {} boxes {} lps {} secs {:.4}", r.witness.is_some(), r.undecided.len(), r.boxes, r.lps, r.seconds);
            if expect_true {
                assert!(r.witness.is_none() && r.undecided.is_empty(), "hp {hp} should be proven inside");
            } else {
                assert!(r.witness.is_some(), "hp {hp} should be proven not inside");
            }
        }
    }

    #[test]
    fn cube8_large_workspace_has_a_proven_outside_corner_and_small_one_none() {
        let p = cube8(0.4, 0.0);
        let cfg = Config::new(eps(&p, 0.05), Mode::Verify);
        let r = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
        let w = r.witness.expect("s = 0.4 has an infeasible corner pose");
        for k in 0..6 {
            assert!(p.workspace.lo[k] <= w.bx.lo[k] && w.bx.hi[k] <= p.workspace.hi[k]);
        }
        let p = cube8(0.2, 0.0);
        let mut cfg = Config::new(eps(&p, 0.05), Mode::Verify);
        cfg.max_boxes = Some(1500);
        let r = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
        assert!(r.witness.is_none(), "s = 0.2 is feasible at every sampled pose");
        assert!(r.n_inside > 0);
    }

    #[test]
    fn total_orientation_map_of_fig8_is_consistent_with_point_tests() {
        let mut p = planar(0.2, -0.2, 0.0);
        let t = std::f64::consts::PI / 5.0;
        p.workspace = PoseBox::new(&[-0.45, -0.45, -t], &[0.45, 0.45, t]);
        let cfg = Config::new([0.05; 6], Mode::Orient);
        let r = pave(&p, vec![p.workspace], &cfg, &mut |_| false);
        let total = r.volume_inside + r.volume_outside + r.volume_undecided;
        assert!((total - r.volume_total).abs() < 1e-9 * r.volume_total);
        assert!(r.volume_inside > 0.0 && r.volume_outside > 0.0);
        // Every returned box spans the whole orientation range.
        for b in r.inside.iter().chain(&r.outside).chain(&r.undecided) {
            assert_eq!((b.lo[2], b.hi[2]), (-t, t));
        }
        // Inside boxes: all orientations feasible at their centres; outside: some orientation fails.
        for b in r.inside.iter().take(40) {
            let c = b.mid();
            for k in 0..=10 {
                let phi = -t + 2.0 * t * k as f64 / 10.0;
                assert!(crate::point::point_check(&p.robot, &p.req, &[c[0], c[1], phi], true).feasible);
            }
        }
        // An outside proof holds at one orientation, the midpoint of an orientation sub-box: a
        // point of the dyadic grid one level below the resolution (2t / 32 <= 0.05 < 2t / 16).
        for b in r.outside.iter().take(40) {
            let c = b.mid();
            let some_fail = (0..=64).any(|k| {
                let phi = -t + 2.0 * t * k as f64 / 64.0;
                !crate::point::point_check(&p.robot, &p.req, &[c[0], c[1], phi], true).feasible
            });
            assert!(some_fail);
        }
        println!(
            "fig8 eps 0.05: boxes {} inside {:.4} outside {:.4} undecided {:.4} secs {:.3}",
            r.boxes, r.volume_inside, r.volume_outside, r.volume_undecided, r.seconds
        );
    }
}
