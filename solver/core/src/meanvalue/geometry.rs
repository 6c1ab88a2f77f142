//! The centre matrix's dependence on the geometry (the tolerances), and the terms of the
//! certificate that keep it to first order, like the pose dependence.
//!
//! The certificate's tensions follow the geometry to first order too (docs/numerics.md,
//! "Inside, parametric"): with delta_g, g = (i, s), the offset of coordinate s of cable i's anchor
//! or attachment (|delta_g| <= t_s), J_g = d(column i of W*)/d delta_g at the box centre and
//! u_g = P mid(J_g) (floats; u_g defines the policy, it need not be exact),
//!     tau_pol(x, f, delta) = tau~ + sum_q dtau_q p_q + sum_g dtau_g delta_g,  dtau_g = -u_g tau~_i,
//!     P(x, delta) = P - sum_k G_k dx_k - sum_g u_g P_i delta_g         (P_i: row i of P),
//! so that the residual f - W*(x, delta) tau_pol and the operator C = I - W*(x, delta) P(x, delta)
//! lose their first-order geometry terms: what is left of those is (J_g - A0_nom u_g) delta_g,
//! a rounding-level vector, and products of two small parameters. Without this the geometry
//! entered the certificate only as interval widths of [A0] (q grew from 0.002 to 0.14 on
//! cube8 s = 0.3 with +-1 mm, and the correction e from 0.1 to 8 N/m).

use crate::interval::{gamma, sum_up, Outward, I};
use crate::meanvalue::{dot_bound, dot_gamma, MeanValue, MidRad, Policy};
use crate::robot::{Kind, PoseBox, Robot, MAXM, MAXN};
use crate::wrench::{cross, cross_unit, nominal_star_matrix, rotated_attachment, trig_of, IMat, V3};

/// Geometry parameters per cable at most: the anchor's coordinates, then the attachment's.
pub const GEO_PARAMS: usize = 6;

/// The centre matrix's dependence on the geometry, cable by cable: column i of W* at the box
/// centre is exactly
///     A0_nom,i + J_i delta_i + Q_i(delta_i),
/// delta_i = (delta a_i, delta b_i) the anchor's and the attachment's offsets within tolerance,
/// J_i the derivative (l = a - p - R b is affine in them; the moment (R b) x (a - p) is
/// bilinear, and Q_i = (R delta b) x (delta a) is its second-order part). Each parameter moves
/// one column, so the tensions' response P J_i delta_i can be bounded parameter by parameter,
/// keeping the sign cancellations inside P J_i, instead of through |P| rad([A0]).
#[derive(Clone, Copy)]
pub struct Geometry {
    pub active: bool,
    /// W* at the box centre for the nominal geometry.
    pub a0nom: IMat,
    pub jac: [[[I; MAXN]; GEO_PARAMS]; MAXM],
    /// `jac` as midpoints and error radii (as `MidRad`'s), for float bounds of P J.
    pub jmid: [[[f64; MAXN]; GEO_PARAMS]; MAXM],
    pub jerr: [[[f64; MAXN]; GEO_PARAMS]; MAXM],
    /// Half-widths of the parameters (the tolerances), by cable and slot.
    pub t: [[f64; GEO_PARAMS]; MAXM],
    pub slots: usize,
    pub q: [[I; MAXN]; MAXM],
    /// `a0nom` as midpoints and error radii.
    pub a0nomf: MidRad,
    /// Bounds of |A0_i(delta) - A0_nom,i| over the tolerances, row by row: spread[r][i].
    pub spread: [[f64; MAXM]; MAXN],
    /// [D_k] over the pose box at the nominal geometry (`MeanValue::df` is over the tolerances
    /// too), for the residual's pose terms D_k tau~ dx_k; what the geometry adds to them is the
    /// mixed derivative below, a product of a pose move and an offset.
    pub dnom: [MidRad; MAXN],
    /// The mixed derivatives E_(k,(i,s)) = d D_k,i / d delta_(i,s) over the pose box and the
    /// tolerances (`form`), as midpoints and error radii (`MidRad`'s), by [k][i][row][slot].
    pub emid: [[[[f64; GEO_PARAMS]; MAXN]; MAXM]; MAXN],
    pub eerr: [[[[f64; GEO_PARAMS]; MAXN]; MAXM]; MAXN],
}

impl Geometry {
    pub fn none() -> Geometry {
        Geometry {
            active: false,
            a0nom: IMat::zeros(MAXN, MAXM),
            jac: [[[I::ZERO; MAXN]; GEO_PARAMS]; MAXM],
            jmid: [[[0.0; MAXN]; GEO_PARAMS]; MAXM],
            jerr: [[[0.0; MAXN]; GEO_PARAMS]; MAXM],
            t: [[0.0; GEO_PARAMS]; MAXM],
            slots: 0,
            q: [[I::ZERO; MAXN]; MAXM],
            a0nomf: MidRad::ZERO,
            spread: [[0.0; MAXM]; MAXN],
            dnom: [MidRad::ZERO; MAXN],
            emid: [[[[0.0; GEO_PARAMS]; MAXN]; MAXM]; MAXN],
            eerr: [[[[0.0; GEO_PARAMS]; MAXN]; MAXM]; MAXN],
        }
    }

    /// Store E_(k,(i,s)) for every slot (columns e[s], zero past the robot's slots).
    pub(super) fn set_mixed(&mut self, k: usize, i: usize, n: usize, m: usize, e: &[[I; MAXN]; GEO_PARAMS]) {
        let g = dot_gamma(m);
        for r in 0..n {
            for s in 0..GEO_PARAMS {
                let x = e[s][r];
                // Most entries are exact zeros (a position's anchor terms, the lengths' rows of
                // the anchor terms): no error, and no rounding to pay for.
                (self.emid[k][i][r][s], self.eerr[k][i][r][s]) =
                    if x.lo == 0.0 && x.hi == 0.0 { (0.0, 0.0) } else { (x.mid(), (x.rad() + g * x.mid().abs()).up()) };
            }
        }
    }

