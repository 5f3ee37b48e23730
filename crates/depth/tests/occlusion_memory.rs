//! The occlusion memory of self-removal (docs/depth.md, "Occlusion memory"; equations.md C9):
//! a body the arm moves up to stays seen where self-removal alone would erase it, a body that
//! has left is not brought back, a hidden body is forgotten after `memory_frames` frames, the
//! robot's own pixels never come back, and `memory_frames = 0` is the memoryless processing.

use tandem_depth::nalgebra::Vector3;
use tandem_depth::{
    Camera, Capsule, DepthImage, FrameProcessor, ProcessingParams, SelfRemovalParams,
    render_capsules,
};

mod common;

/// A forearm-like link along x at depth 1.5 m, its end at `x_end` (the camera at the origin
/// looking along +z).
fn link(x_end: f64) -> Capsule {
    Capsule {
        a: Vector3::new(x_end - 0.35, 0.0, 1.5),
        b: Vector3::new(x_end, 0.0, 1.5),
        radius: 0.05,
    }
}

/// What the camera sees: a wall at 3.9 m and `things`.
fn observe(cam: &Camera, things: &[Capsule]) -> DepthImage {
    let mut img = common::wall(cam, 3.9);
    render_capsules(cam, things, 0.0, &mut img).unwrap();
    img
}

/// The pixels (u, v) of `body` rendered alone, with its depth there.
fn pixels_of(cam: &Camera, body: Capsule) -> Vec<(u32, u32, f32)> {
    let mut img = DepthImage::for_camera(cam);
    img.fill_no_reading();
    render_capsules(cam, &[body], 0.0, &mut img).unwrap();
    let i = *cam.intrinsics();
    (0..i.height)
        .flat_map(|v| (0..i.width).map(move |u| (u, v)))
        .filter_map(|(u, v)| img.get(u, v).map(|d| (u, v, d)))
        .collect()
}

fn params(memory_frames: u32) -> ProcessingParams {
    ProcessingParams {
        self_removal: SelfRemovalParams { memory_frames, ..Default::default() },
        ..Default::default()
    }
}

/// A static ball 1 cm from where the link's end arrives, inside its padding: seen in the first
/// frame; in the second (the link moved up to it) self-removal alone erases the part of it
/// inside the padded silhouette, the memory keeps every one of those pixels at its reading.
#[test]
fn a_body_the_arm_moves_up_to_stays_seen() {
    let cam = Camera::kinect_v1();
    let ball = Capsule::sphere(Vector3::new(0.10, 0.0, 1.5), 0.04);
    let (before, after) = (link(-0.15), link(0.0));
    assert!((after.signed_distance(&ball.a) - ball.radius - 0.01).abs() < 1e-9);
    let ball_px = pixels_of(&cam, ball);
    let run = |p: &ProcessingParams| {
        let mut proc = FrameProcessor::new(&cam);
        let mut first = observe(&cam, &[before, ball]);
        proc.process(&cam, p, &[before], &mut first).unwrap();
        let mut second = observe(&cam, &[after, ball]);
        let stats = proc.process(&cam, p, &[after], &mut second).unwrap();
        (first, second, stats, proc.virtual_depth().clone())
    };
    let (first, second, stats, padded) = run(&ProcessingParams::default());
    let (_, alone, alone_stats, _) = run(&params(0));
    // The ball's pixels the padded link covers in the second frame.
    let covered: Vec<_> =
        ball_px.iter().filter(|(u, v, _)| padded.get(*u, *v).is_some()).copied().collect();
    assert!(covered.len() > 30, "{} ball pixels under the padded link", covered.len());
    let all_seen_first = ball_px.iter().all(|(u, v, d)| first.get(*u, *v) == Some(*d));
    assert!(all_seen_first, "the ball is whole in the first frame");
    let erased = covered.iter().filter(|(u, v, _)| alone.get(*u, *v).is_none()).count();
    assert!(erased * 10 >= covered.len() * 9, "without memory {erased}/{} erased", covered.len());
    for (u, v, d) in &covered {
        assert_eq!(second.get(*u, *v), Some(*d), "ball pixel ({u}, {v}) lost");
    }
    assert!(stats.restored >= erased && alone_stats.restored == 0);
    assert_eq!(stats.removed_robot + stats.restored, alone_stats.removed_robot);
}

