//! URDF loading (feature `std`) with urdf-rs: the chain from a root link to a named tip link,
//! fixed joints folded into their parent bodies.
//!
//! Rules:
//! - supported joint types: revolute, continuous and fixed; any other joint in the file is
//!   an error naming it;
//! - the chain is the path from `root` to `tip`; its number of movable joints must equal N;
//! - every link hanging off a chain link through fixed joints is folded into that body (mass,
//!   centre of mass and inertia combined with the parallel-axis theorem);
//! - what is rigidly attached beyond the tip (fixed joints, e.g. an F/T sensor and a tool) is
//!   folded into the last body as payload by default, as Pinocchio's whole-tree model carries
//!   it: the tip only chooses the frame FK, the Jacobian and IK speak of. The bare chain, without
//!   it, is asked for by name ([`BeyondTip::Excluded`], [`Model::from_urdf_str_with`]);
//! - fixed links become named frames ([`Model::frame`]), e.g. `ft_sensor`, `orthosis`.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::model::{BodyInertia, JointModel, Model};

/// Errors of URDF loading. Each names the joint or link at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read URDF {path}: {reason}")]
    Io {
        /// Path given.
        path: String,
        /// OS message.
        reason: String,
    },
    /// The XML is not a URDF.
    #[error("URDF parse error: {0}")]
    Parse(String),
    /// A joint type other than revolute, continuous or fixed.
    #[error(
        "joint `{joint}` has unsupported type {kind} (supported: revolute, continuous, fixed)"
    )]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A link named by a joint (or as root/tip) does not exist.
    #[error("link `{link}` does not exist")]
    MissingLink {
        /// Link name.
        link: String,
    },
    /// Two links with the same name.
    #[error("link `{link}` is defined twice")]
    DuplicateLink {
        /// Link name.
        link: String,
    },
    /// A link with two parents, or a loop of joints.
    #[error("the kinematic graph has a cycle (or a second parent) at link `{link}`")]
    Cycle {
        /// Link where it was found.
        link: String,
    },
    /// The tip is not below the root.
    #[error("no chain from root `{root}` to tip `{tip}`")]
    NoChain {
        /// Root link.
        root: String,
        /// Tip link.
        tip: String,
    },
    /// The chain's number of movable joints is not N.
    #[error("chain `{root}` → `{tip}` has {got} movable joints, the model expects {expected}")]
    ChainLength {
        /// Root link.
        root: String,
        /// Tip link.
        tip: String,
        /// Movable joints found.
        got: usize,
        /// N.
        expected: usize,
    },
    /// Negative or non-finite mass.
    #[error("link `{link}` has mass {value}: expected a finite value >= 0 kg")]
    BadMass {
        /// Link name.
        link: String,
        /// Mass given.
        value: f64,
    },
    /// An inertia that is not symmetric positive definite (for a link with mass), or not
    /// finite.
    #[error(
        "link `{link}` has an inertia that is not positive definite (eigenvalues {eigenvalues:?})"
    )]
    BadInertia {
        /// Link name.
        link: String,
        /// Its principal moments [kg·m²].
        eigenvalues: [f64; 3],
    },
    /// A zero or non-finite joint axis.
    #[error("joint `{joint}` has a zero or non-finite axis")]
    BadAxis {
        /// Joint name.
        joint: String,
    },
    /// A joint origin or a link's inertial origin with a non-finite xyz [m] or rpy [rad]
    /// (e.g. `1e400`, which parses as infinity).
    #[error("{element} has a non-finite origin (xyz [m] and rpy [rad] must be finite)")]
    BadOrigin {
        /// `joint \`name\`` or `link \`name\` (inertial)`.
        element: String,
    },
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