    /// The terms at the centre pose `centre` (a point box).
    pub fn fill(&mut self, robot: &Robot, centre: &PoseBox) {
        self.active = robot.has_tolerance();
        if !self.active {
            return;
        }
        let kind = robot.kind;
        let (n, m, np) = (kind.n(), robot.m(), kind.npos());
        let trig = trig_of(kind, centre);
        self.slots = 2 * np;
        for i in 0..m {
            for c in 0..np {
                self.t[i][c] = robot.tol_anchors[i][c];
                self.t[i][np + c] = robot.tol_attachments[i][c];
            }
        }
        let unit = |c: usize| {
            let mut e: V3 = [I::ZERO; 3];
            e[c] = I::ONE;
            e
        };
        // The rotation's columns and the rotated attachment-tolerance box, at the centre.
        let mut rcol: [V3; 3] = [[I::ZERO; 3]; 3];
        for (c, col) in rcol.iter_mut().enumerate().take(np) {
            *col = rotated_attachment(kind, &unit(c), centre, &trig);
        }
        // The moment rows of a column: the planar moment is the z component of the cross product.
        let set_moment = |col: &mut [I; MAXN], v: V3| match kind {
            Kind::Planar => col[2] = v[2],
            Kind::Spatial => col[3..6].copy_from_slice(&v),
            _ => {}
        };
        self.a0nom = nominal_star_matrix(robot, centre);
        self.a0nomf.fill(&self.a0nom);
        for i in 0..m {
            let mut q: V3 = [I::ZERO; 3];
            let mut b: V3 = [I::ZERO; 3];
            for c in 0..np {
                q[c] = I::point(robot.anchors[i][c]) - I::point(centre.lo[c]);
                b[c] = I::point(robot.attachments[i][c]);
            }
            let rb = rotated_attachment(kind, &b, centre, &trig);
            for c in 0..np {
                // Anchor coordinate c: l += e_c, moment += (Rb) x e_c.
                let mut col = [I::ZERO; MAXN];
                col[c] = I::ONE;
                set_moment(&mut col, cross_unit(&rb, c));
                self.jac[i][c] = col;
                // Attachment coordinate c: l -= R e_c, moment += (R e_c) x q.
                let mut col = [I::ZERO; MAXN];
                for r in 0..np {
                    col[r] = -rcol[c][r];
                }
                set_moment(&mut col, cross(&rcol[c], &q));
                self.jac[i][np + c] = col;
            }
            let mut dbox: V3 = [I::ZERO; 3];
            let mut abox: V3 = [I::ZERO; 3];
            for c in 0..np {
                let (ta, tb) = (self.t[i][c], self.t[i][np + c]);
                dbox[c] = I::new(-tb, tb);
                abox[c] = I::new(-ta, ta);
            }
            let rdb = rotated_attachment(kind, &dbox, centre, &trig);
            let mut qi = [I::ZERO; MAXN];
            set_moment(&mut qi, cross(&rdb, &abox));
            self.q[i] = qi;
            for r in 0..n {
                let mut s = qi[r].mag();
                for slot in 0..self.slots {
                    s = (s + (self.jac[i][slot][r].mag() * self.t[i][slot]).up()).up();
                }
                self.spread[r][i] = s;
            }
            let g = dot_gamma(m);
            for slot in 0..self.slots {
                for r in 0..n {
                    let x = self.jac[i][slot][r];
                    self.jmid[i][slot][r] = x.mid();
                    self.jerr[i][slot][r] = (x.rad() + g * x.mid().abs()).up();
                }
            }
        }
    }
}

/// The geometry's terms for one policy P (see the module's comment), all upper bounds of
/// nonnegative quantities, each product and sum rounded upward.
///
/// - `u[j][i]` = sum_s t_s |u_(i,s),j|: |sum_s dtau_(i,s),j delta_(i,s)| <= u[j][i] |tau~_i| (dtau_g
///   is defined as -u_g tau~_i exactly, so this is exact but for the upward rounding);
/// - `gg[j][c]` = sum_i u[j][i] |P_ic| >= |sum_g u_g P_i delta_g|, the geometry's part of
///   |P(x, delta) - P|;
/// - `lin_res[r][i]` = sum_s t_s rho_(i,s),r, rho_g,r >= |J_g,r - A0_nom,r . u_g| for every J_g in
///   its enclosure and A0_nom in its enclosure: |J_g,r - jmid| <= jerr, and |jmid - A_r . u_g|
///   <= `dot_bound` (m + 1 terms, `MidRad`'s error model);
/// - `cross[r][i]` = sum_k r_k sum_s t_s |D_k u_(i,s)|_r, the pose-geometry products of the
///   operator C: for every D_k in [D_k], |D_k,r . u_g| <= `dot_bound`(-mid_r . u_g, err_r . |u_g|,
///   0) (`MidRad`). One bound per (k, g) may take a different D_k from its enclosure for each g:
///   a larger sum, still a bound. Kept per (k, g) rather than as |sum_k D_k dx_k| times
///   |sum_g ...|: the sign cancellations inside D_k u_g halved this term on cube8.
/// - `mixed[r][i]` = sum_k r_k sum_s t_s |D_k u_(i,s) - E_(k,(i,s))|_r, the residual's
///   pose-geometry products: the residual takes D_k tau~ dx_k at the nominal geometry
///   (`Geometry::dnom`), and what the offsets add to it, sum_g dx_k delta_g E_(k,g) tau~_i with
///   E the mixed derivative (`Geometry::emid`), has the same factors dx_k delta_g tau~_i as
///   Dx dtau_g delta_g: one bound for both keeps their cancellation (cube8 s = 0.3 with +-1 mm:
///   63,581 -> 58,669 boxes, against [D_k] over the tolerances in the linear terms). E's error
///   (`MidRad`'s, its midpoint's rounding included) joins err . |u_g|.
/// - `v[j][i]` >= |(P Gamma_i(delta))_j| for every delta within tolerance, Gamma_i = J_i delta_i + Q_i
///   the move of column i of the centre matrix: sum_s t_s |P_j . J_(i,s)| + |P_j| |Q_i|, with
///   |P_j . J_g| <= `dot_bound`(u_g,j, |P_j| . jerr_g, 0) (`MidRad`'s error model for the float
///   u_g). The tensions' image of the residual's term -Gamma Delta (`moved_image`, `image_bound`) keeps
///   the sign cancellations inside P J_g, as u does.
/// - `cross_image[j][i]` = sum_k r_k sum_s t_s |P_j . (D_k u_(i,s) - E_(k,(i,s)))| over every D_k
///   in [D_k] and E in its enclosure: the same for the residual's pose-geometry products, which
///   `mixed` bounds row by row. With y the float mid(D_k) u_g - mid(E) (error below
///   err(D_k) . |u_g| + err(E), `MidRad`), |P_j . y_exact| <= |fl(P_j . y)| + |P_j| . (g |y| +
///   err(D_k) . |u_g| + err(E)) up to the factor of `dot_bound`.
pub struct GeoPolicy {
    pub u: [[f64; MAXM]; MAXM],
    pub v: [[f64; MAXM]; MAXM],
    pub cross_image: [[f64; MAXM]; MAXM],
    pub gg: [[f64; MAXN]; MAXM],
    pub lin_res: [[f64; MAXM]; MAXN],
    pub cross: [[f64; MAXM]; MAXN],
    pub mixed: [[f64; MAXM]; MAXN],
}

