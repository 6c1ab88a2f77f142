//! The entries of the mean-value form: the centre matrix and the derivative enclosures [D_k]
//! over the box (derivatives as in the module doc of `meanvalue`).

use super::{MeanValue, GEO_PARAMS};
use crate::interval::{Outward, I};
use crate::robot::{Kind, PoseBox, Robot, MAXN};
use crate::wrench::{cross, cross_unit, rotated_attachment, star_matrix_rotated, IMat, Rotated, V3};

impl MeanValue {
    pub(super) fn fill(&mut self, robot: &Robot, bx: &PoseBox, whole: &IMat, rot: &Rotated, mid: &Rotated) {
        let mv = self;
        let kind = robot.kind;
        let n = kind.n();
        let m = robot.m();
        let np = kind.npos();
        let centre = PoseBox::point(&bx.mid()[..n]);
        mv.k = 0;
        mv.r = [0.0; MAXN];
        mv.a0 = star_matrix_rotated(robot, &centre, mid);
        mv.a0.rho = whole.rho;
        mv.a0f.fill(&mv.a0);
        mv.geo.fill(robot, &centre);
        // Which coordinates vary, and their half-widths (rounded up).
        let mut coords = [0usize; MAXN];
        let mid = bx.mid();
        for c in 0..n {
            if bx.width(c) > 0.0 {
                coords[mv.k] = c;
                mv.r[mv.k] = (bx.hi[c] - mid[c]).max(mid[c] - bx.lo[c]).up();
                mv.k += 1;
            }
        }
        if mv.k == 0 {
            return;
        }
        let mut p: V3 = [I::ZERO; 3];
        for c in 0..np {
            p[c] = I::new(bx.lo[c], bx.hi[c]);
        }
        // Angular velocity axes over the box.
        let mut omega: [V3; 3] = [[I::ZERO; 3]; 3];
        match kind {
            Kind::Planar => omega[0] = [I::ZERO, I::ZERO, I::ONE],
            Kind::Spatial => {
                // trig[0], trig[1]: phi and theta over the box.
                let (s1, c1) = (rot.trig[0].s, rot.trig[0].c);
                let (s2, c2) = (rot.trig[1].s, rot.trig[1].c);
                omega[0] = [I::ONE, I::ZERO, I::ZERO];
                omega[1] = [I::ZERO, c1, s1];
                omega[2] = [s2, -(s1 * c2), c1 * c2];
            }
            _ => {}
        }
        for i in 0..m {
            let mut q: V3 = [I::ZERO; 3];
            for c in 0..np {
                q[c] = I::around(robot.anchors[i][c], robot.tol_anchors[i][c]) - p[c];
            }
            for (slot, &c) in coords[..mv.k].iter().enumerate() {
                let col = &mut mv.df[slot];
                derivative_column(kind, np, c, &omega, &rot.rb[i], &q, |row, x| col.set(row, i, x, m));
            }
        }
        if mv.geo.active {
            mv.fill_nominal(robot, bx, rot, &coords, &p, &omega);
        }
    }

    /// With tolerances: [D_k] at the nominal geometry and the mixed derivatives E (`Geometry`).
    fn fill_nominal(&mut self, robot: &Robot, bx: &PoseBox, rot: &Rotated, coords: &[usize; MAXN], p: &V3, omega: &[V3; 3]) {
        let kind = robot.kind;
        let (n, m, np) = (kind.n(), robot.m(), kind.npos());
        // The rotation's columns R e_s over the box, and w_j x R e_s for each angle j (the same
        // for every cable).
        let mut rcol: [V3; 3] = [[I::ZERO; 3]; 3];
        for (s, col) in rcol.iter_mut().enumerate().take(np) {
            let mut e: V3 = [I::ZERO; 3];
            e[s] = I::ONE;
            *col = rotated_attachment(kind, &e, bx, &rot.trig);
        }
        let mut wr: [[V3; 3]; 3] = [[[I::ZERO; 3]; 3]; 3];
        for (j, w) in omega.iter().enumerate().take(n - np) {
            for s in 0..np {
                wr[j][s] = cross(w, &rcol[s]);
            }
        }
        for i in 0..m {
            let (mut qnom, mut bnom): (V3, V3) = ([I::ZERO; 3], [I::ZERO; 3]);
            for c in 0..np {
                qnom[c] = I::point(robot.anchors[i][c]) - p[c];
                bnom[c] = I::point(robot.attachments[i][c]);
            }
            let rb = rot.rb[i];
            let rbnom = rotated_attachment(kind, &bnom, bx, &rot.trig);
            for (slot, &c) in coords[..self.k].iter().enumerate() {
                let col = &mut self.geo.dnom[slot];
                derivative_column(kind, np, c, omega, &rbnom, &qnom, |row, x| col.set(row, i, x, m));
                // E_(k,g) = d D_k,i / d delta_g. D_k,i(delta) - D_k,i(0) is exactly
                // sum_s delta_a,s E_(k,(i,s)) + sum_s delta_b,s E_(k,(i,np+s)) with, for an angle
                // (v = w_j x R b, bilinear in the offsets): d/d delta_a,s = (0; v(b + delta_b) x e_s)
                // over the attachment tolerances and d/d delta_b,s = (-(w_j x R e_s); (w_j x R e_s)
                // x q_nom), q_nom = a - p at the nominal anchor; for a position c: 0 and
                // (0; -(R e_s) x e_c). R over the pose box: the mean value's xi is anywhere in it.
                let mut e = [[I::ZERO; MAXN]; GEO_PARAMS];
                if c < np {
                    for s in 0..np {
                        set_moment(kind, &mut e[np + s], neg(cross_unit(&rcol[s], c)));
                    }
                } else {
                    let wrb = cross(&omega[c - np], &rb);
                    for s in 0..np {
                        set_moment(kind, &mut e[s], cross_unit(&wrb, s));
                        let v = &wr[c - np][s];
                        for r in 0..np {
                            e[np + s][r] = -v[r];
                        }
                        set_moment(kind, &mut e[np + s], cross(v, &qnom));
                    }
                }
                self.geo.set_mixed(slot, i, n, m, &e);
            }
        }
    }
}