/// A ball 0.3 m in front of where the link arrives, gone when it arrives: the link now seen
/// at those pixels says the ball is not there, and nothing of it comes back.
#[test]
fn a_body_that_left_is_not_brought_back() {
    let cam = Camera::kinect_v1();
    let ball = Capsule::sphere(Vector3::new(-0.1, 0.0, 1.2), 0.04);
    let (before, after) = (link(-0.5), link(0.0));
    let mut proc = FrameProcessor::new(&cam);
    let mut first = observe(&cam, &[before, ball]);
    proc.process(&cam, &ProcessingParams::default(), &[before], &mut first).unwrap();
    let ball_px = pixels_of(&cam, ball);
    assert!(ball_px.iter().all(|(u, v, d)| first.get(*u, *v) == Some(*d)));
    let mut second = observe(&cam, &[after]);
    proc.process(&cam, &ProcessingParams::default(), &[after], &mut second).unwrap();
    let covered = ball_px.iter().filter(|(u, v, _)| proc.virtual_depth().get(*u, *v).is_some());
    assert!(covered.count() * 10 >= ball_px.len() * 9, "the link arrives in front of the ball");
    // The wall behind the link is remembered (the camera saw it there); the ball is not.
    let left = ball_px.iter().filter(|(u, v, _)| second.get(*u, *v).is_some_and(|d| d < 3.8));
    assert_eq!(left.count(), 0);
}

/// A ball behind the link's path, seen, then hidden by the link parked in front of it: it is
/// kept for `memory_frames` frames and then forgotten (the default's 15 frames included).
#[test]
fn a_hidden_body_is_forgotten_after_memory_frames() {
    let cam = Camera::kinect_v1();
    let ball = Capsule::sphere(Vector3::new(-0.1, 0.0, 1.62), 0.05);
    let (before, after) = (link(-0.5), link(0.0));
    for memory in [0u32, 1, 4, SelfRemovalParams::default().memory_frames] {
        let mut proc = FrameProcessor::new(&cam);
        let mut first = observe(&cam, &[before, ball]);
        proc.process(&cam, &params(memory), &[before], &mut first).unwrap();
        let mut restored = Vec::new();
        for _ in 0..20 {
            let mut frame = observe(&cam, &[after, ball]);
            restored
                .push(proc.process(&cam, &params(memory), &[after], &mut frame).unwrap().restored);
        }
        let kept = restored.iter().take_while(|&&r| r > 0).count();
        let expected = (memory as usize).min(restored.len());
        assert_eq!(kept, expected, "memory {memory}: restored per frame {restored:?}");
        assert!(restored[kept..].iter().all(|&r| r == 0), "{restored:?}");
    }
}

/// A link sweeping through the image for 40 frames in front of a wall, alone: no reading is
/// ever left within 0.25 m of it (the memory brings back the wall behind it, never the link).
#[test]
fn the_robots_own_pixels_never_come_back() {
    let cam = Camera::kinect_v1();
    let mut proc = FrameProcessor::new(&cam);
    let i = *cam.intrinsics();
    let mut restored = 0;
    for k in 0..40 {
        let x = -0.6 + 0.03 * k as f64;
        let l = Capsule {
            a: Vector3::new(x - 0.3, -0.1, 1.4),
            b: Vector3::new(x, 0.1, 1.6),
            radius: 0.05,
        };
        let mut frame = observe(&cam, &[l]);
        restored +=
            proc.process(&cam, &ProcessingParams::default(), &[l], &mut frame).unwrap().restored;
        for v in 0..i.height {
            for u in 0..i.width {
                if let Some(d) = frame.get(u, v) {
                    let p = cam.cam_to_world(&i.unproject(u as f64, v as f64, d as f64));
                    assert!(l.signed_distance(&p) > 0.25, "frame {k}: ({u}, {v}) at {d} m");
                }
            }
        }
    }
    assert!(restored > 0, "the wall behind the link is remembered");
}

/// Processing with the static memory set to `static_frames` (the rest default).
fn static_params(static_frames: u32) -> ProcessingParams {
    ProcessingParams {
        self_removal: SelfRemovalParams { static_frames, ..Default::default() },
        ..Default::default()
    }
}

