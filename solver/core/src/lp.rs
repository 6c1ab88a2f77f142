//! A small dense bounded-variable primal simplex, written for the verifier's sizes (a handful of
//! rows, a few more columns). Floating point only: its answers are proposals that the inside and
//! outside tests certify in interval arithmetic before any verdict rests on them.
//!
//! Problem: minimise c.x subject to rl <= A x <= ru (rows; rl = ru for equalities) and
//! xl <= x <= xu (columns; infinite bounds allowed). Internally every row gets a logical
//! variable s = A x, so the constraint matrix is [A, -I] and the all-logical basis is always a
//! valid start. Phase 1 minimises the sum of the bound violations of the basic variables (the
//! textbook composite method); phase 2 the objective. Dantzig pricing, switching to Bland's rule
//! after a run of degenerate steps so that cycling cannot go on forever.

use std::cell::RefCell;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LpStatus {
    Optimal,
    Infeasible,
    Unbounded,
    IterationLimit,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum At {
    Basic,
    Lower,
    Upper,
    /// A free nonbasic variable, held at zero.
    Zero,
}

/// An LP instance plus the solver's state, reusable across solves of the same shape (warm start:
/// change the data, call `solve` again, and the previous basis is the starting point).
#[derive(Clone, Debug)]
pub struct Lp {
    pub nr: usize,
    pub nc: usize,
    /// Row-major nr x nc.
    pub a: Vec<f64>,
    pub rl: Vec<f64>,
    pub ru: Vec<f64>,
    pub xl: Vec<f64>,
    pub xu: Vec<f64>,
    pub c: Vec<f64>,
    /// Values of all nc + nr variables (structural first, then logicals) after a solve.
    pub z: Vec<f64>,
    /// Row multipliers of the last phase (phase-1 ones when infeasible: a Farkas candidate).
    pub y: Vec<f64>,
    pub iterations: usize,
    status: Vec<At>,
    basis: Vec<usize>,
    binv: Vec<f64>,
    warm: bool,
    /// Work space of the factorisation (nr x nr) and of the solve (four nr-vectors), kept so
    /// that a solve allocates nothing.
    work: Vec<f64>,
    rhs: Vec<f64>,
    col: Vec<f64>,
    cb: Vec<f64>,
    alpha: Vec<f64>,
}

const PRIMAL_TOL: f64 = 1e-9;
const DUAL_TOL: f64 = 1e-10;
const PIVOT_TOL: f64 = 1e-11;

thread_local! {
    /// Vectors of dropped LPs, kept for the next ones on this thread: the verifier builds a few
    /// small LPs per box, and their allocations cost about as much as their solves.
    static SPARE: RefCell<Spare> = const { RefCell::new(Spare { floats: Vec::new(), status: Vec::new(), basis: Vec::new() }) };
}

struct Spare {
    floats: Vec<Vec<f64>>,
    status: Vec<Vec<At>>,
    basis: Vec<Vec<usize>>,
}

/// A vector of `len` copies of `x`, reusing a spare one when there is one.
fn reuse<T: Copy>(spare: &mut Vec<Vec<T>>, len: usize, x: T) -> Vec<T> {
    let mut v = spare.pop().unwrap_or_default();
    v.clear();
    v.resize(len, x);
    v
}

/// Spares kept per thread and kind, at most (an LP holds 13 float vectors).
const MAX_SPARE: usize = 64;

impl Drop for Lp {
    fn drop(&mut self) {
        // At thread exit the spares may be gone: the vectors are then simply freed.
        let _ = SPARE.try_with(|spare| {
            let mut spare = spare.borrow_mut();
            for v in [
                &mut self.a,
                &mut self.rl,
                &mut self.ru,
                &mut self.xl,
                &mut self.xu,
                &mut self.c,
                &mut self.z,
                &mut self.y,
                &mut self.binv,
                &mut self.work,
                &mut self.rhs,
                &mut self.col,
                &mut self.cb,
                &mut self.alpha,
            ] {
                if spare.floats.len() < MAX_SPARE {
                    spare.floats.push(std::mem::take(v));
                }
            }
            if spare.status.len() < MAX_SPARE {
                spare.status.push(std::mem::take(&mut self.status));
                spare.basis.push(std::mem::take(&mut self.basis));
            }
        });
    }
}

impl Lp {
    pub fn new(nr: usize, nc: usize) -> Lp {
        SPARE.with(|spare| {
            let mut spare = spare.borrow_mut();
            let f = &mut spare.floats;
            let mut lp = Lp {
                nr,
                nc,
                a: reuse(f, nr * nc, 0.0),
                rl: reuse(f, nr, 0.0),
                ru: reuse(f, nr, 0.0),
                xl: reuse(f, nc, 0.0),
                xu: reuse(f, nc, 0.0),
                c: reuse(f, nc, 0.0),
                z: reuse(f, nc + nr, 0.0),
                y: reuse(f, nr, 0.0),
                iterations: 0,
                status: reuse(&mut spare.status, nc + nr, At::Lower),
                basis: reuse(&mut spare.basis, 0, 0),
                binv: reuse(&mut spare.floats, nr * nr, 0.0),
                warm: false,
                work: reuse(&mut spare.floats, nr * nr, 0.0),
                rhs: reuse(&mut spare.floats, nr, 0.0),
                col: reuse(&mut spare.floats, nr, 0.0),
                cb: reuse(&mut spare.floats, nr, 0.0),
                alpha: reuse(&mut spare.floats, nr, 0.0),
            };
            lp.basis.extend(nc..nc + nr);
            lp
        })
    }

    #[inline]
    pub fn set(&mut self, r: usize, j: usize, v: f64) {
        self.a[r * self.nc + j] = v;
    }

    /// Forget the previous basis: the next solve starts from the all-logical basis.
    pub fn cold(&mut self) {
        self.warm = false;
    }

    fn lower(&self, j: usize) -> f64 {
        if j < self.nc {
            self.xl[j]
        } else {
            self.rl[j - self.nc]
        }
    }
    fn upper(&self, j: usize) -> f64 {
        if j < self.nc {
            self.xu[j]
        } else {
            self.ru[j - self.nc]
        }
    }
    fn cost(&self, j: usize) -> f64 {
        if j < self.nc {
            self.c[j]
        } else {
            0.0
        }
    }
    /// Column j < nc of A into out.
    fn column(a: &[f64], nr: usize, nc: usize, j: usize, out: &mut [f64]) {
        for r in 0..nr {
            out[r] = a[r * nc + j];
        }
    }

    fn place_nonbasic(&mut self, j: usize) {
        let (l, u) = (self.lower(j), self.upper(j));
        let st = match self.status[j] {
            At::Upper if u.is_finite() => At::Upper,
            _ if l.is_finite() => At::Lower,
            _ if u.is_finite() => At::Upper,
            _ => At::Zero,
        };
        self.status[j] = st;
        self.z[j] = match st {
            At::Lower => l,
            At::Upper => u,
            _ => 0.0,
        };
    }

    /// Invert the current basis matrix; false when it is (numerically) singular.
    fn factor(&mut self) -> bool {
        let nr = self.nr;
        let nc = self.nc;
        let m = &mut self.work;
        for (k, &j) in self.basis.iter().enumerate() {
            for r in 0..nr {
                m[r * nr + k] = if j < nc {
                    self.a[r * nc + j]
                } else if r == j - nc {
                    -1.0
                } else {
                    0.0
                };
            }
        }
        let inv = &mut self.binv;
        inv.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..nr {
            inv[i * nr + i] = 1.0;
        }
        for c in 0..nr {
            let mut p = c;
            for r in c + 1..nr {
                if m[r * nr + c].abs() > m[p * nr + c].abs() {
                    p = r;
                }
            }
            if m[p * nr + c].abs() < 1e-12 {
                return false;
            }
            if p != c {
                for j in 0..nr {
                    m.swap(c * nr + j, p * nr + j);
                    inv.swap(c * nr + j, p * nr + j);
                }
            }
            let d = 1.0 / m[c * nr + c];
            for j in 0..nr {
                m[c * nr + j] *= d;
                inv[c * nr + j] *= d;
            }
            for r in 0..nr {
                if r != c {
                    let f = m[r * nr + c];
                    if f != 0.0 {
                        for j in 0..nr {
                            m[r * nr + j] -= f * m[c * nr + j];
                            inv[r * nr + j] -= f * inv[c * nr + j];
                        }
                    }
                }
            }
        }
        true
    }

    /// Basic values from the nonbasic ones: x_B = -B^-1 N x_N.
    fn compute_basics(&mut self) {
        let nr = self.nr;
        let nc = self.nc;
        let rhs = &mut self.rhs;
        rhs.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..nc + nr {
            let zj = self.z[j];
            if self.status[j] != At::Basic && zj != 0.0 {
                if j < nc {
                    for r in 0..nr {
                        rhs[r] -= self.a[r * nc + j] * zj;
                    }
                } else {
                    rhs[j - nc] += zj;
                }
            }
        }
        for k in 0..nr {
            let mut s = 0.0;
            for r in 0..nr {
                s += self.binv[k * nr + r] * rhs[r];
            }
            self.z[self.basis[k]] = s;
        }
    }

    fn start(&mut self) {
        let total = self.nc + self.nr;
        if self.warm {
            for j in 0..total {
                if self.status[j] != At::Basic {
                    self.place_nonbasic(j);
                }
            }
            if self.factor() {
                self.compute_basics();
                return;
            }
        }
        self.basis = (self.nc..total).collect();
        for j in 0..total {
            self.status[j] = if j >= self.nc { At::Basic } else { At::Lower };
            if j < self.nc {
                self.place_nonbasic(j);
            }
        }
        // The logical basis is -I, its own inverse: what `factor` computes for it, bit for bit
        // (pivots -1, nothing to eliminate; scaling the rows by -1 leaves -0.0 off the
        // diagonal), without its n^3 work (a cold start's factorisation was 2 % of Fig. 7's map).
        let nr = self.nr;
        self.binv.iter_mut().for_each(|v| *v = -0.0);
        for i in 0..nr {
            self.binv[i * nr + i] = -1.0;
        }
        self.compute_basics();
    }

    /// Solve from the previous basis (or the logical one). Iteration limit: generous for these
    /// sizes; hitting it is reported, never taken as an answer.
    pub fn solve(&mut self) -> LpStatus {
        self.start();
        self.warm = true;
        let nr = self.nr;
        let total = self.nc + nr;
        let max_iter = 60 * (total + 4);
        let mut cb = std::mem::take(&mut self.cb);
        let mut alpha = std::mem::take(&mut self.alpha);
        let mut col = std::mem::take(&mut self.col);
        let status = self.iterate(&mut cb, &mut alpha, &mut col, max_iter);
        self.cb = cb;
        self.alpha = alpha;
        self.col = col;
        status
    }

    fn iterate(&mut self, cb: &mut [f64], alpha: &mut [f64], col: &mut [f64], max_iter: usize) -> LpStatus {
        let nr = self.nr;
        let total = self.nc + nr;
        let mut degenerate_run = 0usize;
        self.iterations = 0;
        loop {
            // Phase-1 costs where a basic variable violates a bound, phase-2 costs otherwise.
            let mut infeasible = false;
            for k in 0..nr {
                let j = self.basis[k];
                let v = self.z[j];
                cb[k] = if v < self.lower(j) - PRIMAL_TOL {
                    infeasible = true;
                    -1.0
                } else if v > self.upper(j) + PRIMAL_TOL {
                    infeasible = true;
                    1.0
                } else {
                    0.0
                };
            }
            let phase1 = infeasible;
            if !phase1 {
                for k in 0..nr {
                    cb[k] = self.cost(self.basis[k]);
                }
            }
            // y = cb B^-1, row by row of B^-1 (each y_r still sums over k in order), skipping
            // the zero costs, most of them in phase 1: a term 0 b adds +-0 to a sum that starts
            // at +0 and so is never -0, which leaves it bit for bit as it is (B^-1 is finite).
            // With alpha and the pivot below: cube8's frame octant at eps 0.05, 8,591 -> 7,635 M
            // instructions (the Oettli-Prager LPs were a quarter of them), the same LPs.
            self.y.iter_mut().for_each(|v| *v = 0.0);
            for (&c, row) in cb.iter().zip(self.binv.chunks_exact(nr)) {
                if c != 0.0 {
                    self.y.iter_mut().zip(row).for_each(|(y, b)| *y += c * b);
                }
            }
            // Pricing.
            let bland = degenerate_run > 2 * total;
            let mut enter = usize::MAX;
            let mut best = 0.0;
            let mut dir = 0.0;
            for j in 0..total {
                let st = self.status[j];
                if st == At::Basic {
                    continue;
                }
                let cj = if phase1 { 0.0 } else { self.cost(j) };
                let d = if j < self.nc {
                    let mut s = cj;
                    for r in 0..nr {
                        s -= self.y[r] * self.a[r * self.nc + j];
                    }
                    s
                } else {
                    cj + self.y[j - self.nc]
                };
                let (l, u) = (self.lower(j), self.upper(j));
                if l == u {
                    continue; // fixed
                }
                let can_up = st != At::Upper;
                let can_down = st != At::Lower;
                let (score, dj) = if d < -DUAL_TOL && can_up {
                    (-d, 1.0)
                } else if d > DUAL_TOL && can_down {
                    (d, -1.0)
                } else {
                    continue;
                };
                if bland {
                    enter = j;
                    dir = dj;
                    break;
                }
                if score > best {
                    best = score;
                    enter = j;
                    dir = dj;
                }
            }
            if enter == usize::MAX {
                return if phase1 { LpStatus::Infeasible } else { LpStatus::Optimal };
            }
            if self.iterations >= max_iter {
                return LpStatus::IterationLimit;
            }
            self.iterations += 1;
            // alpha = B^-1 a_q ; basics move by -alpha * dir * t. A logical's column is -e_r:
            // its sum is that of one nonzero term, 0 - B^-1_kr bit for bit (as for y above).
            if enter < self.nc {
                Self::column(&self.a, nr, self.nc, enter, col);
                for (a, row) in alpha.iter_mut().zip(self.binv.chunks_exact(nr)) {
                    let mut s = 0.0;
                    for (b, c) in row.iter().zip(&col[..nr]) {
                        s += b * c;
                    }
                    *a = s;
                }
            } else {
                let r = enter - self.nc;
                for (a, row) in alpha.iter_mut().zip(self.binv.chunks_exact(nr)) {
                    *a = 0.0 - row[r];
                }
            }
            let mut t = self.upper(enter) - self.lower(enter); // bound flip distance
            let mut leave = usize::MAX;
            let mut leave_to_upper = false;
            for k in 0..nr {
                let delta = -alpha[k] * dir; // change of basic k per unit t
                if delta.abs() < PIVOT_TOL {
                    continue;
                }
                let j = self.basis[k];
                let v = self.z[j];
                let (l, u) = (self.lower(j), self.upper(j));
                // Limit: feasible variables stay feasible; infeasible ones stop where they become
                // feasible (a breakpoint of the phase-1 objective) or are free to move away.
                let (limit, to_upper) = if delta > 0.0 {
                    if v < l - PRIMAL_TOL {
                        ((l - v) / delta, false)
                    } else if v <= u + PRIMAL_TOL && u.is_finite() {
                        (((u - v).max(0.0)) / delta, true)
                    } else {
                        continue;
                    }
                } else if v > u + PRIMAL_TOL {
                    ((v - u) / -delta, true)
                } else if v >= l - PRIMAL_TOL && l.is_finite() {
                    (((v - l).max(0.0)) / -delta, false)
                } else {
                    continue;
                };
                let take = if limit < t - 1e-12 {
                    true
                } else if limit <= t + 1e-12 {
                    if leave == usize::MAX {
                        true
                    } else if bland {
                        j < self.basis[leave]
                    } else {
                        alpha[k].abs() > alpha[leave].abs()
                    }
                } else {
                    false
                };
                if take {
                    t = limit.min(t);
                    leave = k;
                    leave_to_upper = to_upper;
                }
            }
            if !t.is_finite() {
                // Only phase 2 can get here (phase 1 always has an infeasible basic to stop at).
                return LpStatus::Unbounded;
            }
            if t <= 1e-13 {
                degenerate_run += 1;
            } else {
                degenerate_run = 0;
            }
            // Move.
            self.z[enter] += dir * t;
            for k in 0..nr {
                let j = self.basis[k];
                self.z[j] -= alpha[k] * dir * t;
            }
            if leave == usize::MAX {
                // Bound flip of the entering variable.
                self.status[enter] = if dir > 0.0 { At::Upper } else { At::Lower };
                self.z[enter] = if dir > 0.0 { self.upper(enter) } else { self.lower(enter) };
                continue;
            }
            let jl = self.basis[leave];
            self.status[jl] = if leave_to_upper { At::Upper } else { At::Lower };
            self.z[jl] = if leave_to_upper { self.upper(jl) } else { self.lower(jl) };
            self.status[enter] = At::Basic;
            self.basis[leave] = enter;
            // Update B^-1 with the eta of the pivot.
            let p = alpha[leave];
            let (above, rest) = self.binv.split_at_mut(leave * nr);
            let (pivot, below) = rest.split_at_mut(nr);
            pivot.iter_mut().for_each(|v| *v /= p);
            let others = above.chunks_exact_mut(nr).zip(&alpha[..leave]).chain(below.chunks_exact_mut(nr).zip(&alpha[leave + 1..nr]));
            for (row, &f) in others {
                if f != 0.0 {
                    row.iter_mut().zip(&*pivot).for_each(|(x, y)| *x -= f * y);
                }
            }
            // Refactor now and then to keep B^-1 accurate.
            if self.iterations % 32 == 0 && self.factor() {
                self.compute_basics();
            }
        }
    }

    /// The structural solution x (first nc values).
    pub fn x(&self) -> &[f64] {
        &self.z[..self.nc]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An LP built from a dropped one's vectors starts from zeros and the all-logical basis.
    #[test]
    fn reused_vectors_start_clean() {
        {
            let mut big = Lp::new(6, 9);
            for v in big.a.iter_mut().chain(big.rl.iter_mut()).chain(big.xu.iter_mut()).chain(big.c.iter_mut()) {
                *v = 7.0;
            }
            let _ = big.solve();
        }
        let lp = Lp::new(2, 3);
        assert_eq!((lp.a.len(), lp.rl.len(), lp.xl.len(), lp.z.len(), lp.y.len()), (6, 2, 3, 5, 2));
        assert!(lp.a.iter().chain(&lp.rl).chain(&lp.ru).chain(&lp.xl).chain(&lp.xu).chain(&lp.c).chain(&lp.z).chain(&lp.y).all(|v| *v == 0.0));
        assert_eq!(lp.basis, vec![3, 4]);
        assert!(lp.status.iter().all(|s| *s == At::Lower) && !lp.warm);
    }

    fn feasible(lp: &Lp) -> bool {
        let x = lp.x();
        for j in 0..lp.nc {
            if x[j] < lp.xl[j] - 1e-7 || x[j] > lp.xu[j] + 1e-7 {
                return false;
            }
        }
        for r in 0..lp.nr {
            let s: f64 = (0..lp.nc).map(|j| lp.a[r * lp.nc + j] * x[j]).sum();
            if s < lp.rl[r] - 1e-7 || s > lp.ru[r] + 1e-7 {
                return false;
            }
        }
        true
    }

    /// A cold start's inverse of the logical basis, set directly, is the one `factor` computes
    /// for that basis, bit for bit (so solves, and the Farkas candidates they hand the outside
    /// proofs, are those of a factorised start), for sizes up to cube8's Oettli-Prager LP.
    #[test]
    fn the_cold_start_inverse_is_the_factorisation_of_the_logical_basis() {
        for (nr, nc) in [(1, 2), (3, 4), (6, 4), (12, 8)] {
            let mut lp = Lp::new(nr, nc);
            for r in 0..nr {
                for j in 0..nc {
                    lp.set(r, j, ((r * nc + j) as f64 * 0.37).sin());
                }
            }
            lp.xu.iter_mut().for_each(|u| *u = 1.0);
            lp.start();
            let direct = lp.binv.clone();
            assert!(lp.factor());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&direct), bits(&lp.binv), "{nr} x {nc}");
        }
    }

    #[test]
    fn tiny_feasible_system() {
        // x + y = 1, x - y = 0, 0 <= x, y <= 1
        let mut lp = Lp::new(2, 2);
        lp.set(0, 0, 1.0);
        lp.set(0, 1, 1.0);
        lp.set(1, 0, 1.0);
        lp.set(1, 1, -1.0);
        lp.rl = vec![1.0, 0.0];
        lp.ru = vec![1.0, 0.0];
        lp.xl = vec![0.0, 0.0];
        lp.xu = vec![1.0, 1.0];
        assert_eq!(lp.solve(), LpStatus::Optimal);
        assert!((lp.x()[0] - 0.5).abs() < 1e-12 && (lp.x()[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn tiny_infeasible_system() {
        // x + y = 3 with x, y in [0, 1]
        let mut lp = Lp::new(1, 2);
        lp.set(0, 0, 1.0);
        lp.set(0, 1, 1.0);
        lp.rl = vec![3.0];
        lp.ru = vec![3.0];
        lp.xu = vec![1.0, 1.0];
        assert_eq!(lp.solve(), LpStatus::Infeasible);
        // Farkas: y = +1 on the row (sum of infeasibility grows with s above its bound)
        assert!(lp.y[0].abs() > 0.5);
    }

    #[test]
    fn optimises_a_small_objective() {
        // max x + 2y s.t. x + y <= 4, x <= 3, y <= 2, x, y >= 0 -> (2, 2), value 6
        let mut lp = Lp::new(1, 2);
        lp.set(0, 0, 1.0);
        lp.set(0, 1, 1.0);
        lp.rl = vec![f64::NEG_INFINITY];
        lp.ru = vec![4.0];
        lp.xu = vec![3.0, 2.0];
        lp.c = vec![-1.0, -2.0];
        assert_eq!(lp.solve(), LpStatus::Optimal);
        assert!((lp.x()[0] - 2.0).abs() < 1e-12 && (lp.x()[1] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn random_systems_agree_with_brute_force_feasibility() {
        // Random 2 x 3 systems with an interior point planted or not; check claimed solutions.
        let mut seed = 12345u64;
        let mut rnd = || crate::testrng::uniform(&mut seed);
        let mut lp = Lp::new(3, 5);
        for _ in 0..2000 {
            for v in lp.a.iter_mut() {
                *v = 2.0 * rnd() - 1.0;
            }
            for j in 0..5 {
                lp.xl[j] = rnd();
                lp.xu[j] = lp.xl[j] + 0.1 + rnd() * 3.0;
            }
            for r in 0..3 {
                let f = 4.0 * rnd() - 2.0;
                lp.rl[r] = f;
                lp.ru[r] = f;
            }
            let st = lp.solve();
            match st {
                LpStatus::Optimal => assert!(feasible(&lp)),
                LpStatus::Infeasible => {}
                s => panic!("unexpected {s:?}"),
            }
        }
    }

    /// The multipliers a solve leaves (Farkas candidates when infeasible) are cb B^-1 of its last
    /// basis bit for bit, summed densely over every k as before the zero costs were skipped; the
    /// Oettli-Prager LPs' shape (2n rows, m columns, one side of each row infinite), feasible and
    /// not, warm started from one another, so that logicals leave and re-enter the basis (their
    /// alpha in closed form).
    #[test]
    fn multipliers_are_the_dense_product_bit_for_bit() {
        let mut seed = 777u64;
        let mut rnd = || crate::testrng::uniform(&mut seed);
        let (n, m) = (6, 8);
        let mut lp = Lp::new(2 * n, m);
        let (mut infeasible, mut structural_basics) = (0, 0);
        for trial in 0..500 {
            for j in 0..m {
                lp.xl[j] = rnd();
                lp.xu[j] = lp.xl[j] + rnd();
            }
            // Every other system feasible by construction: f_i = A_lo tau for tensions in bounds.
            let tau: Vec<f64> = (0..m).map(|j| lp.xl[j] + rnd() * (lp.xu[j] - lp.xl[j])).collect();
            for i in 0..n {
                let mut planted = 0.0;
                for j in 0..m {
                    let lo = 2.0 * rnd() - 1.0;
                    lp.set(i, j, lo);
                    lp.set(n + i, j, lo + 0.2 * rnd());
                    planted += lo * tau[j];
                }
                let v = if trial % 2 == 0 { planted } else { 2.0 * rnd() - 1.0 };
                (lp.rl[i], lp.ru[i]) = (f64::NEG_INFINITY, v);
                (lp.rl[n + i], lp.ru[n + i]) = (v, f64::INFINITY);
            }
            let st = lp.solve();
            assert!(matches!(st, LpStatus::Optimal | LpStatus::Infeasible), "{st:?}");
            infeasible += usize::from(st == LpStatus::Infeasible);
            structural_basics += lp.basis.iter().filter(|&&j| j < lp.nc).count();
            let nr = lp.nr;
            let cb: Vec<f64> = lp
                .basis
                .iter()
                .map(|&j| {
                    let v = lp.z[j];
                    if st == LpStatus::Optimal {
                        lp.cost(j)
                    } else if v < lp.lower(j) - PRIMAL_TOL {
                        -1.0
                    } else if v > lp.upper(j) + PRIMAL_TOL {
                        1.0
                    } else {
                        0.0
                    }
                })
                .collect();
            for r in 0..nr {
                let mut s = 0.0;
                for k in 0..nr {
                    s += cb[k] * lp.binv[k * nr + r];
                }
                assert_eq!(s.to_bits(), lp.y[r].to_bits(), "row {r}: dense {s} against {}", lp.y[r]);
            }
        }
        assert!(infeasible > 50 && infeasible < 450, "{infeasible} of 500 infeasible");
        assert!(structural_basics > 500, "{structural_basics} structural basics: too few pivots");
    }
}
