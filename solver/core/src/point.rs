//! The exact point test: at one pose (nominal geometry), for every vertex f_y of the wrench box,
//! is there a tension vector tau in [tau_min, tau_max] with W(x) tau = f_y? By convexity of the
//! available wrench set, the pose is wrench-feasible iff every vertex is producible.
//!
//! This is a floating-point test (a user's grid check, done well); verdicts about boxes never rest
//! on it alone.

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

thread_local! {
    /// The equality LP of this thread's last point test (`first_failure`), for the next one.
    static LAST_LP: std::cell::RefCell<Option<Lp>> = const { std::cell::RefCell::new(None) };
}

/// `equality_lp`, in the LP `give_back` last returned on this thread when it has this shape:
/// cold (its basis forgotten) and refilled, so that it solves as a new one would, bit for bit
/// (`Lp::start` sets every status, value and the inverse from scratch). Making and dropping its
/// fourteen vectors for every point test cost more than some of its solves (Fig. 8 at eps 0.05:
/// 179.0 -> 176.5 M instructions, Fig. 7 113.5 -> 111.8 M).
pub fn equality_lp_reused(w: &[[f64; crate::robot::MAXM]; MAXN], n: usize, m: usize, req: &Requirements) -> Lp {
    let Some(mut lp) = LAST_LP.with(|last| last.borrow_mut().take()).filter(|lp| lp.nr == n && lp.nc == m) else {
        return equality_lp(w, n, m, req);
    };
    lp.cold();
    for r in 0..n {
        for j in 0..m {
            lp.set(r, j, w[r][j]);
        }
    }
    lp.xl.copy_from_slice(&req.tau_min);
    lp.xu.copy_from_slice(&req.tau_max);
    lp.c.iter_mut().for_each(|c| *c = 0.0);
    lp
}

/// Keep `lp` (from `equality_lp_reused`) for this thread's next point test.
pub fn give_back(lp: Lp) {
    // At thread exit the slot may be gone: the LP is then simply dropped.
    let _ = LAST_LP.try_with(|last| *last.borrow_mut() = Some(lp));
}

/// Scales the rows of W so that force and moment rows weigh alike in the LP tolerances (each
/// row's largest entry becomes 1); returns the factors, by which f must be scaled too.
pub fn scale_rows(w: &mut [[f64; crate::robot::MAXM]; MAXN], n: usize, m: usize) -> [f64; MAXN] {
    let mut s = [1.0; MAXN];
    for r in 0..n {
        let mx = (0..m).fold(0.0f64, |a, j| a.max(w[r][j].abs()));
        s[r] = if mx > 0.0 { 1.0 / mx } else { 1.0 };
        for j in 0..m {
            w[r][j] *= s[r];
        }
    }
    s
}

/// W tau = f in closed form when the null space of W has one or two directions (four cables of
/// a planar robot, seven or eight of a spatial one): tau = tau0(f) + N t with tau0 = R f for a
/// right inverse R of W (W R = I) and N an orthonormal basis of the null space, and each cable's
/// bounds make a slab of t. With one direction the slabs are intervals; with two, whether the
/// (shrunk) polygon they make is empty is decided by eliminating one coordinate of t. A float
/// guide like the LP it spares: only a clear answer is taken.
///
/// Sized by the robot (N rows, M cables) where first_failure dispatches on its shape, MAXN x MAXM
/// otherwise (`n`, `m` then say how much is used): the MAXM-wide copies and zeroing of W, R and
/// N cost more than the elimination of a 3 x 4 or 6 x 8 matrix (with the certificate's `Bounds`:
/// Fig. 7's map 136.2 -> 130.4 M instructions, Fig. 8 at eps 0.05 215.3 -> 203.6 M, the same
/// boxes and LPs).
pub struct NullSpace<const N: usize, const M: usize> {
    /// R, row j being cable j's.
    right: [[f64; N]; M],
    /// Columns of N, row j being cable j's.
    null: [[f64; 2]; M],
    /// Cables whose row of N is zero, to rounding.
    flat: [bool; M],
    d: usize,
    n: usize,
    m: usize,
}

/// Below this, a cable's row of N counts as zero (its tension does not move in the null space).
const FLAT: f64 = 1e-9;

/// Below this (W's rows scaled to a largest entry of 1, `scale_rows`), an elimination pivot
/// counts as zero: W is taken as rank deficient and every vertex goes to the LP.
const RANK_TOL: f64 = 1e-7;

