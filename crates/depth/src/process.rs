//! Per-frame processing before distances: removal of the robot's own pixels (docs/depth.md,
//! "Self-removal"; `docs/equations.md` C9) and the minimum-support speckle filter (docs/depth.md,
//! "Speckle (minimum-support) filter").

use crate::render::{check_size, for_each_hit};
use crate::{Camera, Capsule, DepthError, DepthImage, image::NO_READING};

/// Parameters of self-removal. A real pixel of depth `d` whose ray enters a padded capsule of
/// the robot at depth `z_in` and leaves it at `z_out` is removed when
/// `z_in − margin(z_in) ≤ d ≤ z_out + shadow_m`, with `margin(z) = margin_m + noise_per_m2 · z²`
/// (the sensor's noise grows with z²): the reading lies on the padded link, just in front of it
/// (noise), or just behind it (the sliver the link's silhouette hides).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelfRemovalParams {
    /// Inflation of every capsule radius, metres (covers calibration error). Default 0.03.
    pub padding_m: f64,
    /// Depth margin around the rendered surface, metres. Default 0.05.
    pub margin_m: f64,
    /// Depth-dependent part of the margin, metres per m² (≈ 3σ of Kinect noise, σ ≈ 1.4e-3 z²).
    /// Default 0.0042.
    pub noise_per_m2: f64,
    /// Pixels behind the padded link by less than this are the robot's too, metres. Default 0.05.
    pub shadow_m: f64,
    /// Occlusion memory, frames of this camera (0: off). A removed pixel gets back the reading
    /// it had the last time self-removal left it, if that was at most this many frames ago
    /// and not in front of the removed reading by more than the margin (docs/depth.md,
    /// "Occlusion memory"; equations.md C9). Default 15 (0.5 s at 30 Hz).
    pub memory_frames: u32,
}

impl Default for SelfRemovalParams {
    fn default() -> Self {
        SelfRemovalParams {
            padding_m: 0.03,
            margin_m: 0.05,
            noise_per_m2: 0.0042,
            shadow_m: 0.05,
            memory_frames: 15,
        }
    }
}

/// Parameters of the minimum-support filter: a pixel is kept only if at least `min_support`
/// of its 8 neighbours have a reading within `tolerance_m + tolerance_per_m2 · d²` of its depth
/// `d`. Isolated pixels, pairs and one-pixel-wide lines are removed; any blob of 2×2 or more
/// survives (its pixels have ≥ 3 supporting neighbours).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeckleParams {
    /// Whether the filter runs. Default true.
    pub enabled: bool,
    /// Neighbours (of 8) that must agree. Default 3.
    pub min_support: u8,
    /// Constant part of the agreement tolerance, metres. Default 0.03.
    pub tolerance_m: f64,
    /// Depth-dependent part, metres per m². Default 0.0042.
    pub tolerance_per_m2: f64,
}

impl Default for SpeckleParams {
    fn default() -> Self {
        SpeckleParams { enabled: true, min_support: 3, tolerance_m: 0.03, tolerance_per_m2: 0.0042 }
    }
}

/// Everything a frame goes through before distances.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProcessingParams {
    /// Self-removal.
    pub self_removal: SelfRemovalParams,
    /// Speckle filter.
    pub speckle: SpeckleParams,
}

impl ProcessingParams {
    /// Checks every parameter's domain.
    pub fn validate(&self) -> Result<(), DepthError> {
        let s = &self.self_removal;
        for (name, value) in [
            ("padding_m", s.padding_m),
            ("margin_m", s.margin_m),
            ("noise_per_m2", s.noise_per_m2),
            ("shadow_m", s.shadow_m),
            ("tolerance_m", self.speckle.tolerance_m),
            ("tolerance_per_m2", self.speckle.tolerance_per_m2),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(DepthError::InvalidParameter {
                    name,
                    value,
                    why: "must be finite and ≥ 0",
                });
            }
        }
        if self.speckle.min_support > 8 {
            return Err(DepthError::InvalidParameter {
                name: "min_support",
                value: self.speckle.min_support as f64,
                why: "must be ≤ 8 (neighbours of a pixel)",
            });
        }
        Ok(())
    }
}

/// What processing did to a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ProcessStats {
    /// Pixels removed as the robot.
    pub removed_robot: usize,
    /// Pixels self-removal would have removed that got their remembered reading back
    /// (occlusion memory), before the speckle filter.
    pub restored: usize,
    /// Pixels removed as speckle.
    pub removed_speckle: usize,
}

