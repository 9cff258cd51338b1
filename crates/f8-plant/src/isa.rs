//! The instruction set the kernels run on: AVX-512 or AVX2 where the CPU has it, found
//! at run time, so that one portable build is fast everywhere.
//!
//! The wider builds only change the encoding (three-operand instructions, no register
//! copies, masked tails) and the vector width, not the arithmetic: no FMA (a fused
//! multiply-add rounds once where the portable code rounds twice), no reassociation.
//! Every plant step is therefore bit for bit the same on every machine, whatever it
//! has.

#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// AVX-512 with the 256-bit forms (VL) and 64-bit integer products (DQ) that the
/// compiler uses once it has `avx512f`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
}

/// Defines the method `$name`, which runs the `#[inline(always)]` method `$kernel`
/// (same arguments) compiled for AVX2 (as `$avx2`) when the CPU has it, and as built
/// otherwise; with a third name, compiled for AVX-512 (as `$avx512`) first where the
/// CPU has that. A closure would not do: it is not inlined into the wider function,
/// so its body would stay portable code.
macro_rules! avx2_dispatched {
    (
        $(#[$attr:meta])*
        pub fn $name:ident(&mut self $(, $arg:ident: $ty:ty)*) $(-> $ret:ty)?
            = $kernel:ident, $avx2:ident $(, $avx512:ident)?;
    ) => {
        $crate::isa::avx2_dispatched!(@emit [mut] $(#[$attr])* $name ($($arg: $ty),*)
            ($($ret)?) $kernel $avx2 [$($avx512)?]);
    };
    (
        $(#[$attr:meta])*
        pub fn $name:ident(&self $(, $arg:ident: $ty:ty)*) $(-> $ret:ty)?
            = $kernel:ident, $avx2:ident $(, $avx512:ident)?;
    ) => {
        $crate::isa::avx2_dispatched!(@emit [] $(#[$attr])* $name ($($arg: $ty),*)
            ($($ret)?) $kernel $avx2 [$($avx512)?]);
    };
    (
        @emit [$($m:tt)?] $(#[$attr:meta])* $name:ident ($($arg:ident: $ty:ty),*)
            ($($ret:ty)?) $kernel:ident $avx2:ident [$($avx512:ident)?]
    ) => {
        $(#[$attr])*
        pub fn $name(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            $crate::isa::avx2_dispatched!(@wide [$($avx512)?] self ($($arg),*));
            #[cfg(target_arch = "x86_64")]
            if $crate::isa::has_avx2() {
                // SAFETY: the CPU has AVX2, as just checked.
                return unsafe { self.$avx2($($arg),*) };
            }
            self.$kernel($($arg),*)
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            self.$kernel($($arg),*)
        }

        $crate::isa::avx2_dispatched!(@wide_fn [$($avx512)?] [$($m)?] $kernel ($($arg: $ty),*)
            ($($ret)?));
    };
    (@wide [] $self:ident ($($arg:ident),*)) => {};
    (@wide [$avx512:ident] $self:ident ($($arg:ident),*)) => {
        #[cfg(target_arch = "x86_64")]
        if $crate::isa::has_avx512() {
            // SAFETY: the CPU has these AVX-512 subsets, as just checked.
            return unsafe { $self.$avx512($($arg),*) };
        }
    };
    (@wide_fn [] [$($m:tt)?] $kernel:ident ($($arg:ident: $ty:ty),*) ($($ret:ty)?)) => {};
    (@wide_fn [$avx512:ident] [$($m:tt)?] $kernel:ident ($($arg:ident: $ty:ty),*)
        ($($ret:ty)?)) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,avx512vl,avx512dq")]
        fn $avx512(&$($m)? self $(, $arg: $ty)*) $(-> $ret)? {
            self.$kernel($($arg),*)
        }
    };
}
pub(crate) use avx2_dispatched;