impl<const N: usize, const M: usize> NullSpace<N, M> {
    /// None unless m - n is 1 or 2 and W has full row rank (n <= N and m <= M).
    ///
    /// Gauss-Jordan elimination with complete pivoting turns W into [I | S] on n pivot columns
    /// (the largest entry left each time), with E, the product of the row operations, the
    /// inverse of W's pivot columns: tau = E f on those, 0 on the others, solves W tau = f, and
    /// each free column k gives the null vector e_k - S e_k; the d of them orthonormalised make
    /// N. (It replaced W^T (W W^T)^-1 and Gram-Schmidt on I - W^T (W W^T)^-1 W: the same line or
    /// plane of solutions, so the same clear answers and LPs; Fig. 7's map 160.1 -> 157.2 M
    /// instructions, Fig. 8 at eps 0.005 3,440 -> 3,369 M.)
    #[inline(always)]
    pub fn new(w: &[[f64; MAXM]; MAXN], n: usize, m: usize) -> Option<Self> {
        let d = m.checked_sub(n).filter(|d| (1..=2).contains(d))?;
        let mut a = [[0.0; M]; N];
        for r in 0..n {
            a[r][..m].copy_from_slice(&w[r][..m]);
        }
        let mut e = [[0.0; N]; N];
        for (r, row) in e.iter_mut().enumerate().take(n) {
            row[r] = 1.0;
        }
        // pivot_col[r]: the column eliminated with row r; used: columns already pivots.
        let mut pivot_col = [0usize; N];
        let mut used = [false; M];
        for r in 0..n {
            let (mut pr, mut pc, mut best) = (r, 0, -1.0);
            for (i, row) in a.iter().enumerate().take(n).skip(r) {
                for (j, x) in row.iter().enumerate().take(m) {
                    if !used[j] && x.abs() > best {
                        (pr, pc, best) = (i, j, x.abs());
                    }
                }
            }
            if best <= RANK_TOL {
                return None;
            }
            a.swap(r, pr);
            e.swap(r, pr);
            pivot_col[r] = pc;
            used[pc] = true;
            let inv = 1.0 / a[r][pc];
            a[r][..m].iter_mut().for_each(|x| *x *= inv);
            e[r][..n].iter_mut().for_each(|x| *x *= inv);
            let (ar, er) = (a[r], e[r]);
            for i in (0..n).filter(|&i| i != r) {
                let f = a[i][pc];
                if f != 0.0 {
                    a[i][..m].iter_mut().zip(&ar[..m]).for_each(|(x, y)| *x -= f * y);
                    e[i][..n].iter_mut().zip(&er[..n]).for_each(|(x, y)| *x -= f * y);
                }
            }
        }
        let mut right = [[0.0; N]; M];
        for r in 0..n {
            right[pivot_col[r]] = e[r];
        }
        let mut null = [[0.0; 2]; M];
        let mut prev = [0.0; M];
        for (c, k) in (0..m).filter(|&j| !used[j]).enumerate() {
            let mut v = [0.0; M];
            v[k] = 1.0;
            for r in 0..n {
                v[pivot_col[r]] = -a[r][k];
            }
            if c == 1 {
                let along: f64 = (0..m).map(|j| v[j] * prev[j]).sum();
                for j in 0..m {
                    v[j] -= along * prev[j];
                }
            }
            let len = v[..m].iter().map(|x| x * x).sum::<f64>().sqrt();
            for j in 0..m {
                v[j] /= len;
                null[j][c] = v[j];
            }
            prev = v;
        }
        let flat = null.map(|row| row.iter().all(|x| x.abs() < FLAT));
        Some(NullSpace { right, null, flat, d, n, m })
    }