impl GeoPolicy {
    /// The sums over the slots (and pose coordinates) of nonnegative terms are summed in floats
    /// and inflated once: within (1 + (k + 2) eps) of the exact sum of k products (as in
    /// `enclose`). Inner loops of fixed width over the cables (P's columns past m are zero, so
    /// u_g is too): vectorised, inside the AVX2 copy of `correction`.
    #[inline(always)]
    pub fn new(mv: &MeanValue, pol: &Policy) -> GeoPolicy {
        let geo = &mv.geo;
        let (n, m) = (mv.a0.n, mv.a0.m);
        let g = dot_gamma(m);
        let a0 = &geo.a0nomf;
        let mut out = GeoPolicy {
            u: [[0.0; MAXM]; MAXM],
            v: [[0.0; MAXM]; MAXM],
            cross_image: [[0.0; MAXM]; MAXM],
            gg: [[0.0; MAXN]; MAXM],
            lin_res: [[0.0; MAXM]; MAXN],
            cross: [[0.0; MAXM]; MAXN],
            mixed: [[0.0; MAXM]; MAXN],
        };
        let mut pt = [[0.0f64; MAXM]; MAXN];
        for j in 0..m {
            for c in 0..n {
                pt[c][j] = pol.p[j][c];
            }
        }
        // A sum of `terms` nonnegative products, inflated once (`sum_up`).
        let inflate = |x: f64, terms: usize| sum_up(x, gamma(terms + 2));
        const S: usize = GEO_PARAMS;
        let slots = geo.slots;
        for i in 0..m {
            let t = &geo.t[i];
            let mut rts = [[0.0f64; GEO_PARAMS]; MAXN];
            for k in 0..mv.k {
                for slot in 0..slots {
                    rts[k][slot] = (mv.r[k] * t[slot]).up();
                }
            }
            // u_(i,s) for the cable's slots, slot-minor: the loops below run over the slots.
            let mut ug = [[0.0f64; S]; MAXM];
            let mut ua = [[0.0f64; S]; MAXM];
            for j in 0..MAXM {
                for c in 0..n {
                    for slot in 0..S {
                        ug[j][slot] += pt[c][j] * geo.jmid[i][slot][c];
                    }
                }
                for slot in 0..S {
                    ua[j][slot] = ug[j][slot].abs();
                }
            }
            for j in 0..m {
                let mut x = 0.0f64;
                for slot in 0..slots {
                    x += ua[j][slot] * t[slot];
                }
                out.u[j][i] = inflate(x, slots);
                let mut y = 0.0f64;
                for c in 0..n {
                    y += pt[c][j].abs() * geo.q[i][c].mag();
                }
                for slot in 0..slots {
                    let mut a = 0.0f64;
                    for c in 0..n {
                        a += pt[c][j].abs() * geo.jerr[i][slot][c];
                    }
                    y += dot_bound(ug[j][slot], a, 0.0, g) * t[slot];
                }
                out.v[j][i] = inflate(y, slots + n);
            }
            for r in 0..n {
                let (mut sd, mut ad) = ([0.0f64; S], [0.0f64; S]);
                for j in 0..MAXM {
                    let (am, ae) = (a0.mid[r][j], a0.err[r][j]);
                    for slot in 0..S {
                        sd[slot] += am * ug[j][slot];
                        ad[slot] += ae * ua[j][slot];
                    }
                }
                let mut x = 0.0f64;
                for slot in 0..slots {
                    let jm = geo.jmid[i][slot][r];
                    let rho = (dot_bound(jm - sd[slot], ad[slot], jm, g) + geo.jerr[i][slot][r]).up();
                    x += rho * t[slot];
                }
                out.lin_res[r][i] = inflate(x, slots);
            }
            // The pose-geometry products: y = mid(D_k) u_g row by row, with its error bound, for
            // `cross` (by rows); and y - mid(E_(k,g)) with E's error too, for `mixed` (by rows)
            // and `cross_image` (through P).
            let mut crossed = [0.0f64; MAXN];
            let mut mixed = [0.0f64; MAXN];
            let mut imaged = [0.0f64; MAXM];
            for k in 0..mv.k {
                let d = &mv.df[k];
                let (mut y, mut ey) = ([[0.0f64; S]; MAXN], [[0.0f64; S]; MAXN]);
                for r in 0..n {
                    for j in 0..MAXM {
                        let (dm, de) = (d.mid[r][j], d.err[r][j]);
                        for slot in 0..S {
                            y[r][slot] += dm * ug[j][slot];
                            ey[r][slot] += de * ua[j][slot];
                        }
                    }
                    for slot in 0..slots {
                        crossed[r] += dot_bound(y[r][slot], ey[r][slot], 0.0, g) * rts[k][slot];
                    }
                    let (em, ee) = (&geo.emid[k][i][r], &geo.eerr[k][i][r]);
                    for slot in 0..S {
                        y[r][slot] -= em[slot];
                        ey[r][slot] += ee[slot];
                    }
                    for slot in 0..slots {
                        mixed[r] += dot_bound(y[r][slot], ey[r][slot], 0.0, g) * rts[k][slot];
                    }
                }
                for j in 0..m {
                    let (mut py, mut pa) = ([0.0f64; S], [0.0f64; S]);
                    for r in 0..n {
                        let (pj, pja) = (pt[r][j], pt[r][j].abs());
                        for slot in 0..S {
                            py[slot] += pj * y[r][slot];
                            pa[slot] += pja * (g * y[r][slot].abs() + ey[r][slot]);
                        }
                    }
                    for slot in 0..slots {
                        imaged[j] += dot_bound(py[slot], pa[slot], 0.0, g) * rts[k][slot];
                    }
                }
            }
            for r in 0..n {
                out.cross[r][i] = inflate(crossed[r], slots * mv.k);
                out.mixed[r][i] = inflate(mixed[r], slots * mv.k);
            }
            for j in 0..m {
                out.cross_image[j][i] = inflate(imaged[j], slots * mv.k);
            }
        }
        for j in 0..m {
            for c in 0..n {
                let mut x = 0.0f64;
                for i in 0..m {
                    x += out.u[j][i] * pol.p[i][c].abs();
                }
                out.gg[j][c] = inflate(x, m);
            }
        }
        out
    }

