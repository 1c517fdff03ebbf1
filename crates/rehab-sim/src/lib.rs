//! `rehab-sim`: the UR5 in Rapier with a patient, sampled sessions, MCAP logs, reports and
//! the headless `rehab-sim` binary.
//!
//! - [`world`]: the Rapier multibody UR5 with the compliant orthosis;
//! - [`plot`]: stability charts drawn as PNG in the style of Kovács & Stépán Fig. 7;
//! - [`report`]: JSON reports of the analysis for the command line.

pub mod plot;
pub mod report;
pub mod world;
