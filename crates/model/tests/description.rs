//! Loading: the built-in robots' published facts, and a clear error naming the element for
//! every malformed or inconsistent description.

use nalgebra::Vector3;
use tandem_model::{
    ChainSpec, JointKind, KinematicsData, ModelError, PointLocation, RobotModel, Shape,
    forward_kinematics,
};

fn at_zero(model: &RobotModel) -> KinematicsData {
    let mut d = KinematicsData::new(model);
    let z = vec![0.0; model.dof()];
    forward_kinematics(model, &mut d, &z, &z).unwrap();
    d
}

fn close(a: Vector3<f64>, b: [f64; 3]) -> bool {
    (a - Vector3::from(b)).norm() < 1e-12
}

#[test]
fn lwr4_matches_the_published_geometry() {
    let m = RobotModel::builtin("lwr4").unwrap();
    assert_eq!(m.dof(), 7);
    assert_eq!(
        m.joint_names().collect::<Vec<_>>(),
        ["lwr4_a1", "lwr4_a2", "lwr4_e1", "lwr4_a3", "lwr4_a4", "lwr4_a5", "lwr4_a6"]
    );
    let d = at_zero(&m);
    // docs/equations.md, "Robot: KUKA LWR4": shoulder 0.3105, elbow 0.7105, wrist 1.1005, flange
    // 1.1785 (identity).
    assert!(close(d.shoulder(&m), [0.0, 0.0, 0.3105]));
    assert!(close(d.joint_origin(3), [0.0, 0.0, 0.7105]));
    assert!(close(d.joint_origin(5), [0.0, 0.0, 1.1005]));
    let flange = m.frame_id("lwr4_flange").unwrap();
    let mut f = tandem_model::FrameKinematics::default();
    d.frame(&m, flange, &Vector3::zeros(), &mut f);
    assert!(close(f.point.p_world, [0.0, 0.0, 1.1785]));
    assert!((f.rotation - nalgebra::Matrix3::identity()).norm() < 1e-12);
    // The paper's tool: joint 2 -> tool tip = 1 m.
    assert!(((d.ee().point.p_world - d.shoulder(&m)).norm() - 1.0).abs() < 1e-12);
    // Limits (docs/equations.md, "Robot: KUKA LWR4") and the SNS papers' acceleration limit.
    let deg = std::f64::consts::PI / 180.0;
    let vel = [110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0];
    let pos = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0];
    for (j, joint) in m.joints.iter().enumerate() {
        assert_eq!(joint.kind, JointKind::Revolute);
        assert!((joint.limits.velocity - vel[j] * deg).abs() < 1e-12);
        assert!((joint.limits.upper - pos[j] * deg).abs() < 1e-12);
        assert!((joint.limits.lower + pos[j] * deg).abs() < 1e-12);
        assert!((joint.limits.acceleration - 300.0 * deg).abs() < 1e-12);
    }
    m.check_limits_for_control().unwrap();
    // The paper's 9 control points: 4 on the upper arm, 4 on the forearm, the tool tip; then the
    // hand on the flange face (docs/equations.md C13).
    assert_eq!(m.control_points.len(), 10);
    let cps = d.control_points();
    // At 1/4 .. 4/4 of each segment; points 1 and 3 on the kinked links' capsule axes, off the
    // joint axis by the link's offset at that height (docs/robot-description.md).
    let off = [-0.03, 0.0, -0.03, 0.0];
    let off_fore = [0.0, 0.0, 0.0195, 0.0];
    for k in 0..4 {
        let t = (k + 1) as f64 / 4.0;
        assert!((cps[k].p_world - Vector3::new(0.0, off[k], 0.3105 + 0.4 * t)).norm() < 1e-12);
        let fore = cps[4 + k].p_world - Vector3::new(0.0, 0.0, 0.7105 + 0.39 * t);
        let expect = if k == 0 { 0.03075 } else { off_fore[k] };
        assert!((fore - Vector3::new(0.0, expect, 0.0)).norm() < 1e-4, "forearm {k}: {fore}");
    }
    assert!(close(cps[8].p_world, [0.0, 0.0, 1.3105]));
    assert_eq!(m.control_points[9].name, "hand");
    assert!(close(cps[9].p_world, [0.0, 0.0, 1.1785]));
    assert!(matches!(
        m.control_points[1].location,
        PointLocation::BetweenJoints { from: 2, to: 3, .. }
    ));
    // Collision geometry covers the arm from base to tool.
    assert!(m.collision.len() >= 9);
}

