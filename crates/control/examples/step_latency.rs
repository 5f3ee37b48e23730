//! Per-step latency distribution of the full controller step (median, p99, max), which
//! criterion's mean/median do not give: `cargo run --release -p tandem-control --example
//! step_latency (steps)`. The figures go to docs/benchmarks.md.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use tandem_control::{Controller, ControllerParams, DepthInput, HeadSample, Perception, StepInput};
use tandem_depth::{Camera, Capsule, DepthImage, DistanceEngine, render_capsules};
use tandem_model::RobotModel;

fn main() {
    let steps: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let model = RobotModel::builtin("lwr4").expect("built-in robot");
    let p = Vector3::new(1.5, 0.0, 1.2);
    let z = (Vector3::new(0.0, 0.0, 0.6) - p).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let cam = Camera::kinect_v1()
        .with_pose(Matrix3::from_columns(&[x, z.cross(&x), z]), p)
        .expect("camera");
    // A person 1.1 m to the side of the robot, 1 m from the camera, a hand reaching toward the tool.
    let c = |a: [f64; 3], b: [f64; 3], r| Capsule {
        a: Vector3::from(a),
        b: Vector3::from(b),
        radius: r,
    };
    let person = [
        c([0.8, 0.7, 0.9], [0.8, 0.7, 1.4], 0.17),
        c([0.8, 0.7, 1.65], [0.8, 0.7, 1.65], 0.11),
        c([0.8, 0.6, 0.0], [0.8, 0.6, 0.85], 0.08),
        c([0.8, 0.8, 0.0], [0.8, 0.8, 0.85], 0.08),
        c([0.8, 0.5, 1.4], [0.55, 0.3, 1.15], 0.05),
    ];
    let mut frame = DepthImage::for_camera(&cam);
    frame.fill_no_reading();
    render_capsules(&cam, &person, 0.0, &mut frame).expect("render");
    let frames = [&frame];
    let head_rotation = {
        let z = Vector3::new(-0.8, -0.7, -0.5).normalize();
        let x = Vector3::y().cross(&z).normalize();
        Matrix3::from_columns(&[x, z.cross(&x), z])
    };
    let full = format!("full step ({} points vs 640x480)", model.control_points.len());
    for (name, perception) in [
        (full.as_str(), Perception::Depth(DistanceEngine::new(vec![cam.clone()]).expect("engine"))),
        ("step without depth evaluation", Perception::Disabled),
    ] {
        let mut ctl = Controller::new(model.clone(), ControllerParams::default(), perception)
            .expect("controller");
        let (mut q, mut qd) = (vec![0.2, 0.6, -0.1, -1.2, 0.1, 0.8, 0.0], vec![0.0; 7]);
        let mut times = Vec::with_capacity(steps);
        for k in 0..steps {
            let t = k as f64 * 0.005;
            let h = HeadSample {
                t,
                position: Vector3::new(0.8, 0.7 + 0.1 * (t * 0.5).sin(), 1.65),
                rotation: head_rotation,
                valid: true,
            };
            let input = StepInput {
                t,
                q: &q,
                qd: &qd,
                head: Some(&h),
                depth: Some(DepthInput { frames: &frames, stamp: t }),
            };
            let began = Instant::now();
            let out = *ctl.step(&input).expect("step");
            times.push(began.elapsed().as_nanos() as f64 / 1000.0);
            q.copy_from_slice(out.q());
            qd.copy_from_slice(out.qd());
        }
        times.sort_by(f64::total_cmp);
        let at = |f: f64| times[((times.len() - 1) as f64 * f) as usize];
        println!(
            "{name}: {steps} steps, median {:.1} µs, p99 {:.1} µs, max {:.1} µs",
            at(0.5),
            at(0.99),
            at(1.0)
        );
    }
}
