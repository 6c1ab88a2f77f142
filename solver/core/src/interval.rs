//! Interval arithmetic with outward rounding.
//!
//! Every operation computes its result in round-to-nearest and then moves the lower bound at
//! least one floating-point step down and the upper bound at least one step up ([`dn`], [`up`]).
//! IEEE 754 guarantees that +, -, *, / and sqrt are correctly rounded, so the exact result lies
//! within half an ulp of the computed one and the widened interval encloses it. Exact cases (a
//! zero operand, an operation on equal thin bounds that is exact) are widened too: that costs an
//! ulp (2^-511 at zero) and keeps the code free of special cases.
//!
//! `sin` and `cos` do not rely on the platform's libm (which documents no error bound): they are
//! evaluated by a Taylor polynomial in interval arithmetic on an argument reduced with an enclosure
//! of pi/2, plus an enclosure of the Lagrange remainder. See [`sin`] for the error bound.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// u (1 + 2u), u = 2^-53: the factor of Rump, Zimmermann, Boldo and Melquiond, "Computing
/// predecessor and successor in rounding to nearest", BIT Numer. Math. 49 (2009), Algorithm 2,
/// whose step fl(c + fl(PHI |c| + 2^-1074)) is succ(c) or the float after it. We add
/// d = max(fl(PHI |c|), FLOOR) instead. When fl(PHI |c|) is normal it exceeds u |c|, more than
/// half the spacing of the floats at c, so c + d rounds to succ(c) or beyond; when it is
/// subnormal, |c| < 2^-969, the spacing at c is at most 2^-1021 <= FLOOR <= d, so c + d is at
/// least succ(c) before rounding. Symmetrically for the predecessor. For |c| >= 2^-458 the step
/// is the paper's (at most two floats); below, it overshoots by up to FLOOR.
const PHI: f64 = 1.1102230246251568e-16;
/// 2^-511. Why not the paper's 2^-1074: a subnormal operand or result costs a floating-point
/// assist (about a hundred cycles) on common x86 cores. The paper's constant is an addend of
/// every rounding step, and bounds near zero of a few ulps of 0 feed subnormal products. With
/// 2^-511, a product of two such bounds is still normal. Measured on one thread, interleaved
/// runs: cube8's frame octant map 6.5 s with 2^-1074, 1.45 s with 2^-1021, 1.28 s with 2^-511;
/// no quantity of this solver is near 1e-154.
const FLOOR: f64 = 1.4916681462400413e-154;

