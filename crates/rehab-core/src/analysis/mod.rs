//! Stability analysis of sampled force loops (feature `std`).
//!
//! - [`teaching_in`]: the closed form of Kovács & Stépán (eqs. (7), (17), (22)–(41));
//! - [`sampled`]: exact discrete maps of any linear plant, ZOH and d samples of delay;
//! - [`plants`]: ready-made plants (teaching-in with sensor, 3-DOF chain, mass–spring–damper);
//! - [`sim`]: exact piecewise-analytic simulation that confirms the analysis;
//! - [`chart`]: stability charts with labelled boundaries and spectral-radius contours;
//! - [`robust`] (feature `robust`): common quadratic Lyapunov certificates by SDP (clarabel).

pub mod chart;
pub mod plants;
#[cfg(feature = "robust")]
pub mod robust;
pub mod sampled;
pub mod sim;
pub mod table;
pub mod teaching_in;

pub use teaching_in::{Bifurcation, TeachingIn};
