//! Analytical scenes (issue 4, "Verified"): a plane and a sphere in front of the Kinect default
//! camera, frames quantised as TUM PNG (0.2 mm) or 16UC1 (1 mm); control points at known
//! positions. Where every reading is farther than the point (case 1 of (9)) and the nearest
//! surface point is visible, the clearance equals the exact one within the depth quantisation
//! plus the pixel sampling (one pixel footprint; with the frustum correction the footprint is
//! covered and the result may only be smaller). In the grey region (the point behind a surface)
//! the clearance is never larger than the exact one.

mod common;

use common::Rng;
use nalgebra::Vector3;
use tandem_depth::{
    Ball, Camera, Capsule, DepthImage, DistanceEngine, DistanceParams, Encoding, PointDistance,
    RawDepth, render_capsules,
};

/// Quantises a frame through the TUM PNG round trip (0.2 mm steps).
fn via_png(cam: &Camera, img: &DepthImage) -> DepthImage {
    let mut out = DepthImage::for_camera(cam);
    out.decode_tum_png(&img.encode_tum_png().unwrap(), cam.range()).unwrap();
    out
}

/// Quantises a frame through 16UC1 millimetres.
fn via_16uc1(cam: &Camera, img: &DepthImage) -> DepthImage {
    let (w, h) = (img.width(), img.height());
    let mut bytes = Vec::new();
    for v in 0..h {
        for u in 0..w {
            let mm = img.get(u, v).map_or(0, |d| (d * 1000.0).round() as u16);
            bytes.extend_from_slice(&mm.to_le_bytes());
        }
    }
    let raw = RawDepth {
        encoding: Encoding::Mono16Millimetres,
        width: w,
        height: h,
        step: 2 * w as usize,
        big_endian: false,
        data: &bytes,
    };
    let mut out = DepthImage::for_camera(cam);
    out.decode(&raw, cam.range()).unwrap();
    out
}

fn eval(cam: &Camera, frame: &DepthImage, p: Ball, frustum: bool) -> PointDistance {
    let mut out = [PointDistance::default()];
    let params = DistanceParams { frustum_correction: frustum, ..Default::default() };
    DistanceEngine::new(vec![cam.clone()])
        .unwrap()
        .evaluate(&[frame], &[p], &params, &mut out)
        .unwrap();
    out[0]
}

/// The plane `n·x = c` (camera frame) rendered exactly.
fn plane(cam: &Camera, n: Vector3<f64>, c: f64) -> DepthImage {
    let i = *cam.intrinsics();
    let mut m = vec![];
    for v in 0..i.height {
        for u in 0..i.width {
            let k = i.unproject(u as f64, v as f64, 1.0);
            m.push((c / n.dot(&k)) as f32);
        }
    }
    let mut img = DepthImage::for_camera(cam);
    img.load_metres(&m, cam.range()).unwrap();
    img
}

#[test]
fn plane_clearance_within_quantisation() {
    let cam = Camera::kinect_v1();
    let mut rng = Rng::new(3);
    let mut worst = [0f64; 2];
    for (k, n) in [Vector3::z(), Vector3::new(0.3, -0.2, 1.0).normalize()].into_iter().enumerate() {
        let c = 2.0;
        for (quant, q) in [(0.2e-3, 0usize), (1e-3, 1)] {
            let exact_img = plane(&cam, n, c);
            let frame =
                if q == 0 { via_png(&cam, &exact_img) } else { via_16uc1(&cam, &exact_img) };
            for _ in 0..200 {
                // A point in front of the plane, on a ray well inside the image.
                let u = rng.uniform(120.0, 520.0);
                let v = rng.uniform(100.0, 380.0);
                let zp = c / n.dot(&cam.intrinsics().unproject(u, v, 1.0));
                let gap = rng.uniform(0.02, 0.25);
                let radius = rng.uniform(0.0, 0.05);
                let p = cam.intrinsics().unproject(u, v, zp) - n * (gap + radius);
                let exact = gap; // distance to the plane minus the radius
                for frustum in [false, true] {
                    let got =
                        eval(&cam, &frame, Ball { p_world: p, radius }, frustum).d_min.unwrap();
                    // Quantisation moves the surface by ≤ quant/2 along z; the nearest sample is
                    // within half a pixel diagonal of the foot of the perpendicular.
                    let z = p.z + gap;
                    let sample = 0.71 * z / 525.0;
                    let tol = quant + sample * sample / exact;
                    // The footprint square is fronto-parallel: on a tilted plane its corners
                    // stand up to one footprint in front of the surface (conservative).
                    let below = if frustum { tol + 2.0 * sample } else { tol };
                    if !frustum {
                        worst[q] = worst[q].max((got - exact).abs());
                    }
                    assert!(
                        got <= exact + tol && got >= exact - below,
                        "plane {k} q {quant} frustum {frustum}: {got} vs {exact} (tol {tol})"
                    );
                }
            }
        }
    }
    eprintln!(
        "plane: worst |error| {:.2e} m (PNG, 0.2 mm), {:.2e} m (16UC1, 1 mm)",
        worst[0], worst[1]
    );
}

#[test]
fn sphere_clearance_exact_in_view_and_conservative_in_grey_region() {
    let cam = Camera::kinect_v1();
    let s = Vector3::new(0.1, -0.05, 1.8);
    let big_r = 0.25;
    let mut exact_img = DepthImage::for_camera(&cam);
    render_capsules(&cam, &[Capsule::sphere(s, big_r)], 0.0, &mut exact_img).unwrap();
    let frame = via_png(&cam, &exact_img);
    let mut rng = Rng::new(5);
    let (mut visible, mut grey, mut worst_vis, mut worst_grey) = (0, 0, 0f64, f64::NEG_INFINITY);
    while visible < 300 || grey < 300 {
        let dir =
            Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
        if dir.norm() < 0.1 || dir.norm() > 1.0 {
            continue;
        }
        let dir = dir.normalize();
        let gap = rng.uniform(0.02, 0.28);
        let radius = rng.uniform(0.0, 0.03);
        let p = s + dir * (big_r + gap + radius);
        let exact = gap;
        let nearest = s + dir * big_r;
        let front = p.z < s.z - big_r; // every reading of the sphere is farther than the point
        let seen = dir.dot(&nearest) < 0.0; // the nearest surface point faces the camera
        for frustum in [false, true] {
            let got = eval(&cam, &frame, Ball { p_world: p, radius }, frustum).d_min;
            let got = got.expect("within ρ of the sphere");
            let sample = 0.71 * nearest.z / 525.0 * 2.0; // one pixel footprint at that depth
            if front && seen {
                visible += 1;
                if !frustum {
                    worst_vis = worst_vis.max((got - exact).abs());
                }
                // Without the correction: the quantisation plus the second-order effect of
                // sampling; with it, the footprint may reach up to one pixel nearer.
                let tol = 0.2e-3 + sample * sample / exact;
                let below = if frustum { tol + sample } else { tol };
                assert!(
                    got <= exact + tol && got >= exact - below,
                    "in view: {got} vs exact {exact}"
                );
            } else if p.z > s.z {
                grey += 1;
                worst_grey = worst_grey.max(got - exact);
                assert!(got <= exact + 0.2e-3, "grey region: {got} > exact {exact}");
            }
        }
    }
    eprintln!(
        "sphere: worst |error| in view (no frustum correction) {worst_vis:.2e} m; grey region max(computed − exact) {worst_grey:.2e} m (≤ 0 is conservative)"
    );
}
