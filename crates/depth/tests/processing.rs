//! Self-removal and the speckle filter.
//! - A robot (a chain of capsules built here) alone in the scene, rendered as the camera sees it
//!   (true geometry, up to 1 cm of calibration error, 16UC1 quantisation), leaves no obstacle
//!   pixel within ρ of any of its control points, at 100 random configurations.
//! - A hand (sphere) 5 cm from the forearm is still seen, its clearance close to the exact one.
//! - Planted speckle is removed; real surfaces survive; property tests of the filter.

mod common;

use common::{Rng, look_at};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;
use tandem_depth::{
    Ball, Camera, Capsule, DepthImage, DepthRange, DistanceEngine, DistanceParams, FrameProcessor,
    PointDistance, ProcessingParams, SpeckleParams, render_capsules,
};

/// The paper's camera placement (docs/equations.md, "Sensors"): 1.5 m in front of the robot base,
/// 1.2 m high.
fn camera() -> Camera {
    let eye = Vector3::new(1.5, 0.0, 1.2);
    Camera::kinect_v1().with_pose(look_at(eye, Vector3::new(0.0, 0.0, 0.6)), eye).unwrap()
}

/// An LWR-like chain at a random configuration: joint points, its capsules and its 9 control
/// points (4 on the upper arm, 4 on the forearm, 1 at the tool tip).
fn robot(rng: &mut Rng) -> (Vec<Vector3<f64>>, Vec<Capsule>, Vec<Ball>) {
    let lengths = [0.3105, 0.40, 0.39, 0.078 + 0.132];
    let radii = [0.08, 0.07, 0.07, 0.04];
    let mut p = vec![Vector3::zeros()];
    let mut r = Rotation3::identity();
    for (k, l) in lengths.iter().enumerate() {
        if k > 0 {
            r *= Rotation3::from_euler_angles(
                rng.uniform(-1.5, 1.5),
                rng.uniform(-1.5, 1.5),
                rng.uniform(-3.0, 3.0),
            );
        }
        let next = p[k] + r * Vector3::new(0.0, 0.0, *l);
        p.push(next);
    }
    let capsules: Vec<Capsule> =
        (0..4).map(|k| Capsule { a: p[k], b: p[k + 1], radius: radii[k] }).collect();
    let mut cps = vec![];
    for seg in [1, 2] {
        for j in 1..=4 {
            cps.push(Ball {
                p_world: p[seg] + (p[seg + 1] - p[seg]) * (j as f64 / 4.0),
                radius: radii[seg],
            });
        }
    }
    cps.push(Ball { p_world: p[4], radius: radii[3] });
    (p, capsules, cps)
}

/// What the camera sees: a far wall (3.9 m) and `things`, quantised to millimetres.
fn observe(cam: &Camera, things: &[Capsule]) -> DepthImage {
    let mut img = common::wall(cam, 3.9);
    render_capsules(cam, things, 0.0, &mut img).unwrap();
    let i = *cam.intrinsics();
    let mm: Vec<f32> = (0..i.height)
        .flat_map(|v| (0..i.width).map(move |u| (u, v)))
        .map(|(u, v)| img.get(u, v).map_or(0.0, |d| (d * 1000.0).round() / 1000.0))
        .collect();
    img.load_metres(&mm, cam.range()).unwrap();
    img
}

/// On failure: the readings left near a control point, with their distance to every link.
fn report_leftovers(cam: &Camera, frame: &DepthImage, real: &[Capsule], p: Vector3<f64>) {
    let i = *cam.intrinsics();
    let pixels = (0..i.height).flat_map(|v| (0..i.width).map(move |u| (u, v)));
    for (u, v, d) in pixels.filter_map(|(u, v)| frame.get(u, v).map(|d| (u, v, d))) {
        let pw = cam.cam_to_world(&i.unproject(u as f64, v as f64, d as f64));
        if (pw - p).norm() < 0.4 {
            let sd: Vec<f64> = real.iter().map(|c| c.signed_distance(&pw)).collect();
            eprintln!("left: pixel ({u}, {v}) depth {d}, distance to each link {sd:?}");
        }
    }
}

