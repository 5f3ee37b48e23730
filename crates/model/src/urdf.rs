//! URDF → [`RobotModel`]: the chain from a base link to an end-effector link, every link rigidly
//! attached to it as a frame, and the URDF's primitive collision elements.
//!
//! Parsing is done by the `urdf-rs` crate; this module checks the document's structure (every
//! link once, every joint's links present, no loops, a chain from base to tip) and its numbers
//! (finite origins and axes, `lower ≤ upper`, positive velocity limits), naming the element at
//! fault.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::description::{CollisionShape, Frame, Joint, JointKind, JointLimits, RobotModel, Shape};
use crate::{MAX_DOF, ModelError};

/// Which part of a URDF to take as the arm.
#[derive(Debug, Clone, Default)]
pub struct ChainSpec {
    /// The base link (world frame); the URDF's root link when `None`.
    pub base_link: Option<String>,
    /// The end-effector link; the chain runs from the base to it. When `None`, the URDF must
    /// have exactly one leaf link below the base.
    pub ee_link: Option<String>,
}

/// A parsed URDF, checked for structure, from which chains can be taken.
pub(crate) struct UrdfTree {
    robot: urdf_rs::Robot,
    /// Joint index by child link name.
    parent_joint: HashMap<String, usize>,
    links: HashMap<String, usize>,
}

fn finite3(element: &str, field: &'static str, v: &[f64; 3]) -> Result<(), ModelError> {
    for &x in v {
        if !x.is_finite() {
            return Err(ModelError::NotFinite { element: element.to_string(), field, value: x });
        }
    }
    Ok(())
}

/// A URDF `<origin xyz rpy>` as an isometry (rpy = fixed-axis roll about x, pitch about y, yaw
/// about z: R = Rz(yaw) Ry(pitch) Rx(roll)).
pub(crate) fn pose_to_isometry(
    element: &str,
    xyz: &[f64; 3],
    rpy: &[f64; 3],
) -> Result<Isometry3<f64>, ModelError> {
    finite3(element, "origin xyz", xyz)?;
    finite3(element, "origin rpy", rpy)?;
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    ))
}

/// Refuses XML namespaces other than the root element's (declarations aside): a URDF needs
/// none, and urdf-rs, which
/// re-serialises the document before reading it, panics on a name in a namespace without a
/// bound prefix (e.g. an attribute `:velocity` under a default `xmlns`; found by the
/// `robot_description` fuzz target, docs/validation.md).
fn check_namespaces(text: &str) -> Result<(), ModelError> {
    let root: xml::Element = text.parse().map_err(|e| ModelError::UrdfSyntax(format!("{e:?}")))?;
    fn walk(e: &xml::Element, ns: &Option<String>) -> Result<(), ModelError> {
        let foreign = |what: &str, name: &str| {
            Err(ModelError::UrdfSyntax(format!(
                "{what} `{name}` is in an XML namespace; a URDF uses none"
            )))
        };
        if e.ns != *ns {
            return foreign("element", &e.name);
        }
        // Namespace declarations (`xmlns:xacro=…`, as xacro-generated files carry) and `xml:`
        // attributes are in the two namespaces the parser binds itself.
        let bound = ["http://www.w3.org/2000/xmlns/", "http://www.w3.org/XML/1998/namespace"];
        let unbound = |a: &Option<String>| a.as_deref().is_some_and(|a| !bound.contains(&a));
        if let Some(((name, _), _)) = e.attributes.iter().find(|((_, a), _)| unbound(a)) {
            return foreign("attribute", name);
        }
        e.children.iter().try_for_each(|c| match c {
            xml::Xml::ElementNode(child) => walk(child, ns),
            _ => Ok(()),
        })
    }
    walk(&root, &root.ns)
}

