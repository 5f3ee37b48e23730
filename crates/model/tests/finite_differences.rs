//! Jacobians and drift terms against central finite differences of the positions and
//! rotations themselves, on random configurations of every built-in robot and of a URDF with
//! prismatic joints, tilted axes, rpy origins and fixed joints inside the chain.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use tandem_model::{
    ChainSpec, FrameKinematics, KinematicsData, PointKinematics, PointLocation, RobotModel,
    forward_kinematics,
};

const H: f64 = 1e-6;

/// A chain exercising every joint kind and origin form (revolute, continuous, prismatic,
/// fixed joints between moving ones, arbitrary axes, rpy).
pub const MIXED_URDF: &str = r#"<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"/><link name="l1"/><link name="l1b"/><link name="l2"/><link name="l3"/>
  <link name="l4"/><link name="tip"/><link name="sensor"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="2"/></joint>
  <joint name="f1" type="fixed"><parent link="l1"/><child link="l1b"/>
    <origin xyz="0 0.05 0.2" rpy="0 0.4 0"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1b"/><child link="l2"/>
    <origin xyz="0.2 0 0" rpy="0 0 0.5"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="j3" type="continuous"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.3 0.1" rpy="-0.7 0.2 0"/><axis xyz="1 1 0"/>
    <limit effort="1" velocity="3"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.25 0 -0.1" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="2"/></joint>
  <joint name="j5" type="prismatic"><parent link="l4"/><child link="tip"/>
    <origin xyz="0 0 0.2" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.3" effort="1" velocity="0.5"/></joint>
  <joint name="fs" type="fixed"><parent link="l3"/><child link="sensor"/>
    <origin xyz="0.05 0.05 0.05" rpy="1 0 0"/></joint>
</robot>"#;

fn models() -> Vec<RobotModel> {
    let mut v: Vec<RobotModel> =
        tandem_model::BUILTIN_ROBOTS.iter().map(|n| RobotModel::builtin(n).unwrap()).collect();
    v.push(
        RobotModel::from_urdf_str(
            MIXED_URDF,
            &ChainSpec { base_link: None, ee_link: Some("tip".into()) },
        )
        .unwrap(),
    );
    v
}

struct Eval {
    model: RobotModel,
    data: KinematicsData,
}

impl Eval {
    fn at(&mut self, q: &[f64], qd: &[f64]) -> &KinematicsData {
        forward_kinematics(&self.model, &mut self.data, q, qd).unwrap();
        &self.data
    }
    fn point(
        &mut self,
        q: &[f64],
        qd: &[f64],
        get: &dyn Fn(&KinematicsData) -> PointKinematics,
    ) -> PointKinematics {
        get(self.at(q, qd))
    }
    fn frame(&mut self, q: &[f64], frame: usize, offset: &Vector3<f64>) -> FrameKinematics {
        let zeros = vec![0.0; q.len()];
        forward_kinematics(&self.model, &mut self.data, q, &zeros).unwrap();
        let mut out = FrameKinematics::default();
        self.data.frame(&self.model, frame, offset, &mut out);
        out
    }
}

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5
}

fn shifted(q: &[f64], dir: &[f64], h: f64) -> Vec<f64> {
    q.iter().zip(dir).map(|(a, d)| a + h * d).collect()
}

fn unit(n: usize, j: usize) -> Vec<f64> {
    (0..n).map(|i| if i == j { 1.0 } else { 0.0 }).collect()
}

/// Position Jacobian and drift of a point, as functions of q, against finite differences.
fn check_point(
    name: &str,
    eval: &mut Eval,
    q: &[f64],
    qd: &[f64],
    get: &dyn Fn(&KinematicsData) -> PointKinematics,
) {
    let n = q.len();
    let zeros = vec![0.0; n];
    let here = eval.point(q, qd, get);
    let pos = |e: &mut Eval, qq: &[f64]| e.point(qq, &zeros, get).p_world;
    for j in 0..n {
        let dir = unit(n, j);
        let fd = (pos(eval, &shifted(q, &dir, H)) - pos(eval, &shifted(q, &dir, -H))) / (2.0 * H);
        assert!(
            (fd - here.jacobian[j]).norm() < 1e-7,
            "{name}: column {j}: {fd} vs {}",
            here.jacobian[j]
        );
    }
    // Drift J̇q̇ = d/dt (J(q(t)) q̇) along q(t) = q + t q̇.
    let jq = |e: &mut Eval, qq: &[f64]| {
        let pk = e.point(qq, &zeros, get);
        (0..n).fold(Vector3::zeros(), |acc, j| acc + pk.jacobian[j] * qd[j])
    };
    let fd = (jq(eval, &shifted(q, qd, H)) - jq(eval, &shifted(q, qd, -H))) / (2.0 * H);
    assert!(
        (fd - here.drift).norm() < 1e-6 * (1.0 + fd.norm()),
        "{name}: drift {fd} vs {}",
        here.drift
    );
}

