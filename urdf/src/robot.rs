//! Loading and checking a URDF; the joint table; forward kinematics.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// What is wrong with a URDF, naming the element.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// Not readable.
    #[error("cannot read {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a URDF urdf-rs can parse (unknown joint types land here too).
    #[error("not a valid URDF: {0}")]
    Parse(String),
    /// A joint type this crate does not handle.
    #[error("joint {joint}: unknown or unsupported joint type {kind}")]
    UnknownJointType {
        /// Joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A revolute or prismatic joint without usable limits.
    #[error(
        "joint {joint}: {problem} (a revolute/prismatic joint needs <limit lower=.. upper=.. velocity=..>)"
    )]
    Limits {
        /// Joint.
        joint: String,
        /// What is wrong.
        problem: String,
    },
    /// A NaN or infinite number.
    #[error("{element}: {field} is not a finite number")]
    NonFinite {
        /// Element (joint or link) name.
        element: String,
        /// Which attribute.
        field: &'static str,
    },
    /// A joint that references a link the file does not define.
    #[error("joint {joint}: {role} link {link} does not exist")]
    MissingLink {
        /// Joint.
        joint: String,
        /// parent or child.
        role: &'static str,
        /// Link name.
        link: String,
    },
    /// Not a tree: a link with two parent joints (a loop), or more than one root, or none.
    #[error("not a tree: {0}")]
    NotATree(String),
    /// A link asked for that is not in the model.
    #[error("no link named {0}")]
    NoSuchLink(String),
    /// Wrong number of joint values.
    #[error("{expected} joint values needed along the chain to {link}, {got} given")]
    JointCount {
        /// Link.
        link: String,
        /// Needed.
        expected: usize,
        /// Given.
        got: usize,
    },
}

/// Joint types.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation with limits.
    Revolute,
    /// Rotation without limits.
    Continuous,
    /// Translation with limits.
    Prismatic,
    /// No motion.
    Fixed,
}

/// Position and speed limits of one joint (rad, rad/s; m, m/s for prismatic).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Lower position limit.
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Maximum speed.
    pub velocity: f64,
    /// Maximum effort.
    pub effort: f64,
}

/// One row of the joint table.
#[derive(Clone, Debug, PartialEq)]
pub struct JointInfo {
    /// Name.
    pub name: String,
    /// Type.
    pub kind: JointKind,
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
    /// Origin translation in the parent frame.
    pub xyz: [f64; 3],
    /// Origin roll, pitch, yaw.
    pub rpy: [f64; 3],
    /// Axis (unit) in the joint frame.
    pub axis: [f64; 3],
    /// Limits (revolute, prismatic; velocity-only for continuous).
    pub limits: Option<Limits>,
}

impl JointInfo {
    /// The fixed transform from the parent link to the joint frame (origin xyz, rpy).
    fn origin(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]),
        )
    }
}

/// One joint of a [`Chain`], its fixed part computed once.
#[derive(Clone, Debug, PartialEq)]
struct Step {
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    kind: JointKind,
}

impl Step {
    fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, q),
            ),
            JointKind::Prismatic => Isometry3::from_parts(
                Translation3::from(self.axis.into_inner() * q),
                UnitQuaternion::identity(),
            ),
            JointKind::Fixed => Isometry3::identity(),
        }
    }
}

/// One joint of a chain posed at some joint values ([`Chain::frames`]), in the root frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The joint's frame (its parent link's pose times the joint's origin), before its motion.
    pub joint: Isometry3<f64>,
    /// The joint's axis (unit), in the root frame.
    pub axis: Vector3<f64>,
    /// The joint's child link's pose (the joint's frame after its motion).
    pub link: Isometry3<f64>,
    /// The joint's type.
    pub kind: JointKind,
}

impl Frame {
    /// The velocity of a point at `p` (root frame, m) per unit of this joint's speed: its axis
    /// crossed with the arm from the joint to `p` for a revolute joint, its axis for a prismatic
    /// one, nothing for a fixed one.
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        match self.kind {
            JointKind::Revolute | JointKind::Continuous => {
                self.axis.cross(&(p - self.joint.translation.vector))
            }
            JointKind::Prismatic => self.axis,
            JointKind::Fixed => Vector3::zeros(),
        }
    }
}

/// The joints from the root to one link with their origins computed once: forward kinematics
/// that looks nothing up and allocates nothing (the experiments evaluate it every 1 ms cycle).
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    link: String,
    steps: Vec<Step>,
    actuated: usize,
}

impl Chain {
    /// How many joint values the chain takes (its non-fixed joints).
    pub fn actuated(&self) -> usize {
        self.actuated
    }

