//! Benchmarks of the simulator's budget (docs/benchmarks.md, "Simulator"): rendering one
//! 640×480 frame of experiment 1's scene, the robot's removal from it, and one cycle of ground
//! truth (`World::ground_truth`: every robot shape against every body part, the moving ones
//! against every obstacle).

use criterion::{Criterion, criterion_group, criterion_main};
use tandem_depth::{Capsule, DepthImage, FrameProcessor, ProcessingParams};
use tandem_model::{KinematicsData, forward_kinematics};
use tandem_sim::Scenario;
use tandem_sim::camera::SimCamera;
use tandem_sim::geometry::Solid;
use tandem_sim::rng::Rng;
use tandem_sim::world::{World, shape_solid};

fn bench(c: &mut Criterion) {
    let scenario = Scenario::resolve("experiment-1").expect("shipped scenario");
    let world = World::new(&scenario).expect("world");
    let model = &world.model;
    let mut kin = KinematicsData::new(model);
    let q: Vec<f64> = scenario.robot.q0_deg.iter().map(|d| d.to_radians()).collect();
    forward_kinematics(model, &mut kin, &q, &[0.0; 7]).expect("kinematics");
    let robot: Vec<Solid> =
        (0..model.collision.len()).map(|i| shape_solid(&kin.collision_world(model, i))).collect();
    let capsules: Vec<Capsule> = robot
        .iter()
        .filter_map(|s| match *s {
            Solid::Capsule { a, b, radius } => Some(Capsule { a, b, radius }),
            Solid::Cuboid { .. } => None,
        })
        .collect();
    let mut cam = SimCamera::from_spec(&scenario.camera[0]).expect("camera");
    cam.set_static(&world.static_solids()).expect("static");
    let mut scene = Vec::new();
    world.dynamic_scene(33.5, &mut scene);
    scene.extend_from_slice(&robot);
    let mut image = DepthImage::for_camera(cam.camera());
    let mut rng = Rng::new(1);
    c.bench_function("render_frame_experiment_1", |b| {
        b.iter(|| cam.render(&scene, &mut rng, &mut image).expect("render"))
    });
    let mut processor = FrameProcessor::new(cam.camera());
    let params = ProcessingParams::default();
    let mut rendered = image.clone();
    cam.render(&scene, &mut rng, &mut rendered).expect("render");
    c.bench_function("remove_robot_experiment_1", |b| {
        b.iter(|| {
            image.clone_from(&rendered);
            processor.process(cam.camera(), &params, &capsules, &mut image).expect("process")
        })
    });
    let mut full = Vec::new();
    world.scene(33.5, &mut full);
    let mut gt = vec![0.0; 1 + world.obstacles.len()];
    c.bench_function("ground_truth_cycle_experiment_1", |b| {
        b.iter(|| world.ground_truth(&kin, &full, &mut gt))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