/// Runs `seen` frames of the link at `before` with the ball at `ball_at(k)`, then 120 frames
/// of the link parked in front of the ball's last place, the ball still there; returns, per
/// hidden frame, how many of the ball's pixels and of the wall's pixels (those that never
/// showed the ball) the link hides got their reading back.
fn hide(
    p: &ProcessingParams,
    seen: usize,
    ball_at: impl Fn(usize) -> Capsule,
) -> Vec<(usize, usize)> {
    let cam = Camera::kinect_v1();
    let (before, after) = (link(-0.5), link(0.0));
    let mut proc = FrameProcessor::new(&cam);
    let i = *cam.intrinsics();
    let mut wall_px: Vec<_> =
        (0..i.height).flat_map(|v| (0..i.width).map(move |u| (u, v, 3.9f32))).collect();
    for k in 0..seen {
        let mut frame = observe(&cam, &[before, ball_at(k)]);
        // The wall's pixels: those that showed the wall in every frame.
        let scene = observe(&cam, &[ball_at(k)]);
        wall_px.retain(|(u, v, d)| scene.get(*u, *v) == Some(*d));
        proc.process(&cam, p, &[before], &mut frame).unwrap();
    }
    let ball_px = pixels_of(&cam, ball_at(seen - 1));
    let ball = ball_at(seen - 1);
    (0..120)
        .map(|_| {
            let raw = observe(&cam, &[after, ball]);
            let mut frame = raw.clone();
            proc.process(&cam, p, &[after], &mut frame).unwrap();
            // Pixels where the link hides the reading, and of them those given it back.
            let kept = |px: &[(u32, u32, f32)]| {
                let hidden = px.iter().filter(|(u, v, d)| raw.get(*u, *v) != Some(*d));
                hidden.filter(|(u, v, d)| frame.get(*u, *v) == Some(*d)).count()
            };
            (kept(&ball_px), kept(&wall_px))
        })
        .collect()
}

/// A ball that stood still for a second, then hidden behind the parked link for 4 s: with the
/// static memory (the default) every one of its pixels under the padded link keeps its reading
/// in all 120 hidden frames, and so does the wall; without it (0) both are forgotten after
/// `memory_frames` frames.
#[test]
fn a_static_body_is_kept_while_it_stays_hidden() {
    let ball = Capsule::sphere(Vector3::new(-0.1, 0.0, 1.62), 0.05);
    let memory = SelfRemovalParams::default().memory_frames as usize;
    let kept = hide(&ProcessingParams::default(), 31, |_| ball);
    let (ball_px, wall_px) = kept[0];
    assert!(ball_px > 50 && wall_px > 500, "{ball_px} ball and {wall_px} wall pixels hidden");
    assert!(kept.iter().all(|&k| k == (ball_px, wall_px)), "{kept:?}");
    let without = hide(&static_params(0), 31, |_| ball);
    assert!(without[..memory].iter().all(|&k| k == (ball_px, wall_px)), "{without:?}");
    assert!(without[memory..].iter().all(|&k| k == (0, 0)), "{without:?}");
}

/// A ball coming toward the camera at 0.06 m/s (2 mm a frame) until the link hides it: it is
/// forgotten after `memory_frames` frames as before (what moved may have gone on moving),
/// while the wall under the link, static, is kept. Slow enough that its reading agrees with
/// the one 10 frames before (the later copy), not with the one 25 frames before (the earlier
/// copy, the one the static test compares with).
#[test]
fn a_moving_body_is_forgotten_after_memory_frames() {
    let memory = SelfRemovalParams::default().memory_frames as usize;
    let ball_at =
        |k: usize| Capsule::sphere(Vector3::new(-0.1, 0.0, 1.62 + 0.002 * (39 - k) as f64), 0.05);
    let kept = hide(&ProcessingParams::default(), 40, ball_at);
    let (ball_px, wall_px) = kept[0];
    assert!(ball_px > 50 && wall_px > 500, "{ball_px} ball and {wall_px} wall pixels hidden");
    assert!(kept[..memory].iter().all(|&k| k == (ball_px, wall_px)), "{kept:?}");
    assert!(kept[memory..].iter().all(|&k| k == (0, wall_px)), "{kept:?}");
}
