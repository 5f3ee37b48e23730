//! Scene builders and a small deterministic RNG shared by the tests and the benches.
#![allow(dead_code)] // each test binary uses a different part

use nalgebra::Vector3;
use tandem_depth::{Ball, Camera, Capsule, DepthImage, render_capsules};

/// xorshift64* — deterministic, dependency-free.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Number of random cases: `default`, or the env var `name` when set.
pub fn cases(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// A fronto-parallel wall at depth `z` over the whole image.
pub fn wall(camera: &Camera, z: f32) -> DepthImage {
    let i = camera.intrinsics();
    let mut img = DepthImage::for_camera(camera);
    img.load_metres(&vec![z; (i.width * i.height) as usize], camera.range()).unwrap();
    img
}

/// The person of the benchmark scene, camera frame = world frame (camera at the origin looking
/// along +z, y down): torso, head and two arms at 1.2–1.9 m, the right hand reaching toward the
/// robot.
pub fn person() -> Vec<Capsule> {
    let v = Vector3::new;
    vec![
        Capsule { a: v(0.35, -0.1, 1.85), b: v(0.35, 0.45, 1.85), radius: 0.17 }, // torso
        Capsule::sphere(v(0.35, -0.4, 1.85), 0.11),                               // head
        Capsule { a: v(0.15, -0.05, 1.8), b: v(0.0, 0.15, 1.45), radius: 0.05 },  // upper arm
        Capsule { a: v(0.0, 0.15, 1.45), b: v(-0.05, 0.05, 1.25), radius: 0.045 }, // forearm
        Capsule { a: v(0.55, -0.05, 1.85), b: v(0.6, 0.3, 1.8), radius: 0.05 },   // other arm
    ]
}

/// The 9 control points of a bent arm (docs/equations.md I19: 4 on the upper arm, 4 on the forearm,
/// 1 at the tool tip), base at 1.2 m below and 1.5 m in front of the camera.
pub fn arm_points() -> Vec<Ball> {
    let v = Vector3::new;
    let (shoulder, elbow, wrist, tip) =
        (v(-0.3, 0.9, 1.5), v(-0.3, 0.5, 1.5), v(-0.05, 0.3, 1.4), v(0.05, 0.25, 1.35));
    let mut pts = Vec::new();
    for (a, b) in [(shoulder, elbow), (elbow, wrist)] {
        for k in 1..=4 {
            pts.push(Ball { p_world: a + (b - a) * (k as f64 / 4.0), radius: 0.07 });
        }
    }
    pts.push(Ball { p_world: tip, radius: 0.04 });
    pts
}

/// `n` control points spread evenly along the arm of [`arm_points`] (shoulder → tool tip).
pub fn arm_points_n(n: usize) -> Vec<Ball> {
    let nine = arm_points();
    let path: Vec<Vector3<f64>> = std::iter::once(Vector3::new(-0.3, 0.9, 1.5))
        .chain(nine.iter().map(|c| c.p_world))
        .collect();
    (1..=n)
        .map(|k| {
            let s = k as f64 / n as f64 * (path.len() - 1) as f64;
            let i = (s.floor() as usize).min(path.len() - 2);
            Ball { p_world: path[i] + (path[i + 1] - path[i]) * (s - i as f64), radius: 0.07 }
        })
        .collect()
}

/// The benchmark frame: a wall at 3.5 m and the person, for `camera` (its pose applied).
pub fn person_frame(camera: &Camera) -> DepthImage {
    let mut img = wall(camera, 3.5);
    let to_world = |p: Vector3<f64>| p; // the person is given in the world frame
    let body: Vec<Capsule> = person()
        .into_iter()
        .map(|c| Capsule { a: to_world(c.a), b: to_world(c.b), radius: c.radius })
        .collect();
    render_capsules(camera, &body, 0.0, &mut img).unwrap();
    img
}

/// What the independent reference finds for one control point.
pub struct Reference {
    /// Distance (not clearance) to the nearest stand-in point, f64.
    pub d: Option<f64>,
    /// Pixels with D < reach − 1e-5 (certainly inside) and D < reach + 1e-5 (possibly inside).
    pub h_strict: usize,
    pub h_loose: usize,
    /// Sum of world-frame unit vectors over the certain pixels.
    pub sum: Vector3<f64>,
}

/// Equation (9) written out plainly in f64 over every pixel of every camera: the independent
/// brute-force reference (no windows, no tables, no lanes).
pub fn reference(
    cameras: &[Camera],
    frames: &[&DepthImage],
    p: &Ball,
    rho: f64,
    frustum: bool,
) -> Reference {
    let reach = rho + p.radius;
    let mut r = Reference { d: None, h_strict: 0, h_loose: 0, sum: Vector3::zeros() };
    for (cam, frame) in cameras.iter().zip(frames) {
        let i = cam.intrinsics();
        let c = cam.world_to_cam(&p.p_world);
        for v in 0..i.height {
            for u in 0..i.width {
                let Some(d) = frame.get(u, v) else { continue };
                let d = d as f64;
                let de = if d > c.z { d } else { c.z }; // grey region: d_o := d_c
                let lateral = |pix: f64, centre: f64, f: f64, cc: f64| {
                    if frustum {
                        let lo = (pix - 0.5 - centre) / f * de - cc;
                        let hi = (pix + 0.5 - centre) / f * de - cc;
                        lo.max(0.0) + hi.min(0.0)
                    } else {
                        (pix - centre) / f * de - cc
                    }
                };
                let a = Vector3::new(
                    lateral(u as f64, i.cx, i.fx, c.x),
                    lateral(v as f64, i.cy, i.fy, c.y),
                    de - c.z,
                );
                let dist = a.norm();
                if dist < reach + 1e-5 {
                    r.h_loose += 1;
                    if r.d.is_none_or(|m| dist < m) {
                        r.d = Some(dist);
                    }
                }
                if dist < reach - 1e-5 {
                    r.h_strict += 1;
                    if dist > 0.0 {
                        r.sum += cam.r_cam_to_world() * (a / dist);
                    }
                }
            }
        }
    }
    r
}

/// Rotation camera → world of a camera at `eye` looking at `target` (world z up; camera x
/// right, y down, z forward).
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>) -> nalgebra::Matrix3<f64> {
    let z = (target - eye).normalize();
    let up = if z.cross(&Vector3::z()).norm() > 1e-6 { Vector3::z() } else { Vector3::x() };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    nalgebra::Matrix3::from_columns(&[x, y, z])
}
