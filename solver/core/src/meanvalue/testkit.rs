//! What the tests of the mean-value modules share: random samples, sampled geometries, and the
//! exact quantities (moved policy, correction, tensions) the certificate's enclosures claim.

pub(super) use super::correction::correction_in;
pub(super) use super::*;
pub(super) use crate::examples::{cube8, planar};
pub(super) use crate::robot::{PoseBox, Problem, Robot, MAXM, MAXN};
pub(super) use crate::tensions::TensionBox;
pub(super) use crate::wrench::box_matrices;

use crate::linalg::{invert, FMat};

pub(super) fn rnd(seed: &mut u64) -> f64 {
    crate::testrng::uniform(seed)
}

/// How wide `random_box` makes a box in each coordinate, about a uniformly drawn centre: a
/// half-width of a random fraction up to `Random(f)` of the workspace's range, the fraction
/// `Fraction(f)` of it, or `Absolute(w)`.
pub(super) enum Width {
    Random(f64),
    Fraction(f64),
    Absolute(f64),
}

/// A pose box of the workspace (its bounds also as arrays, for sampling in it).
pub(super) fn random_box(p: &Problem, width: Width, seed: &mut u64) -> (PoseBox, [f64; 6], [f64; 6]) {
    let n = p.robot.n();
    let (mut lo, mut hi) = ([0.0; 6], [0.0; 6]);
    for k in 0..n {
        let range = p.workspace.hi[k] - p.workspace.lo[k];
        let c = p.workspace.lo[k] + rnd(seed) * range;
        let w = match width {
            Width::Random(f) => f * rnd(seed) * range,
            Width::Fraction(f) => f * range,
            Width::Absolute(w) => w,
        };
        lo[k] = c - w;
        hi[k] = c + w;
    }
    (PoseBox::new(&lo[..n], &hi[..n]), lo, hi)
}

/// What the paver builds on a box before a certificate: [W*] over it, the mean-value form, the
/// tension box and the policy (None where one of them fails; no random number is drawn).
pub(super) fn policy_on(p: &Problem, bx: &PoseBox) -> Option<(crate::wrench::IMat, PooledMeanValue, TensionBox, Policy)> {
    let whole = box_matrices(&p.robot, bx).star;
    let mv = mean_value(&p.robot, bx, &whole);
    let tb = TensionBox::star_inside(&p.req, &whole)?;
    let pol = policy(&mv, &tb)?;
    Some((whole, mv, tb, pol))
}

/// A pose of [lo, hi] and a wrench of fc +- fr (radius 0: that coordinate stays fc): a corner of
/// each when `corner`, else uniform; drawn coordinate by coordinate, the pose's then the wrench's.
pub(super) fn pose_and_wrench(
    n: usize,
    lo: &[f64; 6],
    hi: &[f64; 6],
    fc: &[f64; MAXN],
    fr: &[f64; MAXN],
    corner: bool,
    seed: &mut u64,
) -> ([f64; 6], [f64; MAXN]) {
    let mut x = [0.0; 6];
    let mut f = *fc;
    for k in 0..n {
        let t = if corner { (rnd(seed) < 0.5) as u8 as f64 } else { rnd(seed) };
        x[k] = lo[k] + t * (hi[k] - lo[k]);
        if fr[k] > 0.0 {
            let t = if corner { (rnd(seed) < 0.5) as u8 as f64 } else { rnd(seed) };
            f[k] = fc[k] - fr[k] + 2.0 * t * fr[k];
        }
    }
    (x, f)
}

/// The wrenches of a certificate, by trial: odd trials one vertex drawn at random (radius 0),
/// even ones the whole wrench box (centre and radius).
pub(super) fn wrench_of_trial(p: &Problem, trial: usize, seed: &mut u64) -> ([f64; MAXN], [f64; MAXN]) {
    let mut fc = [0.0; MAXN];
    let mut fr = [0.0; MAXN];
    if trial % 2 == 1 {
        p.req.wrench_vertex((rnd(seed) * p.req.vertex_count() as f64) as usize, &mut fc);
    } else {
        for i in 0..p.robot.n() {
            fc[i] = 0.5 * (p.req.f_min[i] + p.req.f_max[i]);
            fr[i] = 0.5 * (p.req.f_max[i] - p.req.f_min[i]);
        }
    }
    (fc, fr)
}

/// A geometry within the robot's tolerances (as a robot without them), with its offsets by
/// `Geometry` slot: each coordinate at an extreme offset when `corner`, anywhere within
/// tolerance otherwise.
pub(super) fn sampled_geometry(robot: &Robot, corner: bool, seed: &mut u64) -> (Robot, [[f64; GEO_PARAMS]; MAXM]) {
    let mut g = robot.exact();
    let np = robot.kind.npos();
    let mut delta = [[0.0; GEO_PARAMS]; MAXM];
    let mut offset = |t: f64| {
        if corner {
            if rnd(seed) < 0.5 {
                -t
            } else {
                t
            }
        } else {
            (2.0 * rnd(seed) - 1.0) * t
        }
    };
    for i in 0..robot.m() {
        for c in 0..np {
            delta[i][c] = offset(robot.tol_anchors[i][c]);
            delta[i][np + c] = offset(robot.tol_attachments[i][c]);
            g.anchors[i][c] += delta[i][c];
            g.attachments[i][c] += delta[i][np + c];
        }
    }
    (g, delta)
}

