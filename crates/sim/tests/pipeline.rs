//! The simulated camera through tandem-depth's frame processing: the robot removes itself.

use nalgebra::Vector3;
use tandem_depth::{Camera, Capsule, DepthImage, FrameProcessor, ProcessingParams};
use tandem_model::{KinematicsData, RobotModel, forward_kinematics};
use tandem_sim::camera::{SensorModel, SimCamera, camera_pose};
use tandem_sim::geometry::Solid;
use tandem_sim::rng::Rng;
use tandem_sim::world::shape_solid;

#[test]
fn self_removal_leaves_no_robot_pixel() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let mut kin = KinematicsData::new(&model);
    let p = Vector3::new(1.06, -1.06, 0.4);
    let cam =
        Camera::kinect_v1().with_pose(camera_pose(&p, &Vector3::new(0.2, 0.0, 0.5)), p).unwrap();
    let mut sim = SimCamera::new(
        cam.clone(),
        SensorModel { noise_per_m2: 1.4e-3, baseline_m: 0.075, disparity_step_px: 0.125 },
    );
    let mut proc = FrameProcessor::new(&cam);
    let mut img = DepthImage::for_camera(&cam);
    let mut rng = Rng::new(1);
    let mut configs: Vec<Vec<f64>> = [
        [0.0, -20.0, 0.0, 90.0, 0.0, -40.0, 0.0],
        [-4.5, -7.0, 1.1, 90.3, 0.2, -6.4, 0.0],
        [30.0, 40.0, -20.0, -60.0, 10.0, 50.0, 0.0],
        [-17.2, 2.4, 6.7, 102.0, 90.0, -0.3, 0.0f64],
    ]
    .iter()
    .map(|q| q.iter().map(|d| d.to_radians()).collect())
    .collect();
    // And random configurations with the arm in front of the table (A2 within ±60°).
    let mut r = Rng::new(9);
    for _ in 0..40 {
        configs.push(
            (0..7).map(|j| (r.uniform() * 2.0 - 1.0) * if j == 1 { 1.0 } else { 2.0 }).collect(),
        );
    }
    for q in configs {
        forward_kinematics(&model, &mut kin, &q, &[0.0; 7]).unwrap();
        let solids: Vec<Solid> = (0..model.collision.len())
            .map(|i| shape_solid(&kin.collision_world(&model, i)))
            .collect();
        let caps: Vec<Capsule> = solids
            .iter()
            .map(|s| match *s {
                Solid::Capsule { a, b, radius } => Capsule { a, b, radius },
                Solid::Cuboid { .. } => unreachable!(),
            })
            .collect();
        sim.render(&solids, &mut rng, &mut img).unwrap();
        let before = img.valid_count();
        proc.process(&cam, &ProcessingParams::default(), &caps, &mut img).unwrap();
        let mut left = Vec::new();
        for v in 0..480 {
            for u in 0..640 {
                if let Some(z) = img.get(u, v) {
                    left.push((
                        u,
                        v,
                        z,
                        sim.truth()[(v * 640 + u) as usize],
                        proc.virtual_depth().get(u, v),
                    ));
                }
            }
        }
        assert!(before > 1000);
        assert!(
            left.is_empty(),
            "{} of {before} robot pixels left, e.g. {:?}",
            left.len(),
            &left[..left.len().min(10)]
        );
    }
}
