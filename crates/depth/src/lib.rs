//! Depth-space distance engine (`docs/equations.md` (9)–(16), (21); `docs/depth.md`).
//!
//! The pipeline, Pinocchio-style (an immutable description, a workspace, an allocation-free
//! step):
//!
//! 1. [`Camera`] — intrinsics, valid range and pose camera → world, from TOML or
//!    [`Camera::kinect_v1`].
//! 2. [`DepthImage`] — one per camera, allocated once, refilled from every frame
//!    ([`DepthImage::decode`] for `16UC1`/`32FC1`, [`DepthImage::decode_tum_png`]).
//! 3. [`FrameProcessor::process`] — removes the robot (world-frame [`Capsule`]s, inflated) and
//!    speckle; removed pixels are "no reading".
//! 4. [`DistanceEngine::evaluate`] — for world-frame [`Ball`]s, writes one
//!    [`PointDistance`] each (clearance, nearest point, `u_min`, `ū_mean`, `h`, (13), (21)),
//!    fused over all cameras.
//!
//! Formats, parameters and the rules (grey region, frustum correction, fusion) are documented
//! in `docs/depth.md`.

/// The linear-algebra crate of the API (re-exported so callers use the same version).
pub use nalgebra;

/// Two builds of one function body for the x86-64 SIMD extensions the crate dispatches to at
/// run time: `$avx2` compiled for AVX2 and FMA, `$avx512` for AVX-512F, each with the given
/// arguments and its own body (e.g. another lane count). Callers check the CPU first
/// ([`Kernel::is_supported`]).
macro_rules! simd_builds {
    (
        $(#[doc = $doc:literal])*
        fn($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? {
            avx2: $avx2:ident => $body2:expr,
            avx512: $avx512:ident => $body512:expr $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $body2
        }
        $(#[doc = $doc])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        fn $avx512($($arg: $ty),*) $(-> $ret)? {
            $body512
        }
    };
}

mod camera;
mod distance;
mod error;
mod image;
mod kernel;
mod process;
mod render;

pub use camera::{Camera, DepthRange, Intrinsics, MAX_IMAGE_SIDE};
pub use distance::{Ball, DistanceEngine, DistanceParams, PointDistance};
pub use error::DepthError;
pub use image::{DepthImage, Encoding, NO_READING, ROW_ALIGN, RawDepth, TUM_UNITS_PER_M};
pub use kernel::Kernel;
pub use process::{
    FrameProcessor, ProcessStats, ProcessingParams, SelfRemovalParams, SpeckleParams,
};
pub use render::{Capsule, render_capsules, render_capsules_rows};

/// One-shot evaluation of one recorded frame, for tools (`tandem distances`): processes
/// `image` in place (self-removal of `robot` — world-frame capsules, empty for none — then the
/// speckle filter) and evaluates `points` (world frame). Allocates its workspaces; a control
/// loop builds a [`FrameProcessor`] and a [`DistanceEngine`] once instead.
pub fn inspect_frame(
    camera: &Camera,
    image: &mut DepthImage,
    robot: &[Capsule],
    processing: &ProcessingParams,
    points: &[Ball],
    params: &DistanceParams,
) -> Result<Vec<PointDistance>, DepthError> {
    FrameProcessor::new(camera).process(camera, processing, robot, image)?;
    let mut out = vec![PointDistance::default(); points.len()];
    DistanceEngine::new(vec![camera.clone()])?.evaluate(&[image], points, params, &mut out)?;
    Ok(out)
}
