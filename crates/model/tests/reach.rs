//! C11's reach (docs/equations.md): the farthest the tool gets from the shoulder within the
//! joint limits, checked against the chain's length, the stretched in-line arms and brute-force
//! samples of random poses.

use tandem_model::{KinematicsData, RobotModel, chain_length, forward_kinematics, reach};

fn tool_distance(model: &RobotModel, kin: &mut KinematicsData, q: &[f64]) -> f64 {
    forward_kinematics(model, kin, q, &vec![0.0; q.len()]).unwrap();
    (kin.ee().point.p_world - kin.shoulder(model)).norm()
}

/// C11's reach equals the chain's length for the arms that line up at their zero pose, and
/// that pose puts the tool there.
#[test]
fn the_reach_is_met_by_the_in_line_arms_stretched() {
    for name in ["lwr4", "iiwa14"] {
        let model = RobotModel::builtin(name).unwrap();
        let mut kin = KinematicsData::new(&model);
        let d = tool_distance(&model, &mut kin, &vec![0.0; model.dof()]);
        let (reach, chain) = (reach(&model), chain_length(&model));
        assert!((d - reach).abs() < 1e-9, "{name}: stretched {d} m, reach {reach} m");
        assert!((d - chain.unwrap()).abs() < 1e-9, "{name}: stretched {d} m, chain {chain:?} m");
    }
}

/// The Panda cannot line up (its elbow, joint 4, stops at −4° and carries two 8.25 cm
/// offsets): its reach is well below its chain's length, no brute-force sample of
/// 20 000 random poses beats it, and the best of them comes within 5 mm of it.
#[test]
fn the_pandas_reach_is_found_below_its_chain() {
    let model = RobotModel::builtin("panda").unwrap();
    let mut kin = KinematicsData::new(&model);
    let reach = reach(&model);
    let chain = chain_length(&model).unwrap();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut sampled = 0.0f64;
    for _ in 0..20_000 {
        let q: Vec<f64> = model
            .joints
            .iter()
            .map(|j| {
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                let u = (rng >> 11) as f64 / (1u64 << 53) as f64;
                j.limits.lower + u * (j.limits.upper - j.limits.lower)
            })
            .collect();
        sampled = sampled.max(tool_distance(&model, &mut kin, &q));
    }
    assert!(sampled <= reach && reach - sampled < 0.005, "reach {reach} m, sampled {sampled} m");
    assert!(reach < chain - 0.1, "reach {reach} m, chain {chain} m");
}

proptest::proptest! {
    /// No configuration within the joint limits puts the tool farther from the shoulder than
    /// C11's reach (found by search) or the chain's length, so C11's clamp takes away no target
    /// the arm could reach by more than `REACH_MARGIN`. (The Panda's zero pose, folded at its
    /// elbow, is 0.50 m: a reach taken from it cut its workspace, which this test found.)
    #[test]
    fn no_configuration_of_a_built_in_arm_reaches_beyond_its_reach(
        u in proptest::collection::vec(0.0f64..1.0, 7),
    ) {
        for name in ["lwr4", "iiwa14", "panda"] {
            let model = RobotModel::builtin(name).unwrap();
            let mut kin = KinematicsData::new(&model);
            let q: Vec<f64> = model
                .joints
                .iter()
                .zip(&u)
                .map(|(j, u)| j.limits.lower + u * (j.limits.upper - j.limits.lower))
                .collect();
            let d = tool_distance(&model, &mut kin, &q);
            let (reach, chain) = (reach(&model), chain_length(&model));
            proptest::prop_assert!(d <= reach + 1e-9, "{name}: {d} m at {q:?}, reach {reach} m");
            proptest::prop_assert!(reach <= chain.unwrap() + 1e-12, "{name}: {reach} m, chain {chain:?}");
        }
    }
}
