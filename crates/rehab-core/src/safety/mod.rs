//! Safety: the supervisor that always gets the last word between a controller and the robot
//! ([`supervisor`]), and singularity-robust control after Sharifi et al. ([`singularity`]).

pub mod singularity;
pub mod supervisor;
