//! The simulated depth camera (Kinect-class): ray casting of the whole scene — robot, operator,
//! obstacles, floor — into camera depth, then the sensor's defects: projector shadows at depth
//! edges (the projector sits `baseline` along the camera's x axis), Gaussian noise of σ = k z²,
//! disparity quantisation, and the valid range (everything else is "no reading").

use nalgebra::{Matrix3, Vector3};
use tandem_depth::{Camera, Capsule, DepthError, DepthImage, Intrinsics, render_capsules_rows};

use crate::geometry::{Solid, ray_box};
use crate::rng::Rng;
use crate::scenario::CameraSpec;

/// Sensor defects of a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// σ = `noise_per_m2 · z²` \[1/m\].
    pub noise_per_m2: f64,
    /// Projector baseline along camera x \[m\].
    pub baseline_m: f64,
    /// Disparity quantisation step \[px\]; 0 = none.
    pub disparity_step_px: f64,
}

/// A simulated camera: its calibrated model, sensor defects, and the render buffers
/// (allocated once).
#[derive(Debug, Clone)]
pub struct SimCamera {
    camera: Camera,
    sensor: SensorModel,
    capsules: Vec<Capsule>,
    /// Depth of the static solids alone (rendered once: the camera does not move).
    static_truth: Vec<f32>,
    truth: Vec<f32>,
    noisy: Vec<f32>,
    /// Per-pixel scratch: noise samples, projector columns.
    scratch: Vec<f32>,
    /// Standard normal samples drawn once (from the camera's noise seed); each pixel's noise
    /// picks one at random.
    normals: Box<[f32; NORMALS]>,
}

/// Size of the table of normal samples (a power of two).
const NORMALS: usize = 1 << 16;

/// The pose of a camera at `position` looking at `look_at` with world z up (camera x right,
/// y down, z forward).
pub fn camera_pose(position: &Vector3<f64>, look_at: &Vector3<f64>) -> Matrix3<f64> {
    crate::operator::look_rotation(&(look_at - position))
}

/// Inward unit normals of the view frustum's planes through the optical centre (the image's
/// four pixel-boundary planes and `z = 0`): a camera-frame point `p` is in view iff `n·p ≥ 0`
/// for every `n`.
fn frustum_planes(intr: &Intrinsics) -> [Vector3<f64>; 5] {
    let kx0 = (-0.5 - intr.cx) / intr.fx;
    let kx1 = (intr.width as f64 - 0.5 - intr.cx) / intr.fx;
    let ky0 = (-0.5 - intr.cy) / intr.fy;
    let ky1 = (intr.height as f64 - 0.5 - intr.cy) / intr.fy;
    [
        Vector3::new(1.0, 0.0, -kx0).normalize(),
        Vector3::new(-1.0, 0.0, kx1).normalize(),
        Vector3::new(0.0, 1.0, -ky0).normalize(),
        Vector3::new(0.0, -1.0, ky1).normalize(),
        Vector3::z(),
    ]
}

impl SimCamera {
    /// A Kinect-v1 camera from its scenario entry.
    pub fn from_spec(spec: &CameraSpec) -> Result<SimCamera, DepthError> {
        let p = Vector3::from(spec.position);
        let camera =
            Camera::kinect_v1().with_pose(camera_pose(&p, &Vector3::from(spec.look_at)), p)?;
        Ok(SimCamera::new(
            camera,
            SensorModel {
                noise_per_m2: spec.noise_per_m2,
                baseline_m: spec.baseline_m,
                disparity_step_px: spec.disparity_step_px,
            },
        ))
    }

    /// A camera with a sensor model (its table of noise samples from a fixed seed: see
    /// [`SimCamera::seed_noise`]).
    pub fn new(camera: Camera, sensor: SensorModel) -> SimCamera {
        let Intrinsics { width, height, .. } = *camera.intrinsics();
        let n = (width * height) as usize;
        let mut sim = SimCamera {
            camera,
            sensor,
            capsules: Vec::with_capacity(64),
            static_truth: vec![f32::INFINITY; n],
            truth: vec![f32::INFINITY; n],
            noisy: vec![f32::INFINITY; n],
            scratch: vec![0.0; n],
            normals: vec![0.0; NORMALS].into_boxed_slice().try_into().expect("NORMALS values"),
        };
        sim.seed_noise(0);
        sim
    }

    /// Draws the table of normal samples the pixel noise picks from, from `seed`: copies of a
    /// camera seeded alike (e.g. on several render threads) give the same frame for the same
    /// per-frame random stream.
    pub fn seed_noise(&mut self, seed: u64) {
        let mut rng = Rng::new(seed);
        for g in self.normals.iter_mut() {
            *g = rng.gaussian() as f32;
        }
    }

