//! wfw-core: guaranteed wrench-feasible workspace verification for cable-driven parallel robots.
//!
//! Pure Rust, no Python: interval arithmetic with outward rounding (`interval`), interval wrench
//! matrices (`wrench`), tiny LPs (`lp`) and their interval certificates (`certify`, `outside`),
//! the mean-value certificate (`meanvalue`, with its float guides in `margin`), the inside and
//! outside box tests (`inside`, `outside`, `boxtest`, with `rotations` memoised per run) and the
//! paver (`paver`, bisecting the geometry too: `geosplit`); cable interference (`clearance`, `minnorm`, its own pass `clearance_pave`); `wide` compiles the hot kernels for AVX2 too.

pub mod boxtest;
pub mod certify;
pub mod clearance;
pub mod clearance_pave;
pub mod inside;
pub mod interval;
pub mod linalg;
pub mod lp;
pub mod margin;
pub mod meanvalue;
pub mod minnorm;
pub mod outside;
pub mod paver;
pub mod point;
pub mod robot;
pub mod rotations;
pub mod tensions;
mod wide;
pub mod wrench;

pub mod examples;
pub mod geosplit;

#[cfg(test)]
pub(crate) mod testrng {
    /// A uniform draw in [0, 1) from a xorshift state: the tests' reproducible random numbers.
    pub fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }
}
