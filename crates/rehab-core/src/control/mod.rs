//! Sampled controllers. Every law has one shape (`shared/STYLE.md`, "configure, then step"):
//! `new(config) -> Result<Self, RehabError>` validates and allocates; `step(&mut self, …)`
//! never allocates, never blocks and never fails. A fault is a [`Status`] in the output: a
//! non-finite measurement never becomes a non-finite command, the controller holds its last
//! safe output and flags [`Status::NonFiniteInput`].
//!
//! Clock conventions are those of the analysis ([`crate::analysis::sampled`]): the
//! measurement is sampled at t_k, the command is computed at once and held by a ZOH; a
//! controller with `delay_samples = d` releases c_{k−d}, so the loop that runs is the loop
//! the charts analyse.

pub mod assist;
pub mod blocks;
pub mod clock;
pub mod force;
pub mod guard;
pub mod hybrid;
pub mod impedance;
pub mod inverse_dynamics;
pub mod score;
pub mod servo;
pub mod settings;
#[cfg(feature = "std")]
pub mod teach;

/// Health of a controller output (a `Copy` value, never an `Err`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Status {
    /// Normal operation.
    #[default]
    Ok,
    /// An input was NaN or infinite: the last safe output is held.
    NonFiniteInput,
    /// The output hit a configured limit (clamped).
    Saturated,
    /// A singular configuration: a damped or joint-level fallback is in use.
    Singular,
    /// A fixed-capacity buffer is full (e.g. the teaching-in recorder).
    BufferFull,
}

/// True when every entry is finite.
#[inline]
#[must_use]
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}