/// Workspace of frame processing for one camera: the robot's virtual depth image, the
/// filter's scratch and the occlusion memory, allocated once. The memory makes it stateful:
/// give it one camera's frames in capture order.
#[derive(Debug, Clone)]
pub struct FrameProcessor {
    virtual_depth: DepthImage,
    scratch: DepthImage,
    /// The processed frame before this one.
    previous: Vec<f32>,
    /// Per pixel (buffer index), the processed reading of the last frame in which
    /// self-removal did not remove it ([`NO_READING`]: that frame showed nothing there), and
    /// that frame's number. Brought up to date only where self-removal removes a pixel (from
    /// `previous`, when the frame before did not remove it), so no pass over the whole image.
    memory: Vec<f32>,
    seen: Vec<u32>,
    /// The number of the last frame in which self-removal removed the pixel.
    removed: Vec<u32>,
    /// The number of the frame being processed (the first is 1).
    frame: u32,
}

impl FrameProcessor {
    /// A workspace for frames of `camera`.
    pub fn new(camera: &Camera) -> FrameProcessor {
        let virtual_depth = DepthImage::for_camera(camera);
        let len = virtual_depth.as_slice().len();
        FrameProcessor {
            scratch: virtual_depth.clone(),
            virtual_depth,
            previous: vec![NO_READING; len],
            memory: vec![NO_READING; len],
            seen: vec![0; len],
            removed: vec![0; len],
            frame: 0,
        }
    }

    /// The robot's virtual depth image of the last [`FrameProcessor::process`] (padded model).
    pub fn virtual_depth(&self) -> &DepthImage {
        &self.virtual_depth
    }

    /// Removes the robot (`robot`: world-frame capsules at the configuration of the frame's
    /// timestamp) and then speckle from `image`, in place. Removed pixels become "no reading"
    /// (unknown: never replaced by anything farther) or, by the occlusion memory, the reading
    /// the pixel last had outside the robot. Frames of one camera, in capture order; a frame
    /// rejected with an error leaves the memory as it was. No allocation.
    pub fn process(
        &mut self,
        camera: &Camera,
        params: &ProcessingParams,
        robot: &[Capsule],
        image: &mut DepthImage,
    ) -> Result<ProcessStats, DepthError> {
        params.validate()?;
        check_size(camera, image)?;
        check_size(camera, &self.virtual_depth)?;
        for c in robot {
            c.validate()?;
        }
        self.frame = self.frame.wrapping_add(1);
        let mut stats = ProcessStats::default();
        if !robot.is_empty() {
            (stats.removed_robot, stats.restored) =
                self.remove_robot(camera, &params.self_removal, robot, image)?;
        }
        if params.speckle.enabled {
            stats.removed_speckle = speckle_filter(&params.speckle, image, &mut self.scratch);
        }
        self.previous.copy_from_slice(image.as_slice());
        Ok(stats)
    }

    /// Renders the padded robot into the virtual image and clears the real pixels it explains
    /// (C9); returns the pixels cleared and the pixels given back their remembered reading.
    /// The test is made per capsule and against the whole depth interval the ray spends inside
    /// it, so it does not depend on the link's orientation (a grazing ray enters a padded link
    /// far in front of the real surface) nor on which link is nearer.
    ///
    /// Occlusion memory: a pixel this removes gets back `r`, the reading it had the last time
    /// it was left (at most `memory_frames` frames ago), when `r ≥ d − margin(d)` for the
    /// removed reading `d`: what was there is hidden behind or inside the padded link, or lies
    /// within the sensor's noise of it. An `r` farther in front would be seen now: it has gone.
    /// A restored reading tested again by another capsule is restored again (`r ≥ r − m`).
    fn remove_robot(
        &mut self,
        camera: &Camera,
        p: &SelfRemovalParams,
        robot: &[Capsule],
        image: &mut DepthImage,
    ) -> Result<(usize, usize), DepthError> {
        let (margin, noise, shadow) = (p.margin_m as f32, p.noise_per_m2 as f32, p.shadow_m as f32);
        let (frame, hold) = (self.frame, p.memory_frames);
        let (previous, memory, seen) = (&self.previous, &mut self.memory, &mut self.seen);
        let removed_at = &mut self.removed;
        let virtual_depth = &mut self.virtual_depth;
        image.modify(|real| {
            virtual_depth.modify(|virt| {
                virt.fill(NO_READING);
                let (mut removed, mut restored) = (0, 0);
                for_each_hit(camera, robot, p.padding_m, |idx, z_in, z_out| {
                    virt[idx] = virt[idx].min(z_in);
                    let d = real[idx];
                    let m = margin + noise * z_in * z_in;
                    if d.is_finite() && d >= z_in - m && d <= z_out + shadow {
                        let first = removed_at[idx] != frame;
                        if first && removed_at[idx] != frame.wrapping_sub(1) {
                            // Left by the frame before: that frame's reading is the memory.
                            memory[idx] = previous[idx];
                            seen[idx] = frame.wrapping_sub(1);
                        }
                        removed_at[idx] = frame;
                        let r = memory[idx];
                        let fresh = frame.wrapping_sub(seen[idx]) <= hold;
                        let keep = fresh && r.is_finite() && r >= d - (margin + noise * d * d);
                        real[idx] = if keep { r } else { NO_READING };
                        if first && keep {
                            restored += 1;
                        } else if first {
                            removed += 1;
                        }
                    }
                })
                .map(|()| (removed, restored))
            })
        })
    }
}