    /// Bound of |C_rc| beyond the terms of the geometry-free correction (with A0_nom for [A0]):
    /// C = I - (A0_nom + Gamma + Dx)(P - Gx - Gdelta), Gamma = A0(delta) - A0_nom = J delta + Q,
    /// leaves, besides I - A0_nom P, the pose's terms and Dx Gx,
    ///     -(J delta - A0_nom Gdelta) P-part = -sum_g delta_g (J_g - A0_nom u_g) P_i  [lin_res |P|],
    ///     -Q P                                                                        [|q| |P|],
    ///     Gamma (Gx + Gdelta)                                                   [spread (gs + gg)],
    ///     Dx Gdelta = sum_k sum_g dx_k delta_g (D_k u_g) P_i                       [cross |P|].
    pub fn correction_bound(&self, mv: &MeanValue, pol: &Policy, gs: &[[f64; MAXN]; MAXM]) -> [[f64; MAXN]; MAXN] {
        let geo = &mv.geo;
        let (n, m) = (mv.a0.n, mv.a0.m);
        let mut b = [[0.0f64; MAXN]; MAXN];
        for r in 0..n {
            for c in 0..n {
                let mut x = 0.0f64;
                for i in 0..m {
                    let pa = pol.p[i][c].abs();
                    x = (x + ((self.lin_res[r][i] + geo.q[i][r].mag() + self.cross[r][i]).up() * pa).up()).up();
                    x = (x + (geo.spread[r][i] * (gs[i][c] + self.gg[i][c]).up()).up()).up();
                }
                b[r][c] = x;
            }
        }
        b
    }

    /// |sum_g dtau_g,j delta_g| <= lin_geo_j = sum_i u[j][i] |tau~_i|.
    pub fn lin_geo(&self, m: usize, tau: &[f64; MAXM]) -> [f64; MAXM] {
        let mut out = [0.0f64; MAXM];
        for j in 0..m {
            let mut x = 0.0f64;
            for i in 0..m {
                x = (x + (self.u[j][i] * tau[i].abs()).up()).up();
            }
            out[j] = x;
        }
        out
    }

    /// Bound of the residual's geometry terms but the moves (`moved_bound`), row by row: with
    /// Delta = tau_pol - tau~, f - W*(x, delta) tau_pol has, beyond the geometry-free terms (with
    /// A0_nom for [A0]),
    ///     -(J delta tau~ + A0_nom sum_g dtau_g delta_g) = sum_g delta_g tau~_i (A0_nom u_g - J_g)
    ///                                                                     [lin_res |tau~|],
    ///     -Q tau~                                                            [|q| |tau~|],
    /// and the two products of moves, z2 = -Gamma Delta - Dx sum_g dtau_g delta_g.
    pub fn residual_bound(&self, mv: &MeanValue, tau: &[f64; MAXM]) -> [f64; MAXN] {
        let geo = &mv.geo;
        let (n, m) = (mv.a0.n, mv.a0.m);
        let mut out = [0.0f64; MAXN];
        for r in 0..n {
            let mut x = 0.0f64;
            for i in 0..m {
                x = (x + ((self.lin_res[r][i] + geo.q[i][r].mag()).up() * tau[i].abs()).up()).up();
            }
            out[r] = x;
        }
        out
    }

    /// Bound of |z2|, row by row, z2 = -Gamma(delta) Delta - Dx sum_g dtau_g delta_g - F tau~ the
    /// products of moves (F = sum_k sum_g dx_k delta_g E_(k,g): the offsets' share of the pose
    /// terms, see `mixed`), for |Delta_i| <= d_i = lin_i + lin_geo_i: spread d (|Gamma_ri| <=
    /// spread[r][i]) and, with dtau_g = -u_g tau~_i, Dx sum_g dtau_g delta_g + F tau~ =
    /// -sum_k sum_g dx_k delta_g tau~_i (D_k u_g - E_(k,g)) [mixed |tau~|].
    pub fn moved_bound(&self, mv: &MeanValue, tau: &[f64; MAXM], d: &[f64; MAXM]) -> [f64; MAXN] {
        let geo = &mv.geo;
        let (n, m) = (mv.a0.n, mv.a0.m);
        let mut out = [0.0f64; MAXN];
        for r in 0..n {
            let mut x = 0.0f64;
            for i in 0..m {
                x = (x + (geo.spread[r][i] * d[i]).up()).up();
                x = (x + (self.mixed[r][i] * tau[i].abs()).up()).up();
            }
            out[r] = x;
        }
        out
    }

    /// Bound of |P z2|_j: sum_i v[j][i] d_i + cross_image[j][i] |tau~_i| (see `moved_bound`).
    pub fn moved_image(&self, m: usize, tau: &[f64; MAXM], d: &[f64; MAXM]) -> [f64; MAXM] {
        let mut out = [0.0f64; MAXM];
        for j in 0..m {
            let mut x = 0.0f64;
            for i in 0..m {
                x = (x + (self.v[j][i] * d[i]).up()).up();
                x = (x + (self.cross_image[j][i] * tau[i].abs()).up()).up();
            }
            out[j] = x;
        }
        out
    }

