//! The exact point test: at one pose (nominal geometry), for every vertex f_y of the wrench box,
//! is there a tension vector tau in [tau_min, tau_max] with W(x) tau = f_y? By convexity of the
//! available wrench set, the pose is wrench-feasible iff every vertex is producible.
//!
//! This is a floating-point test (a user's grid check, done well); verdicts about boxes never rest
//! on it alone.

use crate::lp::{Lp, LpStatus};
use crate::robot::{Requirements, Robot, MAXN};
use crate::wrench::point_matrix;

#[derive(Clone, Debug)]
pub struct VertexOutcome {
    pub vertex: usize,
    pub wrench: Vec<f64>,
    pub feasible: bool,
    pub tensions: Option<Vec<f64>>,
}

#[derive(Clone, Debug)]
pub struct PointOutcome {
    pub feasible: bool,
    pub vertices: Vec<VertexOutcome>,
    pub lengths: Vec<f64>,
    pub lps: usize,
}

/// Visit order of the wrench vertices: Gray code, so that consecutive LPs differ in one entry of
/// the right-hand side and the previous basis is a good start.
pub fn gray(k: usize) -> usize {
    k ^ (k >> 1)
}

/// A feasibility LP W tau = f, tau in bounds, ready to be reused across right-hand sides.
pub fn equality_lp(w: &[[f64; crate::robot::MAXM]; MAXN], n: usize, m: usize, req: &Requirements) -> Lp {
    let mut lp = Lp::new(n, m);
    for r in 0..n {
        for j in 0..m {
            lp.set(r, j, w[r][j]);
        }
    }
    lp.xl.copy_from_slice(&req.tau_min);
    lp.xu.copy_from_slice(&req.tau_max);
    lp
}

/// Row scaling so that force and moment rows weigh alike in the LP tolerances.
pub fn row_scale(w: &[[f64; crate::robot::MAXM]; MAXN], n: usize, m: usize) -> [f64; MAXN] {
    let mut s = [1.0; MAXN];
    for r in 0..n {
        let mx = (0..m).fold(0.0f64, |a, j| a.max(w[r][j].abs()));
        s[r] = if mx > 0.0 { 1.0 / mx } else { 1.0 };
    }
    s
}

/// Point test for every vertex of the wrench box (or, with `stop_at_first`, until one fails).
pub fn point_check(robot: &Robot, req: &Requirements, x: &[f64], stop_at_first: bool) -> PointOutcome {
    let n = robot.n();
    let m = robot.m();
    let (mut w, rho) = point_matrix(robot, x);
    let scale = row_scale(&w, n, m);
    for r in 0..n {
        for j in 0..m {
            w[r][j] *= scale[r];
        }
    }
    let mut lp = equality_lp(&w, n, m, req);
    let mut vertices = Vec::new();
    let mut feasible = true;
    let mut f = [0.0; MAXN];
    let mut lps = 0;
    for k in 0..req.vertex_count() {
        let y = gray(k);
        if req.vertex_is_duplicate(y) {
            continue;
        }
        req.wrench_vertex(y, &mut f);
        for r in 0..n {
            lp.rl[r] = f[r] * scale[r];
            lp.ru[r] = f[r] * scale[r];
        }
        lps += 1;
        let st = lp.solve();
        let ok = st == LpStatus::Optimal;
        feasible &= ok;
        vertices.push(VertexOutcome { vertex: y, wrench: f[..n].to_vec(), feasible: ok, tensions: if ok { Some(lp.x().to_vec()) } else { None } });
        if !ok && stop_at_first {
            break;
        }
    }
    vertices.sort_by_key(|v| v.vertex);
    PointOutcome { feasible, vertices, lengths: rho[..m].to_vec(), lps }
}
