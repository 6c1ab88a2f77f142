//! Tensions with the largest margin at a box's centre matrix, and the centred tensions' room at each
//! wrench vertex (`Guide`): float guides for the certificate (its tensions to start from) and for the
//! midpoint test (LPs it can skip). No verdict rests on them.

use crate::linalg::{invert, FMat};
use crate::lp::{Lp, LpStatus};
use crate::meanvalue::{policy, MeanValue, Policy};
use crate::point::gray;
use crate::robot::{Requirements, MAXM, MAXN};
use crate::tensions::TensionBox;

/// Float guides for one box, computed once and shared by the midpoint test and the inside test:
/// the fixed policy, and for every vertex y of [f] the room of its centred tensions
/// c + P (f_y - A c) at the box centre (the least, over the cables, distance to the tension
/// bounds relative to the range; negative: outside the tension box). No verdict rests on them.
pub struct Guide {
    pub pol: Policy,
    pub room: [f64; 64],
}

/// The centred tensions' level, as a fraction of each tension range: the middle keeps the most
/// room. (A lower level, 0.15, proved a few more vertices but cost more than it saved: cube8
/// s=0.3, 5 % more instructions for 8 boxes fewer.)
pub const ALPHA: f64 = 0.5;

impl Guide {
    /// None when the centre matrix has no usable policy.
    pub fn new(mv: &MeanValue, tb: &TensionBox, req: &Requirements) -> Option<Guide> {
        let pol = policy(mv, tb)?;
        let (n, m) = (mv.a0.n, mv.a0.m);
        let count = req.vertex_count().min(64);
        let mut fc = [0.0; MAXN];
        let mut fr = [0.0; MAXN];
        for i in 0..n {
            fc[i] = 0.5 * (req.f_min[i] + req.f_max[i]);
            fr[i] = 0.5 * (req.f_max[i] - req.f_min[i]);
        }
        // Tensions at the centre of [f], then each vertex's offset along the policy's columns,
        // visiting the vertices in Gray-code order: each differs from the last in one component
        // of f, so its tensions in one step per cable.
        let tc = pol.centred(mv, tb, &fc, ALPHA);
        let mut t = [0.0; MAXM];
        let mut inv_range = [0.0; MAXM];
        for j in 0..m {
            t[j] = tc[j] - (0..n).map(|i| pol.p[j][i] * fr[i]).sum::<f64>();
            inv_range[j] = 1.0 / (tb.hi[j] - tb.lo[j]);
        }
        let mut room = [f64::NEG_INFINITY; 64];
        for k in 0..count {
            let y = gray(k);
            if k > 0 {
                let i = k.trailing_zeros() as usize;
                let step = if (y >> i) & 1 == 1 { 2.0 * fr[i] } else { -2.0 * fr[i] };
                for j in 0..m {
                    t[j] += pol.p[j][i] * step;
                }
            }
            room[y] = (0..m).map(|j| (t[j] - tb.lo[j]).min(tb.hi[j] - t[j]) * inv_range[j]).fold(f64::INFINITY, f64::min);
        }
        Some(Guide { pol, room })
    }

    /// The vertices among `which` (bit y: vertex y) whose centred tensions the centre matrix
    /// carries within the tension box: the midpoint test need not solve their LPs. (Asking the
    /// largest-margin tensions too, when the centred ones fail, cost more than the LPs it spared:
    /// Fig. 7's map, 15 % more instructions.)
    pub fn feasible_at_centre(&self, which: u64) -> u64 {
        (0..64).filter(|&y| (which >> y) & 1 == 1 && self.room[y] >= 0.0).fold(0, |mask, y| mask | 1 << y)
    }
}

