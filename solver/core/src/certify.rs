//! Interval certificates of feasibility: a float LP or a float formula proposes tensions, and an
//! interval solve proves that, for every matrix and wrench in the given boxes, the basic tensions
//! that complete them lie within their bounds.
//!
//! Certificate: fix the non-basic tensions tau_N at floats inside their bounds and enclose
//! {tau_B : A_B tau_B = f - A_N tau_N, A in [A], f in [f]} with the verified solve. If the
//! enclosure lies in [l_B, u_B], every system A tau = f (A in [A], f in [f]) has the solution
//! (tau_B, tau_N) within the tension box. With thin [A] and [f] this certifies one vertex system
//! of Rohn's theorem; with the whole box matrix it certifies the box at once ("one-shot").

use crate::interval::I;
use crate::linalg::{invert, verified_solve, FMat, IVec};
use crate::robot::{MAXM, MAXN};
use crate::tensions::TensionBox;
use crate::wrench::IMat;

/// A choice of n basic columns out of m, as a bit set.
pub type Basis = u32;

pub fn basis_columns(b: Basis, out: &mut [usize; MAXN]) -> usize {
    let mut k = 0;
    for j in 0..32 {
        if (b >> j) & 1 == 1 && k < MAXN {
            out[k] = j;
            k += 1;
        }
    }
    k
}

/// Prove that for all A in [a] (n x m) and f in [f], (tau_B from the solve, tau_N = fixed) is a
/// solution within the tension box. `tau` supplies the non-basic values (clamped into bounds).
pub fn certify_basis(a: &IMat, f: &[I; MAXN], tb: &TensionBox, tau: &[f64; MAXM], basis: Basis) -> bool {
    let n = a.n;
    let m = a.m;
    let mut cols = [0usize; MAXN];
    if basis_columns(basis, &mut cols) != n {
        return false;
    }
    let mut ab = [[I::ZERO; MAXN]; MAXN];
    for r in 0..n {
        for (k, &j) in cols[..n].iter().enumerate() {
            ab[r][k] = a.w[r][j];
        }
    }
    let mut rhs: IVec = [I::ZERO; MAXN];
    for r in 0..n {
        let mut s = f[r];
        for j in 0..m {
            if (basis >> j) & 1 == 0 {
                let t = tau[j].clamp(tb.lo[j], tb.hi[j]);
                s = s - a.w[r][j].scale(t);
            }
        }
        rhs[r] = s;
    }
    match verified_solve(&ab, &rhs, n) {
        Some(x) => (0..n).all(|k| {
            let j = cols[k];
            tb.lo[j] <= x[k].lo && x[k].hi <= tb.hi[j]
        }),
        None => false,
    }
}

/// The n columns with the most room (distance of tau_j to its bounds, relative to the range)
/// that form a well-conditioned basis, by greedy column selection with elimination.
pub fn roomiest_basis(a: &[[f64; MAXM]; MAXN], n: usize, m: usize, tau: &[f64], tb: &TensionBox) -> Option<Basis> {
    let mut order: [usize; MAXM] = [0; MAXM];
    for j in 0..m {
        order[j] = j;
    }
    let room = |j: usize| -> f64 {
        let w = tb.hi[j] - tb.lo[j];
        ((tau[j] - tb.lo[j]).min(tb.hi[j] - tau[j])) / w
    };
    order[..m].sort_by(|&p, &q| room(q).partial_cmp(&room(p)).unwrap_or(std::cmp::Ordering::Equal));
    // Gram-Schmidt on the candidate columns, rows scaled to unit max so moments count.
    let mut rs = [1.0; MAXN];
    for r in 0..n {
        let mx = (0..m).fold(0.0f64, |acc, j| acc.max(a[r][j].abs()));
        rs[r] = if mx > 0.0 { 1.0 / mx } else { 1.0 };
    }
    let mut q = [[0.0; MAXN]; MAXN];
    let mut k = 0;
    let mut basis: Basis = 0;
    for &j in &order[..m] {
        if k == n {
            break;
        }
        let mut v = [0.0; MAXN];
        for r in 0..n {
            v[r] = a[r][j] * rs[r];
        }
        let norm0 = v[..n].iter().map(|x| x * x).sum::<f64>().sqrt();
        for qq in q.iter().take(k) {
            let d: f64 = (0..n).map(|r| qq[r] * v[r]).sum();
            for r in 0..n {
                v[r] -= d * qq[r];
            }
        }
        let norm = v[..n].iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-3 * norm0.max(1e-300) && norm > 1e-12 {
            for r in 0..n {
                q[k][r] = v[r] / norm;
            }
            basis |= 1 << j;
            k += 1;
        }
    }
    if k == n {
        Some(basis)
    } else {
        None
    }
}