#[test]
fn robot_alone_leaves_nothing_within_rho_of_its_control_points() {
    let cam = camera();
    let engine = DistanceEngine::new(vec![cam.clone()]).unwrap();
    let mut proc = FrameProcessor::new(&cam);
    let params = ProcessingParams::default();
    let dist = DistanceParams::default();
    let mut rng = Rng::new(21);
    let mut out = [PointDistance::default(); 9];
    let mut seen_pixels = 0;
    for config in 0..100 {
        let (_, capsules, cps) = robot(&mut rng);
        // The real robot is off the model by up to 1 cm (calibration error).
        let err =
            Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0))
                * 0.0058;
        let real: Vec<Capsule> =
            capsules.iter().map(|c| Capsule { a: c.a + err, b: c.b + err, ..*c }).collect();
        let mut frame = observe(&cam, &real);
        let before = frame.valid_count();
        // Without self-removal the arm sees itself.
        engine.evaluate(&[&frame], &cps, &dist, &mut out).unwrap();
        assert!(out.iter().any(|o| o.h > 0), "config {config}: the robot is not in view");
        let stats = proc.process(&cam, &params, &capsules, &mut frame).unwrap();
        seen_pixels += stats.removed_robot;
        assert_eq!(frame.valid_count(), before - stats.removed_robot - stats.removed_speckle);
        engine.evaluate(&[&frame], &cps, &dist, &mut out).unwrap();
        for (k, o) in out.iter().enumerate() {
            if o.h > 0 {
                report_leftovers(&cam, &frame, &real, cps[k].p_world);
            }
            assert_eq!(
                o.h, 0,
                "config {config}: control point {k} still sees {} pixels, nearest {:?}",
                o.h, o.d_min
            );
        }
    }
    eprintln!("100 configurations: {seen_pixels} robot pixels removed in all, none left within ρ");
}

#[test]
fn a_hand_five_cm_from_the_forearm_is_still_seen() {
    let cam = camera();
    let engine = DistanceEngine::new(vec![cam.clone()]).unwrap();
    let params = ProcessingParams::default();
    let dist = DistanceParams::default();
    let mut rng = Rng::new(5);
    let mut out = [PointDistance::default(); 9];
    let (mut tested, mut kept) = (0, 1f64);
    while tested < 20 {
        let (p, capsules, cps) = robot(&mut rng);
        let (elbow, wrist) = (p[2], p[3]);
        let axis = (wrist - elbow).normalize();
        let mid = (elbow + wrist) / 2.0;
        let view = (mid - cam.p_cam_in_world()).normalize();
        let side = axis.cross(&view);
        if side.norm() < 0.5 || cam.world_to_cam(&mid).z < 0.8 {
            continue; // forearm seen end-on or too close to the camera
        }
        let hand_r = 0.04;
        for (name, dir) in [("beside", side.normalize()), ("in front", -view)] {
            let centre = mid + dir * (0.07 + 0.05 + hand_r);
            let hand = Capsule::sphere(centre, hand_r);
            if capsules.iter().any(|c| c.signed_distance(&centre) < 0.05 + hand_r - 1e-9) {
                continue; // another link is nearer than the forearm
            }
            let mut frame = observe(&cam, &[capsules.as_slice(), &[hand]].concat());
            let mut hand_only = DepthImage::for_camera(&cam);
            render_capsules(&cam, &[hand], 0.0, &mut hand_only).unwrap();
            let hand_pixels = |f: &DepthImage| {
                let i = *cam.intrinsics();
                (0..i.height)
                    .flat_map(|v| (0..i.width).map(move |u| (u, v)))
                    .filter(|&(u, v)| matches!((hand_only.get(u, v), f.get(u, v)), (Some(h), Some(d)) if (d - h).abs() < 0.01))
                    .count()
            };
            let (drawn, visible) = (hand_only.valid_count(), hand_pixels(&frame));
            if drawn < 50 || visible < drawn / 2 {
                continue; // the hand is out of view or hidden behind the robot
            }
            // Each case is a scene of its own: a processor without memory of another.
            FrameProcessor::new(&cam).process(&cam, &params, &capsules, &mut frame).unwrap();
            kept = kept.min(hand_pixels(&frame) as f64 / visible as f64);
            engine.evaluate(&[&frame], &cps, &dist, &mut out).unwrap();
            // The forearm's control point nearest to the hand.
            let (k, exact) = (4..8)
                .map(|k| (k, (cps[k].p_world - centre).norm() - hand_r - cps[k].radius))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            let got = out[k].d_min.unwrap_or_else(|| panic!("hand {name} not seen: {:?}", out[k]));
            assert!(out[k].h > 0);
            // Beside the arm the hand's near side is visible; in front, the margin hides the
            // hand's back (≤ 5 cm) so the clearance seen is larger, still well within ρ.
            let slack = if name == "beside" { 0.02 } else { 0.12 };
            assert!(
                got <= exact + slack && got >= exact - 0.02,
                "hand {name}: clearance {got} vs exact {exact}"
            );
            tested += 1;
        }
    }
    eprintln!(
        "hand at 5 cm: {tested} cases, at least {:.0}% of its visible pixels kept",
        kept * 100.0
    );
    // The self-removal takes nothing of the hand (100 % kept on 2026-12-22): a mask wider
    // than the padding would eat its near side while leaving the nearest pixel.
    assert!(kept >= 0.9, "only {:.0}% of the hand's pixels kept", kept * 100.0);
}