/// Tensions for a wrench f at the centre matrix with the largest relative margin to the tension
/// bounds: maximise t with tau_j in [lo_j + t h_j, hi_j - t h_j] (h the half-ranges). With
/// tau = c + H u (c the centres), this is min ||u||_inf over B u = g, B = A H, g = f - A c, and
/// u = u0 + N w with u0 = B^T (B B^T)^-1 g and N a basis of the null space of B (d = m - n
/// columns). The LP is solved in its dual form, d + 1 rows and 2m columns:
///     max sum_j (lambda_j - mu_j) u0_j  s.t.  sum_j (lambda_j + mu_j) = 1,
///         sum_j (mu_j - lambda_j) N_j = 0,  lambda, mu >= 0,
/// whose row multipliers give back s = max |u_j| and w (as -y). Built once per box; each wrench
/// only changes the costs, so each solve starts from the last basis. With one null direction
/// (d = 1) no LP is built: `least_max_along` solves it in closed form.
pub struct MarginLp {
    lp: Option<Lp>,
    /// u0 = ginv (f - A c).
    ginv: [[f64; MAXN]; MAXM],
    null: [[f64; MAXM]; MAXM],
    d: usize,
    centre: [f64; MAXM],
    half: [f64; MAXM],
    a: [[f64; MAXM]; MAXN],
    n: usize,
    m: usize,
}

impl MarginLp {
    pub fn new(mv: &MeanValue, tb: &TensionBox) -> Option<MarginLp> {
        let n = mv.a0.n;
        let m = mv.a0.m;
        let (mut centre, mut half) = ([0.0; MAXM], [0.0; MAXM]);
        for j in 0..m {
            centre[j] = 0.5 * (tb.lo[j] + tb.hi[j]);
            half[j] = 0.5 * (tb.hi[j] - tb.lo[j]);
        }
        // B = A H, G = B B^T, ginv = B^T G^-1.
        let b = |r: usize, j: usize| mv.a0f.mid[r][j] * half[j];
        let mut g: FMat = [[0.0; MAXN]; MAXN];
        for r in 0..n {
            for s in 0..n {
                g[r][s] = (0..m).map(|j| b(r, j) * b(s, j)).sum();
            }
        }
        let gi = invert(&g, n)?;
        let mut ginv = [[0.0; MAXN]; MAXM];
        for j in 0..m {
            for c in 0..n {
                ginv[j][c] = (0..n).map(|r| b(r, j) * gi[r][c]).sum();
            }
        }
        // Null-space basis: Gram-Schmidt on the rows of I - ginv B (symmetric: its columns),
        // largest first. Each row is computed where it is needed, not stored: a 16 x 16 matrix
        // to zero and copy for the few rows that are used (Fig. 8 at eps 0.005: 2,844 -> 2,775 M
        // instructions).
        let row = |k: usize| {
            let mut v = [0.0; MAXM];
            for (i, x) in v.iter_mut().enumerate().take(m) {
                *x = if i == k { 1.0 } else { 0.0 } - (0..n).map(|r| ginv[k][r] * b(r, i)).sum::<f64>();
            }
            v
        };
        let norm = |v: &[f64; MAXM]| v[..m].iter().map(|x| x * x).sum::<f64>().sqrt();
        let mut norms = [0.0; MAXM];
        let mut order = [0usize; MAXM];
        for i in 0..m {
            norms[i] = norm(&row(i));
            order[i] = i;
        }
        order[..m].sort_by(|&x, &y| norms[y].total_cmp(&norms[x]));
        let mut null = [[0.0; MAXM]; MAXM];
        let mut d = 0;
        for &i in &order[..m] {
            if d == m - n {
                break;
            }
            let mut v = row(i);
            for k in 0..d {
                let dot: f64 = (0..m).map(|j| v[j] * null[k][j]).sum();
                for j in 0..m {
                    v[j] -= dot * null[k][j];
                }
            }
            let nv = norm(&v);
            if nv > 1e-8 {
                for j in 0..m {
                    null[d][j] = v[j] / nv;
                }
                d += 1;
            }
        }
        // One null direction (planar robots with four cables): solved in closed form, see
        // `least_max_along`.
        let mut out = MarginLp { lp: None, ginv, null, d, centre, half, a: mv.a0f.mid, n, m };
        if d > 1 {
            let mut lp = Lp::new(d + 1, 2 * m);
            lp.rl[0] = 1.0;
            lp.ru[0] = 1.0;
            for j in 0..m {
                lp.set(0, j, 1.0);
                lp.set(0, m + j, 1.0);
                for k in 0..d {
                    lp.set(1 + k, j, -out.null[k][j]);
                    lp.set(1 + k, m + j, out.null[k][j]);
                }
                lp.xl[j] = 0.0;
                lp.xu[j] = f64::INFINITY;
                lp.xl[m + j] = 0.0;
                lp.xu[m + j] = f64::INFINITY;
            }
            out.lp = Some(lp);
        }
        Some(out)
    }

