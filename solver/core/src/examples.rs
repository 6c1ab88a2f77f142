//! The paper's robots, for the core's own tests and profiling (Python has its own, richer,
//! `solver.examples`; these mirror the ones the tests and benchmarks need).

use crate::robot::{Kind, PoseBox, Problem, Requirements, Robot};

pub fn planar(lp: f64, hp: f64, tol: f64) -> Problem {
    let a = [[0.5, 0.5, 0.0], [-0.5, 0.5, 0.0], [-0.5, -0.5, 0.0], [0.5, -0.5, 0.0]];
    let b = [[lp / 2.0, hp / 2.0, 0.0], [-lp / 2.0, hp / 2.0, 0.0], [-lp / 2.0, -hp / 2.0, 0.0], [lp / 2.0, -hp / 2.0, 0.0]];
    let t = std::f64::consts::PI / 5.0;
    Problem {
        robot: Robot { kind: Kind::Planar, anchors: a.to_vec(), attachments: b.to_vec(), tol_anchor: tol, tol_attach: tol },
        req: Requirements { tau_min: vec![1.0; 4], tau_max: vec![50.0; 4], f_min: vec![-10.0, -10.0, -0.5], f_max: vec![10.0, 10.0, 0.5] },
        workspace: PoseBox::new(&[-0.2, -0.2, -t], &[0.2, 0.2, t]),
    }
}

pub fn cube8(s: f64, tol: f64) -> Problem {
    let k = 0.2 / (2.0 * 2f64.sqrt());
    let a = [
        [-0.5, -0.5, 0.5], [-0.5, 0.5, -0.5], [-0.5, -0.5, -0.5], [0.5, 0.5, -0.5],
        [0.5, -0.5, -0.5], [0.5, 0.5, 0.5], [-0.5, 0.5, 0.5], [0.5, -0.5, 0.5],
    ];
    let bb = [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0], [-1.0, -1.0, 1.0]];
    let b: Vec<[f64; 3]> = bb.iter().map(|v| [k * v[0], k * v[1], k * v[2]]).collect();
    let t = std::f64::consts::PI / 12.0;
    let h = s / 2.0;
    Problem {
        robot: Robot { kind: Kind::Spatial, anchors: a.to_vec(), attachments: b, tol_anchor: tol, tol_attach: tol },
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
}