/// The larger of a and b when neither is NaN (the second when they are equal, +0 and -0
/// included): one instruction where `f64::max`, which also passes over a NaN, takes about
/// eight. Interval products took six of those each (Fig. 8 at eps 0.05: 203.3 -> 195.3 M
/// instructions, Fig. 7's map 130.3 -> 125.4 M, the same bits).
#[inline(always)]
fn max_num(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of a and b when neither is NaN (see `max_num`).
#[inline(always)]
fn min_num(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// A float at or above the successor of x (x itself when x = +inf; NaN stays NaN).
#[inline(always)]
pub fn up(x: f64) -> f64 {
    // The step as for a finite x, checked after: its result is NaN exactly when x is -inf
    // (-inf + inf) or NaN, where next_up gives the answer; for x = +inf it is +inf, next_up's
    // answer too. (One test where x.is_finite() took four instructions: Fig. 8 at eps 0.05
    // 195.3 -> 188.1 M, Fig. 7 125.4 -> 120.7 M. max_num: PHI |x| is NaN only for a NaN x,
    // whose result is NaN whatever the step.)
    let r = x + max_num(PHI * x.abs(), FLOOR);
    if r.is_nan() {
        x.next_up()
    } else {
        r
    }
}
/// Directed rounding steps as methods, for bounds computed outside interval arithmetic.
pub trait Outward {
    /// At or above the successor (see [`up`]).
    fn up(self) -> f64;
    /// At or below the predecessor (see [`dn`]).
    fn dn(self) -> f64;
}

impl Outward for f64 {
    #[inline(always)]
    fn up(self) -> f64 {
        up(self)
    }
    #[inline(always)]
    fn dn(self) -> f64 {
        dn(self)
    }
}

/// The relative bound k eps of `sum_up`, for float results that went through at most k roundings.
#[inline(always)]
pub const fn gamma(k: usize) -> f64 {
    k as f64 * f64::EPSILON
}

/// The float sum of term(0) + ... + term(len - 1) in that order, bit for bit what
/// `(0..len).map(term).sum::<f64>()` gives (`Sum` starts at -0.0), as a plain loop: inside the
/// AVX2 kernels (`wide`) the iterator's fold stayed a call per sum (cube8's frame map at eps
/// 0.05, the inner octant x, y, z <= 0, its first 10,000 boxes: 7.44 -> 7.30 G instructions).
#[inline(always)]
pub fn sum_of(len: usize, term: impl Fn(usize) -> f64) -> f64 {
    let mut s = -0.0f64;
    for i in 0..len {
        s += term(i);
    }
    s
}

/// An upper bound of an exact sum of nonnegative terms from its float evaluation `sum`, inflated
/// once: `sum_up(sum, gamma(k))` when every term reached `sum` through at most k float
/// operations (products and sums, in any order), with g = `gamma(k)` or more.
///
/// Why it holds: all operands are nonnegative, so nothing cancels, and each rounding to nearest
/// multiplies a result by some 1 + d with |d| <= u = eps / 2. A term through at most k roundings
/// lands in the float sum at no less than (1 - u)^k times its exact value, so the exact sum is at
/// most sum / (1 - u)^k <= sum (1 + 2 k u) = sum (1 + k eps) (for k u <= 1/2). `up` covers the
/// rounding of that product, and 1e-300 the absolute error of underflow (at most u 2^-1022 per
/// operation), which no relative bound covers.
#[inline(always)]
pub fn sum_up(sum: f64, g: f64) -> f64 {
    (sum * (1.0 + g)).up() + 1e-300
}

/// A float at or below the predecessor of x.
#[inline(always)]
pub fn dn(x: f64) -> f64 {
    // As in `up`: NaN exactly for x = +inf (inf - inf) or NaN; -inf - inf = -inf = next_down.
    let r = x - max_num(PHI * x.abs(), FLOOR);
    if r.is_nan() {
        x.next_down()
    } else {
        r
    }
}

/// A closed interval [lo, hi] of reals, lo <= hi. NaN never appears in a valid interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct I {
    pub lo: f64,
    pub hi: f64,
}

impl I {
    #[inline(always)]
    pub const fn new(lo: f64, hi: f64) -> I {
        I { lo, hi }
    }
    /// The thin interval [x, x] (exact: x is a float).
    #[inline(always)]
    pub const fn point(x: f64) -> I {
        I { lo: x, hi: x }
    }
    /// The product of two floats, rounded outward: `I::point(a) * I::point(b)` bit for bit (the
    /// four products are one; a NaN one gives NaN bounds either way), without its min and max.
    #[inline(always)]
    pub fn times(a: f64, b: f64) -> I {
        let p = a * b;
        I { lo: dn(p), hi: up(p) }
    }
    /// x +- r, rounded outward.
    #[inline(always)]
    pub fn around(x: f64, r: f64) -> I {
        I { lo: dn(x - r), hi: up(x + r) }
    }
    pub const ZERO: I = I { lo: 0.0, hi: 0.0 };
    pub const ONE: I = I { lo: 1.0, hi: 1.0 };
    /// The whole real line is never needed; [-1, 1] is the range of sin and cos.
    pub const UNIT: I = I { lo: -1.0, hi: 1.0 };

    #[inline(always)]
    pub fn width(self) -> f64 {
        self.hi - self.lo
    }
    /// A float inside the interval near its midpoint.
    #[inline(always)]
    pub fn mid(self) -> f64 {
        let m = 0.5 * (self.lo + self.hi);
        m.clamp(self.lo, self.hi)
    }
    /// Half-width rounded up, so that [mid - rad, mid + rad] contains the interval; 0 for a
    /// point (a float difference is 0 only between equal floats).
    #[inline(always)]
    pub fn rad(self) -> f64 {
        let m = self.mid();
        let d = (self.hi - m).max(m - self.lo);
        if d == 0.0 {
            0.0
        } else {
            up(d)
        }
    }
    /// Magnitude max |x| over the interval.
    #[inline(always)]
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }
    /// Mignitude min |x| over the interval.
    #[inline(always)]
    pub fn mig(self) -> f64 {
        if self.lo > 0.0 {
            self.lo
        } else if self.hi < 0.0 {
            -self.hi
        } else {
            0.0
        }
    }
    #[inline(always)]
    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
    #[inline(always)]
    pub fn contains_zero(self) -> bool {
        self.lo <= 0.0 && 0.0 <= self.hi
    }
    /// True when self lies within other.
    #[inline(always)]
    pub fn subset(self, other: I) -> bool {
        other.lo <= self.lo && self.hi <= other.hi
    }
    #[inline(always)]
    pub fn hull(self, o: I) -> I {
        I { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }
    /// Intersection; None when empty.
    #[inline(always)]
    pub fn intersect(self, o: I) -> Option<I> {
        let lo = self.lo.max(o.lo);
        let hi = self.hi.min(o.hi);
        if lo <= hi {
            Some(I { lo, hi })
        } else {
            None
        }
    }
    /// Intersection for two enclosures of the same quantity: never empty in exact arithmetic, so
    /// an empty result can only come from a bug; keep the first enclosure then.
    #[inline(always)]
    pub fn meet(self, o: I) -> I {
        self.intersect(o).unwrap_or(self)
    }
    /// x * x, the exact range (not x * y with y = x).
    #[inline]
    pub fn sqr(self) -> I {
        let a = self.mig();
        let b = self.mag();
        let lo = if a == 0.0 { 0.0 } else { dn(a * a).max(0.0) };
        I { lo, hi: up(b * b) }
    }
    /// Square root of the nonnegative part (a negative lower bound is clipped to 0: callers only
    /// take roots of sums of squares).
    #[inline]
    pub fn sqrt(self) -> I {
        let lo = if self.lo <= 0.0 { 0.0 } else { dn(self.lo.sqrt()).max(0.0) };
        I { lo, hi: up(self.hi.max(0.0).sqrt()) }
    }
    /// 1 / x for an interval that does not contain zero; None otherwise.
    #[inline]
    pub fn recip(self) -> Option<I> {
        if self.contains_zero() {
            None
        } else {
            Some(I { lo: dn(1.0 / self.hi), hi: up(1.0 / self.lo) })
        }
    }
    /// Product with a float scalar.
    #[inline(always)]
    pub fn scale(self, s: f64) -> I {
        let a = self.lo * s;
        let b = self.hi * s;
        if s >= 0.0 {
            I { lo: dn(a), hi: up(b) }
        } else {
            I { lo: dn(b), hi: up(a) }
        }
    }
}

impl Add for I {
    type Output = I;
    #[inline(always)]
    fn add(self, o: I) -> I {
        I { lo: dn(self.lo + o.lo), hi: up(self.hi + o.hi) }
    }
}
impl Sub for I {
    type Output = I;
    #[inline(always)]
    fn sub(self, o: I) -> I {
        I { lo: dn(self.lo - o.hi), hi: up(self.hi - o.lo) }
    }
}
impl Neg for I {
    type Output = I;
    #[inline(always)]
    fn neg(self) -> I {
        I { lo: -self.hi, hi: -self.lo }
    }
}
impl Mul for I {
    type Output = I;
    #[inline(always)]
    fn mul(self, o: I) -> I {
        let p1 = self.lo * o.lo;
        let p2 = self.lo * o.hi;
        let p3 = self.hi * o.lo;
        let p4 = self.hi * o.hi;
        extremes(p1, p2, p3, p4)
    }
}

/// [dn(min), up(max)] of four products or quotients. Their sum is NaN when one of them is (0 inf,
/// inf / inf), or when infinities of both signs meet: only then are `f64::min` and `max`, which
/// pass over a NaN, needed. Otherwise `min_num` and `max_num` give the same extremes, but for the
/// sign of a zero, which `dn` and `up` do not see (both map -0 and +0 to -FLOOR, resp. FLOOR).
#[inline(always)]
fn extremes(p1: f64, p2: f64, p3: f64, p4: f64) -> I {
    if ((p1 + p2) + (p3 + p4)).is_nan() {
        return I { lo: dn(p1.min(p2).min(p3.min(p4))), hi: up(p1.max(p2).max(p3.max(p4))) };
    }
    I { lo: dn(min_num(min_num(p1, p2), min_num(p3, p4))), hi: up(max_num(max_num(p1, p2), max_num(p3, p4))) }
}

impl Div for I {
    type Output = I;
    /// Division by an interval containing zero is a caller bug; it yields the unbounded interval
    /// so that nothing downstream can be certified from it.
    #[inline]
    fn div(self, o: I) -> I {
        if o.contains_zero() {
            return I { lo: f64::NEG_INFINITY, hi: f64::INFINITY };
        }
        let p1 = self.lo / o.lo;
        let p2 = self.lo / o.hi;
        let p3 = self.hi / o.lo;
        let p4 = self.hi / o.hi;
        extremes(p1, p2, p3, p4)
    }
}

/// Enclosure of pi/2: the two floats adjacent to it.
pub const HALF_PI: I = I { lo: 1.5707963267948966, hi: 1.5707963267948968 };

/// 1/k! for k = 0..=25 as enclosures, built once by exact-integer division.
fn inv_factorials() -> &'static [I; 26] {
    use std::sync::OnceLock;
    static TABLE: OnceLock<[I; 26]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [I::ONE; 26];
        for k in 1..26 {
            // (1/(k-1)!) / k, k exact.
            t[k] = t[k - 1] / I::point(k as f64);
        }
        t
    })
}