    /// The sensor model.
    pub fn sensor(&self) -> &SensorModel {
        &self.sensor
    }

    /// The calibrated camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The noiseless depth of the last render (row-major, `width × height`, +∞ = nothing).
    pub fn truth(&self) -> &[f32] {
        &self.truth
    }

    /// Exchanges the noiseless depth of the last render with `buffer` (of `width × height`
    /// values; every render rewrites all of it), so that it can be kept without a copy.
    pub fn swap_truth(&mut self, buffer: &mut Vec<f32>) -> Result<(), DepthError> {
        if buffer.len() != self.truth.len() {
            return Err(DepthError::LengthMismatch {
                what: "truth buffer vs image size",
                expected: self.truth.len(),
                got: buffer.len(),
            });
        }
        std::mem::swap(&mut self.truth, buffer);
        Ok(())
    }

    /// Renders the solids that never move once; every [`SimCamera::render`] starts from them.
    pub fn set_static(&mut self, solids: &[Solid]) -> Result<(), DepthError> {
        self.static_truth.fill(f32::INFINITY);
        self.draw(solids)?;
        self.static_truth.copy_from_slice(&self.truth);
        Ok(())
    }

    /// Renders `solids` over the static ones and writes the sensor's frame into `out` (sized
    /// for this camera).
    pub fn render(
        &mut self,
        solids: &[Solid],
        rng: &mut Rng,
        out: &mut DepthImage,
    ) -> Result<(), DepthError> {
        let intr = *self.camera.intrinsics();
        self.draw(solids)?;
        self.shadows(&intr);
        self.defects(rng);
        out.load_metres(&self.noisy, self.camera.range())
    }

    /// `truth` = the static depth with `solids` drawn over it (nearest surface per pixel).
    fn draw(&mut self, solids: &[Solid]) -> Result<(), DepthError> {
        let intr = *self.camera.intrinsics();
        // Capsules through tandem-depth's ray caster.
        self.capsules.clear();
        let planes = frustum_planes(&intr);
        for s in solids {
            if let Solid::Capsule { a, b, radius } = *s {
                let (ac, bc) = (self.camera.world_to_cam(&a), self.camera.world_to_cam(&b));
                // Wholly outside one plane of the view frustum: invisible, skipped.
                let outside = planes.iter().any(|n| n.dot(&ac) < -radius && n.dot(&bc) < -radius);
                if !outside {
                    self.capsules.push(Capsule { a, b, radius });
                }
            }
        }
        self.truth.copy_from_slice(&self.static_truth);
        render_capsules_rows(&self.camera, &self.capsules, 0.0, &mut self.truth)?;
        // Boxes: slabs in the box frame, inside the box's projected pixel rectangle.
        for s in solids {
            if let Solid::Cuboid { center, rotation, half } = s {
                self.render_box(center, rotation, half);
            }
        }
        Ok(())
    }

