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
    /// Static memory, frames of this camera (0: off; off too with `memory_frames = 0`). A
    /// remembered reading that agrees, within `static_tolerance_m + 2 · noise_per_m2 · r²`,
    /// with the pixel's reading `static_frames` to `2 · static_frames − 1` frames before it was
    /// hidden was of a static body: it is kept without the `memory_frames` limit for as long as
    /// self-removal goes on removing the pixel (docs/depth.md, "Static memory"). Default 15.
    pub static_frames: u32,
    /// Constant part of the static memory's agreement tolerance, metres. Default 0.01.
    pub static_tolerance_m: f64,
}

impl Default for SelfRemovalParams {
    fn default() -> Self {
        SelfRemovalParams {
            padding_m: 0.03,
            margin_m: 0.05,
            noise_per_m2: 0.0042,
            shadow_m: 0.05,
            memory_frames: 15,
            static_frames: 15,
            static_tolerance_m: 0.01,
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
            ("static_tolerance_m", s.static_tolerance_m),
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
/// filter's output buffer and the occlusion memory, allocated once. The memory makes it
/// stateful: give it one camera's frames in capture order.
#[derive(Debug, Clone)]
pub struct FrameProcessor {
    virtual_depth: DepthImage,
    /// The frame before this one after self-removal and before the speckle filter; the filter
    /// writes each frame into this buffer and it is then exchanged with the frame's, so no
    /// frame is copied. Its processed reading at a pixel is [`remembered`] from it.
    previous: Vec<f32>,
    /// The speckle filter that ran on `previous` (`None`: none did).
    previous_speckle: Option<SpeckleParams>,
    /// Per pixel (buffer index), the processed reading of the last frame in which
    /// self-removal did not remove it ([`NO_READING`]: that frame showed nothing there), and
    /// that frame's number. Brought up to date only where self-removal removes a pixel (from
    /// `previous`, when the frame before did not remove it), so no pass over the whole image.
    memory: Vec<f32>,
    seen: Vec<u32>,
    /// The number of the last frame in which self-removal removed the pixel.
    removed: Vec<u32>,
    /// Per pixel, whether its memory is of a static body (kept without the age limit).
    fixed: Vec<bool>,
    /// Copies of `previous` taken every `static_frames` frames, the later one at frame
    /// `snapshot_frame`: the earlier one is `static_frames` to `2 · static_frames − 1` frames
    /// older than any frame since.
    snapshot: Vec<f32>,
    earlier_snapshot: Vec<f32>,
    snapshot_frame: u32,
    /// The number of the frame being processed (the first is 1).
    frame: u32,
}

impl FrameProcessor {
    /// A workspace for frames of `camera`.
    pub fn new(camera: &Camera) -> FrameProcessor {
        let virtual_depth = DepthImage::for_camera(camera);
        let len = virtual_depth.as_slice().len();
        FrameProcessor {
            virtual_depth,
            previous: vec![NO_READING; len],
            previous_speckle: None,
            memory: vec![NO_READING; len],
            seen: vec![0; len],
            removed: vec![0; len],
            fixed: vec![false; len],
            snapshot: vec![NO_READING; len],
            earlier_snapshot: vec![NO_READING; len],
            snapshot_frame: 0,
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
        let dims = (image.width() as usize, image.height() as usize, image.stride());
        let speckle =
            (params.speckle.enabled && params.speckle.min_support > 0).then_some(&params.speckle);
        let mut stats = ProcessStats::default();
        // One pass over the tile bounds at the end (restored readings can lower a depth).
        image.modify(|data| {
            if !robot.is_empty() {
                (stats.removed_robot, stats.restored) =
                    self.remove_robot(camera, &params.self_removal, robot, data, dims)?;
            }
            match speckle {
                Some(p) => {
                    stats.removed_speckle = speckle_filter(p, data, &mut self.previous, dims);
                    std::mem::swap(data, &mut self.previous);
                }
                None => self.previous.copy_from_slice(data),
            }
            Ok::<_, DepthError>(())
        })?;
        self.previous_speckle = speckle.copied();
        let every = params.self_removal.static_frames;
        if every > 0 && self.frame.wrapping_sub(self.snapshot_frame) >= every {
            std::mem::swap(&mut self.snapshot, &mut self.earlier_snapshot);
            self.snapshot.copy_from_slice(&self.previous);
            self.snapshot_frame = self.frame;
        }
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
    /// Static memory: an `r` that agrees with the earlier snapshot's reading at the pixel has
    /// no age limit.
    fn remove_robot(
        &mut self,
        camera: &Camera,
        p: &SelfRemovalParams,
        robot: &[Capsule],
        real: &mut [f32],
        dims: (usize, usize, usize),
    ) -> Result<(usize, usize), DepthError> {
        let (margin, noise, shadow) = (p.margin_m as f32, p.noise_per_m2 as f32, p.shadow_m as f32);
        let (frame, hold) = (self.frame, p.memory_frames);
        let (previous, speckle) = (self.previous.as_slice(), self.previous_speckle.as_ref());
        let (memory, seen) = (&mut self.memory, &mut self.seen);
        let (removed_at, fixed) = (&mut self.removed, &mut self.fixed);
        let earlier = (p.static_frames > 0 && hold > 0).then_some(self.earlier_snapshot.as_slice());
        let static_tolerance = p.static_tolerance_m as f32;
        self.virtual_depth.modify_unbounded(|virt| {
            virt.fill(NO_READING);
            let (mut removed, mut restored) = (0, 0);
            for_each_hit(camera, robot, p.padding_m, dims.2, |idx, z_in, z_out| {
                virt[idx] = virt[idx].min(z_in);
                let d = real[idx];
                let m = margin + noise * z_in * z_in;
                if d.is_finite() && d >= z_in - m && d <= z_out + shadow {
                    let first = removed_at[idx] != frame;
                    if first && removed_at[idx] != frame.wrapping_sub(1) {
                        // Left by the frame before: that frame's reading is the memory.
                        let r = remembered(previous, speckle, dims, idx);
                        memory[idx] = r;
                        seen[idx] = frame.wrapping_sub(1);
                        fixed[idx] = earlier.is_some_and(|e| {
                            (r - e[idx]).abs() <= static_tolerance + 2.0 * noise * r * r
                        });
                    }
                    removed_at[idx] = frame;
                    let r = memory[idx];
                    let fresh = fixed[idx] || frame.wrapping_sub(seen[idx]) <= hold;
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
    }
}

/// The processed reading at buffer index `idx` of a frame whose pre-filter pixels are
/// `previous`: the pixel, or no reading where the speckle filter `speckle` removed it. The
/// filter's decision depends on the unfiltered frame only, so it is made again here, for the
/// few pixels the memory takes up, instead of keeping a copy of the filtered frame.
fn remembered(
    previous: &[f32],
    speckle: Option<&SpeckleParams>,
    dims: (usize, usize, usize),
    idx: usize,
) -> f32 {
    let d = previous[idx];
    match speckle {
        Some(p) if !supported(p, previous, dims, idx % dims.2, idx / dims.2) => NO_READING,
        _ => d,
    }
}

/// The minimum-support filter (see [`SpeckleParams`]) of `src` into `dst` (same layout, every
/// pixel written), so the decision of every pixel depends on the unfiltered frame only;
/// returns the pixels removed. Interior pixels go through a branch-free loop over three row
/// slices (it vectorises); the one-pixel border through [`supported`], which clips the
/// neighbourhood.
fn speckle_filter(
    p: &SpeckleParams,
    src: &[f32],
    dst: &mut [f32],
    dims: (usize, usize, usize),
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if crate::Kernel::Avx512.is_supported() {
        // SAFETY: the CPU has AVX-512F (checked just above).
        return unsafe { speckle_pass_avx512(p, src, dst, dims) };
    }
    #[cfg(target_arch = "x86_64")]
    if crate::Kernel::Avx2.is_supported() {
        // SAFETY: the CPU has AVX2 and FMA (checked just above).
        return unsafe { speckle_pass_avx2(p, src, dst, dims) };
    }
    speckle_pass(p, src, dst, dims)
}

simd_builds! {
    /// [`speckle_pass`] compiled for a SIMD extension (the same bits: comparisons and counts
    /// only).
    fn(p: &SpeckleParams, src: &[f32], dst: &mut [f32], dims: (usize, usize, usize)) -> usize {
        avx2: speckle_pass_avx2 => speckle_pass(p, src, dst, dims),
        avx512: speckle_pass_avx512 => speckle_pass(p, src, dst, dims),
    }
}

/// Whether neighbour reading `n` agrees with depth `d` within `t`, as 0 or 1.
#[inline(always)]
fn agree(n: f32, d: f32, t: f32) -> u8 {
    ((n - d).abs() <= t) as u8
}

/// The agreement tolerance at depth `d`.
#[inline(always)]
fn tolerance(p: &SpeckleParams, d: f32) -> f32 {
    p.tolerance_m as f32 + p.tolerance_per_m2 as f32 * d * d
}

/// Whether pixel `(u, v)` of `src` keeps its reading: at least `min_support` of its
/// neighbours (those inside the image) agree with it. A pixel with no reading keeps it.
#[inline(always)]
fn supported(
    p: &SpeckleParams,
    src: &[f32],
    (w, h, stride): (usize, usize, usize),
    u: usize,
    v: usize,
) -> bool {
    let d = src[v * stride + u];
    if !d.is_finite() {
        return true;
    }
    let t = tolerance(p, d);
    let mut support = 0u8;
    for r in v.saturating_sub(1)..=(v + 1).min(h - 1) {
        for c in u.saturating_sub(1)..=(u + 1).min(w - 1) {
            if (r, c) != (v, u) {
                support += agree(src[r * stride + c], d, t);
            }
        }
    }
    support >= p.min_support
}

/// One pass of the filter from `src` into `dst` (same layout); returns the pixels removed.
#[inline(always)]
fn speckle_pass(
    p: &SpeckleParams,
    src: &[f32],
    dst: &mut [f32],
    (w, h, stride): (usize, usize, usize),
) -> usize {
    let k = p.min_support;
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
                let t = tolerance(p, d);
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
    // Border and row padding.
    let mut border = |dst: &mut [f32], u: usize, v: usize| {
        let (i, keep) = (v * stride + u, supported(p, src, (w, h, stride), u, v));
        dst[i] = if keep { src[i] } else { NO_READING };
        removed += !keep as usize;
    };
    for v in 0..h {
        if v == 0 || v + 1 == h {
            (0..w).for_each(|u| border(dst, u, v));
        } else {
            border(dst, 0, v);
            if w > 1 {
                border(dst, w - 1, v);
            }
        }
        let pad = v * stride + w..(v + 1) * stride;
        dst[pad.clone()].copy_from_slice(&src[pad]);
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The memory's filtered reading of the frame before, decided again pixel by pixel, is the
    /// filter's output bit for bit, at every pixel of frames with speckle, blobs, borders and
    /// row padding (21 × 13: stride 32).
    #[test]
    fn the_remembered_reading_is_the_filtered_one() {
        let (w, h) = (21usize, 13usize);
        let stride = w.div_ceil(crate::ROW_ALIGN) * crate::ROW_ALIGN;
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for min_support in 1..=8 {
            let p = SpeckleParams { min_support, ..SpeckleParams::default() };
            let mut src = vec![NO_READING; stride * h];
            for v in 0..h {
                for u in 0..w {
                    let x = next();
                    if x % 3 != 0 {
                        src[v * stride + u] = [1.0, 1.02, 1.5, 3.0][(x >> 8) as usize % 4];
                    }
                }
            }
            let mut dst = vec![f32::NAN; stride * h];
            let removed = speckle_filter(&p, &src, &mut dst, (w, h, stride));
            assert!(removed > 0 && removed < w * h, "k = {min_support}: {removed} removed");
            for (idx, out) in dst.iter().enumerate() {
                let again = remembered(&src, Some(&p), (w, h, stride), idx);
                assert_eq!(again.to_bits(), out.to_bits(), "k = {min_support}, pixel {idx}");
            }
            assert_eq!(remembered(&src, None, (w, h, stride), 5).to_bits(), src[5].to_bits());
        }
    }
}