fn check_frame(
    name: &str,
    eval: &mut Eval,
    q: &[f64],
    qd: &[f64],
    frame: usize,
    offset: &Vector3<f64>,
) {
    let n = q.len();
    eval.at(q, qd);
    let mut here = FrameKinematics::default();
    eval.data.frame(&eval.model, frame, offset, &mut here);
    for j in 0..n {
        let dir = unit(n, j);
        let (fp, fm) = (
            eval.frame(&shifted(q, &dir, H), frame, offset),
            eval.frame(&shifted(q, &dir, -H), frame, offset),
        );
        let lin = (fp.point.p_world - fm.point.p_world) / (2.0 * H);
        // Angular velocity column: vee(Ṙ Rᵀ).
        let ang = vee(&((fp.rotation - fm.rotation) / (2.0 * H) * here.rotation.transpose()));
        assert!((lin - here.point.jacobian[j]).norm() < 1e-7, "{name}: linear column {j}");
        assert!(
            (ang - here.jacobian_angular[j]).norm() < 1e-7,
            "{name}: angular column {j}: {ang} vs {}",
            here.jacobian_angular[j]
        );
    }
    let jw = |e: &mut Eval, qq: &[f64]| {
        let f = e.frame(qq, frame, offset);
        let lin = (0..n).fold(Vector3::zeros(), |a, j| a + f.point.jacobian[j] * qd[j]);
        let ang = (0..n).fold(Vector3::zeros(), |a, j| a + f.jacobian_angular[j] * qd[j]);
        (lin, ang)
    };
    let ((lp, ap), (lm, am)) = (jw(eval, &shifted(q, qd, H)), jw(eval, &shifted(q, qd, -H)));
    let (dl, da) = ((lp - lm) / (2.0 * H), (ap - am) / (2.0 * H));
    assert!(
        (dl - here.point.drift).norm() < 1e-6 * (1.0 + dl.norm()),
        "{name}: linear drift {dl} vs {}",
        here.point.drift
    );
    assert!((da - here.drift_angular).norm() < 1e-6 * (1.0 + da.norm()), "{name}: angular drift");
}

fn random_state(model: &RobotModel, u: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = model.dof();
    let q = (0..n)
        .map(|j| {
            let l = &model.joints[j].limits;
            let (lo, hi) = if l.lower.is_finite() { (l.lower, l.upper) } else { (-3.0, 3.0) };
            lo + (hi - lo) * u[j]
        })
        .collect();
    let qd = (0..n).map(|j| model.joints[j].limits.velocity * (2.0 * u[n + j] - 1.0)).collect();
    (q, qd)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn jacobians_and_drift_match_finite_differences(u in proptest::collection::vec(0.0f64..1.0, 16), ox in -0.2f64..0.2, oy in -0.2f64..0.2, oz in -0.2f64..0.2) {
        for model in models() {
            let (q, qd) = random_state(&model, &u);
            let name = model.name.clone();
            let frames: Vec<usize> = (0..model.frames.len()).collect();
            let ncp = model.control_points.len();
            let mut eval = Eval { data: KinematicsData::new(&model), model };
            for &f in &frames {
                check_frame(&format!("{name} frame {f}"), &mut eval, &q, &qd, f, &Vector3::new(ox, oy, oz));
            }
            for i in 0..ncp {
                check_point(&format!("{name} control point {i}"), &mut eval, &q, &qd, &|d| d.control_points()[i]);
            }
            // The end-effector record equals the frame evaluation of the ee frame.
            eval.at(&q, &qd);
            let mut f = FrameKinematics::default();
            eval.data.frame(&eval.model, eval.model.ee_frame, &Vector3::zeros(), &mut f);
            prop_assert_eq!(f, *eval.data.ee());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, .. ProptestConfig::default() })]

    /// `ControlPoint::moved_by` (docs/equations.md, C12) against the positions themselves: a
    /// large motion of any later joint leaves the point where it is, and the last joint it
    /// counts moves it — or has on its axis the point (or, between two joint origins, the later
    /// origin).
    #[test]
    fn moved_by_counts_the_joints_that_move_a_point(u in proptest::collection::vec(0.0f64..1.0, 16), step in 0.3f64..1.5) {
        for model in models() {
            let (q, qd) = random_state(&model, &u);
            let mut eval = Eval { data: KinematicsData::new(&model), model: model.clone() };
            for (i, cp) in model.control_points.iter().enumerate() {
                let k = cp.moved_by();
                prop_assert!(k >= 1 && k <= model.dof(), "{}: moved by {k}", cp.name);
                let p = eval.at(&q, &qd).control_points()[i].p_world;
                for j in k..model.dof() {
                    let moved = eval.at(&shifted(&q, &unit(model.dof(), j), step), &qd).control_points()[i].p_world;
                    prop_assert!((moved - p).norm() < 1e-12, "{}: joint {j} moves it", cp.name);
                }
                let j = k - 1;
                let moved = eval.at(&shifted(&q, &unit(model.dof(), j), step), &qd).control_points()[i].p_world;
                let data = eval.at(&q, &qd);
                let (e, o) = (data.joint_axis(j), data.joint_origin(j));
                let off_axis = |x: Vector3<f64>| ((x - o) - e * (x - o).dot(&e)).norm();
                // Between two origins the point moves with the later one, which may sit on
                // the last joint's axis while the point does not.
                let anchor = match cp.location {
                    PointLocation::BetweenJoints { from, to, .. } => data.joint_origin(from.max(to)),
                    PointLocation::OnBody { .. } => p,
                };
                prop_assert!((moved - p).norm() > 1e-6 || off_axis(p) < 1e-9 || off_axis(anchor) < 1e-9, "{}: joint {j} neither moves it nor has it on its axis", cp.name);
            }
        }
    }
}