    /// Whether some tau in [lo, hi] produces f with room to spare (`room`, in tension units, on
    /// every cable): true is clear; false means "ask the LP".
    #[inline(always)]
    pub fn clearly_feasible(&self, f: &[f64], lo: &[f64], hi: &[f64], room: f64) -> bool {
        // The shape as constants where the type is the robot's (`NullSpace`).
        let (n, m) = if M < MAXM { (N, M) } else { (self.n, self.m) };
        // Slab of cable j: a_j <= N_j . t <= b_j; a cable whose tension the null space does not
        // move (a flat row of N) needs a_j <= 0 <= b_j.
        if self.d == 1 {
            let (mut tlo, mut thi) = (f64::NEG_INFINITY, f64::INFINITY);
            for j in 0..m {
                let t0: f64 = (0..n).map(|c| self.right[j][c] * f[c]).sum();
                let (a, b) = (lo[j] + room - t0, hi[j] - room - t0);
                let nj = self.null[j][0];
                if self.flat[j] {
                    if a > 0.0 || b < 0.0 {
                        return false;
                    }
                    continue;
                }
                let (p, q) = if nj > 0.0 { (a / nj, b / nj) } else { (b / nj, a / nj) };
                tlo = tlo.max(p);
                thi = thi.min(q);
            }
            return tlo <= thi;
        }
        let (mut a, mut b) = ([0.0; M], [0.0; M]);
        for j in 0..m {
            let t0: f64 = (0..n).map(|c| self.right[j][c] * f[c]).sum();
            a[j] = lo[j] + room - t0;
            b[j] = hi[j] - room - t0;
            if a[j] > b[j] || (self.flat[j] && (a[j] > 0.0 || b[j] < 0.0)) {
                return false;
            }
        }
        // Two directions: eliminate t1 (Fourier-Motzkin). Each slab not flat in t1 bounds t1
        // above and below by lines e - s t0; every upper line must lie above every lower one,
        // which bounds t0, as do the slabs flat in t1.
        let (mut lo0, mut hi0) = (f64::NEG_INFINITY, f64::INFINITY);
        let (mut above, mut below) = ([(0.0, 0.0); M], [(0.0, 0.0); M]);
        let mut lines = 0;
        for j in (0..m).filter(|&j| !self.flat[j]) {
            let [c0, c1] = self.null[j];
            if c1.abs() < FLAT {
                let (p, q) = if c0 > 0.0 { (a[j] / c0, b[j] / c0) } else { (b[j] / c0, a[j] / c0) };
                lo0 = lo0.max(p);
                hi0 = hi0.min(q);
                continue;
            }
            let (s, ea, eb) = (c0 / c1, a[j] / c1, b[j] / c1);
            (above[lines], below[lines]) = if c1 > 0.0 { ((s, eb), (s, ea)) } else { ((s, ea), (s, eb)) };
            lines += 1;
        }
        // lo0 only grows and hi0 only shrinks (f64::max and min pass over a NaN quotient): once
        // they cross, the answer is false whatever the pairs left would add (cube8's frame octant
        // at eps 0.05: 7,574 -> 7,553 M instructions).
        for &(si, ei) in &above[..lines] {
            if lo0 > hi0 {
                return false;
            }
            for &(sk, ek) in &below[..lines] {
                // ek - sk t0 <= ei - si t0
                let (ds, de) = (si - sk, ei - ek);
                if ds > FLAT {
                    hi0 = hi0.min(de / ds);
                } else if ds < -FLAT {
                    lo0 = lo0.max(de / ds);
                } else if de < 0.0 {
                    return false; // parallel lines, the upper one below the lower one
                }
            }
        }
        lo0 <= hi0
    }
}