#[test]
fn planted_speckle_is_removed_and_surfaces_survive() {
    let cam = Camera::kinect_v1();
    let mut rng = Rng::new(9);
    let mut frame = common::wall(&cam, 3.9);
    let i = *cam.intrinsics();
    // A person-like blob at 1.5 m survives; speckle at 1.0 m (single pixels and pairs) goes.
    render_capsules(&cam, &[Capsule::sphere(Vector3::new(0.3, 0.0, 1.5), 0.2)], 0.0, &mut frame)
        .unwrap();
    let mut m: Vec<f32> = (0..i.height)
        .flat_map(|v| (0..i.width).map(move |u| (u, v)))
        .map(|(u, v)| frame.get(u, v).unwrap_or(0.0))
        .collect();
    let mut planted = vec![];
    for _ in 0..300 {
        let (u, v) = (2 + rng.below(i.width as usize - 4), 2 + rng.below(i.height as usize - 4));
        let d = rng.uniform(0.6, 1.2) as f32;
        m[v * i.width as usize + u] = d;
        planted.push((u, v));
        if rng.below(2) == 0 {
            m[v * i.width as usize + u + 1] = d + 0.005; // a pair
            planted.push((u + 1, v));
        }
    }
    let clean = frame.clone();
    frame.load_metres(&m, cam.range()).unwrap();
    let engine = DistanceEngine::new(vec![cam.clone()]).unwrap();
    let pts: Vec<Ball> = planted
        .iter()
        .take(50)
        .map(|&(u, v)| Ball {
            p_world: i.unproject(
                u as f64,
                v as f64,
                frame.get(u as u32, v as u32).unwrap() as f64 - 0.1,
            ),
            radius: 0.0,
        })
        .collect();
    let mut out = vec![PointDistance::default(); pts.len()];
    engine.evaluate(&[&frame], &pts, &DistanceParams::default(), &mut out).unwrap();
    assert!(out.iter().all(|o| o.d_min.unwrap() < 0.11), "speckle is seen before filtering");
    let mut proc = FrameProcessor::new(&cam);
    let stats = proc.process(&cam, &ProcessingParams::default(), &[], &mut frame).unwrap();
    assert!(
        stats.removed_speckle >= planted.len() - 5,
        "removed {} of {}",
        stats.removed_speckle,
        planted.len()
    );
    for &(u, v) in &planted {
        if let Some(d) = frame.get(u as u32, v as u32) {
            assert!(d > 1.3, "speckle at ({u}, {v}) survived");
        }
    }
    // After filtering, the points see what they see in the frame without speckle.
    let mut clean_out = out.clone();
    engine.evaluate(&[&clean], &pts, &DistanceParams::default(), &mut clean_out).unwrap();
    engine.evaluate(&[&frame], &pts, &DistanceParams::default(), &mut out).unwrap();
    for (o, c) in out.iter().zip(&clean_out) {
        assert!(
            o.d_min.unwrap_or(1.0) >= c.d_min.unwrap_or(1.0) - 1e-9,
            "speckle still stops the robot: {o:?} vs {c:?}"
        );
    }
    // The sphere (≈ 110 px wide) is intact but for at most a few rim pixels.
    let centre = cam.intrinsics().project(&Vector3::new(0.3, 0.0, 1.5));
    assert!(frame.get(centre.0 as u32, centre.1 as u32).is_some());
    // Disabled: nothing changes.
    let mut again = frame.clone();
    frame.load_metres(&m, cam.range()).unwrap();
    again.load_metres(&m, cam.range()).unwrap();
    let off = ProcessingParams {
        speckle: SpeckleParams { enabled: false, ..Default::default() },
        ..Default::default()
    };
    proc.process(&cam, &off, &[], &mut again).unwrap();
    assert_eq!(again, frame);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// The filter only removes (never adds nor changes a reading), keeps every pixel of a blob
    /// of 2×2 or more at one depth, and removes every pixel with fewer than k supporters; on
    /// frames from 1 × 1 to 24 × 18 (rows padded to 16 or 32 pixels, borders, no interior).
    #[test]
    fn speckle_filter_properties(seed in any::<u64>(), fill in 0.0f64..1.0, k in 0u8..=8, w in 1u32..=24, h in 1u32..=18) {
        let mut rng = Rng::new(seed);
        let r = DepthRange { min_m: 0.3, max_m: 5.0 };
        let m: Vec<f32> = (0..w * h).map(|_| if rng.uniform(0.0, 1.0) < fill { [1.0f32, 1.01, 2.0, 3.5][rng.below(4)] } else { 0.0 }).collect();
        let mut img = DepthImage::new(w, h).unwrap();
        img.load_metres(&m, &r).unwrap();
        let before = img.clone();
        let cam = Camera::new(tandem_depth::Intrinsics { width: w, height: h, fx: 20.0, fy: 20.0, cx: w as f64 / 2.0, cy: h as f64 / 2.0 }, r, nalgebra::Matrix3::identity(), Vector3::zeros()).unwrap();
        let params = ProcessingParams { speckle: SpeckleParams { min_support: k, ..Default::default() }, ..Default::default() };
        FrameProcessor::new(&cam).process(&cam, &params, &[], &mut img).unwrap();
        for v in 0..h {
            for u in 0..w {
                let d0 = before.get(u, v);
                let d1 = img.get(u, v);
                prop_assert!(d1.is_none() || d1 == d0);
                if let Some(d) = d0 {
                    let tol = 0.03 + 0.0042 * d * d;
                    let mut support = 0;
                    for dv in -1i32..=1 {
                        for du in -1i32..=1 {
                            let n = before.get((u as i32 + du) as u32, (v as i32 + dv) as u32);
                            if let (true, Some(n)) = ((du, dv) != (0, 0), n) {
                                support += ((n - d).abs() <= tol) as u8;
                            }
                        }
                    }
                    prop_assert_eq!(d1.is_some(), support >= k, "pixel ({}, {}) support {} k {}", u, v, support, k);
                }
            }
        }
    }
}