    /// None when no tensions with positive margin exist (or the LP gives no answer).
    pub fn solve(&mut self, f: &[f64; MAXN]) -> Option<[f64; MAXM]> {
        let (n, m) = (self.n, self.m);
        let mut g = [0.0; MAXN];
        for r in 0..n {
            g[r] = f[r] - (0..m).map(|j| self.a[r][j] * self.centre[j]).sum::<f64>();
        }
        let mut u = [0.0; MAXM];
        for j in 0..m {
            u[j] = (0..n).map(|r| self.ginv[j][r] * g[r]).sum();
        }
        if self.d == 1 {
            let w = least_max_along(&u[..m], &self.null[0][..m]);
            for j in 0..m {
                u[j] += self.null[0][j] * w;
            }
        } else if let Some(lp) = &mut self.lp {
            // min -(lambda - mu) . u0
            for j in 0..m {
                lp.c[j] = -u[j];
                lp.c[m + j] = u[j];
            }
            if lp.solve() != LpStatus::Optimal {
                return None;
            }
            for k in 0..self.d {
                let w = -lp.y[1 + k];
                for j in 0..m {
                    u[j] += self.null[k][j] * w;
                }
            }
        }
        let s = u[..m].iter().fold(0.0f64, |a, x| a.max(x.abs()));
        if !(1.0 - s > 1e-9) {
            return None;
        }
        let mut t = [0.0; MAXM];
        for j in 0..m {
            t[j] = self.centre[j] + self.half[j] * u[j];
        }
        Some(t)
    }
}

