//! `rehab-core`: the sampled force and position controllers of robot-assisted upper-limb
//! rehabilitation, and the exact stability analysis of the loops they close.
//!
//! The crate is split along what a real-time loop may touch:
//! - the controllers and robot dynamics are allocation-free and build `#![no_std]`
//!   (`cargo build -p rehab-core --no-default-features`);
//! - [`analysis`] (feature `std`, on by default) builds exact discrete maps of sampled loops,
//!   their multipliers, stability charts and (feature `robust`) Lyapunov certificates.
//!
//! Sources are cited on every item, e.g. "Kovács & Stépán eq. (17)"; see
//! `shared/reference/README.md` of the project for what each seed contributes.
#![cfg_attr(not(feature = "std"), no_std)]
#![allow(confusable_idents, mixed_script_confusables)]

#[cfg(feature = "std")]
pub mod analysis;

/// Sampled controllers: allocation-free, `no_std`, one `new`/`step` shape.
pub mod control;

/// Safety supervisor and singularity-robust control.
pub mod safety;

/// Robot models: kinematics and allocation-free dynamics of serial arms (UR5 and others).
pub mod robot;

/// Errors of `rehab-core`.
pub mod error;

pub use error::RehabError;

/// serde forms of the configurations (rows of a rotation, `kind`-first tagged tables).
#[cfg(feature = "serde")]
pub mod serde_repr;
