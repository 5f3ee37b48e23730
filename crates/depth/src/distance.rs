//! Distances of control points to everything the cameras see: equations (9)–(14) and (21),
//! fused over cameras (`docs/equations.md` I17).

use nalgebra::Vector3;

use crate::kernel::{Kernel, Query, Scan, Tables, Window, offset};
use crate::{Camera, DepthError, DepthImage, ROW_ALIGN};

/// A point on the robot whose clearance is monitored: a sphere of `radius` at `p_world`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ball {
    /// Position, world frame, metres.
    pub p_world: Vector3<f64>,
    /// Radius (of the link's capsule), metres, subtracted from distances (`docs/equations.md` I16).
    pub radius: f64,
}

/// Parameters of the evaluation (`docs/equations.md`, "Parameters").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceParams {
    /// Danger threshold ρ on the clearance, metres. Default 0.3.
    pub rho: f64,
    /// Shape α of the sigmoid of (13) and (21). Default 5.
    pub alpha: f64,
    /// Maximum repulsion magnitude `v_max,rep` of (13), m/s. Default 1.5.
    pub v_max_rep: f64,
    /// Measure to the nearest point of each pixel's footprint instead of its centre ray (the
    /// pixel-frustum correction, docs/depth.md). Default false.
    pub frustum_correction: bool,
}

impl Default for DistanceParams {
    fn default() -> Self {
        DistanceParams { rho: 0.3, alpha: 5.0, v_max_rep: 1.5, frustum_correction: false }
    }
}

impl DistanceParams {
    /// Checks `ρ > 0`, `α > 0`, `v_max,rep ≥ 0`, all finite.
    pub fn validate(&self) -> Result<(), DepthError> {
        let check = |name, value: f64, ok: bool, why| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(DepthError::InvalidParameter { name, value, why })
            }
        };
        check("rho", self.rho, self.rho > 0.0, "must be finite and > 0")?;
        check("alpha", self.alpha, self.alpha > 0.0, "must be finite and > 0")?;
        check("v_max_rep", self.v_max_rep, self.v_max_rep >= 0.0, "must be finite and ≥ 0")
    }

    /// The risk `f(D) = 1 / (1 + exp((2D/ρ − 1) α))` of (21) for a clearance `D < ρ`, else 0.
    pub fn risk(&self, clearance: f64) -> f64 {
        if clearance < self.rho {
            1.0 / (1.0 + ((clearance * 2.0 / self.rho - 1.0) * self.alpha).exp())
        } else {
            0.0
        }
    }
}

/// The result for one control point, world frame. Everything but `h`, `magnitude` and `risk`
/// is `None` when nothing is within ρ of the point's surface.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PointDistance {
    /// `D_min` (14) minus the point's radius: clearance to the nearest obstacle point, metres
    /// (negative when an obstacle point is inside the point's sphere).
    pub d_min: Option<f64>,
    /// The nearest obstacle point (its grey-region stand-in when occluded), world frame.
    pub nearest: Option<Vector3<f64>>,
    /// `u_min` (12): unit vector from the control point toward the nearest obstacle point.
    pub u_min: Option<Vector3<f64>>,
    /// `ū_mean` (11): normalised mean of the unit vectors toward all `h` danger-zone points.
    pub u_mean: Option<Vector3<f64>>,
    /// Number of danger-zone points `h` (pixels within ρ of the point's surface, all cameras).
    pub h: usize,
    /// Reaction magnitude `v(c)` of (13), m/s (0 when nothing is within ρ).
    pub magnitude: f64,
    /// Risk `f(D_min)` of (21), in (0, 1) (0 when nothing is within ρ).
    pub risk: f64,
}

/// One camera and its precomputed ray tables.
#[derive(Debug, Clone)]
struct Sensor {
    camera: Camera,
    tables: Tables,
}

/// The distance engine of a set of cameras: immutable after construction (cameras, ray tables,
/// the kernel variant); [`DistanceEngine::evaluate`] reads it and writes the caller's output,
/// without allocating.
#[derive(Debug, Clone)]
pub struct DistanceEngine {
    sensors: Vec<Sensor>,
    kernel: Kernel,
}

/// What one camera found for one control point, camera frame.
struct CameraHit {
    d: f64,
    a_cam: Vector3<f64>,
    c_cam: Vector3<f64>,
}

impl DistanceEngine {
    /// An engine for `cameras` (at least one), with the fastest kernel of this CPU.
    pub fn new(cameras: Vec<Camera>) -> Result<DistanceEngine, DepthError> {
        if cameras.is_empty() {
            return Err(DepthError::LengthMismatch {
                what: "cameras (need at least one)",
                expected: 1,
                got: 0,
            });
        }
        let sensors = cameras
            .into_iter()
            .map(|camera| {
                let i = *camera.intrinsics();
                let stride = (i.width as usize).div_ceil(ROW_ALIGN) * ROW_ALIGN;
                let col = |off: f64| -> Vec<f32> {
                    (0..stride).map(|u| ((u as f64 + off - i.cx) / i.fx) as f32).collect()
                };
                let row = |off: f64| -> Vec<f32> {
                    (0..i.height).map(|v| ((v as f64 + off - i.cy) / i.fy) as f32).collect()
                };
                let tables = Tables {
                    kx_c: col(0.0),
                    kx_lo: col(-0.5),
                    kx_hi: col(0.5),
                    ky_c: row(0.0),
                    ky_lo: row(-0.5),
                    ky_hi: row(0.5),
                };
                Sensor { camera, tables }
            })
            .collect();
        Ok(DistanceEngine { sensors, kernel: Kernel::detect() })
    }