/// The minimum-support filter (see [`SpeckleParams`]); `scratch` keeps the input so the
/// decision of every pixel depends on the unfiltered frame only. Interior pixels go through a
/// branch-free loop over three row slices (it vectorises); the one-pixel border through the
/// general loop that clips the neighbourhood.
fn speckle_filter(p: &SpeckleParams, image: &mut DepthImage, scratch: &mut DepthImage) -> usize {
    if p.min_support == 0 {
        return 0;
    }
    scratch.clone_from(image);
    let (w, h, stride) = (image.width() as usize, image.height() as usize, image.stride());
    image.modify(|dst| {
        #[cfg(target_arch = "x86_64")]
        if crate::Kernel::Avx2.is_supported() {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            return unsafe { speckle_pass_avx2(p, scratch.as_slice(), dst, (w, h, stride)) };
        }
        speckle_pass(p, scratch.as_slice(), dst, (w, h, stride))
    })
}

/// [`speckle_pass`] compiled for AVX2 (the same bits: comparisons and counts only).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn speckle_pass_avx2(
    p: &SpeckleParams,
    src: &[f32],
    dst: &mut [f32],
    dims: (usize, usize, usize),
) -> usize {
    speckle_pass(p, src, dst, dims)
}

/// One pass of the filter from `src` into `dst` (same layout); returns the pixels removed.
#[inline(always)]
fn speckle_pass(
    p: &SpeckleParams,
    src: &[f32],
    dst: &mut [f32],
    (w, h, stride): (usize, usize, usize),
) -> usize {
    let (tol, tol2, k) = (p.tolerance_m as f32, p.tolerance_per_m2 as f32, p.min_support);
    let agree = |n: f32, d: f32, t: f32| ((n - d).abs() <= t) as u8;
    let mut removed = 0;
    // Interior: nine slices of equal length (the neighbours shifted), no bounds checks.
    if w > 2 {
        let n = w - 2;
        for v in 1..h.saturating_sub(1) {
            let row = |r: usize, du: usize| &src[r * stride + du..][..n];
            let (ul, uc, ur) = (row(v - 1, 0), row(v - 1, 1), row(v - 1, 2));
            let (ml, mc, mr) = (row(v, 0), row(v, 1), row(v, 2));
            let (dl, dc, dr) = (row(v + 1, 0), row(v + 1, 1), row(v + 1, 2));
            let out = &mut dst[v * stride + 1..][..n];
            for i in 0..n {
                let d = mc[i];
                let t = tol + tol2 * d * d;
                let support = agree(ul[i], d, t)
                    + agree(uc[i], d, t)
                    + agree(ur[i], d, t)
                    + agree(ml[i], d, t)
                    + agree(mr[i], d, t)
                    + agree(dl[i], d, t)
                    + agree(dc[i], d, t)
                    + agree(dr[i], d, t);
                out[i] = if support < k { NO_READING } else { d };
            }
            // Counted apart so the loop above stays narrow-typed (it vectorises wider).
            removed +=
                mc.iter().zip(out.iter()).filter(|(s, o)| s.is_finite() && !o.is_finite()).count();
        }
    }
    // Border.
    let mut border = |u: usize, v: usize| {
        let d = src[v * stride + u];
        if !d.is_finite() {
            return;
        }
        let t = tol + tol2 * d * d;
        let mut support = 0u8;
        for r in v.saturating_sub(1)..=(v + 1).min(h - 1) {
            for c in u.saturating_sub(1)..=(u + 1).min(w - 1) {
                if (r, c) != (v, u) {
                    support += agree(src[r * stride + c], d, t);
                }
            }
        }
        if support < k {
            dst[v * stride + u] = NO_READING;
            removed += 1;
        }
    };
    for v in 0..h {
        if v == 0 || v + 1 == h {
            (0..w).for_each(|u| border(u, v));
        } else {
            border(0, v);
            if w > 1 {
                border(w - 1, v);
            }
        }
    }
    removed
}