/// sin and cos of a thin interval r with |r| <= 0.8 (after reduction), by Taylor polynomials
/// evaluated in floats at the midpoint x of r, with a rigorous error bound added:
/// - truncation (Lagrange): degree 19 for sin and 18 for cos leave at most 0.8^21/21! < 2e-22 and
///   0.8^20/20! < 5e-21;
/// - rounding: Horner's rule in floats for a polynomial of degree d in x^2 errs by at most
///   gamma_{2d+3} * sum |a_i| |x|^i (Higham, Accuracy and Stability, 2nd ed., eq. 5.3, with the
///   rounding of x^2 and of the coefficients 1/k! counted as three more roundings), and
///   sum |a_i| |x|^i <= cosh(0.8) < 1.34, so the error is below 24 * 1.12e-16 * 1.34 < 3.7e-15;
/// - the width of r: |sin' |, |cos' | <= 1, so moving within r changes the value by at most rad(r).
/// The bound used, 1e-14 + rad(r), covers all three with room to spare.
fn sin_cos_small(r: I) -> (I, I) {
    if !(r.mag() <= 0.8) {
        return (I::UNIT, I::UNIT);
    }
    let f = inv_factorials();
    let x = r.mid();
    let x2 = x * x;
    let mut s = 0.0;
    let mut c = 0.0;
    for k in (0..10).rev() {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        s = s * x2 + sign * f[2 * k + 1].mid();
        c = c * x2 + sign * f[2 * k].mid();
    }
    let s = s * x;
    let err = up(1e-14 + r.rad());
    (I { lo: dn(s - err), hi: up(s + err) }, I { lo: dn(c - err), hi: up(c + err) })
}