impl UrdfTree {
    pub(crate) fn parse(text: &str) -> Result<Self, ModelError> {
        check_namespaces(text)?;
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| ModelError::UrdfSyntax(e.to_string()))?;
        let mut links = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if links.insert(l.name.clone(), i).is_some() {
                return Err(ModelError::DuplicateName { kind: "link", name: l.name.clone() });
            }
        }
        let mut joint_names = HashMap::new();
        let mut parent_joint: HashMap<String, usize> = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.clone(), i).is_some() {
                return Err(ModelError::DuplicateName { kind: "joint", name: j.name.clone() });
            }
            for link in [&j.parent.link, &j.child.link] {
                if !links.contains_key(link) {
                    return Err(ModelError::MissingLink {
                        joint: j.name.clone(),
                        link: link.clone(),
                    });
                }
            }
            if let Some(&other) = parent_joint.get(&j.child.link) {
                return Err(ModelError::Loop {
                    link: j.child.link.clone(),
                    first: robot.joints[other].name.clone(),
                    second: j.name.clone(),
                });
            }
            parent_joint.insert(j.child.link.clone(), i);
        }
        let tree = UrdfTree { robot, parent_joint, links };
        // A cycle: walking up from any link must reach a root within |joints| steps.
        for l in &tree.robot.links {
            let mut cur = l.name.as_str();
            for _ in 0..=tree.robot.joints.len() {
                match tree.parent_joint.get(cur) {
                    Some(&j) => cur = &tree.robot.joints[j].parent.link,
                    None => break,
                }
            }
            if tree.parent_joint.contains_key(cur) {
                return Err(ModelError::Cycle { link: l.name.clone() });
            }
        }
        Ok(tree)
    }

    pub(crate) fn name(&self) -> &str {
        &self.robot.name
    }

    fn root(&self) -> Result<String, ModelError> {
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !self.parent_joint.contains_key(*n))
            .collect();
        match roots.as_slice() {
            [one] => Ok(one.to_string()),
            [] => Err(ModelError::UrdfSyntax("the URDF has no links".into())),
            many => Err(ModelError::UrdfSyntax(format!(
                "the URDF has several root links ({}): it is not one tree",
                many.join(", ")
            ))),
        }
    }

    fn single_leaf_below(&self, base: &str) -> Result<String, ModelError> {
        let leaves: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|n| !self.robot.joints.iter().any(|j| j.parent.link == *n))
            .filter(|n| self.path(base, n).is_ok())
            .collect();
        match leaves.as_slice() {
            [one] => Ok(one.to_string()),
            _ => Err(ModelError::NotAChain {
                base: base.to_string(),
                tip: "?".into(),
                why: format!(
                    "the tree has {} leaf links below the base ({}); name the end-effector link",
                    leaves.len(),
                    leaves.join(", ")
                ),
            }),
        }
    }

    /// Joint indices from `base` down to `tip`.
    fn path(&self, base: &str, tip: &str) -> Result<Vec<usize>, ModelError> {
        for l in [base, tip] {
            if !self.links.contains_key(l) {
                return Err(ModelError::UnknownLink(l.to_string()));
            }
        }
        let mut path = Vec::new();
        let mut cur = tip;
        while cur != base {
            match self.parent_joint.get(cur) {
                Some(&j) => {
                    path.push(j);
                    cur = &self.robot.joints[j].parent.link;
                }
                None => {
                    return Err(ModelError::NotAChain {
                        base: base.to_string(),
                        tip: tip.to_string(),
                        why: format!("`{tip}` is not below `{base}` in the URDF tree"),
                    });
                }
            }
        }
        path.reverse();
        Ok(path)
    }

    /// Builds the model of the chain `spec` selects (limits as the URDF gives them; no control
    /// points; collision from the URDF's primitive elements).
    pub(crate) fn chain(
        &self,
        spec: &ChainSpec,
        warnings: &mut Vec<String>,
    ) -> Result<RobotModel, ModelError> {
        let base = match &spec.base_link {
            Some(b) => b.clone(),
            None => self.root()?,
        };
        let tip = match &spec.ee_link {
            Some(t) => t.clone(),
            None => self.single_leaf_below(&base)?,
        };
        let path = self.path(&base, &tip)?;

        let mut joints = Vec::new();
        // Pose of the link being visited in the frame of the body it belongs to.
        let mut acc = Isometry3::identity();
        // Link name -> (body, placement).
        let mut attached: HashMap<String, (usize, Isometry3<f64>)> = HashMap::new();
        attached.insert(base.clone(), (0, Isometry3::identity()));
        for &ji in &path {
            let j = &self.robot.joints[ji];
            let element = format!("joint `{}`", j.name);
            let origin = pose_to_isometry(&element, &j.origin.xyz.0, &j.origin.rpy.0)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    Some(JointKind::Revolute)
                }
                urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            match kind {
                None => acc *= origin,
                Some(kind) => {
                    let continuous = j.joint_type == urdf_rs::JointType::Continuous;
                    joints.push(Joint {
                        name: j.name.clone(),
                        kind,
                        continuous,
                        origin: acc * origin,
                        axis: joint_axis(&element, &j.axis.xyz.0)?,
                        limits: urdf_limits(&element, &j.limit, continuous)?,
                    });
                    acc = Isometry3::identity();
                }
            }
            attached.insert(j.child.link.clone(), (joints.len(), acc));
        }
        if joints.len() > MAX_DOF {
            return Err(ModelError::TooManyJoints(joints.len()));
        }

        let frames = self.frames(&attached)?;
        let ee_frame = frames.iter().position(|f| f.name == tip).expect("the tip is on the chain");
        let collision = self.collision(&frames, warnings)?;
        Ok(RobotModel {
            name: self.robot.name.clone(),
            base_link: base,
            shoulder_joint: joints.len().min(2).saturating_sub(1),
            joints,
            frames,
            collision,
            control_points: Vec::new(),
            ee_frame,
            warnings: Vec::new(),
        })
    }

    /// Every link rigidly attached to a chain body: the chain's links, and links hung off them
    /// through fixed joints only.
    fn frames(
        &self,
        chain: &HashMap<String, (usize, Isometry3<f64>)>,
    ) -> Result<Vec<Frame>, ModelError> {
        let mut frames = Vec::new();
        for l in &self.robot.links {
            // Walk up through fixed joints until a chain link is met.
            let mut placement = Isometry3::identity();
            let mut cur = l.name.as_str();
            let found = loop {
                if let Some((body, p)) = chain.get(cur) {
                    break Some((*body, p * placement));
                }
                match self.parent_joint.get(cur) {
                    Some(&ji) if self.robot.joints[ji].joint_type == urdf_rs::JointType::Fixed => {
                        let j = &self.robot.joints[ji];
                        let element = format!("joint `{}`", j.name);
                        placement = pose_to_isometry(&element, &j.origin.xyz.0, &j.origin.rpy.0)?
                            * placement;
                        cur = &j.parent.link;
                    }
                    _ => break None,
                }
            };
            if let Some((body, placement)) = found {
                frames.push(Frame { name: l.name.clone(), body, placement });
            }
        }
        Ok(frames)
    }

    fn collision(
        &self,
        frames: &[Frame],
        warnings: &mut Vec<String>,
    ) -> Result<Vec<CollisionShape>, ModelError> {
        let mut out = Vec::new();
        for l in &self.robot.links {
            let Some(frame) = frames.iter().find(|f| f.name == l.name) else { continue };
            for (k, c) in l.collision.iter().enumerate() {
                let element = format!("link `{}` collision #{k}", l.name);
                let origin =
                    frame.placement * pose_to_isometry(&element, &c.origin.xyz.0, &c.origin.rpy.0)?;
                let shape = match &c.geometry {
                    urdf_rs::Geometry::Sphere { radius } => {
                        Shape::Sphere { center: Point3::origin(), radius: *radius }
                    }
                    // A cylinder or capsule along the local z axis: a capsule on the same axis
                    // contains it (for the cylinder, conservatively, by its end caps).
                    urdf_rs::Geometry::Cylinder { radius, length }
                    | urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
                        a: Point3::new(0.0, 0.0, -length / 2.0),
                        b: Point3::new(0.0, 0.0, length / 2.0),
                        radius: *radius,
                    },
                    // A box: a capsule along its longest side that contains it.
                    urdf_rs::Geometry::Box { size } => {
                        let s = size.0;
                        let long = (0..3).max_by(|&i, &j| s[i].total_cmp(&s[j])).unwrap_or(2);
                        let mut half = Vector3::zeros();
                        half[long] = s[long] / 2.0;
                        let (o1, o2) = ((long + 1) % 3, (long + 2) % 3);
                        let radius = 0.5 * (s[o1] * s[o1] + s[o2] * s[o2]).sqrt();
                        Shape::Capsule { a: Point3::from(-half), b: Point3::from(half), radius }
                    }
                    urdf_rs::Geometry::Mesh { filename, .. } => {
                        warnings.push(format!(
                            "{element}: mesh `{filename}` is not used; give the link's capsules in the companion TOML"
                        ));
                        continue;
                    }
                };
                check_shape(&element, &shape)?;
                out.push(CollisionShape {
                    link: l.name.clone(),
                    body: frame.body,
                    shape: shape.transformed(&origin),
                });
            }
        }
        Ok(out)
    }
}