    /// The same engine running `kernel` (an error if this CPU does not support it).
    pub fn with_kernel(mut self, kernel: Kernel) -> Result<DistanceEngine, DepthError> {
        if !kernel.is_supported() {
            return Err(DepthError::InvalidParameter {
                name: "kernel",
                value: kernel.lanes() as f64,
                why: "this CPU does not support the SIMD variant",
            });
        }
        self.kernel = kernel;
        Ok(self)
    }

    /// The kernel variant in use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The cameras, in the order frames are expected.
    pub fn cameras(&self) -> impl Iterator<Item = &Camera> {
        self.sensors.iter().map(|s| &s.camera)
    }

    /// Evaluates every control point against the latest processed frame of every camera
    /// (`frames[k]` from camera `k`), writing `out[i]` for `points[i]`. Each pixel is searched
    /// only in the point's region of surveillance (`docs/equations.md` I18). No allocation.
    pub fn evaluate(
        &self,
        frames: &[&DepthImage],
        points: &[Ball],
        params: &DistanceParams,
        out: &mut [PointDistance],
    ) -> Result<(), DepthError> {
        self.evaluate_impl(frames, points, params, out, true)
    }

    /// As [`DistanceEngine::evaluate`] but every pixel of every frame is examined (no region of
    /// surveillance): the reference the windowed evaluation is tested against. Slow.
    pub fn evaluate_whole_image(
        &self,
        frames: &[&DepthImage],
        points: &[Ball],
        params: &DistanceParams,
        out: &mut [PointDistance],
    ) -> Result<(), DepthError> {
        self.evaluate_impl(frames, points, params, out, false)
    }

    fn evaluate_impl(
        &self,
        frames: &[&DepthImage],
        points: &[Ball],
        params: &DistanceParams,
        out: &mut [PointDistance],
        windowed: bool,
    ) -> Result<(), DepthError> {
        params.validate()?;
        self.check_inputs(frames, points, out)?;
        for (p, o) in points.iter().zip(out.iter_mut()) {
            *o = self.evaluate_point(frames, p, params, windowed);
        }
        Ok(())
    }

    fn check_inputs(
        &self,
        frames: &[&DepthImage],
        points: &[Ball],
        out: &[PointDistance],
    ) -> Result<(), DepthError> {
        if frames.len() != self.sensors.len() {
            return Err(DepthError::LengthMismatch {
                what: "frames vs cameras",
                expected: self.sensors.len(),
                got: frames.len(),
            });
        }
        if out.len() != points.len() {
            return Err(DepthError::LengthMismatch {
                what: "output vs control points",
                expected: points.len(),
                got: out.len(),
            });
        }
        for (s, f) in self.sensors.iter().zip(frames) {
            let i = s.camera.intrinsics();
            if (f.width(), f.height()) != (i.width, i.height) {
                return Err(DepthError::SizeMismatch {
                    width: i.width,
                    height: i.height,
                    got_width: f.width(),
                    got_height: f.height(),
                });
            }
        }
        for p in points {
            if !(p.p_world.iter().all(|x| x.is_finite()) && p.radius.is_finite() && p.radius >= 0.0)
            {
                return Err(DepthError::InvalidGeometry(
                    "control point with a non-finite position or a radius that is not finite and ≥ 0",
                ));
            }
        }
        Ok(())
    }

