//! The session kinds: each is a law, a load and a builder for the one loop
//! ([`crate::engine`]). None has a loop of its own, and none imports the module that
//! dispatches to them ([`crate::session`]).
//!
//! - [`circle`]: the thesis's therapy circle (ThesisHybrid, Blokkum ch. 5–6);
//! - [`teaching`]: Kovács & Stépán's teaching-in (eq. 3), with the stability guard;
//! - [`flexion`]: Moughamir et al.'s sagittal flexion (eq. 7 inside inverse dynamics);
//! - [`replay`]: teaching-in, then the taught path replayed (two phases);
//! - [`singular_pass`]: a pass through a singularity under Sharifi et al.'s law;
//! - [`plant`]: what they share: the world, the clock, the sensor, the servo, the limits.

pub mod circle;
pub mod flexion;
pub mod plant;
pub mod replay;
pub mod singular_pass;
pub mod teaching;