/// Point test for every vertex of the wrench box (or, with `stop_at_first`, until one fails).
pub fn point_check(robot: &Robot, req: &Requirements, x: &[f64], stop_at_first: bool) -> PointOutcome {
    let n = robot.n();
    let m = robot.m();
    let (mut w, rho) = point_matrix(robot, x);
    let scale = scale_rows(&mut w, n, m);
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
    use crate::examples::{cube8, planar};

    /// The elimination's R and N describe W's solutions: W R = I, W N = 0 and N orthonormal, over
    /// random poses of robots with one null direction (planar, four cables) and two (cube8), so
    /// that tau0 + N t sweeps exactly the tensions that produce f.
    #[test]
    fn the_null_space_basis_and_right_inverse_are_ws() {
        let mut seed = 5u64;
        let mut rnd = || crate::testrng::uniform(&mut seed);
        for p in [planar(0.2, -0.2, 0.0), planar(0.2, 0.2, 0.0), cube8(0.2, 0.0)] {
            let (n, m) = (p.robot.n(), p.robot.m());
            for _ in 0..100 {
                let mut x = [0.0; MAXN];
                for (k, xk) in x.iter_mut().enumerate().take(n) {
                    *xk = if p.robot.kind.is_angle(k) { -0.6 + 1.2 * rnd() } else { -0.45 + 0.9 * rnd() };
                }
                let (mut w, _) = point_matrix(&p.robot, &x[..n]);
                scale_rows(&mut w, n, m);
                let ns = NullSpace::<MAXN, MAXM>::new(&w, n, m).expect("one or two null directions, full rank");
                assert_eq!(ns.d, m - n);
                for (r, row) in w.iter().enumerate().take(n) {
                    for c in 0..n {
                        let wr: f64 = (0..m).map(|j| row[j] * ns.right[j][c]).sum();
                        assert!((wr - if r == c { 1.0 } else { 0.0 }).abs() < 1e-9, "{n} x {m}, pose {x:?}: (W R)[{r}][{c}] = {wr}");
                    }
                    for c in 0..ns.d {
                        let wn: f64 = (0..m).map(|j| row[j] * ns.null[j][c]).sum();
                        assert!(wn.abs() < 1e-9, "{n} x {m}, pose {x:?}: (W N)[{r}][{c}] = {wn}");
                    }
                }
                for a in 0..ns.d {
                    for b in 0..ns.d {
                        let dot: f64 = (0..m).map(|j| ns.null[j][a] * ns.null[j][b]).sum();
                        assert!((dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12, "{n} x {m}: N^T N [{a}][{b}] = {dot}");
                    }
                }
            }
        }
    }

    /// The closed form sized by the robot (`first_failure`'s 3 x 4 and 6 x 8) is the MAXN x MAXM
    /// one bit for bit: the same R, N and flat cables, the same clear answers, over random poses.
    #[test]
    fn the_null_space_sized_by_the_robot_is_the_general_one() {
        fn compare<const N: usize, const M: usize>(p: &crate::robot::Problem, seed: &mut u64) -> usize {
            let (n, m) = (p.robot.n(), p.robot.m());
            assert_eq!((n, m), (N, M));
            let room = 1e-6 * p.req.tau_max.iter().fold(1.0f64, |a, t| a.max(t.abs()));
            let mut clear = 0;
            for _ in 0..100 {
                let mut x = [0.0; MAXN];
                for (k, xk) in x.iter_mut().enumerate().take(n) {
                    *xk = if p.robot.kind.is_angle(k) { -0.6 + 1.2 * crate::testrng::uniform(seed) } else { -0.45 + 0.9 * crate::testrng::uniform(seed) };
                }
                let (mut w, _) = point_matrix(&p.robot, &x[..n]);
                let scale = scale_rows(&mut w, n, m);
                let (Some(a), Some(b)) = (NullSpace::<N, M>::new(&w, n, m), NullSpace::<MAXN, MAXM>::new(&w, n, m)) else {
                    panic!("{n} x {m}: full rank expected")
                };
                assert_eq!(a.d, b.d);
                for j in 0..m {
                    assert_eq!(a.flat[j], b.flat[j]);
                    assert_eq!(a.null[j].map(f64::to_bits), b.null[j].map(f64::to_bits), "{n} x {m}, cable {j}: N");
                    assert_eq!(
                        a.right[j][..n].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        b.right[j][..n].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "{n} x {m}, cable {j}: R"
                    );
                }
                let mut f = [0.0; MAXN];
                for y in 0..p.req.vertex_count() {
                    p.req.wrench_vertex(y, &mut f);
                    let fs: Vec<f64> = (0..n).map(|r| f[r] * scale[r]).collect();
                    let says = a.clearly_feasible(&fs, &p.req.tau_min, &p.req.tau_max, room);
                    assert_eq!(says, b.clearly_feasible(&fs, &p.req.tau_min, &p.req.tau_max, room));
                    clear += says as usize;
                }
            }
            clear
        }
        let mut seed = 17u64;
        assert!(compare::<3, 4>(&planar(0.2, -0.2, 0.0), &mut seed) > 100);
        assert!(compare::<6, 8>(&cube8(0.2, 0.0), &mut seed) > 100);
    }

    /// An equality LP refilled after another point test's solves (`equality_lp_reused`, warm
    /// from them) solves as a new one, bit for bit: the same status, multipliers and tensions,
    /// vertex after vertex (each solve warm from the last, as in `first_failure`).
    #[test]
    fn a_reused_equality_lp_solves_as_a_new_one() {
        let mut seed = 23u64;
        let mut infeasible = 0;
        for p in [planar(0.2, -0.2, 0.0), planar(0.2, 0.2, 0.0), cube8(0.3, 0.0)] {
            let (n, m) = (p.robot.n(), p.robot.m());
            for _ in 0..60 {
                let mut x = [0.0; MAXN];
                for (k, xk) in x.iter_mut().enumerate().take(n) {
                    *xk = if p.robot.kind.is_angle(k) {
                        -0.6 + 1.2 * crate::testrng::uniform(&mut seed)
                    } else {
                        -0.45 + 0.9 * crate::testrng::uniform(&mut seed)
                    };
                }
                let (mut w, _) = point_matrix(&p.robot, &x[..n]);
                let scale = scale_rows(&mut w, n, m);
                let (mut fresh, mut reused) = (equality_lp(&w, n, m, &p.req), equality_lp_reused(&w, n, m, &p.req));
                let mut f = [0.0; MAXN];
                for k in 0..p.req.vertex_count() {
                    p.req.wrench_vertex(gray(k), &mut f);
                    for lp in [&mut fresh, &mut reused] {
                        for r in 0..n {
                            lp.rl[r] = f[r] * scale[r];
                            lp.ru[r] = f[r] * scale[r];
                        }
                    }
                    let status = fresh.solve();
                    assert_eq!(status, reused.solve());
                    infeasible += (status == LpStatus::Infeasible) as usize;
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&fresh.y), bits(&reused.y), "{n} x {m}, pose {x:?}, vertex {}", gray(k));
                    assert_eq!(bits(&fresh.z), bits(&reused.z), "{n} x {m}, pose {x:?}, vertex {}", gray(k));
                }
                // The next pose reuses this one's LP, warm from its last solve.
                give_back(reused);
            }
        }
        assert!(infeasible > 50, "only {infeasible} infeasible vertices met");
    }

    /// The closed form's clear answers agree with the LP, and it gives many: over random poses of
    /// feasible and infeasible robots with one null direction (planar, four cables) and two
    /// (cube8, eight cables) and every wrench vertex, "clearly feasible" is never said of an
    /// infeasible vertex, and is said of most feasible ones.
    #[test]
    fn the_null_space_closed_form_agrees_with_the_lp() {
        let mut seed = 11u64;
        let mut rnd = || crate::testrng::uniform(&mut seed);
        let problems = [planar(0.2, -0.2, 0.0), planar(0.2, 0.1, 0.0), planar(0.2, 0.2, 0.0), cube8(0.2, 0.0), cube8(0.4, 0.0)];
        for p in problems {
            let (n, m) = (p.robot.n(), p.robot.m());
            let (mut clear, mut feasible, mut infeasible) = (0, 0, 0);
            for _ in 0..200 {
                let mut x = [0.0; MAXN];
                for (k, xk) in x.iter_mut().enumerate().take(n) {
                    *xk = if p.robot.kind.is_angle(k) { -0.6 + 1.2 * rnd() } else { -0.45 + 0.9 * rnd() };
                }
                let (mut w, _) = point_matrix(&p.robot, &x[..n]);
                let scale = scale_rows(&mut w, n, m);
                let closed = NullSpace::<MAXN, MAXM>::new(&w, n, m).expect("one or two null directions, full rank");
                let mut lp = equality_lp(&w, n, m, &p.req);
                let mut f = [0.0; MAXN];
                for y in 0..p.req.vertex_count() {
                    p.req.wrench_vertex(y, &mut f);
                    let fs: Vec<f64> = (0..n).map(|r| f[r] * scale[r]).collect();
                    lp.rl[..n].copy_from_slice(&fs);
                    lp.ru[..n].copy_from_slice(&fs);
                    let ok = lp.solve() == LpStatus::Optimal;
                    let room = 1e-6 * p.req.tau_max.iter().fold(1.0f64, |a, t| a.max(t.abs()));
                    let says = closed.clearly_feasible(&fs, &p.req.tau_min, &p.req.tau_max, room);
                    assert!(!says || ok, "{n} x {m}, pose {x:?}, vertex {y}: closed form feasible, LP not");
                    clear += says as usize;
                    feasible += ok as usize;
                    infeasible += !ok as usize;
                }
            }
            assert!(infeasible > 50 && feasible > 50, "{n} x {m}: {feasible} feasible and {infeasible} infeasible vertices met");
            assert!(clear as f64 > 0.9 * feasible as f64, "{n} x {m}: clear answers for {clear} of {feasible} feasible vertices");
        }
    }
}