/// Tensions closest to the centre of the box (weighted least squares) that solve A tau = f for
/// the float matrix A: tau = c + H A^T (A H A^T)^-1 (f - A c), H = diag(half-width^2).
pub fn centred_tensions(a: &[[f64; MAXM]; MAXN], n: usize, m: usize, f: &[f64], tb: &TensionBox) -> Option<[f64; MAXM]> {
    let mut c = [0.0; MAXM];
    let mut h = [0.0; MAXM];
    for j in 0..m {
        c[j] = 0.5 * (tb.lo[j] + tb.hi[j]);
        let r = 0.5 * (tb.hi[j] - tb.lo[j]);
        h[j] = r * r;
    }
    let mut g: FMat = [[0.0; MAXN]; MAXN];
    for r in 0..n {
        for s in 0..n {
            g[r][s] = (0..m).map(|j| a[r][j] * h[j] * a[s][j]).sum();
        }
    }
    let gi = invert(&g, n)?;
    let mut res = [0.0; MAXN];
    for r in 0..n {
        res[r] = f[r] - (0..m).map(|j| a[r][j] * c[j]).sum::<f64>();
    }
    let mut lam = [0.0; MAXN];
    for r in 0..n {
        lam[r] = (0..n).map(|s| gi[r][s] * res[s]).sum();
    }
    let mut tau = [0.0; MAXM];
    for j in 0..m {
        tau[j] = c[j] + h[j] * (0..n).map(|r| a[r][j] * lam[r]).sum::<f64>();
    }
    Some(tau)
}

/// Float estimate of how well a basis fits: the smallest (room - predicted radius) over the basic
/// tensions, relative to their ranges. Positive means the certificate will likely succeed.
fn basis_score(a: &IMat, mid: &[[f64; MAXM]; MAXN], frad: &[f64; MAXN], fmid: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM], basis: Basis) -> f64 {
    let n = a.n;
    let m = a.m;
    let mut cols = [0usize; MAXN];
    basis_columns(basis, &mut cols);
    let mut ab: FMat = [[0.0; MAXN]; MAXN];
    for r in 0..n {
        for k in 0..n {
            ab[r][k] = mid[r][cols[k]];
        }
    }
    let Some(inv) = invert(&ab, n) else { return f64::NEG_INFINITY };
    // rhs centre and radius: f - A_N tau_N
    let mut rc = [0.0; MAXN];
    let mut rr = [0.0; MAXN];
    for r in 0..n {
        rc[r] = fmid[r];
        rr[r] = frad[r];
        for j in 0..m {
            if (basis >> j) & 1 == 0 {
                rc[r] -= mid[r][j] * tau[j];
                rr[r] += 0.5 * a.w[r][j].width() * tau[j].abs();
            }
        }
    }
    let mut xc = [0.0; MAXN];
    for k in 0..n {
        xc[k] = (0..n).map(|r| inv[k][r] * rc[r]).sum();
    }
    // radius from the basic matrix's width at the centre solution
    for r in 0..n {
        for k in 0..n {
            rr[r] += 0.5 * a.w[r][cols[k]].width() * xc[k].abs();
        }
    }
    let mut score = f64::INFINITY;
    for k in 0..n {
        let j = cols[k];
        let rad: f64 = (0..n).map(|r| inv[k][r].abs() * rr[r]).sum();
        let room = (xc[k] - tb.lo[j]).min(tb.hi[j] - xc[k]);
        score = score.min((room - rad) / (tb.hi[j] - tb.lo[j]));
    }
    score
}

/// Outcome of the one-shot attempt: the basis that worked or the best candidate (for the hint).
pub struct OneShot {
    pub proven: bool,
    pub basis: Option<Basis>,
}

/// One interval solve that covers every W in [a] and f in [f]. Tries the hinted basis first, then
/// the best-scoring bases among all n-subsets (or a greedy one when there are too many).
pub fn one_shot(a: &IMat, f: &[I; MAXN], tb: &TensionBox, hint: Option<Basis>) -> OneShot {
    let n = a.n;
    let m = a.m;
    let mut mid = [[0.0; MAXM]; MAXN];
    for r in 0..n {
        for j in 0..m {
            mid[r][j] = a.w[r][j].mid();
        }
    }
    let mut fmid = [0.0; MAXN];
    let mut frad = [0.0; MAXN];
    for r in 0..n {
        fmid[r] = f[r].mid();
        frad[r] = 0.5 * f[r].width();
    }
    let Some(tau) = centred_tensions(&mid, n, m, &fmid, tb) else {
        return OneShot { proven: false, basis: None };
    };
    if let Some(b) = hint {
        if certify_basis(a, f, tb, &tau, b) {
            return OneShot { proven: true, basis: Some(b) };
        }
    }
    // Candidate bases.
    let mut best: [(f64, Basis); 2] = [(f64::NEG_INFINITY, 0); 2];
    let mut consider = |b: Basis| {
        let s = basis_score(a, &mid, &frad, &fmid, tb, &tau, b);
        if s > best[0].0 {
            best[1] = best[0];
            best[0] = (s, b);
        } else if s > best[1].0 {
            best[1] = (s, b);
        }
    };
    if binomial(m, n) <= 70 {
        let mut b: Basis = (1 << n) - 1;
        let limit: Basis = 1 << m;
        while b < limit {
            consider(b);
            // next subset with the same number of bits (Gosper's hack)
            let c = b & b.wrapping_neg();
            let r = b + c;
            b = (((r ^ b) >> 2) / c) | r;
        }
    } else if let Some(b) = roomiest_basis(&mid, n, m, &tau, tb) {
        consider(b);
    }
    for &(s, b) in &best {
        if s > -0.05 && Some(b) != hint && b != 0 && certify_basis(a, f, tb, &tau, b) {
            return OneShot { proven: true, basis: Some(b) };
        }
    }
    OneShot { proven: false, basis: if best[0].1 != 0 { Some(best[0].1) } else { None } }
}

fn binomial(m: usize, n: usize) -> usize {
    let mut r = 1usize;
    for k in 0..n {
        r = r * (m - k) / (k + 1);
    }
    r
}