/// Column i of D_k (coordinate c) for the attachment's rotation `rb` and q = a - p (intervals
/// over whatever they enclose), entry by entry into `set(row, x)`: position c:
/// (-e_c; -(Rb) x e_c); angle j = c - np, v = w_j x Rb: (-v; v x q).
#[inline(always)]
fn derivative_column(kind: Kind, np: usize, c: usize, omega: &[V3; 3], rb: &V3, q: &V3, mut set: impl FnMut(usize, I)) {
    if c < np {
        // dl/dp_c = -e_c
        for row in 0..np {
            set(row, if row == c { I::point(-1.0) } else { I::ZERO });
        }
        match kind {
            // M = Rb_x q_y - Rb_y q_x
            Kind::Planar => set(2, if c == 0 { rb[1] } else { -rb[0] }),
            Kind::Spatial => {
                let t = cross_unit(rb, c);
                for row in 0..3 {
                    set(3 + row, -t[row]);
                }
            }
            _ => {}
        }
    } else {
        let v = cross(&omega[c - np], rb);
        for row in 0..np {
            set(row, -v[row]);
        }
        match kind {
            Kind::Planar => set(2, v[0] * q[1] - v[1] * q[0]),
            Kind::Spatial => {
                let t = cross(&v, q);
                for row in 0..3 {
                    set(3 + row, t[row]);
                }
            }
            _ => {}
        }
    }
}

fn neg(v: V3) -> V3 {
    [-v[0], -v[1], -v[2]]
}

