//! The hot float kernels compiled twice: for the baseline target and for AVX2, chosen at run
//! time. Both run the same IEEE operations in the same order (Rust never fuses a multiply and an
//! add on its own, and only `avx2` is enabled, not `fma`); AVX2 only holds more lanes per
//! register. Results are bit-identical, so the error bounds written for the kernels hold for both.

/// `$vis fn $name(args) -> ret` running `$imp(args)`, compiled for AVX2 where the CPU has it.
/// `$imp` and what it calls in its hot loops must be `#[inline(always)]`, to be compiled inside
/// the AVX2 copy.
macro_rules! avx2_dispatch {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $imp:ident) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2.
                    return unsafe { wide($($arg),*) };
                }
            }
            $imp($($arg),*)
        }
    };
}

pub(crate) use avx2_dispatch;
