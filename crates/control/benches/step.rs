//! The controller step (docs/benchmarks.md): kinematics, the LWR4's control points' distances
//! against a 640×480 frame with a person in view, task generation, bound shaping, both SNS
//! levels; and the same step without the depth evaluation.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector3};
use tandem_control::{Controller, ControllerParams, DepthInput, HeadSample, Perception, StepInput};
use tandem_depth::{Camera, Capsule, DepthImage, DistanceEngine, render_capsules};
use tandem_model::RobotModel;

fn camera() -> Camera {
    let p = Vector3::new(1.5, 0.0, 1.2);
    let z = (Vector3::new(0.0, 0.0, 0.6) - p).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    Camera::kinect_v1().with_pose(Matrix3::from_columns(&[x, z.cross(&x), z]), p).unwrap()
}

/// A person 1.1 m to the side of the robot, 1 m from the camera, a hand raised toward the tool.
fn person() -> Vec<Capsule> {
    let c = |a: [f64; 3], b: [f64; 3], r| Capsule {
        a: Vector3::from(a),
        b: Vector3::from(b),
        radius: r,
    };
    vec![
        c([0.8, 0.7, 0.9], [0.8, 0.7, 1.4], 0.17),
        c([0.8, 0.7, 1.65], [0.8, 0.7, 1.65], 0.11),
        c([0.8, 0.6, 0.0], [0.8, 0.6, 0.85], 0.08),
        c([0.8, 0.8, 0.0], [0.8, 0.8, 0.85], 0.08),
        c([0.8, 0.5, 1.4], [0.55, 0.3, 1.15], 0.05),
        c([0.8, 0.9, 1.4], [0.85, 0.95, 0.9], 0.05),
    ]
}

fn bench_step(c: &mut Criterion) {
    let model = RobotModel::builtin("lwr4").unwrap();
    let cam = camera();
    let mut frame = DepthImage::for_camera(&cam);
    frame.fill_no_reading();
    render_capsules(&cam, &person(), 0.0, &mut frame).unwrap();
    let frames = [&frame];
    let q = [0.2, 0.6, -0.1, -1.2, 0.1, 0.8, 0.0];
    let qd = [0.05, -0.02, 0.03, 0.01, -0.04, 0.02, 0.01];
    let head = HeadSample {
        t: 0.0,
        position: Vector3::new(0.8, 0.7, 1.65),
        rotation: {
            let z = Vector3::new(-0.8, -0.7, -0.5).normalize();
            let x = Vector3::y().cross(&z).normalize();
            Matrix3::from_columns(&[x, z.cross(&x), z])
        },
        valid: true,
    };
    let full = format!("step/full ({} points vs 640x480)", model.control_points.len());
    for (name, perception) in [
        (full.as_str(), Perception::Depth(DistanceEngine::new(vec![cam.clone()]).unwrap())),
        ("step/without depth evaluation", Perception::Disabled),
    ] {
        let mut ctl =
            Controller::new(model.clone(), ControllerParams::default(), perception).unwrap();
        let mut t = 0.0;
        c.bench_function(name, |b| {
            b.iter(|| {
                t += 1e-6;
                let h = HeadSample { t, ..head };
                let input = StepInput {
                    t,
                    q: &q,
                    qd: &qd,
                    head: Some(&h),
                    depth: Some(DepthInput { frames: &frames, stamp: t }),
                };
                black_box(ctl.step(black_box(&input)).unwrap().q[0])
            })
        });
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
