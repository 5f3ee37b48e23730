//! Ray casting of world-frame capsules (and spheres) into a depth image with a camera's
//! intrinsics: the robot's virtual depth image for self-removal, and synthetic scenes for tests.

use nalgebra::Vector3;

use crate::{Camera, DepthError, DepthImage};

/// A capsule in the world frame: the points within `radius` of the segment `a`–`b`
/// (a sphere when `a == b`). Metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// First end of the axis, world frame.
    pub a: Vector3<f64>,
    /// Second end of the axis, world frame.
    pub b: Vector3<f64>,
    /// Radius, metres (≥ 0).
    pub radius: f64,
}

impl Capsule {
    /// A sphere of `radius` at `centre`.
    pub fn sphere(centre: Vector3<f64>, radius: f64) -> Capsule {
        Capsule { a: centre, b: centre, radius }
    }

    /// Checks finite ends and a finite radius ≥ 0.
    pub fn validate(&self) -> Result<(), DepthError> {
        if self.a.iter().chain(self.b.iter()).all(|x| x.is_finite())
            && self.radius.is_finite()
            && self.radius >= 0.0
        {
            Ok(())
        } else {
            Err(DepthError::InvalidGeometry(
                "capsule with a non-finite end or a radius that is not finite and ≥ 0",
            ))
        }
    }

    /// Distance from `p` to the capsule's surface (negative inside).
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let ab = self.b - self.a;
        let l2 = ab.norm_squared();
        let t = if l2 > 0.0 { ((p - self.a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (self.a + ab * t)).norm() - self.radius
    }
}

/// A camera-frame capsule prepared for casting many rays from the optical centre.
struct RayCaster {
    /// The end sphere centres and `|c|² − r²` of each.
    ends: [(Vector3<f64>, f64); 2],
    /// Axis `b − a`, `|b − a|²`, `−a`, `(b − a)·(−a)`, and the constant term of the cylinder
    /// quadratic `|b−a|² |a|² − ((b−a)·a)² − r² |b−a|²`.
    ba: Vector3<f64>,
    baba: f64,
    oa: Vector3<f64>,
    baoa: f64,
    qc: f64,
}

/// Side of the pixel blocks culled at once by [`for_each_run`].
const BLOCK: usize = 8;

impl RayCaster {
    /// Distance from the line through the optical centre along `k` to the capsule's axis
    /// segment. Every ray of a pixel block whose direction differs from `k` by at most
    /// `spread` (as `k_z = 1` vectors) stays within `z · spread` of that line up to depth `z`,
    /// so the block can only meet the capsule if this is ≤ `r + z_max · spread`.
    fn line_distance(&self, k: &Vector3<f64>) -> f64 {
        let n = k.normalize();
        let a = -self.oa;
        // |p(s)|² − (p(s)·n)² for p(s) = a + s·ba is a convex quadratic in s ∈ [0, 1].
        let perp = |p: Vector3<f64>| p - n * p.dot(&n);
        let (pa, pb) = (perp(a), perp(self.ba));
        let bb = pb.norm_squared();
        let s = if bb > 0.0 { (-pa.dot(&pb) / bb).clamp(0.0, 1.0) } else { 0.0 };
        (pa + pb * s).norm()
    }

    fn new(a: Vector3<f64>, b: Vector3<f64>, r: f64) -> RayCaster {
        let r2 = r * r;
        let ba = b - a;
        let baba = ba.norm_squared();
        let oa = -a;
        let baoa = ba.dot(&oa);
        RayCaster {
            ends: [(a, a.norm_squared() - r2), (b, b.norm_squared() - r2)],
            ba,
            baba,
            oa,
            baoa,
            qc: baba * oa.norm_squared() - baoa * baoa - r2 * baba,
        }
    }