    fn check(&self, q: &[f64]) -> Result<(), UrdfError> {
        if q.len() == self.actuated {
            Ok(())
        } else {
            Err(UrdfError::JointCount {
                link: self.link.clone(),
                expected: self.actuated,
                got: q.len(),
            })
        }
    }

    /// Pose of the link in the root frame, one value per actuated joint.
    pub fn pose(&self, q: &[f64]) -> Result<Isometry3<f64>, UrdfError> {
        self.check(q)?;
        let mut qi = q.iter();
        Ok(self.steps.iter().fold(Isometry3::identity(), |t, s| {
            let v = match s.kind {
                JointKind::Fixed => 0.0,
                _ => qi.next().copied().unwrap_or(0.0),
            };
            t * s.origin * s.motion(v)
        }))
    }

    /// How many joints (fixed ones too) the chain has from the root to its link.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether the chain has no joints (its link is the root).
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Whether `other` begins with this chain's joints: this chain's link is on the way to
    /// `other`'s, and [`Chain::frames`] along `other` give its pose at index `self.len()`.
    pub fn is_prefix_of(&self, other: &Chain) -> bool {
        other.steps.starts_with(&self.steps)
    }

    /// Forward kinematics in one pass with every frame on the way: `out` is cleared and gets one
    /// [`Frame`] per joint, in root-to-link order. The link of a chain that is a prefix of this one
    /// ([`Chain::is_prefix_of`]) of `n` joints is at `out[n - 1].link` (at the root for `n` = 0), so
    /// one pass poses every link of a serial arm.
    pub fn frames(&self, q: &[f64], out: &mut Vec<Frame>) -> Result<(), UrdfError> {
        self.check(q)?;
        out.clear();
        let mut qi = q.iter();
        let mut t = Isometry3::identity();
        for s in &self.steps {
            let joint = t * s.origin;
            let v = match s.kind {
                JointKind::Fixed => 0.0,
                _ => qi.next().copied().unwrap_or(0.0),
            };
            t = joint * s.motion(v);
            out.push(Frame {
                axis: joint.rotation * s.axis.into_inner(),
                joint,
                link: t,
                kind: s.kind,
            });
        }
        Ok(())
    }

    /// The link's origin and its position Jacobian (one column per actuated joint) in one pass: a
    /// revolute joint's column is its axis crossed with the arm from it to the link, a prismatic
    /// one's is its axis.
    pub fn position_jacobian<const N: usize>(
        &self,
        q: &[f64; N],
    ) -> Result<(Vector3<f64>, [Vector3<f64>; N]), UrdfError> {
        self.point_jacobian(q, &Vector3::zeros())
    }

    /// [`Chain::position_jacobian`] of a point fixed in the link's frame at `local` (m): a tool's
    /// point on the flange.
    pub fn point_jacobian<const N: usize>(
        &self,
        q: &[f64; N],
        local: &Vector3<f64>,
    ) -> Result<(Vector3<f64>, [Vector3<f64>; N]), UrdfError> {
        self.check(q)?;
        let mut columns = [Vector3::zeros(); N];
        // each actuated joint's origin in the root frame (None for a prismatic one), kept until
        // the end is known
        let mut arms = [None; N];
        let mut t = Isometry3::identity();
        let mut k = 0;
        for s in &self.steps {
            t *= s.origin;
            if s.kind != JointKind::Fixed {
                columns[k] = t.rotation * s.axis.into_inner();
                arms[k] = (s.kind != JointKind::Prismatic).then_some(t.translation.vector);
                t *= s.motion(q[k]);
                k += 1;
            }
        }
        let end = t.translation.vector + t.rotation * local;
        for (c, at) in columns.iter_mut().zip(&arms) {
            if let Some(o) = at {
                *c = c.cross(&(end - o));
            }
        }
        Ok((end, columns))
    }
}

/// A checked URDF: a tree of links and joints.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Robot name.
    pub name: String,
    /// The root link.
    pub root: String,
    joints: Vec<JointInfo>,
    links: BTreeSet<String>,
    /// The chain to `flange`, if the model has one.
    flange: Option<Chain>,
}

fn finite3(element: &str, field: &'static str, v: &[f64; 3]) -> Result<(), UrdfError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(UrdfError::NonFinite {
            element: element.to_string(),
            field,
        })
    }
}

impl RobotModel {
    /// The committed Comau Smart5 SiX model (parsed once per process, then copied).
    pub fn smart5() -> Self {
        static MODEL: std::sync::OnceLock<RobotModel> = std::sync::OnceLock::new();
        MODEL
            .get_or_init(|| {
                // The committed file is checked by this crate's tests; failing here would be a
                // build defect.
                #[allow(clippy::expect_used)]
                Self::from_urdf_str(crate::SMART5_URDF)
                    .expect("the committed Smart5 URDF is valid (tested)")
            })
            .clone()
    }