/// Enclosures of sin(x) and cos(x) for a float x with |x| < 1e6 (beyond that: [-1, 1]).
fn sin_cos_point(x: f64) -> (I, I) {
    if !x.is_finite() || x.abs() > 1e6 {
        return (I::UNIT, I::UNIT);
    }
    let k = (x / HALF_PI.mid()).round();
    // r = x - k pi/2 in interval arithmetic (k exact integer, so k * HALF_PI is an enclosure).
    let r = I::point(x) - HALF_PI.scale(k);
    let (s, c) = sin_cos_small(r);
    let q = (k as i64).rem_euclid(4);
    let (s, c) = match q {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    };
    (clip_unit(s), clip_unit(c))
}

#[inline]
fn clip_unit(x: I) -> I {
    I { lo: x.lo.max(-1.0), hi: x.hi.min(1.0) }
}

/// True when [a, b] may contain a point offset + 2 pi k for an integer k (decided conservatively:
/// "may" includes the cases rounding cannot exclude).
fn may_contain_periodic(a: f64, b: f64, offset: I) -> bool {
    let two_pi = HALF_PI.scale(4.0);
    // k in [(a - offset) / 2pi, (b - offset) / 2pi], bounds enclosed outward.
    let klo = (I::point(a) - offset) / two_pi;
    let khi = (I::point(b) - offset) / two_pi;
    let first = klo.lo.ceil();
    first <= khi.hi
}