    fn render_box(&mut self, center: &Vector3<f64>, rotation: &Matrix3<f64>, half: &Vector3<f64>) {
        let intr = *self.camera.intrinsics();
        let r_wc = self.camera.r_cam_to_world().matrix();
        let c = self.camera.world_to_cam(center);
        let r = r_wc.transpose() * rotation;
        // Projected rectangle of the corners (the whole image when a corner is behind).
        let (mut u0, mut u1, mut v0, mut v1) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let mut behind = false;
        for i in 0..8 {
            let s = Vector3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            let p = c + r * half.component_mul(&s);
            if p.z <= 1e-6 {
                behind = true;
                break;
            }
            let (u, v) = intr.project(&p);
            (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
        }
        let (w, h) = (intr.width as f64, intr.height as f64);
        if behind {
            (u0, u1, v0, v1) = (0.0, w - 1.0, 0.0, h - 1.0);
        }
        let (u0, u1) = ((u0 - 1.0).ceil().max(0.0), (u1 + 1.0).floor().min(w - 1.0));
        let (v0, v1) = ((v0 - 1.0).ceil().max(0.0), (v1 + 1.0).floor().min(h - 1.0));
        if u0 > u1 || v0 > v1 {
            return;
        }
        let wi = intr.width as usize;
        // In the box frame: origin o = Rᵀ(0 − c), direction Rᵀ k with k = (x_u, y_v, 1), so the
        // direction is affine in x_u (slabs of the box frame, see `ray_box`).
        let rt = r.transpose();
        let o = -(rt * c);
        for v in v0 as usize..=v1 as usize {
            let ky = (v as f64 - intr.cy) / intr.fy;
            let row_dir = rt * Vector3::new(0.0, ky, 1.0);
            let du = rt.column(0).into_owned();
            for u in u0 as usize..=u1 as usize {
                let d = row_dir + du * ((u as f64 - intr.cx) / intr.fx);
                // The ray t·k has camera depth t (k.z = 1).
                if let Some(t) = ray_box(&o, &d, &Vector3::zeros(), &Matrix3::identity(), half) {
                    let px = &mut self.truth[v * wi + u];
                    if (t as f32) < *px {
                        *px = t as f32;
                    }
                }
            }
        }
    }

    /// `noisy` = `truth` with the projector's shadows: a pixel is dark when a nearer surface
    /// blocks the projector's ray to it. The projector at `+b` along x sees a point of pixel
    /// `u`, depth `z` at column `u − f b / z`; scanning each row from the right, a pixel whose
    /// projector column is not left of every column seen so far is shadowed.
    fn shadows(&mut self, intr: &Intrinsics) {
        let fb = (intr.fx * self.sensor.baseline_m) as f32;
        if fb <= 0.0 {
            self.noisy.copy_from_slice(&self.truth);
            return;
        }
        let w = intr.width as usize;
        let cols = &mut self.scratch[..];
        with_simd(|| projector_columns(&self.truth, w, fb, cols));
        let rows = self.noisy.chunks_exact_mut(w).zip(self.truth.chunks_exact(w));
        for ((noisy, truth), cols) in rows.zip(self.scratch.chunks_exact(w)) {
            with_simd(|| shadow_row(truth, cols, noisy));
        }
    }

    /// Noise σ = k z² (normal samples from the camera's table, picked by 16 random bits of
    /// `rng` per pixel), disparity quantisation (disparity `f b / z` rounded to the step).
    fn defects(&mut self, rng: &mut Rng) {
        // Scalar on purpose: a vector gather is slower here (microcoded on some CPUs).
        for chunk in self.scratch.chunks_mut(4) {
            let mut bits = rng.next_u64();
            for g in chunk {
                // Any 16 bits index the table (no bounds check).
                *g = self.normals[bits as u16 as usize];
                bits >>= 16;
            }
        }
        let fb = (self.camera.intrinsics().fx * self.sensor.baseline_m.max(1e-3)) as f32;
        let defects = Defects {
            k: self.sensor.noise_per_m2 as f32,
            fb,
            step: self.sensor.disparity_step_px as f32,
        };
        with_simd(|| apply_defects(&mut self.noisy, &self.scratch, &defects));
    }
}

/// The per-pixel defects' constants.
struct Defects {
    /// σ / z² \[1/m\].
    k: f32,
    /// Focal length × baseline \[px m\].
    fb: f32,
    /// Disparity step \[px\] (0: none).
    step: f32,
}

/// `cols[i] = u − f b / z` of each pixel `i` (column `u`) of the row-major `depth`, `+∞` where
/// it has no reading (such a pixel neither shadows nor is shadowed).
#[inline(always)]
fn projector_columns(depth: &[f32], w: usize, fb: f32, cols: &mut [f32]) {
    for (row, cols) in depth.chunks_exact(w).zip(cols.chunks_exact_mut(w)) {
        for (u, (c, &z)) in cols.iter_mut().zip(row).enumerate() {
            *c = if z == f32::INFINITY { f32::INFINITY } else { u as f32 - fb / z };
        }
    }
}

/// Pixels of a row the shadow scan takes at once where it can.
const SHADOW_CHUNK: usize = 16;

/// The shadow scan of one row (`truth`, its projector columns `cols`, the output `noisy`),
/// from the right, carrying `m`, the least column seen so far. A run of pixels whose columns
/// rise strictly from left to right, the rightmost left of `m`, is all lit (each pixel's column
/// is left of its right neighbour's, the new least), and a run without readings is unchanged:
/// such runs of [`SHADOW_CHUNK`] pixels are copied whole after one vector test, the others
/// scanned pixel by pixel. The result is the pixel-by-pixel scan's, bit for bit.
#[inline(always)]
fn shadow_row(truth: &[f32], cols: &[f32], noisy: &mut [f32]) {
    let w = truth.len();
    let (cols, noisy) = (&cols[..w], &mut noisy[..w]);
    let mut m = f32::INFINITY;
    let scan = |range: std::ops::Range<usize>, m: &mut f32, noisy: &mut [f32]| {
        for u in range.rev() {
            let (z, c) = (truth[u], cols[u]);
            noisy[u] = if z == f32::INFINITY || c < *m { z } else { f32::INFINITY };
            *m = if c < *m { c } else { *m };
        }
    };
    let whole = w - w % SHADOW_CHUNK;
    scan(whole..w, &mut m, noisy);
    for s in (0..whole).step_by(SHADOW_CHUNK).rev() {
        let (t, c) = (&truth[s..s + SHADOW_CHUNK], &cols[s..s + SHADOW_CHUNK]);
        let mut rising = c[SHADOW_CHUNK - 1] < m;
        let mut empty = true;
        for j in 0..SHADOW_CHUNK - 1 {
            rising &= c[j] < c[j + 1];
        }
        for &z in t {
            empty &= z == f32::INFINITY;
        }
        if rising {
            noisy[s..s + SHADOW_CHUNK].copy_from_slice(t);
            m = c[0];
        } else if empty {
            noisy[s..s + SHADOW_CHUNK].copy_from_slice(t);
        } else {
            scan(s..s + SHADOW_CHUNK, &mut m, noisy);
        }
    }
}

/// Noise and quantisation of every pixel with a reading; `noise` holds one standard normal
/// sample per pixel. Branch-free, so it vectorises.
#[inline(always)]
fn apply_defects(pixels: &mut [f32], noise: &[f32], d: &Defects) {
    let quantise = d.step > 0.0;
    let per_step = d.fb / d.step.max(f32::MIN_POSITIVE);
    for (px, &g) in pixels.iter_mut().zip(noise) {
        let z = *px;
        let zn = z + d.k * z * z * g;
        let disparity = (per_step / zn + 0.5).floor() * d.step;
        let quantised = if disparity > 0.0 { d.fb / disparity } else { f32::INFINITY };
        let out = if quantise && zn > 0.0 { quantised } else { zn };
        *px = if z > 0.0 && z < f32::INFINITY { out } else { z };
    }
}

/// Runs `f` compiled for AVX-512 (sixteen lanes) or AVX2 and FMA (eight) where the CPU has
/// them, so the pixel loops vectorise, as they are elsewhere. The result is the same either
/// way (no fused operations are introduced: Rust does not contract `a * b + c`).
#[inline(always)]
fn with_simd<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            /// # Safety
            /// The CPU must have AVX-512F.
            #[target_feature(enable = "avx512f")]
            unsafe fn widest<R>(f: impl FnOnce() -> R) -> R {
                f()
            }
            // SAFETY: the feature was detected just above.
            return unsafe { widest(f) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            /// # Safety
            /// The CPU must have AVX2 and FMA.
            #[target_feature(enable = "avx2,fma")]
            unsafe fn wide<R>(f: impl FnOnce() -> R) -> R {
                f()
            }
            // SAFETY: both features were detected just above.
            return unsafe { wide(f) };
        }
    }
    f()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> SimCamera {
        let cam = Camera::kinect_v1()
            .with_pose(
                camera_pose(&Vector3::new(2.0, 0.0, 0.5), &Vector3::new(0.0, 0.0, 0.5)),
                Vector3::new(2.0, 0.0, 0.5),
            )
            .unwrap();
        SimCamera::new(
            cam,
            SensorModel { noise_per_m2: 0.0, baseline_m: 0.0, disparity_step_px: 0.0 },
        )
    }

    /// The chunked shadow scan equals the plain right-to-left scan of every pixel, bit for bit,
    /// on rows of smooth slopes, steps toward and away from the camera, runs without readings,
    /// and a width that is not a multiple of the chunk.
    #[test]
    fn the_chunked_shadow_scan_is_the_pixel_scan() {
        let fb = 525.0 * 0.075;
        let mut rng = Rng::new(11);
        let mut shadowed = 0;
        for case in 0..400 {
            let w = if case % 5 == 0 { 637 } else { 640 };
            let mut z = 1.0 + rng.uniform() as f32 * 3.0;
            let truth: Vec<f32> = (0..w)
                .map(|_| {
                    match (rng.uniform() * 100.0) as u32 {
                        0 | 1 => z = 0.5 + rng.uniform() as f32 * 3.5,
                        2 => return f32::INFINITY,
                        _ => z += (rng.uniform() as f32 - 0.5) * 0.01,
                    }
                    if case % 7 == 0 && rng.uniform() < 0.3 { f32::INFINITY } else { z }
                })
                .collect();
            let mut cols = vec![0.0; w];
            projector_columns(&truth, w, fb, &mut cols);
            let mut chunked = vec![f32::NAN; w];
            shadow_row(&truth, &cols, &mut chunked);
            // The scan as the shadow model states it.
            let (mut plain, mut min_col) = (vec![f32::NAN; w], f32::INFINITY);
            for u in (0..w).rev() {
                let (z, c) = (truth[u], u as f32 - fb / truth[u]);
                plain[u] = if z == f32::INFINITY || c < min_col { z } else { f32::INFINITY };
                if z != f32::INFINITY && c < min_col {
                    min_col = c;
                }
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&chunked), bits(&plain), "case {case}");
            shadowed +=
                truth.iter().zip(&plain).filter(|(t, p)| t.is_finite() && !p.is_finite()).count();
        }
        assert!(shadowed > 1000, "{shadowed} pixels shadowed");
    }

    #[test]
    fn a_wall_renders_at_its_depth_and_a_sphere_in_front_of_it() {
        let mut c = camera();
        let wall = Solid::Cuboid {
            center: Vector3::new(-1.0, 0.0, 0.5),
            rotation: Matrix3::identity(),
            half: Vector3::new(0.05, 5.0, 5.0),
        };
        let ball = Solid::sphere(Vector3::new(0.0, 0.0, 0.5), 0.2);
        let mut out = DepthImage::for_camera(c.camera());
        c.render(&[wall, ball], &mut Rng::new(1), &mut out).unwrap();
        // Camera looks along −x from x = 2: the wall face at x = −0.95 → z = 2.95 on the axis
        // (principal point 319.5, 239.5 lies between pixels: take the nearest ones).
        let z_corner = c.truth()[0];
        let ray = Vector3::new(-319.5 / 525.0, -239.5 / 525.0, 1.0);
        assert!((z_corner as f64 - 2.95).abs() < 1e-5, "{z_corner} (ray {ray:?})");
        let centre = c.truth()[240 * 640 + 320] as f64;
        // The sphere's front at x = 0.2: depth ≈ 1.8 (the pixel ray is 0.5 px off axis).
        assert!((centre - 1.8).abs() < 1e-3, "{centre}");
        assert!(out.get(320, 240).unwrap().is_finite());
    }

    #[test]
    fn noise_grows_with_z_squared_and_shadows_appear_beside_an_edge() {
        let mut c = camera();
        c.sensor = SensorModel { noise_per_m2: 1.4e-3, baseline_m: 0.075, disparity_step_px: 0.0 };
        let wall = Solid::Cuboid {
            center: Vector3::new(-1.0, 0.0, 0.5),
            rotation: Matrix3::identity(),
            half: Vector3::new(0.05, 5.0, 5.0),
        };
        let mut out = DepthImage::for_camera(c.camera());
        c.render(&[wall], &mut Rng::new(3), &mut out).unwrap();
        let (mut n, mut sum, mut sum2) = (0.0, 0.0, 0.0);
        for (t, z) in c.truth().iter().zip(&c.noisy) {
            if t.is_finite() && z.is_finite() {
                let e = (*z - *t) as f64 / (*t as f64 * *t as f64);
                n += 1.0;
                sum += e;
                sum2 += e * e;
            }
        }
        let sd = (sum2 / n - (sum / n).powi(2)).sqrt();
        assert!((sd - 1.4e-3).abs() < 5e-5, "σ/z² = {sd}");
        // A post in front of the wall casts a shadow on the wall to its left (smaller u), of
        // width f b (1/z_near − 1/z_far) pixels.
        let post = Solid::Cuboid {
            center: Vector3::new(1.0, 0.0, 0.5),
            rotation: Matrix3::identity(),
            half: Vector3::new(0.05, 0.05, 5.0),
        };
        c.sensor.noise_per_m2 = 0.0;
        c.render(&[wall, post], &mut Rng::new(3), &mut out).unwrap();
        let row = &c.noisy[240 * 640..241 * 640];
        let left_edge = row.iter().position(|z| (*z - 0.95).abs() < 1e-3).unwrap();
        let dark = row[..left_edge].iter().rev().take_while(|z| !z.is_finite()).count() as f64;
        let expected = 525.0 * 0.075 * (1.0 / 0.95 - 1.0 / 2.95);
        assert!((dark - expected).abs() <= 1.5, "{dark} vs {expected}");
        // Nothing is shadowed on the right side.
        let right_edge = row.iter().rposition(|z| (*z - 0.95).abs() < 1e-3).unwrap();
        assert!(row[right_edge + 1].is_finite());
    }
}