fn kind_name(k: &urdf_rs::JointType) -> &'static str {
    match k {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

/// Mass properties of one link in its own frame, validated.
fn link_inertia(link: &urdf_rs::Link) -> Result<(f64, Vector3<f64>, Matrix3<f64>), UrdfError> {
    let m = link.inertial.mass.value;
    if !(m.is_finite() && m >= 0.0) {
        return Err(UrdfError::BadMass {
            link: link.name.clone(),
            value: m,
        });
    }
    let i = &link.inertial.inertia;
    #[rustfmt::skip]
    let im = Matrix3::new(
        i.ixx, i.ixy, i.ixz,
        i.ixy, i.iyy, i.iyz,
        i.ixz, i.iyz, i.izz,
    );
    let eig = im.symmetric_eigenvalues();
    let finite = im.iter().all(|v| v.is_finite());
    let all_zero = im.iter().all(|v| *v == 0.0);
    if !finite
        || (m > 0.0 && eig.iter().any(|&e| e <= 0.0))
        || (m == 0.0 && !all_zero && eig.iter().any(|&e| e < 0.0))
    {
        return Err(UrdfError::BadInertia {
            link: link.name.clone(),
            eigenvalues: [eig[0], eig[1], eig[2]],
        });
    }
    let o = pose(&link.inertial.origin);
    let r = o.rotation.to_rotation_matrix();
    Ok((
        m,
        o.translation.vector,
        r.matrix() * im * r.matrix().transpose(),
    ))
}

/// Accumulates mass properties in one body frame.
#[derive(Default)]
struct Accum {
    parts: Vec<(f64, Vector3<f64>, Matrix3<f64>)>,
}

impl Accum {
    fn add(&mut self, body_from_link: &Isometry3<f64>, m: f64, c: Vector3<f64>, i: Matrix3<f64>) {
        let r = body_from_link.rotation.to_rotation_matrix();
        let cb = (body_from_link * Point3::from(c)).coords;
        self.parts
            .push((m, cb, r.matrix() * i * r.matrix().transpose()));
    }

    fn finish(&self) -> BodyInertia {
        let m: f64 = self.parts.iter().map(|p| p.0).sum();
        if m <= 0.0 {
            return BodyInertia {
                mass_kg: 0.0,
                com_m: Vector3::zeros(),
                inertia_com: Matrix3::zeros(),
            };
        }
        let c = self
            .parts
            .iter()
            .fold(Vector3::zeros(), |a, p| a + p.1 * p.0)
            / m;
        let mut i = Matrix3::zeros();
        for (mi, ci, ii) in &self.parts {
            let d = ci - c;
            i += ii + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * *mi;
        }
        BodyInertia {
            mass_kg: m,
            com_m: c,
            inertia_com: i,
        }
    }
}

/// What a model loaded from a URDF carries of the links rigidly attached (fixed joints)
/// beyond its tip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BeyondTip {
    /// Folded into the last body as payload, as Pinocchio's whole-tree model carries them
    /// (the default): gravity and inverse dynamics include the tooling.
    #[default]
    Payload,
    /// Left out: the bare chain `root` → `tip` (the UR5 arm alone, e.g. for a simulation that
    /// models its tooling as bodies of their own).
    Excluded,
}