pub(crate) fn check_shape(element: &str, shape: &Shape) -> Result<(), ModelError> {
    let (a, b, r) = shape.segment();
    finite3(element, "position", &[a.x, a.y, a.z])?;
    finite3(element, "position", &[b.x, b.y, b.z])?;
    if !(r.is_finite() && r > 0.0) {
        return Err(ModelError::Invalid {
            element: element.to_string(),
            message: format!("radius must be finite and positive, got {r}"),
        });
    }
    Ok(())
}

fn joint_axis(element: &str, xyz: &[f64; 3]) -> Result<Unit<Vector3<f64>>, ModelError> {
    finite3(element, "axis", xyz)?;
    let v = Vector3::from(*xyz);
    Unit::try_new(v, 1e-9).ok_or_else(|| ModelError::Invalid {
        element: element.to_string(),
        message: "axis has zero length".into(),
    })
}

fn urdf_limits(
    element: &str,
    l: &urdf_rs::JointLimit,
    continuous: bool,
) -> Result<JointLimits, ModelError> {
    let (lower, upper) =
        if continuous { (f64::NEG_INFINITY, f64::INFINITY) } else { (l.lower, l.upper) };
    if !continuous {
        for (field, v) in [("lower limit", lower), ("upper limit", upper)] {
            if v.is_nan() {
                return Err(ModelError::NotFinite { element: element.into(), field, value: v });
            }
        }
        if lower > upper {
            return Err(ModelError::Invalid {
                element: element.into(),
                message: format!("lower limit {lower} is above upper limit {upper}"),
            });
        }
    }
    if l.velocity.is_nan() || l.velocity <= 0.0 {
        return Err(ModelError::Invalid {
            element: element.into(),
            message: format!("velocity limit must be positive, got {}", l.velocity),
        });
    }
    let acceleration = if l.acceleration.is_nan() { f64::INFINITY } else { l.acceleration };
    let jerk = if l.jerk.is_nan() { f64::INFINITY } else { l.jerk };
    for (field, v) in [("acceleration limit", acceleration), ("jerk limit", jerk)] {
        if v <= 0.0 {
            return Err(ModelError::Invalid {
                element: element.into(),
                message: format!("{field} must be positive, got {v}"),
            });
        }
    }
    Ok(JointLimits { lower, upper, velocity: l.velocity, acceleration, jerk })
}
