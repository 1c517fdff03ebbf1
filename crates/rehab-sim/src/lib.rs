//! `rehab-sim`: the UR5 in Rapier with a patient, sampled sessions, MCAP logs, reports and
//! the headless `rehab-sim` binary.
//!
//! - [`world`]: the Rapier multibody UR5 with the compliant orthosis;
//! - [`patient`]: force-profile patients;
//! - [`human_arm`]: the articulated human arm tied to the handle by a cuff;
//! - [`scenario`]: TOML scenarios, validated;
//! - [`sensor`]: the F/T sensor model (bias, noise, saturation, ZOH, dropouts);
//! - [`flexion`] and [`replay`]: Moughamir's flexion, and teaching-in then replay;
//! - [`session`]: the sampled session loop (physics at dt, controller at τ with ZOH and delay);
//! - [`log`] and [`cdr`]: MCAP logs with the ROS 2 profile;
//! - [`plot`]: stability charts drawn as PNG in the style of Kovács & Stépán Fig. 7;
//! - [`report`]: JSON reports of the analysis for the command line.

pub mod cdr;
pub mod flexion;
pub mod human_arm;
pub mod log;
pub mod patient;
pub mod plot;
pub mod replay;
pub mod report;
pub mod scenario;
pub mod sensor;
pub mod session;
pub mod singular_pass;
pub mod sweep;
pub mod teaching;
pub mod world;
