//! The region of surveillance loses nothing: the windowed evaluation equals the same kernel over
//! the whole image bit for bit, and an independent f64 brute force to f32 precision, on random
//! frames, cameras and control points (off-axis, near and beyond the border, behind the
//! camera). Every kernel variant gives the same bits as its portable twin.
//! Cases: `TANDEM_DEPTH_CASES` (default 3000).

mod common;

use common::{Rng, cases, reference};
use nalgebra::{Matrix3, Rotation3, Vector3};
use tandem_depth::{
    Ball, Camera, DepthImage, DepthRange, DistanceEngine, DistanceParams, Intrinsics, Kernel,
    PointDistance,
};

fn random_camera(rng: &mut Rng) -> Camera {
    let width = 16 + rng.below(150) as u32;
    let height = 8 + rng.below(120) as u32;
    let f = rng.uniform(40.0, 400.0);
    let intr = Intrinsics {
        width,
        height,
        fx: f,
        fy: f * rng.uniform(0.8, 1.25),
        cx: width as f64 * rng.uniform(0.2, 0.8),
        cy: height as f64 * rng.uniform(0.2, 0.8),
    };
    let r = Rotation3::from_euler_angles(
        rng.uniform(-3.0, 3.0),
        rng.uniform(-1.5, 1.5),
        rng.uniform(-3.0, 3.0),
    );
    let t = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
    Camera::new(intr, DepthRange { min_m: 0.3, max_m: 5.0 }, r.into_inner(), t).unwrap()
}

/// A tilted plane with bumps, noise and holes.
fn random_frame(rng: &mut Rng, cam: &Camera) -> DepthImage {
    let i = *cam.intrinsics();
    let (z0, gx, gy) = (rng.uniform(0.5, 3.0), rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01));
    let holes = rng.uniform(0.0, 0.3);
    // A step to a farther surface and a rectangle with no reading: whole tiles to skip.
    let (split, step) = (rng.uniform(0.0, 1.2) * i.width as f64, rng.uniform(0.0, 2.0));
    let (hu, hv) = (rng.uniform(0.0, i.width as f64), rng.uniform(0.0, i.height as f64));
    let mut m = Vec::with_capacity((i.width * i.height) as usize);
    for v in 0..i.height {
        for u in 0..i.width {
            let far = if (u as f64) > split { step } else { 0.0 };
            let z = z0 + far + gx * u as f64 + gy * v as f64 + rng.uniform(-0.05, 0.05);
            let hole = rng.uniform(0.0, 1.0) < holes
                || ((u as f64 - hu).abs() < 20.0 && (v as f64 - hv).abs() < 12.0);
            m.push(if hole { 0.0 } else { z as f32 });
        }
    }
    let mut img = DepthImage::for_camera(cam);
    img.load_metres(&m, cam.range()).unwrap();
    img
}

/// A control point near a random pixel's reading, or off the image, or behind the camera.
fn random_point(rng: &mut Rng, cam: &Camera, frame: &DepthImage) -> Ball {
    let i = *cam.intrinsics();
    let u = rng.uniform(-0.2, 1.2) * i.width as f64;
    let v = rng.uniform(-0.2, 1.2) * i.height as f64;
    let z = match frame
        .get(u.clamp(0.0, i.width as f64 - 1.0) as u32, v.clamp(0.0, i.height as f64 - 1.0) as u32)
    {
        Some(d) if rng.uniform(0.0, 1.0) < 0.8 => d as f64 + rng.uniform(-0.6, 0.3),
        _ => rng.uniform(-0.5, 3.5),
    };
    let p_cam = if z > 0.05 {
        i.unproject(u, v, z)
    } else {
        Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), z)
    };
    Ball { p_world: cam.cam_to_world(&p_cam), radius: rng.uniform(0.0, 0.1) }
}