    /// For the rays `t·k`, `k = (kx[l], ky, 1)` of `L` pixels of one row: the depths
    /// (camera z) at which each enters and leaves the capsule, and whether it meets it at all.
    /// With `k_z = 1` the ray parameter is the depth, so no normalisation is needed. The capsule
    /// is convex, so a ray meets it in one interval: the earliest entry and the latest exit
    /// over its parts (two end spheres, the cylinder between them; a cylinder root counts where
    /// it lies between the end planes). A camera inside the capsule sees it from depth 0.
    /// Branch-free over fixed lanes, so the compiler vectorises it.
    #[inline(always)]
    fn intervals<const L: usize>(&self, kx: &[f64; L], ky: f64) -> ([f64; L], [f64; L], [bool; L]) {
        let (mut t_in, mut t_out, mut hit) = ([0.0; L], [0.0; L], [false; L]);
        let (ba, oa) = (&self.ba, &self.oa);
        for l in 0..L {
            let (x, y) = (kx[l], ky);
            let kk = x * x + y * y + 1.0;
            // Cylinder: qa t² + 2 qb t + qc = 0.
            let bard = ba.x * x + ba.y * y + ba.z;
            let qa = self.baba * kk - bard * bard;
            let qb = self.baba * (oa.x * x + oa.y * y + oa.z) - self.baoa * bard;
            let disc = qb * qb - qa * self.qc;
            // A ray that misses the infinite cylinder misses the capsule (a segment axis only).
            let off_cylinder = self.baba > 0.0 && disc < 0.0;
            let roots = self.baba > 0.0 && qa > 1e-12 * self.baba * kk && disc >= 0.0;
            let s = if disc > 0.0 { disc.sqrt() } else { 0.0 };
            let inv = 1.0 / if roots { qa } else { 1.0 };
            let (t1, t2) = ((-qb - s) * inv, (-qb + s) * inv);
            let between = |t: f64| {
                let h = self.baoa + t * bard;
                h > 0.0 && h < self.baba
            };
            let mut lo = if roots && between(t1) { t1 } else { f64::INFINITY };
            let mut hi = if roots && between(t2) { t2 } else { f64::NEG_INFINITY };
            // End spheres: kk t² − 2 (k·c) t + |c|² − r² = 0.
            let inv_kk = 1.0 / kk;
            for (c, c0) in &self.ends {
                let kc = c.x * x + c.y * y + c.z;
                let d = kc * kc - kk * c0;
                let s = if d > 0.0 { d.sqrt() } else { 0.0 };
                let (e0, e1) = ((kc - s) * inv_kk, (kc + s) * inv_kk);
                lo = if d >= 0.0 && e0 < lo { e0 } else { lo };
                hi = if d >= 0.0 && e1 > hi { e1 } else { hi };
            }
            hit[l] = !off_cylinder && hi >= 0.0 && lo <= hi;
            t_in[l] = if lo > 0.0 { lo } else { 0.0 };
            t_out[l] = hi;
        }
        (t_in, t_out, hit)
    }
}

/// Renders the nearest surface of `capsules`, each inflated by `padding` metres, into `out`
/// (camera `camera`'s intrinsics and pose): each pixel gets the smaller of its current value
/// and the depth at which its centre ray first meets a capsule (no reading stays `+∞`).
/// Clear `out` first with [`DepthImage::fill_no_reading`] for a fresh image.
pub fn render_capsules(
    camera: &Camera,
    capsules: &[Capsule],
    padding: f64,
    out: &mut DepthImage,
) -> Result<(), DepthError> {
    check_size(camera, out)?;
    let stride = out.stride();
    out.modify(|data| render_into(camera, capsules, padding, data, stride))
}

/// [`render_capsules`] into a plain row-major buffer of the camera's `width × height` depths
/// (no row padding, no tile bounds: a simulator's frame before its sensor model).
pub fn render_capsules_rows(
    camera: &Camera,
    capsules: &[Capsule],
    padding: f64,
    depth: &mut [f32],
) -> Result<(), DepthError> {
    let intr = camera.intrinsics();
    let n = intr.width as usize * intr.height as usize;
    if depth.len() != n {
        return Err(DepthError::LengthMismatch {
            what: "depth buffer vs image size",
            expected: n,
            got: depth.len(),
        });
    }
    render_into(camera, capsules, padding, depth, intr.width as usize)
}

fn render_into(
    camera: &Camera,
    capsules: &[Capsule],
    padding: f64,
    data: &mut [f32],
    stride: usize,
) -> Result<(), DepthError> {
    for_each_run(camera, capsules, padding, stride, |start, z_in, _, hits| {
        // Branch-free over the run, so it vectorises.
        let out = &mut data[start..start + hits.len()];
        for ((d, &z), &h) in out.iter_mut().zip(z_in).zip(hits) {
            *d = if h && z < *d { z } else { *d };
        }
    })
}

pub(crate) fn check_size(camera: &Camera, img: &DepthImage) -> Result<(), DepthError> {
    let intr = camera.intrinsics();
    if (img.width(), img.height()) == (intr.width, intr.height) {
        Ok(())
    } else {
        Err(DepthError::SizeMismatch {
            width: intr.width,
            height: intr.height,
            got_width: img.width(),
            got_height: img.height(),
        })
    }
}

/// Calls `hit(index, z_in, z_out)` for every pixel (buffer index `v · stride + u`) whose
/// centre ray meets a capsule inflated by `padding`, once per capsule, with the depths where
/// the ray enters and leaves it. Validates the capsules and the padding first.
pub(crate) fn for_each_hit(
    camera: &Camera,
    capsules: &[Capsule],
    padding: f64,
    stride: usize,
    mut hit: impl FnMut(usize, f32, f32),
) -> Result<(), DepthError> {
    for_each_run(camera, capsules, padding, stride, |start, z_in, z_out, hits| {
        for (l, &h) in hits.iter().enumerate() {
            if h {
                hit(start + l, z_in[l], z_out[l]);
            }
        }
    })
}

/// [`for_each_hit`] by runs of adjacent pixels of a row: `run(start, z_in, z_out, hits)` for
/// the pixels `start ..` (buffer indices) of a run of at most eight in which some pixel's ray
/// meets the capsule (`hits`), with every pixel's entry and exit depths (only those that hit
/// mean anything). Each pixel that hits is in exactly one run per capsule.
pub(crate) fn for_each_run(
    camera: &Camera,
    capsules: &[Capsule],
    padding: f64,
    stride: usize,
    run: impl FnMut(usize, &[f32], &[f32], &[bool]),
) -> Result<(), DepthError> {
    if !(padding.is_finite() && padding >= 0.0) {
        return Err(DepthError::InvalidParameter {
            name: "padding",
            value: padding,
            why: "must be finite and ≥ 0",
        });
    }
    for c in capsules {
        c.validate()?;
    }
    #[cfg(target_arch = "x86_64")]
    if crate::Kernel::Avx512.is_supported() {
        // SAFETY: the CPU has AVX-512F (checked just above).
        unsafe { cast_avx512(camera, capsules, padding, stride, run) };
        return Ok(());
    }
    #[cfg(target_arch = "x86_64")]
    if crate::Kernel::Avx2.is_supported() {
        // SAFETY: the CPU has AVX2 and FMA (checked just above).
        unsafe { cast_avx2(camera, capsules, padding, stride, run) };
        return Ok(());
    }
    cast::<4>(camera, capsules, padding, stride, run);
    Ok(())
}

simd_builds! {
    /// [`cast`] compiled for a SIMD extension: a block's row of 8 pixels at a time on AVX-512, 4
    /// on AVX2 (each pixel goes through the portable build's IEEE operations, none fused: the
    /// same bits).
    fn(
        camera: &Camera,
        capsules: &[Capsule],
        padding: f64,
        stride: usize,
        run: impl FnMut(usize, &[f32], &[f32], &[bool]),
    ) {
        avx2: cast_avx2 => cast::<4>(camera, capsules, padding, stride, run),
        avx512: cast_avx512 => cast::<8>(camera, capsules, padding, stride, run),
    }
}

/// The loop of [`for_each_run`] over validated capsules, `L` pixels of a row at a time.
#[inline(always)]
fn cast<const L: usize>(
    camera: &Camera,
    capsules: &[Capsule],
    padding: f64,
    stride: usize,
    mut run: impl FnMut(usize, &[f32], &[f32], &[bool]),
) {
    let intr = *camera.intrinsics();
    let (inv_fx, inv_fy) = (1.0 / intr.fx, 1.0 / intr.fy);
    let kx = |u: f64| (u - intr.cx) * inv_fx;
    let ky = |v: f64| (v - intr.cy) * inv_fy;
    for c in capsules {
        let a = camera.world_to_cam(&c.a);
        let b = camera.world_to_cam(&c.b);
        let r = c.radius + padding;
        let Some((u0, u1, v0, v1)) = pixel_box(&intr, &a, &b, r) else {
            continue;
        };
        let caster = RayCaster::new(a, b, r);
        let z_max = a.z.max(b.z) + r;
        // Blocks of BLOCK×BLOCK pixels are culled with one test on their centre ray.
        for bv in (v0..=v1).step_by(BLOCK) {
            let bv1 = (bv + BLOCK - 1).min(v1);
            for bu in (u0..=u1).step_by(BLOCK) {
                let bu1 = (bu + BLOCK - 1).min(u1);
                let centre =
                    Vector3::new(kx((bu + bu1) as f64 / 2.0), ky((bv + bv1) as f64 / 2.0), 1.0);
                let spread =
                    Vector3::new(kx(bu1 as f64) - centre.x, ky(bv1 as f64) - centre.y, 0.0).norm();
                if caster.line_distance(&centre) > r + z_max * spread {
                    continue;
                }
                for v in bv..=bv1 {
                    for u in (bu..=bu1).step_by(L) {
                        let xs: [f64; L] = std::array::from_fn(|l| kx((u + l) as f64));
                        let (z_in, z_out, hits) = caster.intervals(&xs, ky(v as f64));
                        let n = L.min(bu1 + 1 - u);
                        if hits[..n].iter().any(|&h| h) {
                            let z_in: [f32; L] = std::array::from_fn(|l| z_in[l] as f32);
                            let z_out: [f32; L] = std::array::from_fn(|l| z_out[l] as f32);
                            run(v * stride + u, &z_in[..n], &z_out[..n], &hits[..n]);
                        }
                    }
                }
            }
        }
    }
}

/// Inclusive pixel box that holds the projection of a camera-frame capsule (the projection of
/// its axis-aligned bounding box); the whole image when the box reaches `z ≤ 0`; `None` when
/// it lies wholly outside the image.
fn pixel_box(
    intr: &crate::Intrinsics,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    r: f64,
) -> Option<(usize, usize, usize, usize)> {
    let lo = a.inf(b).add_scalar(-r);
    let hi = a.sup(b).add_scalar(r);
    let (w, h) = (intr.width as f64, intr.height as f64);
    if hi.z <= 0.0 {
        return None;
    }
    let (mut umin, mut umax, mut vmin, mut vmax) = (0.0, w - 1.0, 0.0, h - 1.0);
    if lo.z > 1e-9 {
        (umin, umax, vmin, vmax) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for x in [lo.x, hi.x] {
            for y in [lo.y, hi.y] {
                for z in [lo.z, hi.z] {
                    let (u, v) = intr.project(&Vector3::new(x, y, z));
                    umin = f64::min(umin, u);
                    umax = f64::max(umax, u);
                    vmin = f64::min(vmin, v);
                    vmax = f64::max(vmax, v);
                }
            }
        }
    }
    clip_box(umin - 1.0, umax + 1.0, vmin - 1.0, vmax + 1.0, intr.width, intr.height)
}

/// Integer pixel box `[ceil(umin), floor(umax)] × [ceil(vmin), floor(vmax)]` clipped to the
/// image, or `None` when empty.
pub(crate) fn clip_box(
    umin: f64,
    umax: f64,
    vmin: f64,
    vmax: f64,
    width: u32,
    height: u32,
) -> Option<(usize, usize, usize, usize)> {
    let u0 = umin.ceil().max(0.0);
    let u1 = umax.floor().min(width as f64 - 1.0);
    let v0 = vmin.ceil().max(0.0);
    let v1 = vmax.floor().min(height as f64 - 1.0);
    (u0 <= u1 && v0 <= v1).then_some((u0 as usize, u1 as usize, v0 as usize, v1 as usize))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 and AVX-512 builds of the caster give the same bits as the portable one.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn simd_casters_equal_portable() {
        let cam = Camera::kinect_v1();
        let caps = [
            Capsule {
                a: Vector3::new(-0.2, 0.1, 1.2),
                b: Vector3::new(0.3, -0.2, 1.6),
                radius: 0.08,
            },
            Capsule::sphere(Vector3::new(0.1, 0.2, 0.9), 0.1),
            Capsule {
                a: Vector3::new(0.0, 0.0, 0.5),
                b: Vector3::new(0.0, 0.0, 2.5),
                radius: 0.05,
            },
        ];
        let collect = |variant: crate::Kernel| {
            let mut hits = Vec::new();
            let f = |start: usize, z_in: &[f32], z_out: &[f32], hit: &[bool]| {
                for l in (0..hit.len()).filter(|&l| hit[l]) {
                    hits.push((start + l, z_in[l].to_bits(), z_out[l].to_bits()));
                }
            };
            match variant {
                // SAFETY: the callers below checked AVX2 and FMA.
                crate::Kernel::Avx2 => unsafe { cast_avx2(&cam, &caps, 0.02, 640, f) },
                // SAFETY: the callers below checked AVX-512F.
                crate::Kernel::Avx512 => unsafe { cast_avx512(&cam, &caps, 0.02, 640, f) },
                _ => cast::<4>(&cam, &caps, 0.02, 640, f),
            }
            hits
        };
        let portable = collect(crate::Kernel::Portable8);
        assert!(portable.len() > 10_000);
        let mut checked = 0;
        for variant in [crate::Kernel::Avx2, crate::Kernel::Avx512] {
            if variant.is_supported() {
                assert_eq!(portable, collect(variant), "{variant:?}");
                checked += 1;
            }
        }
        eprintln!("{checked} SIMD build(s) checked against the portable caster");
    }
}