/// The policy's geometry response u_g = P mid(J_g), as `GeoPolicy` computes it.
pub(super) fn geometry_response(mv: &MeanValue, pol: &Policy, i: usize, slot: usize) -> [f64; MAXM] {
    let mut u = [0.0; MAXM];
    for j in 0..mv.a0.m {
        u[j] = (0..mv.a0.n).map(|c| pol.p[j][c] * mv.geo.jmid[i][slot][c]).sum();
    }
    u
}

/// P(x, delta) = P - sum_k G_k dx_k - sum_g u_g P_i delta_g, and the policy's tensions'
/// geometry part -sum_g u_g tau~_i delta_g (zero without tolerances).
pub(super) fn moved_policy(
    mv: &MeanValue,
    pol: &Policy,
    bx: &PoseBox,
    x: &[f64; 6],
    delta: &[[f64; GEO_PARAMS]; MAXM],
    tau0: &[f64; MAXM],
) -> ([[f64; MAXN]; MAXM], [f64; MAXM]) {
    let (n, m) = (mv.a0.n, mv.a0.m);
    let xc = bx.mid();
    let coords: Vec<usize> = (0..n).filter(|&k| bx.width(k) > 0.0).collect();
    let mut px = pol.p;
    for (slot, &k) in coords.iter().enumerate() {
        let g = inverse_update(mv, pol, slot).1;
        for j in 0..m {
            for c in 0..n {
                px[j][c] -= g[j][c] * (x[k] - xc[k]);
            }
        }
    }
    let mut dt = [0.0; MAXM];
    if mv.geo.active {
        for i in 0..m {
            for slot in 0..mv.geo.slots {
                let u = geometry_response(mv, pol, i, slot);
                for j in 0..m {
                    dt[j] -= u[j] * tau0[i] * delta[i][slot];
                    for c in 0..n {
                        px[j][c] -= u[j] * pol.p[i][c] * delta[i][slot];
                    }
                }
            }
        }
    }
    (px, dt)
}

/// The exact correction e and tensions the certificate describes, at pose x of box `bx`,
/// wrench f (the certificate's centre f_c) and the given geometry: the policy's first-order
/// tensions, and e solving (W(x) P(x)) e = f - W(x) tau_policy, in floats.
#[allow(clippy::too_many_arguments)]
pub(super) fn exact_tensions(
    mv: &MeanValue,
    pol: &Policy,
    enc: &Enclosure,
    bx: &PoseBox,
    tau0: &[f64; MAXM],
    geometry: &(Robot, [[f64; GEO_PARAMS]; MAXM]),
    x: &[f64; 6],
    f: &[f64; MAXN],
    fc: &[f64; MAXN],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = mv.a0.n;
    let m = mv.a0.m;
    let w = box_matrices(&geometry.0, &PoseBox::point(&x[..n])).star;
    let xc = bx.mid();
    let coords: Vec<usize> = (0..n).filter(|&k| bx.width(k) > 0.0).collect();
    let (px, dt) = moved_policy(mv, pol, bx, x, &geometry.1, tau0);
    let mut tp = *tau0;
    for j in 0..m {
        tp[j] += dt[j];
    }
    for (slot, &k) in coords.iter().enumerate() {
        let dx = x[k] - xc[k];
        for j in 0..m {
            tp[j] += enc.dtau[slot][j] * dx;
        }
    }
    for q in mv.k..enc.np {
        let df = f[enc.fidx[q]] - fc[enc.fidx[q]];
        for j in 0..m {
            tp[j] += enc.dtau[q][j] * df;
        }
    }
    let mut mm: FMat = [[0.0; MAXN]; MAXN];
    let mut z = [0.0; MAXN];
    for r in 0..n {
        z[r] = f[r] - (0..m).map(|j| w.w[r][j].mid() * tp[j]).sum::<f64>();
        for c in 0..n {
            mm[r][c] = (0..m).map(|j| w.w[r][j].mid() * px[j][c]).sum();
        }
    }
    let inv = invert(&mm, n).unwrap();
    let e: Vec<f64> = (0..n).map(|r| (0..n).map(|c| inv[r][c] * z[c]).sum()).collect();
    let t = (0..m).map(|j| tp[j] + (0..n).map(|c| px[j][c] * e[c]).sum::<f64>()).collect();
    (e, t, z[..n].to_vec())
}