/// The ranges of sin and cos over [x], enclosing every interior extremum.
pub fn sin_cos(x: I) -> (I, I) {
    if x.lo == x.hi {
        return sin_cos_point(x.lo);
    }
    if x.width() >= 6.3 || !x.lo.is_finite() || !x.hi.is_finite() {
        return (I::UNIT, I::UNIT);
    }
    let (sa, ca) = sin_cos_point(x.lo);
    let (sb, cb) = sin_cos_point(x.hi);
    let mut s = sa.hull(sb);
    let mut c = ca.hull(cb);
    if may_contain_periodic(x.lo, x.hi, HALF_PI) {
        s.hi = 1.0;
    }
    if may_contain_periodic(x.lo, x.hi, -HALF_PI) {
        s.lo = -1.0;
    }
    if may_contain_periodic(x.lo, x.hi, I::ZERO) {
        c.hi = 1.0;
    }
    if may_contain_periodic(x.lo, x.hi, HALF_PI.scale(2.0)) {
        c.lo = -1.0;
    }
    (s, c)
}

/// The range of sin over [x].
pub fn sin(x: I) -> I {
    sin_cos(x).0
}

/// The range of cos over [x].
pub fn cos(x: I) -> I {
    sin_cos(x).1
}

#[cfg(test)]
mod tests {
    /// up and dn against next_up and next_down over every binade, its edges, subnormals and
    /// random bit patterns: at least one step outward, at most two.
    #[test]
    fn fast_rounding_steps_outward() {
        let mut xs: Vec<f64> = vec![0.0, -0.0, 5e-324, -5e-324, f64::MIN_POSITIVE, f64::MAX, -f64::MAX, 1.0, -1.0];
        for e in 0..2047u64 {
            for mant in [0u64, 1, 2, 3, (1 << 51) - 1, 1 << 51, (1 << 52) - 2, (1 << 52) - 1] {
                for sign in [0u64, 1 << 63] {
                    xs.push(f64::from_bits(sign | (e << 52) | mant));
                }
            }
        }
        let mut seed = 0x9e3779b97f4a7c15u64;
        for _ in 0..2_000_000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let x = f64::from_bits(seed);
            if x.is_finite() {
                xs.push(x);
            }
        }
        for x in xs {
            // At least one step outward; at most two for |x| >= 2^-458, at most FLOOR more below.
            let (hi, lo) = if x.abs() >= 2f64.powi(-458) { (x.next_up().next_up(), x.next_down().next_down()) } else { (x + 2.0 * FLOOR, x - 2.0 * FLOOR) };
            assert!(up(x) >= x.next_up() && up(x) <= hi, "up({x:e}) = {:e}", up(x));
            assert!(dn(x) <= x.next_down() && dn(x) >= lo, "dn({x:e}) = {:e}", dn(x));
            assert!(!(up(x) - x).is_subnormal() && !(x - dn(x)).is_subnormal(), "step at {x:e} is subnormal");
        }
        assert_eq!(up(f64::INFINITY), f64::INFINITY);
        assert_eq!(dn(f64::NEG_INFINITY), f64::NEG_INFINITY);
        assert_eq!(up(f64::NEG_INFINITY), -f64::MAX);
        assert_eq!(dn(f64::INFINITY), f64::MAX);
        assert!(up(f64::NAN).is_nan() && dn(f64::NAN).is_nan());
    }

    /// Floats where the fast steps and extremes could part from the careful ones: zeros of both
    /// signs, infinities, NaN, the edges of the range and of the subnormals, and random bits.
    fn edge_floats() -> Vec<f64> {
        let mut xs = vec![
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            5e-324,
            -5e-324,
            FLOOR,
            -FLOOR,
            f64::MIN_POSITIVE,
            f64::MAX,
            -f64::MAX,
            1.0,
            -1.0,
            0.5,
            -3.0,
        ];
        let mut seed = 0x2545f4914f6cdd1du64;
        for _ in 0..40 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            xs.push(f64::from_bits(seed));
            xs.push((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
        }
        xs
    }

    /// `up` and `dn` are, bit for bit, the steps as first written (a finite x stepped by
    /// max(PHI |x|, FLOOR) with f64::max, any other x by next_up / next_down).
    #[test]
    fn rounding_steps_are_the_careful_ones_bit_for_bit() {
        let careful_up = |x: f64| if x.is_finite() { x + (PHI * x.abs()).max(FLOOR) } else { x.next_up() };
        let careful_dn = |x: f64| if x.is_finite() { x - (PHI * x.abs()).max(FLOOR) } else { x.next_down() };
        for x in edge_floats() {
            assert_eq!(up(x).to_bits(), careful_up(x).to_bits(), "up({x:e})");
            assert_eq!(dn(x).to_bits(), careful_dn(x).to_bits(), "dn({x:e})");
        }
    }

    /// Products and quotients of intervals are, bit for bit, [dn(min), up(max)] of the four
    /// bound products with f64::min and max (which pass over a NaN), for bounds among zeros of
    /// both signs, infinities (0 inf and inf / inf make NaN) and other edge values.
    #[test]
    fn products_and_quotients_are_the_careful_ones_bit_for_bit() {
        let careful = |p: [f64; 4]| I { lo: dn(p[0].min(p[1]).min(p[2].min(p[3]))), hi: up(p[0].max(p[1]).max(p[2].max(p[3]))) };
        let xs: Vec<f64> = edge_floats().into_iter().filter(|x| !x.is_nan()).collect();
        let ivs: Vec<I> = xs.iter().flat_map(|&a| xs.iter().map(move |&b| I::new(a.min(b), a.max(b)))).step_by(7).collect();
        let bits = |i: I| (i.lo.to_bits(), i.hi.to_bits());
        let mut nan_cases = 0;
        for &a in &ivs {
            for &b in &ivs {
                let p = [a.lo * b.lo, a.lo * b.hi, a.hi * b.lo, a.hi * b.hi];
                nan_cases += p.iter().any(|x| x.is_nan()) as usize;
                assert_eq!(bits(a * b), bits(careful(p)), "{a:?} * {b:?}");
                if !b.contains_zero() {
                    let q = [a.lo / b.lo, a.lo / b.hi, a.hi / b.lo, a.hi / b.hi];
                    assert_eq!(bits(a / b), bits(careful(q)), "{a:?} / {b:?}");
                }
            }
        }
        assert!(nan_cases > 100, "only {nan_cases} products with a NaN among the bound products");
        for &a in &xs {
            for &b in &xs {
                assert_eq!(bits(I::times(a, b)), bits(I::point(a) * I::point(b)), "{a:e} times {b:e}");
            }
        }
    }

    use super::*;

    fn sample(x: I, k: usize, n: usize) -> f64 {
        x.lo + (x.hi - x.lo) * (k as f64) / (n as f64)
    }

    #[test]
    fn arithmetic_encloses_float_results() {
        let a = I::new(-1.5, 2.25);
        let b = I::new(0.3, 0.7);
        for i in 0..=20 {
            for j in 0..=20 {
                let x = sample(a, i, 20);
                let y = sample(b, j, 20);
                assert!((a + b).contains(x + y));
                assert!((a - b).contains(x - y));
                assert!((a * b).contains(x * y));
                assert!((a / b).contains(x / y));
                assert!(a.sqr().contains(x * x));
            }
        }
    }

    #[test]
    fn rounding_is_outward() {
        let a = I::point(0.1) + I::point(0.2);
        assert!(a.lo < a.hi);
        assert!(a.lo <= 0.30000000000000004 && a.hi >= 0.3);
        let third = I::ONE / I::point(3.0);
        assert!(third.lo < 1.0 / 3.0 || third.hi > 1.0 / 3.0);
        assert!(third.lo * 3.0 <= 1.0 && third.hi * 3.0 >= 1.0);
    }

    #[test]
    fn sqr_of_interval_straddling_zero_starts_at_zero() {
        let a = I::new(-2.0, 1.0).sqr();
        assert_eq!(a.lo, 0.0);
        assert!(a.hi >= 4.0);
    }

    #[test]
    fn sin_cos_of_points_are_tight_and_enclose_libm() {
        let mut x = -20.0;
        while x < 20.0 {
            let (s, c) = sin_cos(I::point(x));
            assert!(s.contains(x.sin()) || (s.lo - x.sin()).abs() < 1e-15, "sin {x}");
            assert!(c.contains(x.cos()) || (c.lo - x.cos()).abs() < 1e-15, "cos {x}");
            assert!(s.width() < 5e-14 && c.width() < 5e-14, "tight at {x}");
            // Far tighter than any box width the verifier uses, and never wrong: the same values
            // agree with libm to a few ulps.
            assert!((s.mid() - x.sin()).abs() < 4e-15 && (c.mid() - x.cos()).abs() < 4e-15);
            x += 0.0137;
        }
    }

    #[test]
    fn sin_cos_known_values() {
        let (s, c) = sin_cos(I::point(0.0));
        assert!(s.contains(0.0) && c.contains(1.0));
        // sin(pi/6) = 1/2 where pi/6 is not a float: the enclosure of sin at the float nearest
        // pi/6 must be within an ulp or two of 0.5.
        let (s, _) = sin_cos(I::point(std::f64::consts::FRAC_PI_6));
        assert!((s.mid() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn interval_sin_cos_include_interior_extrema() {
        let s = sin(I::new(1.0, 2.0));
        assert_eq!(s.hi, 1.0);
        assert!(s.lo <= 1.0f64.sin());
        let c = cos(I::new(-0.1, 0.2));
        assert_eq!(c.hi, 1.0);
        let c = cos(I::new(3.0, 3.3));
        assert_eq!(c.lo, -1.0);
        let s = sin(I::new(-7.0, -4.0));
        // -3pi/2 = -4.712 is in the interval: sin = 1 there.
        assert_eq!(s.hi, 1.0);
        // An interval without extrema stays narrow.
        let s = sin(I::new(0.1, 0.2));
        assert!(s.hi < 0.2 && s.lo > 0.09);
    }

    #[test]
    fn interval_sin_cos_enclose_samples() {
        let boxes = [I::new(-0.7, 0.4), I::new(2.0, 5.0), I::new(-3.3, -3.1), I::new(10.0, 10.5)];
        for b in boxes {
            let s = sin(b);
            let c = cos(b);
            for k in 0..=200 {
                let x = sample(b, k, 200);
                assert!(s.lo <= x.sin() + 1e-16 && x.sin() - 1e-16 <= s.hi);
                assert!(c.lo <= x.cos() + 1e-16 && x.cos() - 1e-16 <= c.hi);
            }
        }
    }
}
