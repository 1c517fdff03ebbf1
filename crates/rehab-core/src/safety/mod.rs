//! Safety: the supervisor that always gets the last word between a controller and the robot
//! ([`supervisor`]), the limiter that scales a command before it gets there ([`limiter`]), and
//! singularity-robust control after Sharifi et al. ([`singularity`]).

pub mod limiter;
pub mod singularity;
pub mod supervisor;
