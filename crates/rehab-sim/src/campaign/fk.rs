//! The checker's own forward kinematics, read from the URDF a log carries
//! (`/robot_description`). It shares no code with the supervisor or with rehab-core's
//! `robot` module (`tests/module_graph.rs` checks the imports): the chain is walked from the
//! URDF's joints with `urdf-rs`, and every joint is its `<origin>` (xyz, then the fixed-axis
//! roll–pitch–yaw of the URDF specification, R = Rz(yaw)·Ry(pitch)·Rx(roll)) followed by a
//! rotation about its `<axis>` by the joint angle.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// One joint of the chain, as the URDF gives it.
#[derive(Debug, Clone)]
struct ChainJoint {
    /// The joint's name.
    name: String,
    /// parent link → joint frame at q = 0.
    origin: Isometry3<f64>,
    /// Rotation axis in the joint frame (None: a fixed joint).
    axis: Option<Unit<Vector3<f64>>>,
}

/// The kinematic chain from one link down to another.
#[derive(Debug, Clone)]
pub struct Chain {
    joints: Vec<ChainJoint>,
    /// The revolute joints' names, in chain order.
    pub joint_names: Vec<String>,
    /// Their URDF velocity limits [rad/s].
    pub velocity_limits: Vec<f64>,
}

/// A chain that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChainError {
    /// The URDF text does not parse.
    #[error("the log's URDF does not parse: {0}")]
    Parse(String),
    /// No path of joints from `base` to `tip`.
    #[error("the log's URDF has no chain from `{base}` to `{tip}`")]
    NoChain {
        /// The root link.
        base: String,
        /// The tip link.
        tip: String,
    },
    /// A joint that is neither revolute, continuous nor fixed.
    #[error("joint `{0}` of the chain is not revolute, continuous or fixed")]
    JointType(String),
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    // URDF: fixed-axis roll about x, then pitch about y, then yaw about z
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), ya)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pi)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
    Isometry3::from_parts(Translation3::new(x, y, z), rot)
}

impl Chain {
    /// The chain `base` → `tip` of the URDF `text`.
    ///
    /// # Errors
    /// A URDF that does not parse, no such chain, or a prismatic or floating joint on it.
    pub fn from_urdf(text: &str, base: &str, tip: &str) -> Result<Self, ChainError> {
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| ChainError::Parse(e.to_string()))?;
        // walk up from the tip through each link's parent joint
        let mut rev = Vec::new();
        let mut link = tip.to_string();
        while link != base {
            let Some(j) = robot.joints.iter().find(|j| j.child.link == link) else {
                return Err(ChainError::NoChain {
                    base: base.to_string(),
                    tip: tip.to_string(),
                });
            };
            rev.push(j);
            link.clone_from(&j.parent.link);
        }
        rev.reverse();
        let mut joints = Vec::new();
        let (mut joint_names, mut velocity_limits) = (Vec::new(), Vec::new());
        for j in rev {
            let axis = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let [x, y, z] = j.axis.xyz.0;
                    joint_names.push(j.name.clone());
                    velocity_limits.push(j.limit.velocity);
                    Some(Unit::new_normalize(Vector3::new(x, y, z)))
                }
                urdf_rs::JointType::Fixed => None,
                _ => return Err(ChainError::JointType(j.name.clone())),
            };
            joints.push(ChainJoint {
                name: j.name.clone(),
                origin: pose(&j.origin),
                axis,
            });
        }
        Ok(Self {
            joints,
            joint_names,
            velocity_limits,
        })
    }

    /// The number of revolute joints.
    #[must_use]
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// base → tip at the joint angles `q` [rad] (in the order of [`Chain::joint_names`];
    /// missing angles count as 0).
    #[must_use]
    pub fn pose(&self, q: &[f64]) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        let mut i = 0;
        for j in &self.joints {
            t *= j.origin;
            if let Some(a) = j.axis {
                let qi = q.get(i).copied().unwrap_or(0.0);
                t *= UnitQuaternion::from_axis_angle(&a, qi);
                i += 1;
            }
        }
        t
    }

    /// The names of every joint on the chain, fixed ones included.
    #[must_use]
    pub fn all_joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const URDF: &str = include_str!("../../../../urdf/ur5.urdf");

    #[test]
    fn the_ur5_at_zero_is_stretched_along_minus_x() {
        let c = Chain::from_urdf(URDF, "base_link", "tool0").unwrap();
        assert_eq!(c.dof(), 6);
        // UR5 DH: d1 = 0.089159, a2 = -0.425, a3 = -0.39225, d4 = 0.10915, d5 = 0.09465,
        // d6 = 0.0823; at q = 0 the flange is at (a2 + a3, -(d4 + d6), d1 - d5)
        let p = c.pose(&[0.0; 6]).translation.vector;
        let want = Vector3::new(-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465);
        assert!((p - want).norm() < 1e-9, "{p} vs {want}");
        assert!(c
            .velocity_limits
            .iter()
            .all(|v| (v - std::f64::consts::PI).abs() < 1e-9));
    }

    #[test]
    fn a_missing_tip_is_an_error() {
        assert!(matches!(
            Chain::from_urdf(URDF, "base_link", "nowhere"),
            Err(ChainError::NoChain { .. })
        ));
        assert!(matches!(
            Chain::from_urdf("<robot", "base_link", "tool0"),
            Err(ChainError::Parse(_))
        ));
    }
}