impl<const N: usize> Model<N> {
    /// Load the chain `root` → `tip` from a URDF file, with what is rigidly attached beyond
    /// the tip as payload ([`BeyondTip::Payload`]).
    ///
    /// # Errors
    /// [`UrdfError`] as described in the module docs.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        root: &str,
        tip: &str,
    ) -> Result<Self, UrdfError> {
        Self::from_urdf_file_with(path, root, tip, BeyondTip::Payload)
    }

    /// [`Model::from_urdf_file`], choosing what it carries beyond the tip.
    ///
    /// # Errors
    /// [`UrdfError`] as described in the module docs.
    pub fn from_urdf_file_with(
        path: impl AsRef<Path>,
        root: &str,
        tip: &str,
        beyond: BeyondTip,
    ) -> Result<Self, UrdfError> {
        let p = path.as_ref();
        let text = std::fs::read_to_string(p).map_err(|e| UrdfError::Io {
            path: p.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str_with(&text, root, tip, beyond)
    }

    /// Load the chain `root` → `tip` from URDF text, with what is rigidly attached beyond the
    /// tip as payload ([`BeyondTip::Payload`]).
    ///
    /// # Errors
    /// [`UrdfError`] as described in the module docs.
    pub fn from_urdf_str(text: &str, root: &str, tip: &str) -> Result<Self, UrdfError> {
        Self::from_urdf_str_with(text, root, tip, BeyondTip::Payload)
    }

    /// [`Model::from_urdf_str`], choosing what it carries beyond the tip.
    ///
    /// # Errors
    /// [`UrdfError`] as described in the module docs.
    #[allow(clippy::too_many_lines)]
    pub fn from_urdf_str_with(
        text: &str,
        root: &str,
        tip: &str,
        beyond: BeyondTip,
    ) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
        let finite =
            |p: &urdf_rs::Pose| p.xyz.0.iter().chain(p.rpy.0.iter()).all(|v| v.is_finite());
        for j in &robot.joints {
            if !finite(&j.origin) {
                return Err(UrdfError::BadOrigin {
                    element: format!("joint `{}`", j.name),
                });
            }
        }
        for l in &robot.links {
            if !finite(&l.inertial.origin) {
                return Err(UrdfError::BadOrigin {
                    element: format!("link `{}` (inertial)", l.name),
                });
            }
        }
        let mut links: HashMap<&str, &urdf_rs::Link> = HashMap::new();
        for l in &robot.links {
            if links.insert(l.name.as_str(), l).is_some() {
                return Err(UrdfError::DuplicateLink {
                    link: l.name.clone(),
                });
            }
        }
        let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            match j.joint_type {
                urdf_rs::JointType::Revolute
                | urdf_rs::JointType::Continuous
                | urdf_rs::JointType::Fixed => {}
                ref k => {
                    return Err(UrdfError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: kind_name(k).to_string(),
                    })
                }
            }
            for l in [&j.parent.link, &j.child.link] {
                if !links.contains_key(l.as_str()) {
                    return Err(UrdfError::MissingLink { link: l.clone() });
                }
            }
            if parent_joint.insert(j.child.link.as_str(), j).is_some() {
                return Err(UrdfError::Cycle {
                    link: j.child.link.clone(),
                });
            }
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        for l in [root, tip] {
            if !links.contains_key(l) {
                return Err(UrdfError::MissingLink {
                    link: l.to_string(),
                });
            }
        }
        // walk up from the tip to the root
        let mut chain: Vec<&urdf_rs::Joint> = Vec::new();
        let mut seen = HashSet::new();
        let mut cur = tip;
        while cur != root {
            if !seen.insert(cur) {
                return Err(UrdfError::Cycle {
                    link: cur.to_string(),
                });
            }
            let Some(j) = parent_joint.get(cur) else {
                return Err(UrdfError::NoChain {
                    root: root.to_string(),
                    tip: tip.to_string(),
                });
            };
            chain.push(j);
            cur = j.parent.link.as_str();
        }
        chain.reverse();
        let movable = chain
            .iter()
            .filter(|j| j.joint_type != urdf_rs::JointType::Fixed)
            .count();
        if movable != N {
            return Err(UrdfError::ChainLength {
                root: root.to_string(),
                tip: tip.to_string(),
                got: movable,
                expected: N,
            });
        }
        let chain_links: HashSet<&str> = chain.iter().map(|j| j.child.link.as_str()).collect();
        // the links beyond the tip: left out of the folding for the bare chain; for the
        // payload, those rigidly attached are folded (the fold follows fixed joints only)
        let mut beyond_tip = HashSet::new();
        let mut payload_links = Vec::new();
        let mut stack = vec![(tip, true)];
        while let Some((l, rigid)) = stack.pop() {
            for j in children.get(l).map_or(&[][..], Vec::as_slice) {
                let c = j.child.link.as_str();
                let rigid = rigid && j.joint_type == urdf_rs::JointType::Fixed;
                if beyond_tip.insert(c) {
                    if rigid {
                        payload_links.push(c.to_string());
                    }
                    stack.push((c, rigid));
                }
            }
        }
        let below_tip = match beyond {
            BeyondTip::Payload => HashSet::new(),
            BeyondTip::Excluded => {
                payload_links.clear();
                beyond_tip
            }
        };

        let mut joints = Vec::with_capacity(N);
        let mut accums: Vec<Accum> = (0..N).map(|_| Accum::default()).collect();
        let mut frames = Vec::new();
        let mut joint_names = Vec::with_capacity(N);
        // current body index (None = base) and transform from that body to the current link
        let mut body: Option<usize> = None;
        let mut body_from_link = Isometry3::identity();
        frames.push((root.to_string(), None, Isometry3::identity()));

        let fold = |accums: &mut Vec<Accum>,
                    frames: &mut Vec<(String, Option<usize>, Isometry3<f64>)>,
                    body: Option<usize>,
                    start: &str,
                    start_tf: Isometry3<f64>,
                    skip: &HashSet<&str>|
         -> Result<(), UrdfError> {
            // fold `start` and its fixed descendants that are not on the chain / below tip
            let mut st = vec![(start.to_string(), start_tf)];
            while let Some((name, tf)) = st.pop() {
                let link = links[name.as_str()];
                let (m, c, i) = link_inertia(link)?;
                if let Some(b) = body {
                    accums[b].add(&tf, m, c, i);
                }
                for j in children.get(name.as_str()).map_or(&[][..], Vec::as_slice) {
                    let child = j.child.link.as_str();
                    if j.joint_type != urdf_rs::JointType::Fixed
                        || chain_links.contains(child)
                        || skip.contains(child)
                    {
                        continue;
                    }
                    let ctf = tf * pose(&j.origin);
                    frames.push((child.to_string(), body, ctf));
                    st.push((child.to_string(), ctf));
                }
            }
            Ok(())
        };

        fold(
            &mut accums,
            &mut frames,
            body,
            root,
            Isometry3::identity(),
            &below_tip,
        )?;
        for j in &chain {
            let origin = pose(&j.origin);
            let child = j.child.link.as_str();
            if j.joint_type == urdf_rs::JointType::Fixed {
                body_from_link *= origin;
                frames.push((child.to_string(), body, body_from_link));
                {
                    // the chain link itself is rigid with the current body
                    let link = links[child];
                    let (m, c, i) = link_inertia(link)?;
                    if let Some(b) = body {
                        if !below_tip.contains(child) {
                            accums[b].add(&body_from_link, m, c, i);
                        }
                    }
                    // and its off-chain fixed children
                    for cj in children.get(child).map_or(&[][..], Vec::as_slice) {
                        let cc = cj.child.link.as_str();
                        if cj.joint_type == urdf_rs::JointType::Fixed
                            && !chain_links.contains(cc)
                            && !below_tip.contains(cc)
                        {
                            let ctf = body_from_link * pose(&cj.origin);
                            frames.push((cc.to_string(), body, ctf));
                            fold(&mut accums, &mut frames, body, cc, ctf, &below_tip)?;
                        }
                    }
                }
                continue;
            }
            let [ax, ay, az] = j.axis.xyz.0;
            let axis = Vector3::new(ax, ay, az);
            if !(axis.iter().all(|v| v.is_finite()) && axis.norm() > 1e-12) {
                return Err(UrdfError::BadAxis {
                    joint: j.name.clone(),
                });
            }
            let (lower, upper) = if j.joint_type == urdf_rs::JointType::Continuous {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (j.limit.lower, j.limit.upper)
            };
            joints.push(JointModel {
                parent_from_joint: body_from_link * origin,
                axis: Unit::new_normalize(axis),
                lower_rad: lower,
                upper_rad: upper,
                velocity_limit_rad_per_s: j.limit.velocity,
                effort_limit_nm: j.limit.effort,
            });
            joint_names.push(j.name.clone());
            let b = joints.len() - 1;
            body = Some(b);
            body_from_link = Isometry3::identity();
            frames.push((child.to_string(), body, body_from_link));
            fold(
                &mut accums,
                &mut frames,
                body,
                child,
                Isometry3::identity(),
                &below_tip,
            )?;
        }
        // the tip frame relative to the last body
        let last_from_tip = body_from_link;
        let bodies: Vec<BodyInertia> = accums.iter().map(Accum::finish).collect();
        let joints: [JointModel; N] = joints.try_into().map_err(|_| UrdfError::ChainLength {
            root: root.to_string(),
            tip: tip.to_string(),
            got: movable,
            expected: N,
        })?;
        let bodies: [BodyInertia; N] = bodies.try_into().map_err(|_| UrdfError::ChainLength {
            root: root.to_string(),
            tip: tip.to_string(),
            got: movable,
            expected: N,
        })?;
        // dedupe frames by name, keep the first
        let mut seen_f = HashSet::new();
        frames.retain(|(n, _, _)| seen_f.insert(n.clone()));
        let mut model =
            Self::new(joints, bodies, last_from_tip).map_err(|_| UrdfError::BadMass {
                link: "(folded body)".into(),
                value: f64::NAN,
            })?;
        model.joint_names = joint_names;
        model.frames = frames;
        model.payload_links = payload_links;
        Ok(model)
    }

    /// A named frame: the body it is fixed to (`None`: the base) and its pose in that body.
    #[must_use]
    pub fn frame(&self, name: &str) -> Option<(Option<usize>, Isometry3<f64>)> {
        self.frames
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, b, t)| (*b, *t))
    }
}