#[test]
fn processing_rejects_bad_input() {
    let cam = Camera::kinect_v1();
    let mut proc = FrameProcessor::new(&cam);
    let mut wrong = DepthImage::new(320, 240).unwrap();
    let ok = ProcessingParams::default();
    assert!(proc.process(&cam, &ok, &[], &mut wrong).is_err());
    let mut frame = DepthImage::for_camera(&cam);
    let nan = Capsule { a: Vector3::new(f64::NAN, 0.0, 1.0), b: Vector3::zeros(), radius: 0.1 };
    let neg = Capsule::sphere(Vector3::new(0.0, 0.0, 1.0), -0.1);
    assert!(proc.process(&cam, &ok, &[nan], &mut frame).is_err());
    assert!(proc.process(&cam, &ok, &[neg], &mut frame).is_err());
    let mut bad = ok;
    bad.self_removal.padding_m = f64::NAN;
    assert!(proc.process(&cam, &bad, &[], &mut frame).is_err());
    for tolerance in [f64::NAN, -0.01, f64::INFINITY] {
        let mut bad = ok;
        bad.self_removal.static_tolerance_m = tolerance;
        assert!(proc.process(&cam, &bad, &[], &mut frame).is_err(), "{tolerance}");
    }
    let mut bad = ok;
    bad.speckle.min_support = 9;
    assert!(proc.process(&cam, &bad, &[], &mut frame).is_err());
    // The camera inside a capsule: every reading explained by it (depth 0) within the margin.
    let mut near = common::wall(&cam, 0.45);
    proc.process(&cam, &ok, &[Capsule::sphere(Vector3::zeros(), 0.3)], &mut near).unwrap();
    assert_eq!(near.valid_count(), 640 * 480);
    let mut near2 = common::wall(&cam, 0.45);
    let deep = ProcessingParams {
        self_removal: tandem_depth::SelfRemovalParams { shadow_m: 0.5, ..Default::default() },
        ..ok
    };
    // A fresh processor: this one remembers the wall of the frame before at those pixels.
    let mut proc = FrameProcessor::new(&cam);
    proc.process(&cam, &deep, &[Capsule::sphere(Vector3::zeros(), 0.3)], &mut near2).unwrap();
    assert_eq!(near2.valid_count(), 0);
}

