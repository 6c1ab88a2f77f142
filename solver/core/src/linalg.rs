//! Small dense linear algebra: a float inverse (the preconditioner) and the verified solve of an
//! interval linear system [A] x = [b] (Krawczyk's operator with a midpoint inverse; Rump's
//! verifylss and Neumaier 1990, ch. 4), n <= MAXN.

use crate::interval::{gamma, sum_of, sum_up, Outward, I};
use crate::robot::MAXN;

pub type FMat = [[f64; MAXN]; MAXN];
pub type IVec = [I; MAXN];

/// Inverse of the leading n x n block by Gauss-Jordan with partial pivoting; None when a pivot is
/// negligible relative to the row scale (the preconditioner would be useless anyway).
pub fn invert(a: &FMat, n: usize) -> Option<FMat> {
    let mut m = *a;
    let mut inv = [[0.0; MAXN]; MAXN];
    for i in 0..n {
        inv[i][i] = 1.0;
    }
    let scale = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).fold(0.0f64, |s, (i, j)| s.max(a[i][j].abs()));
    if !(scale > 0.0) || !scale.is_finite() {
        return None;
    }
    for col in 0..n {
        let mut piv = col;
        for r in col + 1..n {
            if m[r][col].abs() > m[piv][col].abs() {
                piv = r;
            }
        }
        if m[piv][col].abs() <= 1e-13 * scale {
            return None;
        }
        m.swap(col, piv);
        inv.swap(col, piv);
        let p = 1.0 / m[col][col];
        for j in 0..n {
            m[col][j] *= p;
            inv[col][j] *= p;
        }
        for r in 0..n {
            if r != col {
                let f = m[r][col];
                if f != 0.0 {
                    for j in 0..n {
                        m[r][j] -= f * m[col][j];
                        inv[r][j] -= f * inv[col][j];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// An enclosure of the solution set {x : A x = b, A in [A], b in [b]} (which the check also proves
/// to be made of nonsingular A), or None when the Krawczyk contraction cannot be shown.
///
/// With R ~ mid(A)^-1 and x~ = R mid(b): every solution satisfies e = x - x~ = z + C e with
/// z = R (b - A x~) and C = I - R A. If q = ||[C]||_inf < 1 then ||e||_inf <= ||[z]||_inf / (1 - q)
/// and every A in [A] is nonsingular. The box is then refined by e := e meet ([z] + [C] e).
pub fn verified_solve(a: &[[I; MAXN]; MAXN], b: &IVec, n: usize) -> Option<IVec> {
    let mut mid = [[0.0; MAXN]; MAXN];
    for i in 0..n {
        for j in 0..n {
            mid[i][j] = a[i][j].mid();
        }
    }
    let r = invert(&mid, n)?;
    verified_solve_with(a, b, n, &r)
}

/// The same with a given preconditioner R (any float matrix; a good one is near mid(A)^-1).
pub fn verified_solve_with(a: &[[I; MAXN]; MAXN], b: &IVec, n: usize, r: &FMat) -> Option<IVec> {
    // x~ = R mid(b) in floats: any approximation is fine, the bound below makes it rigorous.
    let mut xt = [0.0; MAXN];
    for i in 0..n {
        let mut s = 0.0;
        for j in 0..n {
            s += r[i][j] * b[j].mid();
        }
        xt[i] = s;
    }
    // residual [b] - [A] x~
    let mut res = [I::ZERO; MAXN];
    for i in 0..n {
        let mut s = b[i];
        for j in 0..n {
            s = s - a[i][j].scale(xt[j]);
        }
        res[i] = s;
    }
    let mut z = [I::ZERO; MAXN];
    for i in 0..n {
        let mut s = I::ZERO;
        for j in 0..n {
            s = s + res[j].scale(r[i][j]);
        }
        z[i] = s;
    }
    // |C| for C = I - R [A]
    let mut cmag: FMat = [[0.0; MAXN]; MAXN];
    let mut q = 0.0f64;
    for i in 0..n {
        let mut rowsum = 0.0f64;
        for j in 0..n {
            let mut s = if i == j { I::ONE } else { I::ZERO };
            for k in 0..n {
                s = s - a[k][j].scale(r[i][k]);
            }
            cmag[i][j] = s.mag();
            rowsum = (rowsum + s.mag()).up();
        }
        q = q.max(rowsum);
    }
    if !(q < 1.0) {
        return None;
    }
    let e = krawczyk_error(&z, &cmag, q, n)?;
    let mut x = [I::ZERO; MAXN];
    for i in 0..n {
        x[i] = I::point(xt[i]) + e[i];
    }
    Some(x)
}

/// The enclosure of e = z + C e given |C_ij| <= cmag_ij with row sums of cmag at most q < 1: the
/// ball ||e|| <= ||z|| / (1 - q), refined twice by e_i := e_i meet (z_i +- sum_j cmag_ij |e_j|).
/// None when the bound overflows. (Inlined: it runs inside the certificate's AVX2 kernel.)
#[inline(always)]
pub fn krawczyk_error(z: &IVec, cmag: &FMat, q: f64, n: usize) -> Option<IVec> {
    let zn = (0..n).fold(0.0f64, |m, i| m.max(z[i].mag()));
    // beta = ||z|| / (1 - q), rounded up: the denominator rounded down.
    let beta = (zn / (1.0 - q).dn()).up();
    if !beta.is_finite() {
        return None;
    }
    // Sums of n nonnegative products: `sum_up` with gamma(n + 2).
    let g = gamma(n + 2);
    let mut e = [I::new(-beta, beta); MAXN];
    for _ in 0..2 {
        let mut ne = [I::ZERO; MAXN];
        for i in 0..n {
            let t = sum_up(sum_of(n, |j| cmag[i][j] * e[j].mag()), g);
            ne[i] = I::new((z[i].lo - t).dn(), (z[i].hi + t).up()).meet(e[i]);
        }
        e = ne;
    }
    Some(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_of_a_known_matrix() {
        let mut a = [[0.0; MAXN]; MAXN];
        a[0][0] = 2.0;
        a[0][1] = 1.0;
        a[1][0] = 1.0;
        a[1][1] = 3.0;
        let r = invert(&a, 2).unwrap();
        assert!((r[0][0] - 0.6).abs() < 1e-15 && (r[0][1] + 0.2).abs() < 1e-15);
        assert!((r[1][1] - 0.4).abs() < 1e-15);
    }

    #[test]
    fn singular_matrix_has_no_inverse() {
        let mut a = [[0.0; MAXN]; MAXN];
        a[0][0] = 1.0;
        a[0][1] = 2.0;
        a[1][0] = 2.0;
        a[1][1] = 4.0;
        assert!(invert(&a, 2).is_none());
    }

    #[test]
    fn verified_solve_encloses_every_vertex_solution() {
        // [A] = [[2 +- .1, 1], [1, 3 +- .1]], b = [1, 2 +- .05]
        let mut a = [[I::ZERO; MAXN]; MAXN];
        a[0][0] = I::new(1.9, 2.1);
        a[0][1] = I::point(1.0);
        a[1][0] = I::point(1.0);
        a[1][1] = I::new(2.9, 3.1);
        let mut b = [I::ZERO; MAXN];
        b[0] = I::point(1.0);
        b[1] = I::new(1.95, 2.05);
        let x = verified_solve(&a, &b, 2).unwrap();
        for a00 in [1.9, 2.1] {
            for a11 in [2.9, 3.1] {
                for b1 in [1.95, 2.05] {
                    let det = a00 * a11 - 1.0;
                    let x0 = (1.0 * a11 - 1.0 * b1) / det;
                    let x1 = (a00 * b1 - 1.0) / det;
                    assert!(x[0].contains(x0) && x[1].contains(x1));
                }
            }
        }
        assert!(x[0].width() < 0.2 && x[1].width() < 0.2);
    }

    #[test]
    fn verified_solve_refuses_possibly_singular_systems() {
        let mut a = [[I::ZERO; MAXN]; MAXN];
        a[0][0] = I::new(-1.0, 1.0);
        a[1][1] = I::ONE;
        let b = [I::ONE; MAXN];
        assert!(verified_solve(&a, &b, 2).is_none());
    }
}
