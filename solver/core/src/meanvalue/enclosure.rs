//! The inside certificate: the enclosure of the residual, of the correction (Krawczyk) and of
//! the tensions, for all poses of the box and all wrenches of a wrench box.

use super::products::product_image;
use super::residual::{residual_bounds, Lanes};
use super::{dot_bound, dot_gamma, Correction, MeanValue, Policy};
use crate::interval::{gamma, sum_of, sum_up, Outward, I};
use crate::linalg::krawczyk_error;
use crate::robot::{MAXM, MAXN};
use crate::tensions::TensionBox;
use crate::wide::avx2_dispatch;

/// Most parameters of the certificate: pose coordinates and wrench components.
pub(super) const NPAR: usize = 2 * MAXN;

/// Prove that for every pose of the box, every geometry within tolerance and every f in
/// f_c +- f_r, the tensions
///     tau = tau~ + sum_k dtau_k dx_k + sum_i dtau_i df_i + P(x) e
/// lie in the tension box, where the first terms are the policy's first-order response and the
/// correction e solves (W(x) P(x)) e = f - W(x) (tau~ + ...) exactly (so that W(x) tau = f). The
/// residual is enclosed with the parameters kept apart, and e with Krawczyk's operator on the
/// well-conditioned W(x) P(x) ~ I.
///
/// (Dispatched as a whole, not through `enclose`: only a yes or no leaves the kernel, instead of
/// a 2 KB enclosure copied out for every call.)
pub fn certify(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool {
    certify_in(mv, cor, pol, f_c, f_r, tb, tau)
}

avx2_dispatch! {
    fn certify_in(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool = certify_of
}

/// With the robot's n and m as constants for cube8 (6 x 8) and the planar robots (3 x 4): their
/// loops unrolled and vectorised, the same operations in the same order (the frame's inner octant
/// at eps 0.05, its first 3,000 boxes: 1.51 -> 1.25 G instructions, with `correction` likewise
/// 1.19 G); dtau and the lanes with m rows there (`Lanes`).
#[inline(always)]
fn certify_of(mv: &MeanValue, cor: &Correction, pol: &Policy, f_c: &[f64; MAXN], f_r: &[f64; MAXN], tb: &TensionBox, tau: &[f64; MAXM]) -> bool {
    let bounds = match (mv.a0.n, mv.a0.m) {
        (6, 8) => enclosure::<6, 8, 8>(mv, cor, pol, f_c, f_r, tau, Some(tb), &mut [[0.0; 8]; NPAR]),
        (3, 4) => enclosure::<3, 4, 4>(mv, cor, pol, f_c, f_r, tau, Some(tb), &mut [[0.0; 4]; NPAR]),
        _ => enclosure::<0, 0, MAXM>(mv, cor, pol, f_c, f_r, tau, Some(tb), &mut [[0.0; MAXM]; NPAR]),
    };
    bounds.is_some_and(|enc| (0..mv.a0.m).all(|j| tb.lo[j] <= enc.tension[j].lo && enc.tension[j].hi <= tb.hi[j]))
}

/// What the certificate encloses, for all poses of the box and all f in f_c +- f_r: the
/// correction e and the tensions; with the policy's parameters (dtau_q for parameter q: the
/// first kx are pose coordinates, the others wrench components `fidx`).
pub struct Enclosure {
    /// The residual f - W*(x) tau_policy (with tolerances: of every geometry within them).
    pub z: [I; MAXN],
    pub e: [I; MAXN],
    pub tension: [I; MAXM],
    pub dtau: [[f64; MAXM]; NPAR],
    pub fidx: [usize; NPAR],
    pub np: usize,
}

/// An `Enclosure` but its dtau, which `enclosure` writes into its caller's array: the
/// certificate needs only the tensions, and the 1.5 KB of dtau returned with them were copied
/// out on every call (2.9 M of Fig. 8's 215 M instructions at eps 0.05).
struct Bounds {
    z: [I; MAXN],
    e: [I; MAXN],
    tension: [I; MAXM],
    fidx: [usize; NPAR],
    np: usize,
}

impl Bounds {
    fn with(self, dtau: [[f64; MAXM]; NPAR]) -> Enclosure {
        let Bounds { z, e, tension, fidx, np } = self;
        Enclosure { z, e, tension, dtau, fidx, np }
    }
}

avx2_dispatch! {
    /// The enclosures behind `certify`; None when Krawczyk's operator does not contract, or,
    /// given `reject`, as soon as the first-order response alone leaves that tension box.
    pub fn enclose(
        mv: &MeanValue,
        cor: &Correction,
        pol: &Policy,
        f_c: &[f64; MAXN],
        f_r: &[f64; MAXN],
        tau: &[f64; MAXM],
        reject: Option<&TensionBox>,
    ) -> Option<Enclosure> = enclose_of
}

/// Dispatched as `certify_of`, but for dtau, which the enclosure returns with MAXM columns.
#[inline(always)]
fn enclose_of(
    mv: &MeanValue,
    cor: &Correction,
    pol: &Policy,
    f_c: &[f64; MAXN],
    f_r: &[f64; MAXN],
    tau: &[f64; MAXM],
    reject: Option<&TensionBox>,
) -> Option<Enclosure> {
    let mut dtau = [[0.0; MAXM]; NPAR];
    let bounds = match (mv.a0.n, mv.a0.m) {
        (6, 8) => enclosure::<6, 8, MAXM>(mv, cor, pol, f_c, f_r, tau, reject, &mut dtau),
        (3, 4) => enclosure::<3, 4, MAXM>(mv, cor, pol, f_c, f_r, tau, reject, &mut dtau),
        _ => enclosure::<0, 0, MAXM>(mv, cor, pol, f_c, f_r, tau, reject, &mut dtau),
    };
    bounds.map(|b| b.with(dtau))
}

/// The enclosures for a robot of N rows and M cables (0: any, read from the form), with dtau and
/// the lanes of R >= m cables (`Lanes`); dtau (zero on entry) receives the parameters' responses.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn enclosure<const N: usize, const M: usize, const R: usize>(
    mv: &MeanValue,
    cor: &Correction,
    pol: &Policy,
    f_c: &[f64; MAXN],
    f_r: &[f64; MAXN],
    tau: &[f64; MAXM],
    reject: Option<&TensionBox>,
    dtau: &mut [[f64; R]; NPAR],
) -> Option<Bounds> {
    let n = if N > 0 { N } else { mv.a0.n };
    let m = if M > 0 { M } else { mv.a0.m };
    let kx = mv.k;
    // Parameters: kx pose coordinates, then the wrench components with positive radius.
    let mut rad = [0.0; NPAR];
    let mut fidx = [0usize; NPAR];
    let mut np = 0;
    // dtv_k = -mid(D_k) tau~ (in floats) and dtau_k = P dtv_k. With tolerances D_k is taken at
    // the nominal geometry for these terms: the geometry's share of D_k tau~ dx_k is a product of
    // a pose move and an offset, bounded with the others (`GeoPolicy::mixed`, `cross_image`).
    let gp = cor.geo.as_deref().filter(|_| mv.geo.active);
    let dlin = if gp.is_some() { &mv.geo.dnom } else { &mv.df };
    let mut dtv = [[0.0; MAXN]; MAXN];
    for k in 0..kx {
        for r in 0..n {
            dtv[k][r] = -sum_of(m, |j| dlin[k].mid[r][j] * tau[j]);
        }
        pol.apply(m, n, &dtv[k], &mut dtau[np]);
        rad[np] = mv.r[k];
        np += 1;
    }
    for i in 0..n {
        if f_r[i] > 0.0 {
            for j in 0..m {
                dtau[np][j] = pol.p[j][i];
            }
            rad[np] = f_r[i];
            fidx[np] = i;
            np += 1;
        }
    }
    // Sums of nonnegative products are summed in floats and inflated once (`sum_up`): a sum of
    // `terms` products takes gamma(terms + 2).
    let inflate = |sum: f64, terms: usize| sum_up(sum, gamma(terms + 2));
    let mut lin = [0.0f64; MAXM];
    for j in 0..m {
        lin[j] = inflate(sum_of(np, |q| dtau[q][j].abs() * rad[q]), np);
        // The first-order response alone leaves the tension box: nothing more can help.
        if reject.is_some_and(|tb| tau[j] - lin[j] < tb.lo[j] || tau[j] + lin[j] > tb.hi[j]) {
            return None;
        }
    }
    // Residual r = f - W tau_policy: centre term, linear terms, products of two parameters. The
    // centre term f_c - [A0] tau~ in midpoint-radius form: within `dot_bound(0, ...)` of the
    // float f_c - mid(A0) tau~ (see `MidRad`). With tolerances [A0] is the nominal centre matrix
    // and the geometry's terms (`GeoPolicy::residual_bound`) are added.
    let g = dot_gamma(m);
    let a0 = if gp.is_some() { &mv.geo.a0nomf } else { &mv.a0f };
    let mut z = [I::ZERO; MAXN];
    for r in 0..n {
        let s = f_c[r] - sum_of(m, |j| a0.mid[r][j] * tau[j]);
        let d = dot_bound(0.0, sum_of(m, |j| a0.err[r][j] * tau[j].abs()), f_c[r], g);
        z[r] = I::new((s - d).dn(), (s + d).up());
    }
    // Single wrenches have only pose parameters (at most MAXN): narrower lanes for them.
    // With tolerances the products of two parameters join z2 (below), through their image.
    let (acc, prod) = if np <= MAXN {
        let mut lanes = Lanes::<MAXN, R>::ZERO;
        lanes.fill(mv, dtau, &rad, np);
        (residual_bounds::<_, _, N, M>(mv, a0, dlin, tau, &lanes, &dtv, &fidx, gp.is_none()), gp.map(|_| product_image(mv, pol, &lanes)))
    } else {
        let mut lanes = Lanes::<NPAR, R>::ZERO;
        lanes.fill(mv, dtau, &rad, np);
        (residual_bounds::<_, _, N, M>(mv, a0, dlin, tau, &lanes, &dtv, &fidx, gp.is_none()), gp.map(|_| product_image(mv, pol, &lanes)))
    };
    for r in 0..n {
        z[r] = z[r] + I::new(-acc[r], acc[r]);
    }
    // With tolerances the residual's products of moves z2 (the columns' move times the tensions'
    // move, the pose's move of the matrix times the geometry's of the tensions, and the pose's
    // times the policy's pose and wrench terms) are kept out of z: their image in the tensions
    // is bounded through P Gamma, P D_k u_g and P D_k dtau_q (`GeoPolicy::image_bound`,
    // `product_image`), not through |P| |z2|.
    let mut lin_geo = [0.0f64; MAXM];
    let mut zs = [0.0f64; MAXN];
    let mut image = [0.0f64; MAXM];
    let mut ew = [0.0f64; MAXN];
    if let Some(gp) = gp {
        lin_geo = gp.lin_geo(m, tau);
        let res = gp.residual_bound(mv, tau);
        for r in 0..n {
            z[r] = z[r] + I::new(-res[r], res[r]);
        }
        let mut d = [0.0f64; MAXM];
        for j in 0..m {
            d[j] = (lin[j] + lin_geo[j]).up();
        }
        zs = gp.moved_bound(mv, tau, &d);
        let mut pz = gp.moved_image(m, tau, &d);
        let (rows, img) = prod.expect("the products' image with tolerances");
        for r in 0..n {
            zs[r] = (zs[r] + rows[r]).up();
        }
        for j in 0..m {
            pz[j] = (pz[j] + img[j]).up();
        }
        (image, ew) = gp.image_bound(n, m, pol, &cor.gs, &cor.cmag, cor.q, &pz, &zs);
    }
    let e1 = krawczyk_error(&z, &cor.cmag, cor.q, n)?;
    // tau_policy + P(x) e, with |P(x) - P| <= gs and e in em +- er: the float tau~ + P em, within
    // (n + 2) eps (|tau~| + |P| |em|) of the exact one, plus a radius of nonnegative terms. With
    // tolerances e = e1 + (W P(x, delta))^-1 z2 (e1 from z without z2): the policy's geometry
    // response adds lin_geo, P(x, delta) - P(x) gg |e1|, and z2's image.
    let (mut em, mut er) = ([0.0; MAXN], [0.0; MAXN]);
    for c in 0..n {
        (em[c], er[c]) = (e1[c].mid(), e1[c].rad());
    }
    let gc = gamma(n + 2);
    let mut tension = [I::ZERO; MAXM];
    for j in 0..m {
        let t = tau[j] + sum_of(n, |c| pol.p[j][c] * em[c]);
        let spread = sum_of(n, |c| cor.gs[j][c] * e1[c].mag() + pol.p[j][c].abs() * (er[c] + gc * em[c].abs()));
        let mut r = inflate(lin[j] + spread + gc * tau[j].abs(), 3 * n + 3);
        if let Some(gp) = gp {
            r = (r + lin_geo[j]).up();
            for c in 0..n {
                r = (r + (gp.gg[j][c] * e1[c].mag()).up()).up();
            }
            r = (r + image[j]).up();
        }
        tension[j] = I::new((t - r).dn(), (t + r).up());
    }
    // The residual and the correction with z2's share, for what they claim: every residual and
    // every exact correction.
    let mut e = e1;
    if gp.is_some() {
        for c in 0..n {
            z[c] = z[c] + I::new(-zs[c], zs[c]);
            e[c] = e[c] + I::new(-ew[c], ew[c]);
        }
    }
    Some(Bounds { z, e, tension, fidx, np })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meanvalue::testkit::*;

    /// The AVX2 copies of the kernels (chosen at run time where the CPU has AVX2), with n and m
    /// fixed for cube8 and the planar robots, give the same bits as the baseline generic ones,
    /// called here directly.
    #[test]
    fn wide_kernels_match_the_baseline_bit_for_bit() {
        let mut seed = 5u64;
        let mut compared = 0;
        for p in [planar(0.2, -0.2, 0.001), cube8(0.3, 0.002)] {
            for trial in 0..60 {
                let (bx, _, _) = random_box(&p, Width::Random(0.05), &mut seed);
                let Some((_, mv, tb, pol)) = policy_on(&p, &bx) else { continue };
                let (Some(a), Some(b)) = (correction(&mv, &pol), correction_in::<0, 0>(&mv, &pol)) else {
                    assert_eq!(correction(&mv, &pol).is_some(), correction_in::<0, 0>(&mv, &pol).is_some());
                    continue;
                };
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(a.q.to_bits(), b.q.to_bits());
                assert_eq!(bits(a.cmag.as_flattened()), bits(b.cmag.as_flattened()));
                assert_eq!(bits(a.gs.as_flattened()), bits(b.gs.as_flattened()));
                let (fc, fr) = wrench_of_trial(&p, trial, &mut seed);
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let (x, y) = (enclose(&mv, &a, &pol, &fc, &fr, &tau0, None), {
                    let mut dtau = [[0.0; MAXM]; NPAR];
                    enclosure::<0, 0, MAXM>(&mv, &a, &pol, &fc, &fr, &tau0, None, &mut dtau).map(|b| b.with(dtau))
                });
                assert_eq!(x.is_some(), y.is_some());
                // The certificate, with its dtau and lanes sized by the robot, says what the
                // baseline's tensions say.
                let within = |e: &Enclosure| (0..mv.a0.m).all(|j| tb.lo[j] <= e.tension[j].lo && e.tension[j].hi <= tb.hi[j]);
                assert_eq!(certify(&mv, &a, &pol, &fc, &fr, &tb, &tau0), y.as_ref().is_some_and(within));
                if let (Some(x), Some(y)) = (x, y) {
                    let ends = |e: &[I]| e.iter().flat_map(|i| [i.lo.to_bits(), i.hi.to_bits()]).collect::<Vec<_>>();
                    assert_eq!(ends(&x.e), ends(&y.e));
                    assert_eq!(ends(&x.tension), ends(&y.tension));
                    compared += 1;
                }
            }
        }
        assert!(compared > 20, "only {compared} enclosures compared");
    }

    /// The certificate's claim itself, at sampled poses (corners included, where the second-order
    /// terms peak) and wrenches: the exact correction e(x) = (W(x) P(x))^-1 (f - W(x) tau_pol(x))
    /// lies in the enclosure of e, and tau_pol(x) + P(x) e(x) in that of the tensions.
    #[test]
    fn enclosure_holds_at_sampled_poses_and_wrenches() {
        let mut seed = 11u64;
        let mut checked = 0;
        // With tolerances, each sample also draws a geometry within them (the extreme offsets
        // first): the enclosures must hold for every geometry.
        for p in [
            planar(0.2, -0.2, 0.0),
            planar(0.3, 0.1, 0.0),
            cube8(0.3, 0.0),
            cube8(0.2, 0.0),
            planar(0.2, -0.2, 0.002),
            planar(0.2, -0.1, 0.001),
            cube8(0.3, 0.002),
            cube8(0.2, 0.003),
        ] {
            let n = p.robot.n();
            let m = p.robot.m();
            for trial in 0..150 {
                let (bx, lo, hi) = random_box(&p, Width::Random(0.1), &mut seed);
                let Some((_, mv, tb, pol)) = policy_on(&p, &bx) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                // Odd trials: one wrench vertex; even ones: the whole wrench box.
                let (fc, fr) = wrench_of_trial(&p, trial, &mut seed);
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &fc, &fr, &tau0, None) else { continue };
                for sample in 0..12 {
                    // Corners first, then interior points; wrenches likewise.
                    let corner = sample < 6;
                    let (x, f) = pose_and_wrench(n, &lo, &hi, &fc, &fr, corner, &mut seed);
                    let geometry = sampled_geometry(&p.robot, corner, &mut seed);
                    let (e, tensions, _) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &fc);
                    for c in 0..n {
                        let tol = 1e-9 * (1.0 + enc.e[c].mag());
                        assert!(enc.e[c].lo - tol <= e[c] && e[c] <= enc.e[c].hi + tol, "e[{c}] = {} not in {:?}", e[c], enc.e[c]);
                    }
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-9 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 2000, "only {checked} samples checked");
    }

    /// The enclosure with tolerances takes the pose products through `product_image`: at every
    /// corner of large pose boxes (a fifth of the workspace, where the products of two pose
    /// moves are as large as the enclosure's other second-order terms) and a tolerance too small
    /// to matter, the exact tensions of the certificate's policy lie in the enclosure. (Dropping
    /// the image from the enclosure is not seen here: the other second-order bounds leave that
    /// much slack at these corners. `product_image_bounds_the_pose_products` checks the bound.)
    #[test]
    fn enclosure_holds_at_every_corner_of_large_boxes() {
        let mut seed = 37u64;
        let mut checked = 0;
        for p in [cube8(0.3, 1e-7), cube8(0.2, 1e-7), planar(0.2, -0.1, 1e-7), planar(0.3, 0.1, 1e-7)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..80 {
                let (bx, lo, hi) = random_box(&p, Width::Fraction(0.1), &mut seed);
                let Some((_, mv, tb, pol)) = policy_on(&p, &bx) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let mut f = [0.0; MAXN];
                p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut f);
                let tau0 = pol.centred(&mv, &tb, &f, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &f, &[0.0; MAXN], &tau0, None) else { continue };
                for corner in 0..1usize << n {
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = if (corner >> k) & 1 == 1 { hi[k] } else { lo[k] };
                    }
                    let geometry = (p.robot.exact(), [[0.0; GEO_PARAMS]; MAXM]);
                    let (_, tensions, _) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &f);
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-10 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 2000, "only {checked} corners checked");
    }

    /// Small boxes, where the tolerances dominate: the tension enclosure with the geometry kept to
    /// first order holds at sampled geometries (extreme offsets, then interior ones), poses and
    /// wrench vertices, and it is tighter than with the geometry collapsed into the widths of
    /// [A0] (the reason for it).
    #[test]
    fn geometry_wise_tensions_hold_for_sampled_geometries() {
        let mut seed = 21u64;
        let (mut checked, mut tighter, mut compared) = (0, 0, 0);
        for p in [planar(0.2, -0.1, 0.003), planar(0.3, 0.1, 0.002), cube8(0.3, 0.003), cube8(0.2, 0.002)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for _ in 0..40 {
                let (bx, lo, hi) = random_box(&p, Width::Absolute(1e-4), &mut seed);
                let Some((whole, mv, tb, pol)) = policy_on(&p, &bx) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let mut f = [0.0; MAXN];
                p.req.wrench_vertex((rnd(&mut seed) * p.req.vertex_count() as f64) as usize, &mut f);
                let tau0 = pol.centred(&mv, &tb, &f, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &f, &[0.0; MAXN], &tau0, None) else { continue };
                // The enclosure the geometry-free form gives for the same box, for comparison.
                let plain = {
                    let mut form = mean_value(&p.robot, &bx, &whole);
                    form.0.as_mut().unwrap().geo.active = false;
                    correction(&form, &pol).and_then(|c| enclose(&form, &c, &pol, &f, &[0.0; MAXN], &tau0, None).map(|e| e.tension))
                };
                if let Some(plain) = plain {
                    for j in 0..m {
                        compared += 1;
                        tighter += (enc.tension[j].width() < 0.9 * plain[j].width()) as usize;
                    }
                }
                for sample in 0..20 {
                    let corner = sample < 12;
                    let geometry = sampled_geometry(&p.robot, corner, &mut seed);
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = lo[k] + rnd(&mut seed) * (hi[k] - lo[k]);
                    }
                    let (_, tensions, _) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &f);
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-9 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1500, "only {checked} samples checked");
        assert!(tighter * 2 > compared, "the geometry-wise enclosure was tighter for only {tighter} of {compared} tensions");
    }

    /// Tolerances of 5 to 20 mm, where the geometry's second-order terms (Q, the pose-geometry and
    /// geometry-geometry products) are as large as the first-order ones are at 1 mm: the exact
    /// residual f - W*(x, delta) tau_pol(x, f, delta) lies in the enclosure z, the exact correction
    /// in e and the tensions in theirs, at corners of the pose box, of the tolerance box and of
    /// [f] first. (The tests at 1 to 3 mm cannot see a dropped second-order term; this one does.)
    #[test]
    fn second_order_geometry_terms_hold_at_large_tolerances() {
        let mut seed = 41u64;
        let mut checked = 0;
        for p in [cube8(0.3, 0.01), cube8(0.2, 0.02), cube8(0.4, 0.005), planar(0.2, -0.2, 0.01), planar(0.2, 0.1, 0.02)] {
            let n = p.robot.n();
            let m = p.robot.m();
            for trial in 0..120 {
                let (bx, lo, hi) = random_box(&p, Width::Random(0.02), &mut seed);
                let Some((_, mv, tb, pol)) = policy_on(&p, &bx) else { continue };
                let Some(cor) = correction(&mv, &pol) else { continue };
                let (fc, fr) = wrench_of_trial(&p, trial, &mut seed);
                let tau0 = pol.centred(&mv, &tb, &fc, 0.5);
                let Some(enc) = enclose(&mv, &cor, &pol, &fc, &fr, &tau0, None) else { continue };
                for sample in 0..16 {
                    let corner = sample < 10;
                    let (x, f) = pose_and_wrench(n, &lo, &hi, &fc, &fr, corner, &mut seed);
                    let geometry = sampled_geometry(&p.robot, corner, &mut seed);
                    let (e, tensions, z) = exact_tensions(&mv, &pol, &enc, &bx, &tau0, &geometry, &x, &f, &fc);
                    for c in 0..n {
                        let tol = 1e-10 * (1.0 + z[c].abs());
                        assert!(enc.z[c].lo - tol <= z[c] && z[c] <= enc.z[c].hi + tol, "residual {c}: {} not in {:?}", z[c], enc.z[c]);
                        let tol = 1e-9 * (1.0 + enc.e[c].mag());
                        assert!(enc.e[c].lo - tol <= e[c] && e[c] <= enc.e[c].hi + tol, "e[{c}] = {} not in {:?}", e[c], enc.e[c]);
                    }
                    for (j, &t) in tensions.iter().enumerate().take(m) {
                        let tol = 1e-9 * (1.0 + t.abs());
                        assert!(enc.tension[j].lo - tol <= t && t <= enc.tension[j].hi + tol, "tau[{j}] = {t} not in {:?}", enc.tension[j]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 2000, "only {checked} samples checked");
    }
}