/// After self-removal no reading is left inside any padded robot capsule, whatever the angle
/// between the rays and the links (rays nearly along a link's axis, rays slipping between two
/// links of a padded silhouette) and with depth noise on the robot's own pixels.
#[test]
fn no_reading_survives_inside_a_padded_capsule() {
    use tandem_depth::nalgebra::Vector3;
    use tandem_depth::{
        Camera, Capsule, DepthImage, FrameProcessor, ProcessingParams, render_capsules,
    };
    let cam = Camera::kinect_v1();
    let params = ProcessingParams::default();
    let pad = params.self_removal.padding_m;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = |lo: f64, hi: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
    };
    for case in 0..60 {
        // A three-link chain in front of the camera, some links nearly along the optical axis.
        let mut p = Vector3::new(uniform(-0.4, 0.4), uniform(-0.3, 0.3), uniform(0.9, 1.6));
        let mut links = Vec::new();
        for _ in 0..3 {
            let dir = Vector3::new(uniform(-0.3, 0.3), uniform(-0.3, 0.3), uniform(-1.0, 1.0))
                .normalize();
            let q = p + dir * uniform(0.2, 0.4);
            links.push(Capsule { a: p, b: q, radius: uniform(0.04, 0.08) });
            p = q;
        }
        let mut img = DepthImage::for_camera(&cam);
        img.fill_no_reading();
        render_capsules(&cam, &links, 0.0, &mut img).unwrap();
        // Kinect-like noise on every reading (σ = 1.4e-3 z²).
        let mut metres = vec![0.0f32; 640 * 480];
        for v in 0..480 {
            for u in 0..640 {
                metres[v * 640 + u] = img.get(u as u32, v as u32).map_or(0.0, |z| {
                    let n = (uniform(-1.0, 1.0) + uniform(-1.0, 1.0) + uniform(-1.0, 1.0))
                        * 1.4e-3
                        * (z as f64).powi(2);
                    (z as f64 + n) as f32
                });
            }
        }
        img.load_metres(&metres, cam.range()).unwrap();
        FrameProcessor::new(&cam).process(&cam, &params, &links, &mut img).unwrap();
        let intr = *cam.intrinsics();
        for v in 0..480u32 {
            for u in 0..640u32 {
                if let Some(z) = img.get(u, v) {
                    let pt = cam.cam_to_world(&intr.unproject(u as f64, v as f64, z as f64));
                    for c in &links {
                        assert!(
                            c.signed_distance(&pt) > pad,
                            "case {case}: pixel ({u}, {v}) at {z} m left inside a padded link"
                        );
                    }
                }
            }
        }
    }
}
