//! The instruction set the robust lanes run on: AVX-512 (F, DQ and VL) where the CPU
//! has it, else AVX2, else the portable build, found at run time.
//!
//! As with `crate::isa`, a wider build changes the encoding and the vector width,
//! not the arithmetic: the same integer operations and the same `f32` and `f64`
//! operations in the same order, no contraction into FMA (the compiler fuses
//! nothing it is not told to). What AVX-512DQ adds for the draws is a 64-bit
//! multiply (`vpmullq`), which AVX2 builds from three 32-bit ones; SplitMix64 takes
//! two a pair.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction set, narrowest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Portable = 0,
    Avx2 = 1,
    Avx512 = 2,
}

/// The widest set the lanes may use ([`cap`]): all of them unless told otherwise.
static CAP: AtomicU8 = AtomicU8::new(Isa::Avx512 as u8);

/// Caps the instruction set of the robust lanes (for tests and benchmarks, which
/// run each path on one CPU); returns the cap it replaces. Every path gives the
/// same bits, so the cap changes only the speed.
pub fn cap(isa: Isa) -> Isa {
    match CAP.swap(isa as u8, Ordering::Relaxed) {
        0 => Isa::Portable,
        1 => Isa::Avx2,
        _ => Isa::Avx512,
    }
}

/// The instruction sets this CPU runs, narrowest first (whatever the cap).
pub fn available() -> Vec<Isa> {
    [Isa::Portable, Isa::Avx2, Isa::Avx512]
        .into_iter()
        .filter(|&isa| runs(isa))
        .collect()
}

/// Whether this CPU runs `isa`.
#[inline(always)]
pub fn runs(isa: Isa) -> bool {
    match isa {
        Isa::Portable => true,
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => crate::isa::has_avx2(),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => has_avx512(),
        #[cfg(not(target_arch = "x86_64"))]
        _ => false,
    }
}

#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512vl")
}

/// The widest set both the CPU and the cap allow.
#[inline(always)]
pub(crate) fn chosen() -> Isa {
    let cap = CAP.load(Ordering::Relaxed);
    [Isa::Avx512, Isa::Avx2]
        .into_iter()
        .find(|&isa| cap >= isa as u8 && runs(isa))
        .unwrap_or(Isa::Portable)
}

/// Defines the method `$name`, which runs the `#[inline(always)]` method `$kernel`
/// (same arguments) compiled for AVX-512 (as `$avx512`) or AVX2 (as `$avx2`), the
/// widest that [`chosen`] allows, and as built otherwise (as `crate::isa`'s
/// `avx2_dispatched`, one set wider).
macro_rules! wide_dispatched {
    (
        $(#[$attr:meta])*
        pub fn $name:ident(&mut self $(, $arg:ident: $ty:ty)*) $(-> $ret:ty)?
            = $kernel:ident, $avx2:ident, $avx512:ident;
    ) => {
        $crate::robust::simd::wide_dispatched!(@emit [mut] $(#[$attr])* $name ($($arg: $ty),*)
            ($($ret)?) $kernel $avx2 $avx512);
    };
    (
        $(#[$attr:meta])*
        pub fn $name:ident(&self $(, $arg:ident: $ty:ty)*) $(-> $ret:ty)?
            = $kernel:ident, $avx2:ident, $avx512:ident;
    ) => {
        $crate::robust::simd::wide_dispatched!(@emit [] $(#[$attr])* $name ($($arg: $ty),*)
            ($($ret)?) $kernel $avx2 $avx512);
    };
    (
        @emit [$($m:tt)?] $(#[$attr:meta])* $name:ident ($($arg:ident: $ty:ty),*)
            ($($ret:ty)?) $kernel:ident $avx2:ident $avx512:ident
    ) => {
        $(#[$attr])*
        pub fn $name(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            match $crate::robust::simd::chosen() {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: the CPU has AVX-512F, DQ and VL (`chosen` checked).
                $crate::robust::simd::Isa::Avx512 => unsafe { self.$avx512($($arg),*) },
                #[cfg(target_arch = "x86_64")]
                // SAFETY: the CPU has AVX2 (`chosen` checked).
                $crate::robust::simd::Isa::Avx2 => unsafe { self.$avx2($($arg),*) },
                _ => self.$kernel($($arg),*),
            }
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            self.$kernel($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx512dq,avx512vl")]
        fn $avx512(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            self.$kernel($($arg),*)
        }
    };
}
pub(crate) use wide_dispatched;
