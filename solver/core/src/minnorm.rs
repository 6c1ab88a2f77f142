//! The point of minimum norm in the convex hull of a few points of R^3 (Wolfe's algorithm,
//! "Finding the nearest point in a polytope", Math. Programming 11, 1976).
//!
//! The clearance checks (`clearance`) need the closest points of two convex sets (a cable and
//! another cable, or a cable and the platform body): that is the minimum-norm point of the
//! differences of their vertices. Floating point only: the answer proposes a separating direction
//! and a pair of points, which the interval checks then verify.

/// Most points handled: two cable ends times at most 32 body vertices.
pub const MAXP: usize = 64;

#[derive(Clone, Copy, Debug)]
pub struct MinNorm {
    /// The minimum-norm point (approximately; exact up to rounding when `converged`).
    pub x: [f64; 3],
    /// Convex weights of the points (nonnegative, summing to 1 up to rounding); zero for all but
    /// at most four.
    pub w: [f64; MAXP],
    pub converged: bool,
}

#[inline]
fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Coefficients (summing to 1) of the minimum-norm point of the affine hull of `s`, or None when
/// the points are (numerically) affinely dependent.
fn affine_min(pts: &[[f64; 3]], s: &[usize]) -> Option<[f64; 4]> {
    let k = s.len();
    let mut alpha = [0.0; 4];
    if k == 1 {
        alpha[0] = 1.0;
        return Some(alpha);
    }
    // y = p0 + sum_j beta_j q_j with q_j = p_j - p0; normal equations (Q^T Q) beta = -Q^T p0.
    let p0 = pts[s[0]];
    let mut q = [[0.0; 3]; 3];
    for j in 1..k {
        for c in 0..3 {
            q[j - 1][c] = pts[s[j]][c] - p0[c];
        }
    }
    let d = k - 1;
    let mut a = [[0.0; 4]; 3];
    let mut scale = 0.0f64;
    for r in 0..d {
        for c in 0..d {
            a[r][c] = dot(&q[r], &q[c]);
        }
        a[r][d] = -dot(&q[r], &p0);
        scale = scale.max(a[r][r]);
    }
    for col in 0..d {
        let piv = (col..d).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if !(a[piv][col].abs() > 1e-13 * scale) {
            return None;
        }
        a.swap(col, piv);
        for r in 0..d {
            if r != col {
                let f = a[r][col] / a[col][col];
                for c in col..=d {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    let mut sum = 0.0;
    for j in 0..d {
        alpha[j + 1] = a[j][d] / a[j][j];
        sum += alpha[j + 1];
    }
    alpha[0] = 1.0 - sum;
    Some(alpha)
}

/// The minimum-norm point of conv(pts), 1 <= pts.len() <= MAXP.
pub fn min_norm(pts: &[[f64; 3]]) -> MinNorm {
    let n = pts.len().min(MAXP);
    // The corral (at most 4 points of R^3 are affinely independent) and its weights, in arrays:
    // the clearance pass calls this for every check of every box.
    let mut s = [0usize; 4];
    let mut lam = [0.0f64; 4];
    let mut k = 1;
    let (mut big, mut k0, mut least) = (0.0f64, 0, f64::INFINITY);
    for (i, p) in pts[..n].iter().enumerate() {
        let pp = dot(p, p);
        big = big.max(pp);
        if pp < least {
            (k0, least) = (i, pp);
        }
    }
    s[0] = k0;
    lam[0] = 1.0;
    let mut x = pts[k0];
    let mut converged = false;
    for _ in 0..64 {
        let xx = dot(&x, &x);
        if xx <= 1e-30 * big {
            converged = true; // the origin is (to rounding) in the hull
            break;
        }
        let (mut j, mut xj) = (0, f64::INFINITY);
        for (i, p) in pts[..n].iter().enumerate() {
            let d = dot(&x, p);
            if d < xj {
                (j, xj) = (i, d);
            }
        }
        if xj >= xx - 1e-13 * big || s[..k].contains(&j) || k == 4 {
            converged = xj >= xx - 1e-13 * big;
            break;
        }
        s[k] = j;
        lam[k] = 0.0;
        k += 1;
        let mut ok = false;
        for _ in 0..8 {
            let Some(alpha) = affine_min(pts, &s[..k]) else { break };
            if (0..k).all(|t| alpha[t] > 0.0) {
                lam[..k].copy_from_slice(&alpha[..k]);
                ok = true;
                break;
            }
            // Move from lam towards alpha until a weight reaches zero, and drop that point.
            let mut theta = 1.0f64;
            let mut out = 0;
            for t in 0..k {
                if alpha[t] <= 0.0 {
                    let th = lam[t] / (lam[t] - alpha[t]);
                    if th < theta {
                        theta = th;
                        out = t;
                    }
                }
            }
            for t in 0..k {
                lam[t] = (1.0 - theta) * lam[t] + theta * alpha[t];
            }
            lam[out] = 0.0;
            let mut t = 0;
            while t < k {
                if lam[t] <= 0.0 && k > 1 {
                    s.copy_within(t + 1..k, t);
                    lam.copy_within(t + 1..k, t);
                    k -= 1;
                } else {
                    t += 1;
                }
            }
        }
        if !ok {
            // Affinely dependent points (rounding): keep the last good combination.
            let sum: f64 = lam[..k].iter().sum();
            for l in lam[..k].iter_mut() {
                *l = l.max(0.0) / sum;
            }
        }
        x = [0.0; 3];
        for t in 0..k {
            for c in 0..3 {
                x[c] += lam[t] * pts[s[t]][c];
            }
        }
        if !ok {
            break;
        }
    }
    let mut w = [0.0; MAXP];
    for t in 0..k {
        w[s[t]] = lam[t].max(0.0);
    }
    MinNorm { x, w, converged }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn norm(x: &[f64; 3]) -> f64 {
        dot(x, x).sqrt()
    }

    /// Against brute force: the distance from the origin to the hull of points is at most the
    /// norm of any convex combination sampled, and the answer's weights reproduce its point.
    #[test]
    fn min_norm_point_beats_sampled_combinations() {
        let mut seed = 12345u64;
        let mut rnd = || crate::testrng::uniform(&mut seed) * 2.0 - 1.0;
        for case in 0..300 {
            let k = 1 + case % 9;
            let off = [rnd() * 2.0, rnd() * 2.0, if case % 3 == 0 { 0.0 } else { rnd() * 2.0 }];
            let pts: Vec<[f64; 3]> = (0..k).map(|_| [off[0] + rnd(), off[1] + rnd(), if case % 3 == 0 { 0.0 } else { off[2] + rnd() }]).collect();
            let r = min_norm(&pts);
            assert!(r.converged, "case {case}");
            let d = norm(&r.x);
            let mut y = [0.0; 3];
            for i in 0..k {
                assert!(r.w[i] >= 0.0);
                for c in 0..3 {
                    y[c] += r.w[i] * pts[i][c];
                }
            }
            assert!((norm(&[y[0] - r.x[0], y[1] - r.x[1], y[2] - r.x[2]])) < 1e-12);
            // Optimality: every point lies on the far side of the plane through x normal to x.
            for p in &pts {
                assert!(dot(&r.x, p) >= dot(&r.x, &r.x) - 1e-9, "case {case}");
            }
            for _ in 0..200 {
                let mut ws: Vec<f64> = (0..k).map(|_| rnd().abs()).collect();
                let s: f64 = ws.iter().sum();
                ws.iter_mut().for_each(|w| *w /= s);
                let mut z = [0.0; 3];
                for i in 0..k {
                    for c in 0..3 {
                        z[c] += ws[i] * pts[i][c];
                    }
                }
                assert!(norm(&z) >= d - 1e-12, "case {case}");
            }
        }
    }

    #[test]
    fn origin_inside_gives_zero() {
        let pts = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]];
        let r = min_norm(&pts);
        assert!(norm(&r.x) < 1e-12 && r.converged);
    }
}