#[test]
fn iiwa14_and_panda_match_their_published_geometry() {
    let iiwa = RobotModel::builtin("iiwa14").unwrap();
    let d = at_zero(&iiwa);
    let fl = iiwa.frame_id("iiwa14_flange").unwrap();
    let mut f = tandem_model::FrameKinematics::default();
    d.frame(&iiwa, fl, &Vector3::zeros(), &mut f);
    assert!(close(f.point.p_world, [0.0, 0.0, 1.306]));
    assert!(close(d.shoulder(&iiwa), [0.0, 0.0, 0.36]));

    let panda = RobotModel::builtin("panda").unwrap();
    let d = at_zero(&panda);
    let fl = panda.frame_id("panda_flange").unwrap();
    d.frame(&panda, fl, &Vector3::zeros(), &mut f);
    // Franka's DH at q = 0: flange at (0.088, 0, 0.926), pointing down.
    assert!(close(f.point.p_world, [0.088, 0.0, 0.926]));
    assert!((f.rotation * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    assert!((panda.joints[3].limits.upper - -0.0698).abs() < 1e-12);
    assert!((panda.joints[1].limits.jerk - 3750.0).abs() < 1e-12);
}

/// The published DH parameters of a built-in arm, the flange frame's pose as the product of
/// their transforms: standard `Rz(q) Tz(d) Tx(a) Rx(α)` (LWR4, iiwa), or Franka's modified
/// `Rx(α) Tx(a) Rz(q) Tz(d)` (Panda) and the flange's `Tz(d_F)`. Written from the tables, not
/// from the URDF (docs/equations.md, "Robot: KUKA LWR4"; docs/robot-description.md).
struct Dh {
    name: &'static str,
    flange: &'static str,
    modified: bool,
    a: [f64; 7],
    d: [f64; 7],
    alpha: [f64; 7],
    d_flange: f64,
}

const H: f64 = std::f64::consts::FRAC_PI_2;

const PUBLISHED: [Dh; 3] = [
    Dh {
        name: "lwr4",
        flange: "lwr4_flange",
        modified: false,
        a: [0.0; 7],
        d: [0.3105, 0.0, 0.40, 0.0, 0.39, 0.0, 0.078],
        alpha: [H, -H, -H, H, H, -H, 0.0],
        d_flange: 0.0,
    },
    Dh {
        name: "iiwa14",
        flange: "iiwa14_flange",
        modified: false,
        a: [0.0; 7],
        d: [0.36, 0.0, 0.42, 0.0, 0.40, 0.0, 0.126],
        alpha: [-H, H, H, -H, -H, H, 0.0],
        d_flange: 0.0,
    },
    Dh {
        name: "panda",
        flange: "panda_flange",
        modified: true,
        a: [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088],
        d: [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0],
        alpha: [0.0, -H, H, H, -H, H, H],
        d_flange: 0.107,
    },
];

impl Dh {
    fn flange_pose(&self, q: &[f64]) -> nalgebra::Isometry3<f64> {
        use nalgebra::{Isometry3, Translation3, UnitQuaternion};
        let rz = |t: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_euler_angles(0.0, 0.0, t),
            )
        };
        let rx = |t: f64| {
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_euler_angles(t, 0.0, 0.0),
            )
        };
        let tz = |d: f64| Isometry3::translation(0.0, 0.0, d);
        let tx = |a: f64| Isometry3::translation(a, 0.0, 0.0);
        let mut t = Isometry3::identity();
        for i in 0..7 {
            t *= if self.modified {
                rx(self.alpha[i]) * tx(self.a[i]) * rz(q[i]) * tz(self.d[i])
            } else {
                rz(q[i]) * tz(self.d[i]) * tx(self.a[i]) * rx(self.alpha[i])
            };
        }
        t * tz(self.d_flange)
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
    /// At any configuration within the limits, the loaded description's flange is where the
    /// published DH table puts it, in position and orientation (a joint axis of the wrong sign
    /// or a wrong α only shows away from q = 0).
    #[test]
    fn the_built_in_arms_follow_their_published_dh_tables(
        u in proptest::collection::vec(0.0..1.0f64, 7),
    ) {
        for dh in &PUBLISHED {
            let m = RobotModel::builtin(dh.name).unwrap();
            let q: Vec<f64> = m.joints.iter().zip(&u).map(|(j, u)| {
                j.limits.lower + u * (j.limits.upper - j.limits.lower)
            }).collect();
            let mut d = KinematicsData::new(&m);
            forward_kinematics(&m, &mut d, &q, &[0.0; 7]).unwrap();
            let mut f = tandem_model::FrameKinematics::default();
            d.frame(&m, m.frame_id(dh.flange).unwrap(), &Vector3::zeros(), &mut f);
            let want = dh.flange_pose(&q);
            let dp = (f.point.p_world - want.translation.vector).norm();
            let dr = (f.rotation - want.rotation.to_rotation_matrix().into_inner()).norm();
            proptest::prop_assert!(dp < 1e-12 && dr < 1e-12, "{}: q {q:?}: position off by {dp}, rotation by {dr}", dh.name);
        }
    }
}

