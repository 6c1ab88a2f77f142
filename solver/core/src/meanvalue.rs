//! A first-order (mean-value) form of W* over a pose box, and the parametric inside certificate
//! built on it.
//!
//! Every entry of W*(x, u) is smooth in the pose x, so for each geometry u within tolerance
//!     W*(x, u) = W*(x_c, u) + sum_k D_k(xi) (x_k - x_c,k),   D_k = dW*/dx_k,
//! with xi in the box. [A0] = W*(x_c, [u]) and [D_k] = dW*/dx_k([x], [u]) enclose these. Unlike the
//! interval hull [W*], the form keeps the fact that all entries move with the *same* dx, so an
//! interval solve with it (Krawczyk's operator with the parameters kept apart: Rump 1994, Popova,
//! Skalna 2018) loses O(w^2) instead of O(w).
//!
//! Derivatives (docs/model.md conventions, l = a - p - Rb, M = (Rb) x (a - p)):
//!   position:  dl/dp_k = -e_k,  dM/dp_k = -(Rb) x e_k;
//!   angle j:   d(Rb)/dtheta_j = w_j x (Rb) with w_phi = e_x, w_theta = Rx e_y, w_psi = Rx Ry e_z
//!              (planar: w = e_z), so dl/dtheta_j = -(w_j x Rb), dM/dtheta_j = (w_j x Rb) x (a - p).
//!
//! How the pieces fit (one job each):
//!   `midrad`      interval matrices as floats and the bound of a dot product with them (the
//!                 error model of every float bound below);
//!   `form`        the entries of the form: centre matrix [A0] and derivatives [D_k] (with
//!                 tolerances also [D_k] at the nominal geometry and the mixed derivatives);
//!   `geometry`    with tolerances, the centre matrix's dependence on each cable's geometry;
//!   `policy`      the right inverse P of the centre matrix through which tensions follow;
//!   `correction`  C = I - W(x) P(x) bounded over the box (q = ||C|| < 1 or no certificate);
//!   `enclosure`   the certificate: residual, correction (Krawczyk) and tension enclosures,
//!                 with the residual's terms from `residual` and, with tolerances, the pose
//!                 products' image from `products`;
//!   `robust`      tensions chosen for all geometries at once (an LP).
//! This file keeps the form itself and its per-thread pool; the entry points are re-exported here.

use std::cell::RefCell;
use std::ops::Deref;

use crate::robot::{PoseBox, Robot, MAXM, MAXN};
use crate::wrench::{IMat, Rotated};

/// W*(x) in [A0] + sum_k [D_k] dx_k, dx_k in [-r_k, r_k], over the free coordinates of a box.
/// Beside the intervals, their midpoints and error radii in floats (`MidRad`), for the bounds of
/// the certificate.
pub struct MeanValue {
    pub a0: IMat,
    pub k: usize,
    pub r: [f64; MAXN],
    pub a0f: MidRad,
    /// [D_k] as midpoints and error radii.
    pub df: [MidRad; MAXN],
    /// With tolerances: how the centre matrix depends on each cable's geometry.
    pub geo: Geometry,
}

mod correction;
mod enclosure;
mod form;
mod geometry;
mod midrad;
mod policy;
mod products;
mod residual;
mod robust;
#[cfg(test)]
mod testkit;
pub use correction::{correction, inverse_update, Correction};
pub use enclosure::{certify, enclose, Enclosure};
pub use geometry::{GeoPolicy, Geometry, GEO_PARAMS};
pub use midrad::MidRad;
pub(crate) use midrad::{dot_bound, dot_gamma};
pub use policy::{policy, policy_weighted, Policy};
pub use robust::robust_tensions;

/// The mean-value form of W* over the box (rho in `a0` is the range over the whole box). Filled
/// in place, in a form kept from an earlier box of this thread: the form is large (about 12 KB),
/// and zeroing or moving a new one for every box costs more than filling it.
pub fn mean_value(robot: &Robot, bx: &PoseBox, whole: &IMat) -> PooledMeanValue {
    let rot = Rotated::of(robot, bx);
    mean_value_rotated(robot, bx, whole, &rot, &rot.at_mid_orientation(robot, bx))
}

/// The same from the box's rotations (`Rotated::of` the box, which [W*] was built from too) and
/// those at its midpoint orientation (`Rotated::at_mid_orientation`), for the centre matrix.
pub fn mean_value_rotated(robot: &Robot, bx: &PoseBox, whole: &IMat, rot: &Rotated, mid: &Rotated) -> PooledMeanValue {
    let mut mv = POOL.with(|pool| pool.borrow_mut().pop()).unwrap_or_else(|| {
        Box::new(MeanValue { a0: IMat::zeros(MAXN, MAXM), k: 0, r: [0.0; MAXN], a0f: MidRad::ZERO, df: [MidRad::ZERO; MAXN], geo: Geometry::none() })
    });
    mv.fill(robot, bx, whole, rot, mid);
    PooledMeanValue(Some(mv))
}

thread_local! {
    static POOL: RefCell<Vec<Box<MeanValue>>> = const { RefCell::new(Vec::new()) };
}

/// A mean-value form on loan from its thread's pool, returned when dropped. Only the entries of
/// the robot's n x m and of the k varying coordinates are meaningful: `fill` writes them all.
pub struct PooledMeanValue(Option<Box<MeanValue>>);

impl Deref for PooledMeanValue {
    type Target = MeanValue;
    fn deref(&self) -> &MeanValue {
        self.0.as_deref().expect("a form on loan")
    }
}

impl Drop for PooledMeanValue {
    fn drop(&mut self) {
        if let Some(mv) = self.0.take() {
            // At thread exit the pool may be gone: the form is then simply freed.
            let _ = POOL.try_with(|pool| pool.borrow_mut().push(mv));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanvalue::testkit::*;

    #[test]
    fn pooled_forms_keep_nothing_from_earlier_boxes() {
        let p = planar(0.2, -0.2, 0.001);
        let n = p.robot.n();
        let bx = PoseBox::new(&[0.05, -0.02, 0.1][..n], &[0.07, 0.0, 0.13][..n]);
        let enclosure_bits = |p: &crate::robot::Problem, bx: &PoseBox| {
            let whole = box_matrices(&p.robot, bx).star;
            let mv = mean_value(&p.robot, bx, &whole);
            let tb = TensionBox::star_inside(&p.req, &whole).unwrap();
            let pol = policy(&mv, &tb).unwrap();
            let cor = correction(&mv, &pol).unwrap();
            let mut f = [0.0; MAXN];
            p.req.wrench_vertex(5, &mut f);
            let enc = enclose(&mv, &cor, &pol, &f, &[0.0; MAXN], &pol.centred(&mv, &tb, &f, 0.5), None).unwrap();
            enc.e.iter().chain(&enc.tension).flat_map(|i| [i.lo.to_bits(), i.hi.to_bits()]).collect::<Vec<_>>()
        };
        let fresh = {
            let (p, bx) = (p.clone(), bx);
            std::thread::spawn(move || enclosure_bits(&p, &bx)).join().unwrap()
        };
        // Leave a cube8 form (n = 6, m = 8, five varying coordinates) in this thread's pool first.
        let c = cube8(0.3, 0.002);
        drop(mean_value(&c.robot, &c.workspace, &box_matrices(&c.robot, &c.workspace).star));
        assert_eq!(enclosure_bits(&p, &bx), fresh);
    }
}
