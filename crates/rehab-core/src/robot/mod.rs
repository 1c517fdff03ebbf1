//! Robot models: a Model/Data split for N-joint serial arms, the UR5's own geometry
//! (singularities, analytic inverse kinematics) and URDF loading (feature `std`).

pub mod model;
pub mod spatial;
pub mod ur5;
#[cfg(feature = "std")]
pub mod urdf;

pub use model::{BodyInertia, Data, JointModel, Model};
#[cfg(feature = "std")]
pub use urdf::BeyondTip;
