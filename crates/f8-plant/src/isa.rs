//! The instruction set the kernels run on: AVX-512 (F, DQ and VL) or AVX2 where the
//! CPU has it, found at run time, so that one portable build is fast everywhere.
//!
//! The wider builds only change the encoding (three-operand instructions, no register
//! copies, masked tails) and the vector width, not the arithmetic: no FMA (a fused
//! multiply-add rounds once where the portable code rounds twice; the compiler fuses
//! nothing it is not told to), no reassociation. Every plant step is therefore bit
//! for bit the same on every machine, whatever it has; the tests run each set this
//! CPU has ([`cap`]) against the others.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction set, narrowest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Portable = 0,
    Avx2 = 1,
    Avx512 = 2,
}

/// The widest set the kernels may use ([`cap`]): all of them unless told otherwise.
static CAP: AtomicU8 = AtomicU8::new(Isa::Avx512 as u8);

/// Caps the instruction set of the dispatched kernels (for tests and benchmarks,
/// which run each path on one CPU); returns the cap it replaces. Every path gives the
/// same bits, so the cap changes only the speed (and a step running meanwhile on
/// another thread may take either path).
pub fn cap(isa: Isa) -> Isa {
    let before = CAP.swap(isa as u8, Ordering::Relaxed);
    CHOSEN.store(UNKNOWN, Ordering::Relaxed);
    from_u8(before)
}

fn from_u8(v: u8) -> Isa {
    match v {
        0 => Isa::Portable,
        1 => Isa::Avx2,
        _ => Isa::Avx512,
    }
}

/// [`chosen`]'s answer, found once (every kernel call asks; `UNKNOWN` after a cap).
static CHOSEN: AtomicU8 = AtomicU8::new(UNKNOWN);
const UNKNOWN: u8 = u8::MAX;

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
        Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
        // The 256-bit forms (VL) and 64-bit integer products (DQ) come with the
        // 512-bit registers on every CPU that has them; the kernels use all three.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512vl")
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => false,
    }
}

/// The widest set both the CPU and the cap allow.
#[inline(always)]
pub(crate) fn chosen() -> Isa {
    match CHOSEN.load(Ordering::Relaxed) {
        UNKNOWN => choose(),
        v => from_u8(v),
    }
}

#[cold]
fn choose() -> Isa {
    let cap = CAP.load(Ordering::Relaxed);
    let isa = [Isa::Avx512, Isa::Avx2]
        .into_iter()
        .find(|&isa| cap >= isa as u8 && runs(isa))
        .unwrap_or(Isa::Portable);
    CHOSEN.store(isa as u8, Ordering::Relaxed);
    isa
}

/// Defines the method `$name`, which runs the `#[inline(always)]` method `$kernel`
/// (same arguments) compiled for AVX-512 (as `$avx512`) or AVX2 (as `$avx2`), the
/// widest that [`chosen`] allows, and as built otherwise. Without the third name
/// the widest is AVX2 (kernels that gain nothing from 512-bit registers). A closure
/// would not do: it is not inlined into the wider function, so its body would stay
/// portable code.
macro_rules! dispatched {
    (
        $(#[$attr:meta])*
        pub fn $name:ident(&mut self $(, $arg:ident: $ty:ty)*) $(-> $ret:ty)?
            = $kernel:ident, $avx2:ident $(, $avx512:ident)?;
    ) => {
        $crate::isa::dispatched!(@emit [mut] $(#[$attr])* $name ($($arg: $ty),*)
            ($($ret)?) $kernel $avx2 [$($avx512)?]);
    };
    (
        $(#[$attr:meta])*
        pub fn $name:ident(&self $(, $arg:ident: $ty:ty)*) $(-> $ret:ty)?
            = $kernel:ident, $avx2:ident $(, $avx512:ident)?;
    ) => {
        $crate::isa::dispatched!(@emit [] $(#[$attr])* $name ($($arg: $ty),*)
            ($($ret)?) $kernel $avx2 [$($avx512)?]);
    };
    (
        @emit [$($m:tt)?] $(#[$attr:meta])* $name:ident ($($arg:ident: $ty:ty),*)
            ($($ret:ty)?) $kernel:ident $avx2:ident [$($avx512:ident)?]
    ) => {
        $(#[$attr])*
        pub fn $name(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            match $crate::isa::chosen() {
                $crate::isa::Isa::Avx512 => {
                    return $crate::isa::dispatched!(@wide [$($avx512)?] self $avx2
                        ($($arg),*));
                }
                // SAFETY: the CPU has AVX2 (`chosen` checked).
                $crate::isa::Isa::Avx2 => return unsafe { self.$avx2($($arg),*) },
                $crate::isa::Isa::Portable => {}
            }
            self.$kernel($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            self.$kernel($($arg),*)
        }

        $crate::isa::dispatched!(@wide_fn [$($avx512)?] [$($m)?] $kernel ($($arg: $ty),*)
            ($($ret)?));
    };
    // The widest build there is: AVX-512's, else AVX2's (AVX-512F implies AVX2).
    (@wide [] $self:ident $avx2:ident ($($arg:ident),*)) => {
        // SAFETY: the CPU has AVX2 (`chosen` checked AVX-512F, which implies it).
        unsafe { $self.$avx2($($arg),*) }
    };
    (@wide [$avx512:ident] $self:ident $avx2:ident ($($arg:ident),*)) => {
        // SAFETY: the CPU has AVX-512F, DQ and VL (`chosen` checked).
        unsafe { $self.$avx512($($arg),*) }
    };
    (@wide_fn [] [$($m:tt)?] $kernel:ident ($($arg:ident: $ty:ty),*) ($($ret:ty)?)) => {};
    (@wide_fn [$avx512:ident] [$($m:tt)?] $kernel:ident ($($arg:ident: $ty:ty),*)
        ($($ret:ty)?)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx512dq,avx512vl")]
        fn $avx512(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            self.$kernel($($arg),*)
        }
    };
}
pub(crate) use dispatched;