#[test]
fn windowed_equals_whole_image_and_reference() {
    let n = cases("TANDEM_DEPTH_CASES", 3000);
    let mut rng = Rng::new(7);
    let (mut compared, mut nonempty, mut worst_d, mut worst_dir) = (0, 0, 0f64, 0f64);
    let mut out = [PointDistance::default(); 4];
    let mut whole = [PointDistance::default(); 4];
    for case in 0..n.div_ceil(4) {
        let ncam = 1 + (case % 3 == 0) as usize;
        let cams: Vec<Camera> = (0..ncam).map(|_| random_camera(&mut rng)).collect();
        let frames: Vec<DepthImage> = cams.iter().map(|c| random_frame(&mut rng, c)).collect();
        let refs: Vec<&DepthImage> = frames.iter().collect();
        let points: Vec<Ball> =
            (0..4).map(|k| random_point(&mut rng, &cams[k % ncam], &frames[k % ncam])).collect();
        let params = DistanceParams {
            rho: rng.uniform(0.05, 0.8),
            frustum_correction: case % 2 == 1,
            ..DistanceParams::default()
        };
        let engine = DistanceEngine::new(cams.clone()).unwrap();
        engine.evaluate(&refs, &points, &params, &mut out).unwrap();
        engine.evaluate_whole_image(&refs, &points, &params, &mut whole).unwrap();
        assert_eq!(out, whole, "case {case}: windowed differs from the whole image");
        for (p, o) in points.iter().zip(&out) {
            let r = reference(&cams, &refs, p, params.rho, params.frustum_correction);
            assert!(
                r.h_strict <= o.h && o.h <= r.h_loose,
                "case {case}: h {} not in [{}, {}]",
                o.h,
                r.h_strict,
                r.h_loose
            );
            compared += 1;
            match (o.d_min, r.d) {
                (Some(d), Some(rd)) => {
                    let err = (d + p.radius - rd).abs();
                    worst_d = worst_d.max(err);
                    assert!(err < 2e-5, "case {case}: D {d} vs reference {rd}");
                    if r.h_strict > 0 && r.sum.norm() > 0.1 * r.h_strict as f64 {
                        nonempty += 1;
                        let ang = o.u_mean.unwrap().angle(&r.sum);
                        // A pixel in the ±1e-5 band may or may not count: each moves the sum by ≤ 1.
                        let band = (r.h_loose - r.h_strict) as f64 / r.sum.norm();
                        if band == 0.0 {
                            worst_dir = worst_dir.max(ang);
                        }
                        assert!(
                            ang < 1e-4 + 2.0 * band,
                            "case {case}: ū_mean off by {ang} rad (h {} in [{}, {}], |sum| {})",
                            o.h,
                            r.h_strict,
                            r.h_loose,
                            r.sum.norm()
                        );
                    }
                }
                (None, Some(rd)) => {
                    assert!(rd > params.rho + p.radius - 1e-5, "case {case}: missed {rd}")
                }
                (Some(d), None) => panic!("case {case}: found {d}, reference nothing"),
                (None, None) => {}
            }
        }
    }
    eprintln!(
        "{compared} points ({nonempty} with a danger zone): worst |ΔD| {worst_d:.2e} m, worst ū_mean angle {worst_dir:.2e} rad"
    );
    assert!(nonempty > compared / 5, "too few points with obstacles nearby: the test is weak");
}

/// Every variant this CPU runs gives the bits of `Portable8`: the result of an episode does not
/// depend on the vector width of the machine it runs on (the 16-lane scan once summed (11) in
/// another order than the 8-lane one, and a campaign shard gave other contacts on AVX-512 than
/// on AVX2).
#[test]
fn every_kernel_variant_gives_the_same_bits() {
    let mut rng = Rng::new(11);
    let cam = Camera::kinect_v1();
    let frame = common::person_frame(&cam);
    let mut variants = vec![];
    for kernel in [Kernel::Avx2, Kernel::Portable16, Kernel::Avx512] {
        if kernel.is_supported() {
            variants.push(kernel);
        } else {
            eprintln!("{kernel:?} not supported on this CPU: not compared");
        }
    }
    let engine = DistanceEngine::new(vec![cam.clone()]).unwrap();
    let mut with_zone = 0;
    for _ in 0..200 {
        let points: Vec<Ball> = (0..5).map(|_| random_point(&mut rng, &cam, &frame)).collect();
        let params = DistanceParams {
            rho: rng.uniform(0.05, 0.6),
            frustum_correction: rng.below(2) == 1,
            ..Default::default()
        };
        let mut reference = [PointDistance::default(); 5];
        let portable8 = engine.clone().with_kernel(Kernel::Portable8).unwrap();
        portable8.evaluate(&[&frame], &points, &params, &mut reference).unwrap();
        with_zone += reference.iter().filter(|r| r.h > 1).count();
        for &kernel in &variants {
            let mut out = [PointDistance::default(); 5];
            let e = engine.clone().with_kernel(kernel).unwrap();
            e.evaluate(&[&frame], &points, &params, &mut out).unwrap();
            assert_eq!(out, reference, "{kernel:?} vs Portable8");
        }
    }
    eprintln!("{with_zone} points with more than one danger-zone pixel");
    assert!(with_zone > 100, "too few points whose sums (11) have several terms: the test is weak");
}