/// The w minimising max_j |a_j + b_j w|: the maximum of these lines is convex and piecewise
/// linear, so its minimum lies where two of the lines +-(a_j + b_j w) cross (or anywhere, when
/// no b_j is non-zero). Candidates are all such crossings: m (m - 1) of them, each evaluated in m
/// steps, far cheaper than building the LP for small m.
fn least_max_along(a: &[f64], b: &[f64]) -> f64 {
    let worst = |w: f64| a.iter().zip(b).fold(0.0f64, |acc, (x, y)| acc.max((x + y * w).abs()));
    let (mut best_w, mut best) = (0.0, worst(0.0));
    for j in 0..a.len() {
        for k in j + 1..a.len() {
            for (num, den) in [(a[k] - a[j], b[j] - b[k]), (-(a[j] + a[k]), b[j] + b[k])] {
                if den != 0.0 {
                    let w = num / den;
                    let v = worst(w);
                    if v < best {
                        (best_w, best) = (w, v);
                    }
                }
            }
        }
    }
    best_w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::{cube8, planar};
    use crate::meanvalue::mean_value;
    use crate::robot::PoseBox;
    use crate::wrench::box_matrices;

    fn rnd(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The guide's rooms, built from the centre of [f] and the policy's columns, are those of the
    /// centred tensions computed vertex by vertex; vertices past the count have none.
    #[test]
    fn guide_rooms_are_the_centred_tensions_rooms() {
        let mut seed = 9u64;
        let mut checked = 0;
        for p in [planar(0.2, -0.2, 0.0), cube8(0.3, 0.001)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..40 {
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - 0.01;
                    hi[k] = c + 0.01;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let Some(guide) = Guide::new(&mv, &tb, &p.req) else { continue };
                let count = p.req.vertex_count();
                for y in 0..count {
                    let mut f = [0.0; MAXN];
                    p.req.wrench_vertex(y, &mut f);
                    let t = guide.pol.centred(&mv, &tb, &f, ALPHA);
                    let room = (0..m).map(|j| (t[j] - tb.lo[j]).min(tb.hi[j] - t[j]) / (tb.hi[j] - tb.lo[j])).fold(f64::INFINITY, f64::min);
                    assert!((guide.room[y] - room).abs() < 1e-9, "vertex {y}: {} against {room}", guide.room[y]);
                    assert_eq!((guide.feasible_at_centre(1 << y) >> y) & 1 == 1, guide.room[y] >= 0.0);
                }
                assert!(guide.room[count..].iter().all(|r| *r == f64::NEG_INFINITY));
                if count < 64 {
                    assert_eq!(guide.feasible_at_centre(!0) >> count, 0);
                }
                checked += 1;
            }
        }
        assert!(checked > 40, "only {checked} boxes checked");
    }

    /// The largest-margin tensions (closed form for the planar robots' one null direction, the
    /// dual LP for cube8's two) against the primal LP (maximise t over tau directly, 2m rows
    /// more): the same largest margin, and tensions that produce the wrench.
    #[test]
    fn margin_lp_matches_the_primal_lp() {
        use crate::lp::{Lp, LpStatus};
        let mut seed = 3u64;
        let mut compared = 0;
        for p in [planar(0.2, -0.2, 0.0), planar(0.3, 0.1, 0.0), cube8(0.3, 0.0), cube8(0.2, 0.001)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..100 {
                let mut x = [0.0; 6];
                for k in 0..n {
                    x[k] = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                }
                let bx = PoseBox::point(&x[..n]);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let Some(tb) = TensionBox::star_inside(&p.req, &whole) else { continue };
                let mut dual = MarginLp::new(&mv, &tb).unwrap();
                let mut f = [0.0; MAXN];
                p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut f);
                let mut lp = Lp::new(n + 2 * m, m + 1);
                for r in 0..n {
                    for j in 0..m {
                        lp.set(r, j, mv.a0f.mid[r][j]);
                    }
                    lp.rl[r] = f[r];
                    lp.ru[r] = f[r];
                }
                for j in 0..m {
                    let h = 0.5 * (tb.hi[j] - tb.lo[j]);
                    lp.set(n + j, j, 1.0 / h);
                    lp.set(n + j, m, -1.0);
                    lp.rl[n + j] = tb.lo[j] / h;
                    lp.ru[n + j] = f64::INFINITY;
                    lp.set(n + m + j, j, 1.0 / h);
                    lp.set(n + m + j, m, 1.0);
                    lp.rl[n + m + j] = f64::NEG_INFINITY;
                    lp.ru[n + m + j] = tb.hi[j] / h;
                    lp.xl[j] = tb.lo[j];
                    lp.xu[j] = tb.hi[j];
                }
                lp.xl[m] = -1.0;
                lp.xu[m] = 1.0;
                lp.c[m] = -1.0;
                let t_primal = match lp.solve() {
                    LpStatus::Optimal => lp.x()[m],
                    LpStatus::Infeasible => -1.0,
                    other => panic!("primal LP: {other:?}"),
                };
                match dual.solve(&f) {
                    None => assert!(t_primal < 1e-6, "dual found no margin, primal {t_primal}"),
                    Some(tau) => {
                        let t = (0..m).map(|j| (tau[j] - tb.lo[j]).min(tb.hi[j] - tau[j]) / (0.5 * (tb.hi[j] - tb.lo[j]))).fold(f64::INFINITY, f64::min);
                        assert!((t - t_primal).abs() < 1e-7, "margin {t} vs primal {t_primal}");
                        for r in 0..n {
                            let s: f64 = (0..m).map(|j| mv.a0f.mid[r][j] * tau[j]).sum();
                            assert!((s - f[r]).abs() < 1e-8 * (1.0 + f[r].abs()), "row {r}: {s} vs {}", f[r]);
                        }
                        compared += 1;
                    }
                }
            }
        }
        assert!(compared > 100, "only {compared} margins compared");
    }
}
