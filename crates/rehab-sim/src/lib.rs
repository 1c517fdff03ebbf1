//! `rehab-sim`: simulation, reports and the headless `rehab-sim` binary.
//!
//! - [`plot`]: stability charts drawn as PNG in the style of Kovács & Stépán Fig. 7;
//! - [`report`]: JSON reports of the analysis for the command line.

pub mod plot;
pub mod report;