    /// Load and check a URDF file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, UrdfError> {
        let p = path.as_ref();
        let text = std::fs::read_to_string(p).map_err(|source| UrdfError::Io {
            path: p.display().to_string(),
            source,
        })?;
        Self::from_urdf_str(&text)
    }

    /// Load and check URDF text.
    pub fn from_urdf_str(text: &str) -> Result<Self, UrdfError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
        Self::try_from(&robot)
    }

    /// Every joint, parents before children.
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    /// The actuated (non-fixed) joints, parents first.
    pub fn actuated(&self) -> impl Iterator<Item = &JointInfo> {
        self.joints.iter().filter(|j| j.kind != JointKind::Fixed)
    }

    /// A joint by name.
    pub fn joint(&self, name: &str) -> Option<&JointInfo> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// The joints from the root to `link`, root first.
    pub fn chain_to(&self, link: &str) -> Result<Vec<&JointInfo>, UrdfError> {
        if !self.links.contains(link) {
            return Err(UrdfError::NoSuchLink(link.to_string()));
        }
        let mut chain = Vec::new();
        let mut at = link;
        while let Some(j) = self.joints.iter().find(|j| j.child == at) {
            chain.push(j);
            at = &j.parent;
        }
        chain.reverse();
        Ok(chain)
    }

    /// The chain from the root to `link`, its fixed transforms computed once.
    pub fn chain(&self, link: &str) -> Result<Chain, UrdfError> {
        let joints = self.chain_to(link)?;
        Ok(Chain {
            link: link.to_string(),
            actuated: joints.iter().filter(|j| j.kind != JointKind::Fixed).count(),
            steps: joints
                .iter()
                .map(|j| Step {
                    origin: j.origin(),
                    axis: Unit::new_normalize(Vector3::from(j.axis)),
                    kind: j.kind,
                })
                .collect(),
        })
    }

    /// Pose of `link` in the root frame, given one value per actuated joint on the chain to it.
    pub fn link_pose(&self, link: &str, q: &[f64]) -> Result<Isometry3<f64>, UrdfError> {
        self.chain(link)?.pose(q)
    }

    /// The chain to the flange (built once with the model).
    pub fn flange_chain(&self) -> Result<&Chain, UrdfError> {
        self.flange
            .as_ref()
            .ok_or_else(|| UrdfError::NoSuchLink("flange".to_string()))
    }

    /// Flange pose for the six joint angles (rad) of the Smart5 chain.
    pub fn flange(&self, q: &[f64; 6]) -> Result<Isometry3<f64>, UrdfError> {
        self.flange_chain()?.pose(q)
    }

    /// Axes 1-3 that put the flange at `target` (m), axes 4-6 held at `start`'s: damped
    /// Gauss-Newton from `start` (steps of at most 0.2 rad, no joint limits). None when it does not
    /// get within 0.1 mm in 100 steps.
    pub fn flange_ik(&self, target: &Vector3<f64>, start: [f64; 6]) -> Option<[f64; 6]> {
        self.point_ik(target, &Vector3::zeros(), start)
    }

    /// [`RobotModel::flange_ik`] for a point fixed in the flange's frame at `local` (m): a tool's.
    pub fn point_ik(
        &self,
        target: &Vector3<f64>,
        local: &Vector3<f64>,
        start: [f64; 6],
    ) -> Option<[f64; 6]> {
        let chain = self.flange.as_ref()?;
        let mut q = start;
        for _ in 0..100 {
            let (at, c) = chain.point_jacobian::<6>(&q, local).ok()?;
            let e = target - at;
            if e.norm() < 1e-8 {
                break;
            }
            let j = nalgebra::Matrix3::from_columns(&[c[0], c[1], c[2]]);
            let jt = j.transpose();
            let step = (jt * j + nalgebra::Matrix3::identity() * 1e-6).try_inverse()? * jt * e;
            (0..3).for_each(|k| q[k] += step[k].clamp(-0.2, 0.2));
        }
        let (at, _) = chain.point_jacobian::<6>(&q, local).ok()?;
        ((target - at).norm() < 1e-4).then_some(q)
    }

    /// Wrist centre (axes 4-6 meet) position for the six joint angles.
    pub fn wrist_centre(&self, q: &[f64; 6]) -> Result<Vector3<f64>, UrdfError> {
        Ok(self.link_pose("link_5", &q[..5])?.translation.vector)
    }

    /// Limits of the actuated joints, in order.
    pub fn limits(&self) -> Vec<(String, Limits)> {
        self.actuated()
            .filter_map(|j| j.limits.map(|l| (j.name.clone(), l)))
            .collect()
    }
}

