//! The entries of the mean-value form: the centre matrix and the derivative enclosures [D_k]
//! over the box (derivatives as in the module doc of `meanvalue`).

use super::MeanValue;
use crate::interval::{Outward, I};
use crate::robot::{Kind, PoseBox, Robot, MAXN};
use crate::wrench::{cross, cross_unit, star_matrix_rotated, IMat, Rotated, V3};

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
            let rb = rot.rb[i];
            for (slot, &c) in coords[..mv.k].iter().enumerate() {
                let col = &mut mv.df[slot];
                if c < np {
                    // dl/dp_c = -e_c
                    for row in 0..np {
                        col.set(row, i, if row == c { I::point(-1.0) } else { I::ZERO }, m);
                    }
                    match kind {
                        Kind::Planar => {
                            // M = Rb_x q_y - Rb_y q_x
                            col.set(2, i, if c == 0 { rb[1] } else { -rb[0] }, m);
                        }
                        Kind::Spatial => {
                            let t = cross_unit(&rb, c);
                            for row in 0..3 {
                                col.set(3 + row, i, -t[row], m);
                            }
                        }
                        _ => {}
                    }
                } else {
                    let j = c - np;
                    let v = cross(&omega[j], &rb);
                    for row in 0..np {
                        col.set(row, i, -v[row], m);
                    }
                    match kind {
                        Kind::Planar => col.set(2, i, v[0] * q[1] - v[1] * q[0], m),
                        Kind::Spatial => {
                            let t = cross(&v, &q);
                            for row in 0..3 {
                                col.set(3 + row, i, t[row], m);
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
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
                let mut lo = [0.0; 6];
                let mut hi = [0.0; 6];
                for k in 0..n {
                    let c = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    let w = 0.2 * rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                    lo[k] = c - w;
                    hi[k] = c + w;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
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
}