const GOOD: &str = r#"<robot name="two">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

fn load(urdf: &str) -> Result<RobotModel, ModelError> {
    RobotModel::from_urdf_str(urdf, &ChainSpec::default())
}

fn err(urdf: &str) -> String {
    load(urdf).unwrap_err().to_string()
}

#[test]
fn a_good_urdf_loads_with_its_leaf_as_end_effector() {
    let m = load(GOOD).unwrap();
    assert_eq!(m.dof(), 2);
    assert_eq!(m.frames[m.ee_frame].name, "b");
    // Acceleration limits are unknown without a companion file: a controller refuses it.
    let e = m.check_limits_for_control().unwrap_err().to_string();
    assert!(e.contains("j1") && e.contains("acceleration"), "{e}");
}

#[test]
fn every_malformed_urdf_is_rejected_naming_the_element() {
    // Missing link.
    let e = err(&GOOD.replace(r#"<link name="b"/>"#, ""));
    assert!(e.contains("j2") && e.contains("`b`"), "{e}");
    // Loop: a link with two parents.
    let e = err(&GOOD.replace(
        "</robot>",
        r#"<joint name="j3" type="fixed"><parent link="base"/><child link="b"/></joint></robot>"#,
    ));
    assert!(e.contains("loop") && e.contains("`b`") && e.contains("j3"), "{e}");
    // Cycle with no root.
    let e = err(&GOOD.replace(
        "</robot>",
        r#"<joint name="j0" type="fixed"><parent link="b"/><child link="base"/></joint></robot>"#,
    ));
    assert!(e.contains("cycle") || e.contains("root"), "{e}");
    // Unknown joint type.
    let e = err(&GOOD.replace(r#"name="j2" type="revolute""#, r#"name="j2" type="hinge""#));
    assert!(e.contains("parsed"), "{e}");
    // A joint type a serial arm cannot have.
    let e = err(&GOOD.replace(r#"name="j2" type="revolute""#, r#"name="j2" type="floating""#));
    assert!(e.contains("j2") && e.contains("floating"), "{e}");
    // Limits lower > upper.
    let e = err(&GOOD.replace(
        r#"lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#,
        r#"lower="1" upper="-1" effort="1" velocity="1"/></joint>
</robot>"#,
    ));
    assert!(e.contains("j2") && e.contains("above"), "{e}");
    // NaN in an origin, in an axis, in a limit.
    let e = err(&GOOD.replace(r#"xyz="0 0 0.2""#, r#"xyz="0 NaN 0.2""#));
    assert!(e.contains("j2") && e.contains("origin"), "{e}");
    let e = err(&GOOD.replace(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#));
    assert!(e.contains("j2") && e.contains("axis"), "{e}");
    let e = err(&GOOD.replacen(r#"lower="-1""#, r#"lower="NaN""#, 1));
    assert!(e.contains("j1") && e.contains("lower"), "{e}");
    let e = err(&GOOD.replacen(r#"velocity="1""#, r#"velocity="0""#, 1));
    assert!(e.contains("j1") && e.contains("velocity"), "{e}");
    // Duplicates.
    let e = err(&GOOD.replace(r#"<link name="b"/>"#, r#"<link name="b"/><link name="a"/>"#));
    assert!(e.contains("two links") && e.contains("`a`"), "{e}");
    // Not XML at all.
    assert!(err("<robot name=").contains("parsed"));
}

#[test]
fn base_and_tip_must_form_a_chain() {
    let branchy = GOOD.replace(
        "</robot>",
        r#"<link name="c"/><joint name="j3" type="revolute"><parent link="a"/><child link="c"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
    );
    // Two leaves: the end-effector must be named.
    let e = load(&branchy).unwrap_err().to_string();
    assert!(e.contains("leaf") && e.contains("b") && e.contains("c"), "{e}");
    let m = RobotModel::from_urdf_str(
        &branchy,
        &ChainSpec { base_link: None, ee_link: Some("c".into()) },
    )
    .unwrap();
    assert_eq!(m.joint_names().collect::<Vec<_>>(), ["j1", "j3"]);
    // `b` hangs off the chain by a moving joint: not a frame of this chain.
    assert!(m.frame_id("b").is_none());
    // Tip not below base.
    let e = RobotModel::from_urdf_str(
        &branchy,
        &ChainSpec { base_link: Some("b".into()), ee_link: Some("c".into()) },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no kinematic chain") && e.contains("`b`"), "{e}");
    let e = RobotModel::from_urdf_str(
        &branchy,
        &ChainSpec { base_link: None, ee_link: Some("nope".into()) },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("unknown link `nope`"), "{e}");
}

#[test]
fn primitive_collision_elements_become_capsules_and_spheres() {
    let urdf = GOOD.replace(r#"<link name="b"/>"#, r#"<link name="b">
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
    <collision><geometry><box size="0.1 0.1 0.4"/></geometry></collision>
    <collision><geometry><mesh filename="package://x/b.stl"/></geometry></collision>
  </link>"#);
    let m = load(&urdf).unwrap();
    assert_eq!(m.collision.len(), 3);
    assert_eq!(m.collision[0].body, 2);
    match m.collision[0].shape {
        Shape::Capsule { a, b, radius } => {
            assert!(close(a.coords, [0.0, 0.0, 0.0]) && close(b.coords, [0.0, 0.0, 0.2]));
            assert_eq!(radius, 0.05);
        }
        s => panic!("{s:?}"),
    }
    assert!(matches!(m.collision[1].shape, Shape::Sphere { radius: 0.03, .. }));
    // The box's capsule contains its corners.
    let (a, b, r) = m.collision[2].shape.segment();
    for corner in [[0.05, 0.05, 0.2], [-0.05, 0.05, -0.2]] {
        let c = nalgebra::Point3::from(corner);
        let t = ((c - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
        assert!((c - (a + (b - a) * t)).norm() <= r + 1e-12);
    }
    assert_eq!(m.warnings.len(), 1);
    assert!(m.warnings[0].contains("mesh"));
}

#[test]
fn companion_config_errors_name_key_and_line() {
    let urdf = GOOD;
    let parse = |toml: &str| -> String {
        match tandem_model::RobotConfig::parse(toml, "robot.toml") {
            Err(e) => e.to_string(),
            Ok(cfg) => {
                RobotModel::from_parts(urdf, Some((&cfg, "robot.toml")), &ChainSpec::default())
                    .unwrap_err()
                    .to_string()
            }
        }
    };
    let e = parse("format = 1\nbase_link = \"base\"\nacceleraton = 3\n");
    assert!(e.contains("robot.toml") && e.contains("acceleraton") && e.contains("line 3"), "{e}");
    let e = parse("format = 2\n");
    assert!(e.contains("format = 2"), "{e}");
    let e = parse("format = 1\n[limits.acceleration]\nj9 = 3.0\n");
    assert!(e.contains("j9"), "{e}");
    let e = parse("format = 1\n[limits.acceleration]\nj1 = -3.0\n");
    assert!(e.contains("j1") && e.contains("positive"), "{e}");
    let e = parse(
        "format = 1\n[[collision]]\nlink = \"zz\"\nsphere = { center = [0,0,0], radius = 0.1 }\n",
    );
    assert!(e.contains("zz"), "{e}");
    let e = parse("format = 1\n[[collision]]\nlink = \"a\"\n");
    assert!(e.contains("exactly one"), "{e}");
    let e = parse(
        "format = 1\n[[collision]]\nlink = \"a\"\nsphere = { center = [0,0,0], radius = -0.1 }\n",
    );
    assert!(e.contains("radius"), "{e}");
    let e = parse(
        "format = 1\n[[control_point]]\nname = \"p\"\nradius = 0.1\nbetween = [\"j1\", \"j7\"]\nfraction = 0.5\n",
    );
    assert!(e.contains("j7"), "{e}");
    let e = parse(
        "format = 1\n[[control_point]]\nname = \"p\"\nradius = 0.1\nbetween = [\"j1\", \"j2\"]\nfraction = 1.5\n",
    );
    assert!(e.contains("`p`") && e.contains("fraction"), "{e}");
    let e = parse("format = 1\nshoulder_joint = \"elbow\"\n");
    assert!(e.contains("elbow"), "{e}");
    // And a good one applies.
    let cfg = tandem_model::RobotConfig::parse(
        "format = 1\nname = \"two\"\n[limits.acceleration]\n\"*\" = 2.0\nj2 = 4.0\n[[control_point]]\nname = \"tip\"\nradius = 0.02\nlink = \"b\"\noffset = [0, 0, 0.05]\n",
        "robot.toml",
    )
    .unwrap();
    let m =
        RobotModel::from_parts(urdf, Some((&cfg, "robot.toml")), &ChainSpec::default()).unwrap();
    assert_eq!((m.joints[0].limits.acceleration, m.joints[1].limits.acceleration), (2.0, 4.0));
    m.check_limits_for_control().unwrap();
    let d = at_zero(&m);
    assert!(close(d.control_points()[0].p_world, [0.0, 0.0, 0.35]));
}

#[test]
fn files_load_by_path_with_their_companion() {
    let dir = std::env::temp_dir().join(format!("tandem-model-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("two.urdf");
    std::fs::write(&urdf, GOOD).unwrap();
    // Without companion: loads, no acceleration limits.
    let m = RobotModel::load(urdf.to_str().unwrap()).unwrap();
    assert!(m.check_limits_for_control().is_err());
    // With a sibling companion.
    std::fs::write(
        dir.join("two.toml"),
        "format = 1\nurdf = \"two.urdf\"\n[limits.acceleration]\n\"*\" = 1.5\n",
    )
    .unwrap();
    let m = RobotModel::load(urdf.to_str().unwrap()).unwrap();
    m.check_limits_for_control().unwrap();
    let m2 = RobotModel::load(dir.join("two.toml").to_str().unwrap()).unwrap();
    assert_eq!(m2.joints[1].limits.acceleration, 1.5);
    // Unknown names and missing files.
    assert!(RobotModel::load("ur5").unwrap_err().to_string().contains("lwr4"));
    std::fs::write(dir.join("bad.toml"), "format = 1\nurdf = \"missing.urdf\"\n").unwrap();
    let e = RobotModel::load(dir.join("bad.toml").to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("missing.urdf"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn kinematics_rejects_bad_input_without_touching_the_data() {
    let m = RobotModel::builtin("lwr4").unwrap();
    let mut d = at_zero(&m);
    let before = d.ee().point.p_world;
    let mut q = vec![0.3; 7];
    let qd = vec![0.0; 7];
    assert!(forward_kinematics(&m, &mut d, &q[..6], &qd).is_err());
    q[4] = f64::NAN;
    let e = forward_kinematics(&m, &mut d, &q, &qd).unwrap_err();
    assert_eq!(e, tandem_model::KinematicsError::NotFinite { index: 4, what: "position" });
    q[4] = 0.0;
    let mut bad = qd.clone();
    bad[6] = f64::INFINITY;
    assert!(forward_kinematics(&m, &mut d, &q, &bad).is_err());
    assert_eq!(d.ee().point.p_world, before);
}

/// A name in an XML namespace without a bound prefix (here the attribute `:velocity` under a
/// default `xmlns`) made urdf-rs panic while it re-serialised the document; it is a typed
/// syntax error now. The input is the `robot_description` fuzz target's crash, kept as its seed
/// `fuzz/seeds/robot_description/namespace-without-prefix`. A namespace *declaration* on the
/// root (as xacro-generated files carry) still loads.
#[test]
fn a_name_in_an_unbound_namespace_is_a_syntax_error_not_a_panic() {
    let text = include_str!("data/namespace-without-prefix.urdf");
    let e = RobotModel::from_urdf_str(text, &ChainSpec::default()).unwrap_err();
    assert!(matches!(&e, ModelError::UrdfSyntax(m) if m.contains("namespace")), "{e}");
    let panda = include_str!("../robots/panda/panda.urdf").replacen(
        "<robot name=\"franka_panda\"",
        "<robot xmlns:xacro=\"http://www.ros.org/wiki/xacro\" name=\"franka_panda\"",
        1,
    );
    assert!(panda.contains("xmlns:xacro"));
    let model = RobotModel::from_urdf_str(&panda, &ChainSpec::default()).unwrap();
    assert_eq!(model.dof(), 7);
}
