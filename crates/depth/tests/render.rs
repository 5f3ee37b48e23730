//! The capsule ray caster (virtual depth images, synthetic scenes) against the capsule's
//! signed distance: a rendered depth lies on the surface with free space just in front of it,
//! and a pixel with no hit sees no point of the capsule along its ray (marched finely).

mod common;

use common::Rng;
use nalgebra::{Rotation3, Vector3};
use tandem_depth::{
    Camera, Capsule, DepthError, DepthImage, DepthRange, Intrinsics, render_capsules,
    render_capsules_rows,
};

#[test]
fn rendered_depth_is_the_first_surface_point() {
    let mut rng = Rng::new(17);
    let intr = Intrinsics { width: 48, height: 36, fx: 40.0, fy: 44.0, cx: 23.0, cy: 18.5 };
    let (mut hits, mut misses) = (0, 0);
    for case in 0..300 {
        let r = Rotation3::from_euler_angles(
            rng.uniform(-3.0, 3.0),
            rng.uniform(-1.5, 1.5),
            rng.uniform(-3.0, 3.0),
        );
        let t =
            Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        let cam =
            Camera::new(intr, DepthRange { min_m: 0.1, max_m: 10.0 }, r.into_inner(), t).unwrap();
        let centre = cam.cam_to_world(&Vector3::new(
            rng.uniform(-0.5, 0.5),
            rng.uniform(-0.5, 0.5),
            rng.uniform(0.6, 2.0),
        ));
        let half =
            Vector3::new(rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4))
                * (case % 4 != 0) as u8 as f64;
        let cap = Capsule { a: centre - half, b: centre + half, radius: rng.uniform(0.02, 0.2) };
        let mut img = DepthImage::for_camera(&cam);
        render_capsules(&cam, &[cap], 0.0, &mut img).unwrap();
        let (pu, pv) = intr.project(&cam.world_to_cam(&centre));
        for k in 0..20 {
            let (u, v) = if k % 2 == 0 {
                (rng.below(48) as u32, rng.below(36) as u32)
            } else {
                // Near the capsule's projection.
                (
                    (pu + rng.uniform(-8.0, 8.0)).clamp(0.0, 47.0) as u32,
                    (pv + rng.uniform(-8.0, 8.0)).clamp(0.0, 35.0) as u32,
                )
            };
            let ray = |z: f64| cam.cam_to_world(&intr.unproject(u as f64, v as f64, z));
            match img.get(u, v) {
                Some(z) => {
                    hits += 1;
                    let z = z as f64;
                    assert!(
                        cap.signed_distance(&ray(z)).abs() < 1e-5,
                        "case {case}: not on the surface"
                    );
                    assert!(
                        cap.signed_distance(&ray(z - 1e-3)) > 0.0,
                        "case {case}: not the first hit"
                    );
                }
                None => {
                    misses += 1;
                    let inside = (1..10_000)
                        .map(|i| i as f64 * 1e-3)
                        .any(|z| cap.signed_distance(&ray(z)) < -1e-4);
                    assert!(
                        !inside,
                        "case {case}: pixel ({u}, {v}) misses a capsule its ray enters"
                    );
                }
            }
        }
    }
    assert!(hits > 1000 && misses > 1000, "hits {hits} misses {misses}");
}

/// Rendering into a plain row-major buffer over a background (a simulator's static scene) gives
/// at every pixel the smaller of the background and the image's render, bit for bit, on a width
/// that is not a multiple of the image's row alignment (45: stride 48).
#[test]
fn rows_render_is_the_image_render_without_padding() {
    let mut rng = Rng::new(5);
    let intr = Intrinsics { width: 45, height: 31, fx: 40.0, fy: 44.0, cx: 22.0, cy: 15.5 };
    let cam = Camera::new(
        intr,
        DepthRange { min_m: 0.1, max_m: 10.0 },
        Rotation3::identity().into_inner(),
        Vector3::zeros(),
    )
    .unwrap();
    let caps: Vec<Capsule> = (0..6)
        .map(|_| {
            let c =
                Vector3::new(rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4), rng.uniform(0.8, 2.0));
            let h = Vector3::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
            );
            Capsule { a: c - h, b: c + h, radius: rng.uniform(0.03, 0.15) }
        })
        .collect();
    let mut img = DepthImage::for_camera(&cam);
    render_capsules(&cam, &caps, 0.01, &mut img).unwrap();
    let (w, h) = (intr.width as usize, intr.height as usize);
    let background: Vec<f32> = (0..w * h)
        .map(|i| if i % 7 == 0 { f32::INFINITY } else { rng.uniform(0.9, 2.5) as f32 })
        .collect();
    let mut rows = background.clone();
    render_capsules_rows(&cam, &caps, 0.01, &mut rows).unwrap();
    let mut drawn = 0;
    for v in 0..h {
        for u in 0..w {
            let z = img.get(u as u32, v as u32).unwrap_or(f32::INFINITY);
            let expected = if z < background[v * w + u] { z } else { background[v * w + u] };
            assert_eq!(rows[v * w + u].to_bits(), expected.to_bits(), "pixel ({u}, {v})");
            drawn += (z < background[v * w + u]) as usize;
        }
    }
    assert!(drawn > 100, "{drawn} pixels drawn over the background");
    let err = render_capsules_rows(&cam, &caps, 0.01, &mut rows[1..]).unwrap_err();
    assert!(matches!(err, DepthError::LengthMismatch { expected: 1395, got: 1394, .. }), "{err:?}");
}
