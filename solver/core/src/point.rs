//! The exact point test: at one pose (nominal geometry), for every vertex f_y of the wrench box,
//! is there a tension vector tau in [tau_min, tau_max] with W(x) tau = f_y? By convexity of the
//! available wrench set, the pose is wrench-feasible iff every vertex is producible.
//!
//! This is a floating-point test (a user's grid check, done well); verdicts about boxes never rest
//! on it alone.

use crate::linalg::invert;
use crate::lp::{Lp, LpStatus};
use crate::robot::{Requirements, Robot, MAXM, MAXN};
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

/// W tau = f in closed form when the null space of W has one direction (planar robots with four
/// cables): tau = tau0(f) + t N with tau0 = W^T (W W^T)^-1 f, and each cable's bounds make an
/// interval of t. A float guide like the LP it spares: only a clear answer is taken.
pub struct OneNullDirection {
    pinv: [[f64; MAXN]; MAXM],
    null: [f64; MAXM],
    n: usize,
    m: usize,
}

impl OneNullDirection {
    /// None unless m = n + 1 and W W^T is invertible.
    pub fn new(w: &[[f64; MAXM]; MAXN], n: usize, m: usize) -> Option<OneNullDirection> {
        if m != n + 1 {
            return None;
        }
        let mut g = [[0.0; MAXN]; MAXN];
        for r in 0..n {
            for s in 0..n {
                g[r][s] = (0..m).map(|j| w[r][j] * w[s][j]).sum();
            }
        }
        let gi = invert(&g, n)?;
        let mut pinv = [[0.0; MAXN]; MAXM];
        for j in 0..m {
            for c in 0..n {
                pinv[j][c] = (0..n).map(|r| w[r][j] * gi[r][c]).sum();
            }
        }
        // N: the longest column of I - pinv W, normalised.
        let (mut null, mut best) = ([0.0; MAXM], 0.0);
        for i in 0..m {
            let mut v = [0.0; MAXM];
            for k in 0..m {
                v[k] = if i == k { 1.0 } else { 0.0 } - (0..n).map(|r| pinv[k][r] * w[r][i]).sum::<f64>();
            }
            let norm = v[..m].iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > best {
                best = norm;
                null = v.map(|x| x / norm);
            }
        }
        (best > 1e-6).then_some(OneNullDirection { pinv, null, n, m })
    }

    /// Whether some tau in [lo, hi] produces f with room to spare (`room`, in tension units, on
    /// the interval of t): true is clear; false means "ask the LP".
    pub fn clearly_feasible(&self, f: &[f64], lo: &[f64], hi: &[f64], room: f64) -> bool {
        let (mut tlo, mut thi) = (f64::NEG_INFINITY, f64::INFINITY);
        for j in 0..self.m {
            let t0: f64 = (0..self.n).map(|c| self.pinv[j][c] * f[c]).sum();
            let nj = self.null[j];
            if nj.abs() < 1e-9 {
                if t0 < lo[j] + room || t0 > hi[j] - room {
                    return false;
                }
                continue;
            }
            let (a, b) = ((lo[j] - t0) / nj, (hi[j] - t0) / nj);
            let (a, b) = if nj > 0.0 { (a, b) } else { (b, a) };
            tlo = tlo.max(a);
            thi = thi.min(b);
        }
        thi - tlo > room
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::planar;

    /// The closed form's clear answers agree with the LP, and it gives many: over random poses of
    /// feasible and infeasible planar robots and every wrench vertex, "clearly feasible" is never
    /// said of an infeasible vertex, and is said of most feasible ones.
    #[test]
    fn one_null_direction_agrees_with_the_lp() {
        let mut seed = 11u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut clear, mut feasible, mut infeasible) = (0, 0, 0);
        for hp in [-0.2, 0.1, 0.2] {
            let p = planar(0.2, hp, 0.0);
            let (n, m) = (p.robot.n(), p.robot.m());
            for _ in 0..200 {
                let x = [-0.45 + 0.9 * rnd(), -0.45 + 0.9 * rnd(), -1.0 + 2.0 * rnd()];
                let (mut w, _) = point_matrix(&p.robot, &x);
                let scale = row_scale(&w, n, m);
                for r in 0..n {
                    for j in 0..m {
                        w[r][j] *= scale[r];
                    }
                }
                let one = OneNullDirection::new(&w, n, m).expect("four cables, full rank");
                let mut lp = equality_lp(&w, n, m, &p.req);
                let mut f = [0.0; MAXN];
                for y in 0..p.req.vertex_count() {
                    p.req.wrench_vertex(y, &mut f);
                    let fs: Vec<f64> = (0..n).map(|r| f[r] * scale[r]).collect();
                    lp.rl[..n].copy_from_slice(&fs);
                    lp.ru[..n].copy_from_slice(&fs);
                    let ok = lp.solve() == LpStatus::Optimal;
                    let says = one.clearly_feasible(&fs, &p.req.tau_min, &p.req.tau_max, 1e-6 * 50.0);
                    assert!(!says || ok, "hp {hp}, pose {x:?}, vertex {y}: closed form feasible, LP not");
                    clear += says as usize;
                    feasible += ok as usize;
                    infeasible += !ok as usize;
                }
            }
        }
        assert!(infeasible > 200, "only {infeasible} infeasible vertices met");
        assert!(clear as f64 > 0.9 * feasible as f64, "clear answers for {clear} of {feasible} feasible vertices");
    }
}