    /// Bound of |P(x, delta) (W P(x, delta))^-1 z2|_j over the box, for the residual's products
    /// of moves z2 (`moved_bound`) with |P z2| <= pz (`moved_image`) and |z2| <= zs. With
    /// C = I - W P(x, delta) (|C| <= cmag, row sums <= q < 1) and (I - C)^-1 z2 = z2 + w,
    /// w = C (z2 + w):
    ///     P(x, delta) (z2 + w) = P z2 + (P(x, delta) - P) z2 + P(x, delta) w,
    ///     |P z2|_j <= pz_j,
    ///     |P(x, delta) - P| <= gs + gg,
    ///     ||w|| <= q ||zs|| / (1 - q) =: wm, |w| <= cmag (zs + wm),
    /// so P's image of z2 keeps the cancellations inside P J_g and P D_k u_g instead of |P| |z2| (cube8
    /// s = 0.3 with +-1 mm, the cable nearest its bound on the boxes left undecided, Gamma Delta's
    /// share: 2.9 -> 1.7 N).
    /// Also the bound of |z2 + w| (`e`'s share of z2), component by component.
    #[allow(clippy::too_many_arguments)]
    pub fn image_bound(
        &self,
        n: usize,
        m: usize,
        pol: &Policy,
        gs: &[[f64; MAXN]; MAXM],
        cmag: &[[f64; MAXN]; MAXN],
        q: f64,
        pz: &[f64; MAXM],
        zs: &[f64; MAXN],
    ) -> ([f64; MAXM], [f64; MAXN]) {
        let zm = zs[..n].iter().fold(0.0f64, |a, &x| a.max(x));
        let wm = ((q * zm).up() / (1.0 - q).dn()).up();
        let mut wb = [0.0f64; MAXN];
        let mut ew = [0.0f64; MAXN];
        for c in 0..n {
            let mut x = 0.0f64;
            for col in 0..n {
                x = (x + (cmag[c][col] * (zs[col] + wm).up()).up()).up();
            }
            wb[c] = x;
            ew[c] = (zs[c] + x).up();
        }
        let mut out = [0.0f64; MAXM];
        for j in 0..m {
            let mut x = pz[j];
            for c in 0..n {
                let moved = (gs[j][c] + self.gg[j][c]).up();
                x = (x + (moved * zs[c]).up()).up();
                x = (x + ((pol.p[j][c].abs() + moved).up() * wb[c]).up()).up();
            }
            out[j] = x;
        }
        (out, ew)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::{cube8, planar};
    use crate::meanvalue::testkit::{geometry_response, policy_on, random_box, rnd, Width};
    use crate::meanvalue::{mean_value, policy};
    use crate::tensions::TensionBox;
    use crate::wrench::box_matrices;

    /// Each term of `residual_bound` against its exact value at sampled poses and geometries
    /// (corners of both): with tensions on one cable only, so that no sign cancellation across
    /// cables can hide a missing term,
    /// - Q tau~ within residual_bound(tau~), which is all lin_res and |q|;
    /// - the pose-geometry products, Dx Delta_g and the geometry's share of D_k tau~ dx_k (exact:
    ///   (W*(x, delta) - W*(x_c, delta)) Delta_g + F tau~ with F the mixed second difference
    ///   W*(x, delta) - W*(x_c, delta) - W*(x, 0) + W*(x_c, 0)) within moved_bound(tau~, 0)
    ///   (`mixed`), and their image through P within moved_image(tau~, 0) (`cross_image`;
    ///   nonzero in most samples, so a dropped term fails); F alone goes beyond `cross` (so
    ///   the mixed derivatives E are needed) and Dx Delta_g alone beyond the bound of F alone
    ///   (so D_k u_g is needed too);
    /// - Gamma(delta) Delta for the worst Delta with |Delta_i| <= lin_i + lin_geo_i (exact:
    ///   sum_i |Gamma_ri| (lin_i + lin_geo_i)) within moved_bound(0, lin + lin_geo).
    ///
    /// Dropping the q, the cross or the spread term fails this test; q and cross are too small
    /// (second order) for the end-to-end sampling tests of `meanvalue` to notice.
    #[test]
    fn residual_bound_covers_each_geometry_term() {
        let mut seed = 3u64;
        let mut checked = 0;
        let mut imaged = 0;
        let (mut needs_e, mut needs_cross) = (0, 0);
        for p in [cube8(0.3, 0.001), cube8(0.2, 0.003), planar(0.2, -0.1, 0.002), cube8(0.3, 0.01)] {
            let n = p.robot.n();
            let m = p.robot.m();
            let np = p.robot.kind.npos();
            for trial in 0..40 {
                // Even trials: a pose box (cross terms); odd ones: a point (Q alone, cross = 0).
                let (bx, lo, hi) = random_box(&p, Width::Absolute(if trial % 2 == 0 { 0.005 } else { 0.0 }), &mut seed);
                let Some((_, mv, _, pol)) = policy_on(&p, &bx) else { continue };
                let gp = GeoPolicy::new(&mv, &pol);
                let centre = PoseBox::point(&bx.mid()[..n]);
                let cable = trial % m;
                let mut tau = [0.0; MAXM];
                tau[cable] = 100.0;
                let zero = [0.0; MAXM];
                let base = gp.residual_bound(&mv, &tau);
                let crossed_bound = gp.moved_bound(&mv, &tau, &zero);
                let crossed_image = gp.moved_image(m, &tau, &zero);
                let mut lin = [0.0; MAXM];
                for (j, l) in lin.iter_mut().enumerate().take(m) {
                    *l = 0.3 * (j + 1) as f64;
                }
                let lin_geo = gp.lin_geo(m, &tau);
                let mut d = [0.0; MAXM];
                for j in 0..m {
                    d[j] = lin[j] + lin_geo[j];
                }
                let zs = gp.moved_bound(&mv, &zero, &d);
                for sample in 0..12 {
                    let corner = sample < 8;
                    let mut g = p.robot.exact();
                    let mut delta = [[0.0; GEO_PARAMS]; MAXM];
                    for i in 0..m {
                        for c in 0..2 * np {
                            let t = geo_t(&mv, i, c);
                            delta[i][c] = if corner {
                                if rnd(&mut seed) < 0.5 {
                                    -t
                                } else {
                                    t
                                }
                            } else {
                                (2.0 * rnd(&mut seed) - 1.0) * t
                            };
                            if c < np {
                                g.anchors[i][c] += delta[i][c];
                            } else {
                                g.attachments[i][c - np] += delta[i][c];
                            }
                        }
                    }
                    let mut x = [0.0; 6];
                    for k in 0..n {
                        x[k] = if !corner {
                            lo[k] + rnd(&mut seed) * (hi[k] - lo[k])
                        } else if rnd(&mut seed) < 0.5 {
                            lo[k]
                        } else {
                            hi[k]
                        };
                    }
                    let wc = box_matrices(&g, &centre).star;
                    let wx = box_matrices(&g, &PoseBox::point(&x[..n])).star;
                    let nominal = p.robot.exact();
                    let wc0 = box_matrices(&nominal, &centre).star;
                    let wx0 = box_matrices(&nominal, &PoseBox::point(&x[..n])).star;
                    // Delta_g = -sum_g u_g tau~_i delta_g (only cable `cable` carries tension).
                    let mut dg = [0.0; MAXM];
                    for slot in 0..mv.geo.slots {
                        for j in 0..m {
                            let u: f64 = (0..n).map(|c| pol.p[j][c] * mv.geo.jmid[cable][slot][c]).sum();
                            dg[j] -= u * tau[cable] * delta[cable][slot];
                        }
                    }
                    // F tau~ (on the one cable) and Dx Delta_g, row by row.
                    let mut mixed_rows = [0.0; MAXN];
                    let mut crossed_rows = [0.0; MAXN];
                    for r in 0..n {
                        let f = (wx.w[r][cable].mid() - wc.w[r][cable].mid()) - (wx0.w[r][cable].mid() - wc0.w[r][cable].mid());
                        mixed_rows[r] = f * tau[cable];
                        crossed_rows[r] = (0..m).map(|j| (wx.w[r][j].mid() - wc.w[r][j].mid()) * dg[j]).sum();
                    }
                    for j in 0..m {
                        let image: f64 = (0..n).map(|r| pol.p[j][r] * (mixed_rows[r] + crossed_rows[r])).sum();
                        let tol = 1e-12 * tau[cable] * (0..n).map(|r| pol.p[j][r].abs()).sum::<f64>();
                        assert!(image.abs() <= crossed_image[j] + tol, "tension {j}: P (F tau + Dx Delta_g) = {image} beyond {}", crossed_image[j]);
                        imaged += (image.abs() > 10.0 * tol) as usize;
                    }
                    for r in 0..n {
                        let jd: f64 = (0..mv.geo.slots).map(|s| mv.geo.jac[cable][s][r].mid() * delta[cable][s]).sum();
                        let q = wc.w[r][cable].mid() - mv.geo.a0nom.w[r][cable].mid() - jd;
                        let crossed = mixed_rows[r] + crossed_rows[r];
                        let tol = 1e-12 * (1.0 + wc.w[r][cable].mid().abs()) * tau[cable];
                        assert!((q * tau[cable]).abs() <= base[r] + tol, "row {r}: Q tau = {} beyond {}", q * tau[cable], base[r]);
                        assert!(crossed.abs() <= crossed_bound[r] + tol, "row {r}: F tau + Dx Delta_g = {crossed} beyond {}", crossed_bound[r]);
                        // The two parts, against bounds without the other's terms.
                        let cross_only = gp.cross[r][cable] * tau[cable];
                        let mixed_only = mixed_alone(&mv, cable, r) * tau[cable];
                        needs_e += (mixed_rows[r].abs() > cross_only + tol) as usize;
                        needs_cross += (crossed_rows[r].abs() > mixed_only + tol) as usize;
                        let spread: f64 = (0..m).map(|i| (wc.w[r][i].mid() - mv.geo.a0nom.w[r][i].mid()).abs() * (lin[i] + lin_geo[i])).sum();
                        assert!(spread <= zs[r] + tol, "row {r}: |Gamma| (lin + lin_geo) = {spread} beyond {}", zs[r]);
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "only {checked} samples");
        assert!(imaged > 2 * checked, "the pose-geometry image was visible in only {imaged} of {} tensions", 8 * checked);
        assert!(needs_e > 0 && needs_cross > 0, "a part of `mixed` was never needed: E {needs_e}, D u {needs_cross}");
    }

    /// sum_k r_k sum_s t_s |E_(k,(i,s)),r| (rounding aside): `mixed` without the D_k u_g terms.
    fn mixed_alone(mv: &MeanValue, i: usize, r: usize) -> f64 {
        (0..mv.k).map(|k| (0..mv.geo.slots).map(|s| mv.r[k] * mv.geo.t[i][s] * (mv.geo.emid[k][i][r][s].abs() + mv.geo.eerr[k][i][r][s])).sum::<f64>()).sum()
    }

    /// The terms of `correction_bound` against their exact values: at a point box (no pose terms)
    /// -Q(delta) P, exact (W*(x_c, delta) - A0_nom - J delta) P, within what the bound holds besides
    /// spread gg (lin_res and |q| times |P|); and the bound grows by spread gs with gs. Dropping the
    /// q term or gs fails this test (the sampling test of the whole operator cannot see them).
    #[test]
    fn correction_bound_covers_each_geometry_term() {
        let mut seed = 9u64;
        let mut checked = 0;
        for p in [cube8(0.3, 0.001), cube8(0.2, 0.003), planar(0.2, -0.1, 0.002)] {
            let n = p.robot.n();
            let m = p.robot.m();
            let np = p.robot.kind.npos();
            for _ in 0..30 {
                let mut x = [0.0; 6];
                for k in 0..n {
                    x[k] = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                }
                let bx = PoseBox::point(&x[..n]);
                let Some((_, mv, _, pol)) = policy_on(&p, &bx) else { continue };
                let gp = GeoPolicy::new(&mv, &pol);
                let zero = [[0.0; MAXN]; MAXM];
                let base = gp.correction_bound(&mv, &pol, &zero);
                let mut gs = [[0.0; MAXN]; MAXM];
                for row in gs.iter_mut().take(m) {
                    for v in row.iter_mut().take(n) {
                        *v = rnd(&mut seed);
                    }
                }
                let grown = gp.correction_bound(&mv, &pol, &gs);
                for r in 0..n {
                    for c in 0..n {
                        let sg: f64 = (0..m).map(|i| mv.geo.spread[r][i] * gs[i][c]).sum();
                        assert!(grown[r][c] - base[r][c] >= sg * (1.0 - 1e-9), "spread gs missing at {r},{c}");
                    }
                }
                for _ in 0..10 {
                    let mut g = p.robot.exact();
                    let mut delta = [[0.0; GEO_PARAMS]; MAXM];
                    for i in 0..m {
                        for c in 0..2 * np {
                            let t = mv.geo.t[i][c];
                            delta[i][c] = if rnd(&mut seed) < 0.5 { -t } else { t };
                            if c < np {
                                g.anchors[i][c] += delta[i][c];
                            } else {
                                g.attachments[i][c - np] += delta[i][c];
                            }
                        }
                    }
                    let wc = box_matrices(&g, &bx).star;
                    for r in 0..n {
                        for c in 0..n {
                            let mut exact = 0.0;
                            for i in 0..m {
                                let jd: f64 = (0..mv.geo.slots).map(|s| mv.geo.jac[i][s][r].mid() * delta[i][s]).sum();
                                let q = wc.w[r][i].mid() - mv.geo.a0nom.w[r][i].mid() - jd;
                                exact += q * pol.p[i][c];
                            }
                            let sgg: f64 = (0..m).map(|i| mv.geo.spread[r][i] * gp.gg[i][c]).sum();
                            let tol = 1e-12 * (0..m).map(|i| pol.p[i][c].abs()).sum::<f64>();
                            assert!(exact.abs() <= base[r][c] - sgg * (1.0 - 1e-9) + tol, "Q P at {r},{c}: {exact} beyond {}", base[r][c] - sgg);
                        }
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 500, "only {checked} samples");
    }

    /// `v` bounds the tensions' image of each column's move: |(P Gamma_i(delta))_j| <= v[j][i] at
    /// the geometries where the first-order part peaks (delta_(i,s) = +-t_s sign(P_j . J_(i,s)),
    /// both signs: the second-order Q_i(delta) is even in delta, so for one of them it adds to
    /// the peak). Large tolerances (5 to 20 mm) make Q visible: dropping the |P| |Q| term or
    /// taking |P| |J| for |P J| the wrong way fails this test.
    #[test]
    fn the_image_of_a_columns_move_is_within_v() {
        let mut seed = 17u64;
        let mut checked = 0;
        let mut q_visible = 0;
        for p in [cube8(0.3, 0.01), cube8(0.2, 0.02), planar(0.2, -0.1, 0.01), planar(0.3, 0.1, 0.02)] {
            let (n, m, np) = (p.robot.n(), p.robot.m(), p.robot.kind.npos());
            for _ in 0..20 {
                let mut x = [0.0; 6];
                for k in 0..n {
                    x[k] = p.workspace.lo[k] + rnd(&mut seed) * (p.workspace.hi[k] - p.workspace.lo[k]);
                }
                let bx = PoseBox::point(&x[..n]);
                let Some((_, mv, _, pol)) = policy_on(&p, &bx) else { continue };
                let gp = GeoPolicy::new(&mv, &pol);
                for i in 0..m {
                    for j in 0..m {
                        let mut worst = 0.0f64;
                        for sign in [1.0, -1.0] {
                            let mut g = p.robot.exact();
                            for slot in 0..2 * np {
                                let u: f64 = (0..n).map(|c| pol.p[j][c] * mv.geo.jmid[i][slot][c]).sum();
                                let d = sign * if u >= 0.0 { 1.0 } else { -1.0 } * mv.geo.t[i][slot];
                                if slot < np {
                                    g.anchors[i][slot] += d;
                                } else {
                                    g.attachments[i][slot - np] += d;
                                }
                            }
                            let w = box_matrices(&g, &bx).star;
                            let image: f64 = (0..n).map(|c| pol.p[j][c] * (w.w[c][i].mid() - mv.geo.a0nom.w[c][i].mid())).sum();
                            worst = worst.max(image.abs());
                        }
                        let tol = 1e-12 * (1.0 + gp.v[j][i]);
                        assert!(worst <= gp.v[j][i] + tol, "cable {i} tension {j}: |P Gamma| = {worst} beyond v = {}", gp.v[j][i]);
                        // How much of v the first-order part leaves (for the claim above).
                        let first: f64 = (0..2 * np).map(|s| mv.geo.t[i][s] * (0..n).map(|c| pol.p[j][c] * mv.geo.jmid[i][s][c]).sum::<f64>().abs()).sum();
                        q_visible += (worst > first * (1.0 + 1e-9) + 1e-12) as usize;
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 1000, "only {checked} checked");
        assert!(q_visible * 4 > checked, "the second-order part showed beyond the first-order one in only {q_visible} of {checked}");
    }

    /// `image_bound`'s algebra on synthetic data with a large operator C (row sums up to 0.6)
    /// and large moves of P, so that every term shows: for Gamma fixed, Delta at corners of
    /// |Delta| <= d, C and P(x, delta) at corners of their bounds, the exact
    /// P(x, delta) (I - C)^-1 Gamma Delta lies within the image bound and (I - C)^-1 Gamma Delta
    /// within `e`'s share; each of the three terms (P z2 by v, (P(x, delta) - P) z2, P(x, delta) w)
    /// is needed (the test checks that the bound without it is exceeded somewhere).
    #[test]
    fn image_bound_bounds_the_exact_image() {
        let mut seed = 23u64;
        let (n, m) = (3usize, 5usize);
        let mut needed = [0usize; 3];
        let mut checked = 0;
        for _ in 0..40 {
            let r = |seed: &mut u64| 2.0 * rnd(seed) - 1.0;
            let mut pol = Policy { p: [[0.0; MAXN]; MAXM] };
            let mut gamma = [[0.0; MAXM]; MAXN];
            let mut gs = [[0.0; MAXN]; MAXM];
            let mut gp = GeoPolicy {
                u: [[0.0; MAXM]; MAXM],
                v: [[0.0; MAXM]; MAXM],
                cross_image: [[0.0; MAXM]; MAXM],
                gg: [[0.0; MAXN]; MAXM],
                lin_res: [[0.0; MAXM]; MAXN],
                cross: [[0.0; MAXM]; MAXN],
                mixed: [[0.0; MAXM]; MAXN],
            };
            for j in 0..m {
                for c in 0..n {
                    pol.p[j][c] = r(&mut seed);
                    gs[j][c] = 0.1 * rnd(&mut seed);
                    gp.gg[j][c] = 0.1 * rnd(&mut seed);
                }
            }
            for c in 0..n {
                for i in 0..m {
                    gamma[c][i] = 0.05 * r(&mut seed);
                }
            }
            for j in 0..m {
                for i in 0..m {
                    gp.v[j][i] = (0..n).map(|c| pol.p[j][c] * gamma[c][i]).sum::<f64>().abs() * (1.0 + 1e-12);
                }
            }
            let mut cmag = [[0.0; MAXN]; MAXN];
            for row in cmag.iter_mut().take(n) {
                for x in row.iter_mut().take(n) {
                    *x = 0.2 * rnd(&mut seed);
                }
            }
            let q = (0..n).map(|c| cmag[c][..n].iter().sum::<f64>()).fold(0.0f64, f64::max) * (1.0 + 1e-12);
            let mut d = [0.0; MAXM];
            for x in d.iter_mut().take(m) {
                *x = 10.0 * rnd(&mut seed);
            }
            let mut zs = [0.0; MAXN];
            for c in 0..n {
                zs[c] = (0..m).map(|i| gamma[c][i].abs() * d[i]).sum::<f64>() * (1.0 + 1e-12);
            }
            let v_part = gp.moved_image(m, &[0.0; MAXM], &d);
            let (out, ew) = gp.image_bound(n, m, &pol, &gs, &cmag, q, &v_part, &zs);
            // The bounds without each term (for `needed`).
            let moved_part: Vec<f64> = (0..m).map(|j| (0..n).map(|c| (gs[j][c] + gp.gg[j][c]) * zs[c]).sum()).collect();
            for _ in 0..200 {
                let corner = |seed: &mut u64, b: f64| if rnd(seed) < 0.5 { -b } else { b };
                let mut delta = [0.0; MAXM];
                for i in 0..m {
                    delta[i] = corner(&mut seed, d[i]);
                }
                let mut z2 = [0.0; MAXN];
                for c in 0..n {
                    z2[c] = -(0..m).map(|i| gamma[c][i] * delta[i]).sum::<f64>();
                }
                let mut cm: crate::linalg::FMat = [[0.0; MAXN]; MAXN];
                let mut imc: crate::linalg::FMat = [[0.0; MAXN]; MAXN];
                for a in 0..n {
                    for b in 0..n {
                        cm[a][b] = corner(&mut seed, cmag[a][b]);
                        imc[a][b] = if a == b { 1.0 } else { 0.0 } - cm[a][b];
                    }
                }
                let inv = crate::linalg::invert(&imc, n).unwrap();
                let y: Vec<f64> = (0..n).map(|a| (0..n).map(|b| inv[a][b] * z2[b]).sum()).collect();
                let w: Vec<f64> = (0..n).map(|a| y[a] - z2[a]).collect();
                for c in 0..n {
                    assert!(y[c].abs() <= ew[c] * (1.0 + 1e-9), "(I - C)^-1 z2 [{c}] = {} beyond {}", y[c], ew[c]);
                }
                for j in 0..m {
                    let mut px = [0.0; MAXN];
                    for c in 0..n {
                        px[c] = pol.p[j][c] + corner(&mut seed, gs[j][c] + gp.gg[j][c]);
                    }
                    let exact: f64 = (0..n).map(|c| px[c] * y[c]).sum();
                    assert!(exact.abs() <= out[j] * (1.0 + 1e-9), "image {j}: {exact} beyond {}", out[j]);
                    let pz: f64 = (0..n).map(|c| pol.p[j][c] * z2[c]).sum();
                    let moved: f64 = (0..n).map(|c| (px[c] - pol.p[j][c]) * z2[c]).sum();
                    let pw: f64 = (0..n).map(|c| px[c] * w[c]).sum();
                    needed[0] += (exact.abs() > out[j] - v_part[j] + 1e-12) as usize;
                    needed[1] += (exact.abs() > out[j] - moved_part[j] + 1e-12) as usize;
                    needed[2] += (exact.abs() > v_part[j] + moved_part[j] + 1e-12) as usize;
                    assert!((pz + moved + pw - exact).abs() <= 1e-9 * (1.0 + exact.abs()));
                    checked += 1;
                }
            }
        }
        assert!(checked > 10000);
        assert!(needed.iter().all(|&k| k > 0), "a term of the image bound was never needed: {needed:?}");
    }

    fn geo_t(mv: &MeanValue, cable: usize, slot: usize) -> f64 {
        mv.geo.t[cable][slot]
    }

    /// The geometry terms are exact: at the box centre, column i of W* for the geometry moved by
    /// delta (within tolerance) lies in A0_nom,i + J_i delta + Q_i, for random and extreme delta.
    #[test]
    fn geometry_terms_give_the_moved_columns() {
        let mut seed = 31u64;
        let mut checked = 0;
        for p in [planar(0.2, -0.1, 0.002), planar(0.3, 0.1, 0.003), cube8(0.3, 0.002), cube8(0.2, 0.003)] {
            let n = p.robot.n();
            let m = p.robot.m();
            let np = p.robot.kind.npos();
            for _ in 0..30 {
                let (bx, _, _) = random_box(&p, Width::Absolute(0.01), &mut seed);
                let whole = box_matrices(&p.robot, &bx).star;
                let mv = mean_value(&p.robot, &bx, &whole);
                let geo = &mv.geo;
                assert!(geo.active && geo.slots == 2 * np);
                let centre = PoseBox::point(&bx.mid()[..n]);
                // The policy's geometry terms, for this box's policy.
                let response = TensionBox::star_inside(&p.req, &whole).and_then(|tb| policy(&mv, &tb)).map(|pol| {
                    let gp = GeoPolicy::new(&mv, &pol);
                    (pol, gp)
                });
                for sample in 0..10 {
                    let mut g = p.robot.exact();
                    let mut delta = [[0.0; GEO_PARAMS]; MAXM];
                    for i in 0..m {
                        for c in 0..np {
                            let draw = |seed: &mut u64, t: f64| {
                                if sample < 5 {
                                    if rnd(seed) < 0.5 {
                                        -t
                                    } else {
                                        t
                                    }
                                } else {
                                    (2.0 * rnd(seed) - 1.0) * t
                                }
                            };
                            delta[i][c] = draw(&mut seed, p.robot.tol_anchors[i][c]);
                            delta[i][np + c] = draw(&mut seed, p.robot.tol_attachments[i][c]);
                            g.anchors[i][c] += delta[i][c];
                            g.attachments[i][c] += delta[i][np + c];
                        }
                    }
                    let moved = box_matrices(&g, &centre).star;
                    for i in 0..m {
                        for r in 0..n {
                            let mut x = geo.a0nom.w[r][i] + geo.q[i][r];
                            for slot in 0..geo.slots {
                                x = x + geo.jac[i][slot][r].scale(delta[i][slot]);
                            }
                            let w = moved.w[r][i].mid();
                            let tol = 1e-12 * (1.0 + w.abs());
                            assert!(x.lo - tol <= w && w <= x.hi + tol, "cable {i} row {r}: {w} not in {x:?}");
                            // And the spread bounds the move.
                            assert!((w - geo.a0nom.w[r][i].mid()).abs() <= geo.spread[r][i] + tol);
                        }
                        if let Some((pol, gp)) = &response {
                            // u bounds the policy's linear response, and that response is P's
                            // image of the column's move up to the second-order |P| |q|.
                            for j in 0..m {
                                let lin: f64 = (0..geo.slots).map(|slot| geometry_response(&mv, pol, i, slot)[j] * delta[i][slot]).sum();
                                assert!(lin.abs() <= gp.u[j][i] * (1.0 + 1e-9) + 1e-15, "cable {i} tension {j}: {lin} beyond {}", gp.u[j][i]);
                                let t: f64 = (0..n).map(|c| pol.p[j][c] * (moved.w[c][i].mid() - geo.a0nom.w[c][i].mid())).sum();
                                let q2: f64 = (0..n).map(|c| pol.p[j][c].abs() * geo.q[i][c].mag()).sum();
                                assert!((t - lin).abs() <= q2 + 1e-9 * (1.0 + t.abs()), "cable {i} tension {j}: first order {lin} vs {t}");
                            }
                        }
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "only {checked} geometries checked");
    }
}