#[test]
fn fusion_is_min_over_cameras_and_union_of_danger_zones() {
    let eye_a = Vector3::new(1.5, 0.0, 1.2);
    let eye_b = Vector3::new(0.0, 1.5, 1.0);
    let target = Vector3::new(0.0, 0.0, 0.6);
    let k = Camera::kinect_v1();
    let a = k.with_pose(common::look_at(eye_a, target), eye_a).unwrap();
    let b = k.with_pose(common::look_at(eye_b, target), eye_b).unwrap();
    let obstacle = [tandem_depth::Capsule::sphere(Vector3::new(0.1, 0.05, 0.7), 0.1)];
    let frame = |c: &Camera| {
        let mut f = DepthImage::for_camera(c);
        tandem_depth::render_capsules(c, &obstacle, 0.0, &mut f).unwrap();
        f
    };
    let (fa, fb) = (frame(&a), frame(&b));
    let points = [
        Ball { p_world: Vector3::new(0.0, 0.0, 0.6), radius: 0.05 },
        Ball { p_world: Vector3::new(0.25, 0.2, 0.8), radius: 0.0 },
    ];
    let params = DistanceParams::default();
    let eval = |cams: Vec<Camera>, frames: &[&DepthImage]| {
        let mut out = [PointDistance::default(); 2];
        DistanceEngine::new(cams).unwrap().evaluate(frames, &points, &params, &mut out).unwrap();
        out
    };
    let both = eval(vec![a.clone(), b.clone()], &[&fa, &fb]);
    let only_a = eval(vec![a.clone()], &[&fa]);
    let only_b = eval(vec![b.clone()], &[&fb]);
    for k in 0..2 {
        let (da, db) = (only_a[k].d_min.unwrap(), only_b[k].d_min.unwrap());
        let best = if da <= db { &only_a[k] } else { &only_b[k] };
        assert_eq!(both[k].d_min, Some(da.min(db)));
        assert_eq!(both[k].nearest, best.nearest);
        assert_eq!(both[k].u_min, best.u_min);
        assert_eq!(both[k].h, only_a[k].h + only_b[k].h);
        let r = reference(&[a.clone(), b.clone()], &[&fa, &fb], &points[k], params.rho, false);
        assert!(both[k].u_mean.unwrap().angle(&r.sum) < 1e-4);
    }
    // A camera that sees nothing changes nothing.
    let empty = DepthImage::for_camera(&b);
    let with_empty = eval(vec![a.clone(), b.clone()], &[&fa, &empty]);
    assert_eq!(with_empty, only_a);
    let _ = Matrix3::<f64>::identity();
}

/// Frames written by the renderer and by processing keep their tile bounds valid: windowed
/// (with tile skipping) = whole image (without) on rendered, then processed, frames.
#[test]
fn rendered_and_processed_frames_keep_tile_bounds_valid() {
    let mut rng = Rng::new(23);
    let cam = Camera::kinect_v1();
    let engine = DistanceEngine::new(vec![cam.clone()]).unwrap();
    let mut proc = tandem_depth::FrameProcessor::new(&cam);
    let (mut out, mut whole) = ([PointDistance::default(); 8], [PointDistance::default(); 8]);
    for case in 0..20 {
        let mut frame = common::person_frame(&cam);
        let caps: Vec<tandem_depth::Capsule> = (0..3)
            .map(|_| {
                let a = Vector3::new(
                    rng.uniform(-0.8, 0.8),
                    rng.uniform(-0.6, 0.6),
                    rng.uniform(0.8, 3.0),
                );
                let b = a + Vector3::new(
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.3, 0.3),
                );
                tandem_depth::Capsule { a, b, radius: rng.uniform(0.03, 0.15) }
            })
            .collect();
        tandem_depth::render_capsules(&cam, &caps[..2], 0.0, &mut frame).unwrap();
        if case % 2 == 0 {
            proc.process(&cam, &Default::default(), &caps[1..], &mut frame).unwrap();
        }
        let points: Vec<Ball> = (0..8).map(|_| random_point(&mut rng, &cam, &frame)).collect();
        let params = DistanceParams { frustum_correction: case % 3 == 0, ..Default::default() };
        engine.evaluate(&[&frame], &points, &params, &mut out).unwrap();
        engine.evaluate_whole_image(&[&frame], &points, &params, &mut whole).unwrap();
        assert_eq!(out, whole, "case {case}");
    }
}