impl TryFrom<&urdf_rs::Robot> for RobotModel {
    type Error = UrdfError;

    fn try_from(robot: &urdf_rs::Robot) -> Result<Self, UrdfError> {
        let links: BTreeSet<String> = robot.links.iter().map(|l| l.name.clone()).collect();
        for l in &robot.links {
            let i = &l.inertial;
            let vals = [
                i.mass.value,
                i.inertia.ixx,
                i.inertia.iyy,
                i.inertia.izz,
                i.inertia.ixy,
                i.inertia.ixz,
                i.inertia.iyz,
            ];
            if !vals.iter().all(|x| x.is_finite()) {
                return Err(UrdfError::NonFinite {
                    element: format!("link {}", l.name),
                    field: "inertial",
                });
            }
            finite3(
                &format!("link {}", l.name),
                "inertial origin",
                &i.origin.xyz.0,
            )?;
        }
        let mut joints = Vec::new();
        let mut parent_of: BTreeMap<String, String> = BTreeMap::new();
        for j in &robot.joints {
            let name = j.name.clone();
            let el = format!("joint {name}");
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(UrdfError::UnknownJointType {
                        joint: name,
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !links.contains(link) {
                    return Err(UrdfError::MissingLink {
                        joint: name.clone(),
                        role,
                        link: link.clone(),
                    });
                }
            }
            finite3(&el, "origin xyz", &j.origin.xyz.0)?;
            finite3(&el, "origin rpy", &j.origin.rpy.0)?;
            finite3(&el, "axis", &j.axis.xyz.0)?;
            let l = &j.limit;
            for (field, x) in [
                ("limit lower", l.lower),
                ("limit upper", l.upper),
                ("limit velocity", l.velocity),
                ("limit effort", l.effort),
            ] {
                if !x.is_finite() {
                    return Err(UrdfError::NonFinite { element: el, field });
                }
            }
            let limits = match kind {
                JointKind::Revolute | JointKind::Prismatic => {
                    let problem = if l.lower == 0.0 && l.upper == 0.0 && l.velocity == 0.0 {
                        Some("missing <limit>".to_string())
                    } else if l.lower >= l.upper {
                        Some(format!("lower {} is not below upper {}", l.lower, l.upper))
                    } else if l.velocity <= 0.0 {
                        Some(format!("velocity {} is not positive", l.velocity))
                    } else {
                        None
                    };
                    if let Some(problem) = problem {
                        return Err(UrdfError::Limits {
                            joint: name,
                            problem,
                        });
                    }
                    Some(Limits {
                        lower: l.lower,
                        upper: l.upper,
                        velocity: l.velocity,
                        effort: l.effort,
                    })
                }
                JointKind::Continuous => Some(Limits {
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                    velocity: l.velocity,
                    effort: l.effort,
                }),
                JointKind::Fixed => None,
            };
            let axis = j.axis.xyz.0;
            if kind != JointKind::Fixed && axis.iter().map(|a| a * a).sum::<f64>() < 1e-12 {
                return Err(UrdfError::Limits {
                    joint: name,
                    problem: "axis is zero".into(),
                });
            }
            if let Some(prev) = parent_of.insert(j.child.link.clone(), name.clone()) {
                return Err(UrdfError::NotATree(format!(
                    "link {} is the child of both joint {prev} and joint {name} (a loop)",
                    j.child.link
                )));
            }
            joints.push(JointInfo {
                name,
                kind,
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                xyz: j.origin.xyz.0,
                rpy: j.origin.rpy.0,
                axis,
                limits,
            });
        }
        let roots: Vec<&String> = links
            .iter()
            .filter(|l| !parent_of.contains_key(*l))
            .collect();
        let root = match roots.as_slice() {
            [r] => (*r).clone(),
            [] => {
                return Err(UrdfError::NotATree(
                    "every link has a parent: the joints form a loop".into(),
                ));
            }
            many => {
                return Err(UrdfError::NotATree(format!(
                    "{} roots ({}): links not connected by joints",
                    many.len(),
                    many.iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
        };
        // order parents before children, and catch cycles unreachable from the root
        let mut ordered = Vec::with_capacity(joints.len());
        let mut frontier = vec![root.clone()];
        while let Some(link) = frontier.pop() {
            for j in joints.iter().filter(|j| j.parent == link) {
                frontier.push(j.child.clone());
                ordered.push(j.clone());
            }
        }
        if ordered.len() != joints.len() {
            return Err(UrdfError::NotATree(
                "some joints are not reachable from the root: a loop".into(),
            ));
        }
        let mut model = Self {
            name: robot.name.clone(),
            root,
            joints: ordered,
            links,
            flange: None,
        };
        model.flange = model.chain("flange").ok();
        Ok(model)
    }
}
