//! The crate's integration tests, one binary (each test binary is linked and
//! LTO-optimised on its own in release, so one binary keeps `cargo test --release`
//! quick to build).

// The f8-protocol binary is built only with the cli feature.
#[cfg(feature = "cli")]
mod cli;
mod dynamics;
mod env;
mod lqr;
mod protocol;
mod region;
mod robust;
mod spec;
mod step;