/// The moment rows of a column: the planar moment is the z component of the cross product.
#[inline(always)]
fn set_moment(kind: Kind, col: &mut [I; MAXN], v: V3) {
    match kind {
        Kind::Planar => col[2] = v[2],
        Kind::Spatial => col[3..6].copy_from_slice(&v),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanvalue::testkit::*;

    /// W*(x) - W*(x_c) must lie in sum_k [D_k] (x_k - x_c,k) for the actual dx: this checks the
    /// derivative enclosures themselves, not only the box hull.
    #[test]
    fn mean_value_form_encloses_sampled_matrices() {
        let mut seed = 99u64;
        for p in [planar(0.2, -0.2, 0.0), planar(0.3, 0.1, 0.0), cube8(0.3, 0.0)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..200 {
                let (bx, lo, hi) = random_box(&p, Width::Random(0.2), &mut seed);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let xc = bx.mid();
                let wc = box_matrices(&p.robot, &PoseBox::point(&xc[..n])).star;
                for _ in 0..10 {
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = lo[k] + rnd(&mut seed) * (hi[k] - lo[k]);
                    }
                    let wx = box_matrices(&p.robot, &PoseBox::point(&x[..n])).star;
                    let mut coords = vec![];
                    for k in 0..n {
                        if bx.width(k) > 0.0 {
                            coords.push(k);
                        }
                    }
                    for r in 0..n {
                        for j in 0..m {
                            let mut s = wc.w[r][j];
                            for (slot, &k) in coords.iter().enumerate() {
                                let (mid, err) = (mv.df[slot].mid[r][j], mv.df[slot].err[r][j]);
                                s = s + I::new(mid - err, mid + err) * I::point(x[k] - xc[k]);
                            }
                            let v = wx.w[r][j];
                            assert!(s.lo <= v.hi + 1e-12 && v.lo - 1e-12 <= s.hi, "entry {r},{j}: {v:?} not in {s:?}");
                        }
                    }
                }
            }
        }
    }

    /// With tolerances: [D_k] at the nominal geometry (`Geometry::dnom`) encloses the nominal
    /// W*(x) - W*(x_c), and the mixed derivatives E are the exact mixed second differences: with
    /// one pose coordinate k moved by dx (to the box's faces) and one offset g = (i, s) by delta
    /// (to the tolerance's ends), F = W*(x, delta) - W*(x_c, delta) - W*(x, 0) + W*(x_c, 0) is
    /// d^2 W* / dx_k d delta_g at some point of the box and the tolerances (the mean value
    /// theorem twice), so column i of F / (dx delta) lies in E_(k,g). Every term of E is checked
    /// on its own here (a term dropped or with its sign flipped fails); the sampling tests of the
    /// whole residual cannot see the small ones (the angle's anchor terms, a ratio |b| / |a - p|
    /// of the attachment terms).
    #[test]
    fn nominal_derivatives_and_mixed_derivatives_enclose_the_exact_ones() {
        let mut seed = 57u64;
        let (mut checked, mut nonzero) = (0, 0);
        for p in [planar(0.2, -0.2, 0.002), planar(0.3, 0.1, 0.003), cube8(0.3, 0.001), cube8(0.2, 0.003)] {
            let n = p.robot.n();
            let m = p.robot.m();
            let np = p.robot.kind.npos();
            let nominal = p.robot.exact();
            for _ in 0..40 {
                let (bx, lo, hi) = random_box(&p, Width::Random(0.05), &mut seed);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let coords: Vec<usize> = (0..n).filter(|&k| bx.width(k) > 0.0).collect();
                assert!(mv.geo.active && mv.k == coords.len());
                let xc = bx.mid();
                let wc0 = box_matrices(&nominal, &PoseBox::point(&xc[..n])).star;
                for _ in 0..4 {
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = lo[k] + rnd(&mut seed) * (hi[k] - lo[k]);
                    }
                    let wx0 = box_matrices(&nominal, &PoseBox::point(&x[..n])).star;
                    for r in 0..n {
                        for j in 0..m {
                            let mut s = wc0.w[r][j];
                            for (slot, &k) in coords.iter().enumerate() {
                                let (mid, err) = (mv.geo.dnom[slot].mid[r][j], mv.geo.dnom[slot].err[r][j]);
                                s = s + I::new(mid - err, mid + err) * I::point(x[k] - xc[k]);
                            }
                            let v = wx0.w[r][j];
                            assert!(s.lo <= v.hi + 1e-12 && v.lo - 1e-12 <= s.hi, "nominal entry {r},{j}: {v:?} not in {s:?}");
                        }
                    }
                }
                for (kk, &k) in coords.iter().enumerate() {
                    let dx = if rnd(&mut seed) < 0.5 { lo[k] - xc[k] } else { hi[k] - xc[k] };
                    let mut x = xc;
                    x[k] += dx;
                    let at = |robot: &Robot, x: &[f64; 6]| box_matrices(robot, &PoseBox::point(&x[..n])).star;
                    let (wx0, wc0) = (at(&nominal, &x), at(&nominal, &xc));
                    for i in 0..m {
                        for slot in 0..2 * np {
                            let mut g = nominal.clone();
                            let t = mv.geo.t[i][slot];
                            let delta = if rnd(&mut seed) < 0.5 { -t } else { t };
                            if slot < np {
                                g.anchors[i][slot] += delta;
                            } else {
                                g.attachments[i][slot - np] += delta;
                            }
                            let (wx, wc) = (at(&g, &x), at(&g, &xc));
                            for r in 0..n {
                                let f = (wx.w[r][i].mid() - wc.w[r][i].mid()) - (wx0.w[r][i].mid() - wc0.w[r][i].mid());
                                let e = f / (dx * delta);
                                let (mid, err) = (mv.geo.emid[kk][i][r][slot], mv.geo.eerr[kk][i][r][slot]);
                                let tol = 1e-12 * (1.0 + wx.w[r][i].mid().abs()) / (dx * delta).abs();
                                assert!((e - mid).abs() <= err + tol, "k {k} cable {i} slot {slot} row {r}: {e} not in {mid} +- {err}");
                                nonzero += (e.abs() > 10.0 * tol) as usize;
                                checked += 1;
                            }
                        }
                    }
                }
            }
        }
        assert!(checked > 20000, "only {checked} checked");
        assert!(nonzero * 5 > checked, "the mixed derivative was visible in only {nonzero} of {checked}");
    }
}