    /// Equations (9)–(14), (21) for one point, fused over cameras: `D_min`, nearest point and
    /// `u_min` from the camera that sees the nearest point; `h` and `ū_mean` over the union of
    /// all cameras' danger-zone points (each unit vector rotated into the world frame).
    fn evaluate_point(
        &self,
        frames: &[&DepthImage],
        p: &Ball,
        params: &DistanceParams,
        windowed: bool,
    ) -> PointDistance {
        let reach = params.rho + p.radius;
        let mut best: Option<(usize, CameraHit)> = None;
        let mut h = 0usize;
        let mut sum_world = Vector3::zeros();
        for (k, (s, frame)) in self.sensors.iter().zip(frames).enumerate() {
            let c_cam = s.camera.world_to_cam(&p.p_world);
            let win = if windowed {
                match surveillance_window(
                    s.camera.intrinsics(),
                    &c_cam,
                    reach,
                    params.frustum_correction,
                    frame.stride(),
                ) {
                    Some(w) => w,
                    None => continue,
                }
            } else {
                whole_image(frame)
            };
            let q = Query {
                xc: c_cam.x as f32,
                yc: c_cam.y as f32,
                dc: c_cam.z as f32,
                reach2: (reach * reach) as f32,
            };
            // The whole-image reference uses no tile bounds either.
            let tiles = windowed.then(|| frame.tile_min());
            let (data, stride) = (frame.as_slice(), frame.stride());
            let scan = if params.frustum_correction {
                self.kernel.scan::<true>(data, stride, &s.tables, win, &q, tiles)
            } else {
                self.kernel.scan::<false>(data, stride, &s.tables, win, &q, tiles)
            };
            if scan.count == 0 {
                continue;
            }
            h += scan.count as usize;
            let sum = Vector3::new(scan.sum[0] as f64, scan.sum[1] as f64, scan.sum[2] as f64);
            sum_world += s.camera.r_cam_to_world() * sum;
            let hit = Self::camera_hit(s, frame, &scan, &q, c_cam, params.frustum_correction);
            if best.as_ref().is_none_or(|(_, b)| hit.d < b.d) {
                best = Some((k, hit));
            }
        }
        let Some((k, hit)) = best else {
            return PointDistance::default();
        };
        let cam = &self.sensors[k].camera;
        let clearance = hit.d - p.radius;
        let risk = params.risk(clearance);
        let u_min_cam = if hit.d > 0.0 {
            hit.a_cam / hit.d
        } else {
            // Contact: no direction to the obstacle; it is seen in front of the point, so point
            // toward the camera (the optical axis if the point is at the optical centre).
            let n = hit.c_cam.norm();
            if n > 0.0 { -hit.c_cam / n } else { -Vector3::z() }
        };
        let u_min = cam.r_cam_to_world() * u_min_cam;
        let n = sum_world.norm();
        PointDistance {
            d_min: Some(clearance),
            nearest: Some(cam.cam_to_world(&(hit.c_cam + hit.a_cam))),
            u_min: Some(u_min),
            u_mean: Some(if n > 0.0 { sum_world / n } else { u_min }),
            h,
            magnitude: params.v_max_rep * risk,
            risk,
        }
    }

    /// The nearest pixel of a scan: its distance and offset `a` (9), camera frame.
    fn camera_hit(
        s: &Sensor,
        frame: &DepthImage,
        scan: &Scan,
        q: &Query,
        c_cam: Vector3<f64>,
        frustum: bool,
    ) -> CameraHit {
        let idx = scan.min_idx as usize;
        let (u, v) = (idx % frame.stride(), idx / frame.stride());
        let t = &s.tables;
        let d = frame.as_slice()[idx];
        let kx = (t.kx_c[u], t.kx_lo[u], t.kx_hi[u]);
        let ky = (t.ky_c[v], t.ky_lo[v], t.ky_hi[v]);
        let (ax, ay, az) =
            if frustum { offset::<true>(d, kx, ky, q) } else { offset::<false>(d, kx, ky, q) };
        CameraHit {
            d: (scan.min_d2 as f64).sqrt(),
            a_cam: Vector3::new(ax as f64, ay as f64, az as f64),
            c_cam,
        }
    }
}

fn whole_image(frame: &DepthImage) -> Window {
    Window { u0: 0, u1: frame.stride(), v0: 0, v1: frame.height() as usize - 1 }
}

/// The region of surveillance (`docs/equations.md` (9), I18): the pixel bounding box of the
/// projections of the eight points `(X_c ± r, Y_c ± r, z)`, `z ∈ {d_c, d_c + r}`
/// (`r = ρ + radius`), widened by one pixel for rounding (two with the frustum correction, whose
/// footprints reach half a pixel farther), clipped to the image, columns aligned to
/// [`ROW_ALIGN`]. The whole image when `d_c ≤ 0` (the point is at or behind the camera plane:
/// every reading is farther than it, so case 1 of (9) applies everywhere). `None` when the box
/// misses the image.
fn surveillance_window(
    intr: &crate::Intrinsics,
    c: &Vector3<f64>,
    reach: f64,
    frustum: bool,
    stride: usize,
) -> Option<Window> {
    let pad = if frustum { 2.0 } else { 1.0 };
    let (umin, umax, vmin, vmax) = if c.z > 1e-9 {
        let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for x in [c.x - reach, c.x + reach] {
            for y in [c.y - reach, c.y + reach] {
                for z in [c.z, c.z + reach] {
                    let (u, v) = intr.project(&Vector3::new(x, y, z));
                    b = (b.0.min(u), b.1.max(u), b.2.min(v), b.3.max(v));
                }
            }
        }
        b
    } else {
        (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY)
    };
    let (u0, u1, v0, v1) = crate::render::clip_box(
        umin - pad,
        umax + pad,
        vmin - pad,
        vmax + pad,
        intr.width,
        intr.height,
    )?;
    Some(Window {
        u0: u0 / ROW_ALIGN * ROW_ALIGN,
        u1: ((u1 + 1).div_ceil(ROW_ALIGN) * ROW_ALIGN).min(stride),
        v0,
        v1,
    })
}
