//! Camera files and depth encodings: round trips (property tests) and every bad input rejected
//! with its typed error.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use tandem_depth::{
    Ball, Camera, DepthError, DepthImage, DepthRange, DistanceEngine, DistanceParams, Encoding,
    Intrinsics, PointDistance, RawDepth,
};

/// An expected-error predicate.
type Expect = fn(&DepthError) -> bool;

const KINECT_TOML: &str = include_str!("../data/kinect-default.toml");

#[test]
fn shipped_example_is_the_kinect_default() {
    assert_eq!(Camera::from_toml_str(KINECT_TOML).unwrap(), Camera::kinect_v1());
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/kinect-default.toml");
    assert_eq!(Camera::from_toml_file(&path).unwrap(), Camera::kinect_v1());
}

#[test]
fn quaternion_and_matrix_poses_agree() {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let text = |pose: &str| {
        format!(
            "[intrinsics]\nwidth = 4\nheight = 3\nfx = 2.0\nfy = 2.0\ncx = 1.5\ncy = 1.0\n[range]\nmin_m = 0.5\nmax_m = 3.0\n[pose]\ntranslation = [1.0, 2.0, 3.0]\n{pose}\n"
        )
    };
    let q =
        Camera::from_toml_str(&text(&format!("quaternion_xyzw = [0.0, 0.0, {h}, {h}]"))).unwrap();
    let m = Camera::from_toml_str(&text(
        "rotation = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]",
    ))
    .unwrap();
    assert!((q.r_cam_to_world().matrix() - m.r_cam_to_world().matrix()).abs().max() < 1e-12);
    let p = q.cam_to_world(&Vector3::new(1.0, 0.0, 0.0));
    assert!((p - Vector3::new(1.0, 3.0, 3.0)).norm() < 1e-12);
    assert!((q.world_to_cam(&p) - Vector3::x()).norm() < 1e-12);
    assert_eq!(
        *m.intrinsics(),
        Intrinsics { width: 4, height: 3, fx: 2.0, fy: 2.0, cx: 1.5, cy: 1.0 }
    );
}

#[test]
fn bad_cameras_are_rejected() {
    let base = KINECT_TOML.to_owned();
    let pose = |s: &str| {
        base.replace("rotation = [[1.0, 0.0, 0.0],\n            [0.0, 1.0, 0.0],\n            [0.0, 0.0, 1.0]]", s)
    };
    let cases: Vec<(String, Expect)> = vec![
        (base.replace("fx = 525.0", "fx = 0.0"), |e| matches!(e, DepthError::InvalidIntrinsics(_))),
        (base.replace("fy = 525.0", "fy = -1.0"), |e| {
            matches!(e, DepthError::InvalidIntrinsics(_))
        }),
        (base.replace("cx = 319.5", "cx = nan"), |e| matches!(e, DepthError::InvalidIntrinsics(_))),
        (base.replace("width = 640", "width = 0"), |e| {
            matches!(e, DepthError::InvalidIntrinsics(_))
        }),
        (base.replace("height = 480", "height = 100000"), |e| {
            matches!(e, DepthError::InvalidIntrinsics(_))
        }),
        (base.replace("min_m = 0.4", "min_m = 5.0"), |e| {
            matches!(e, DepthError::InvalidRange { .. })
        }),
        (base.replace("min_m = 0.4", "min_m = 0.0"), |e| {
            matches!(e, DepthError::InvalidRange { .. })
        }),
        (base.replace("max_m = 4.0", "max_m = inf"), |e| {
            matches!(e, DepthError::InvalidRange { .. })
        }),
        (pose("rotation = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"), |e| {
            matches!(e, DepthError::InvalidPose(_))
        }),
        (pose("rotation = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"), |e| {
            matches!(e, DepthError::InvalidPose(_))
        }),
        (pose("rotation = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]"), |e| {
            matches!(e, DepthError::InvalidPose(_))
        }),
        (pose("quaternion_xyzw = [0.0, 0.0, 0.0, 2.0]"), |e| {
            matches!(e, DepthError::InvalidPose(_))
        }),
        (
            pose(
                "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nquaternion_xyzw = [0.0, 0.0, 0.0, 1.0]",
            ),
            |e| matches!(e, DepthError::InvalidPose(_)),
        ),
        (base.replace("translation = [0.0, 0.0, 0.0]", "translation = [nan, 0.0, 0.0]"), |e| {
            matches!(e, DepthError::InvalidPose(_))
        }),
        (base.replace("fx = 525.0", "fx = \"big\""), |e| matches!(e, DepthError::CameraToml(_))),
        (base.replace("[range]", "[rnage]"), |e| matches!(e, DepthError::CameraToml(_))),
        ("not toml at all [".into(), |e| matches!(e, DepthError::CameraToml(_))),
    ];
    for (text, is_expected) in &cases {
        let err = Camera::from_toml_str(text).unwrap_err();
        assert!(is_expected(&err), "unexpected error {err} for\n{text}");
        assert!(!err.to_string().is_empty());
    }
    let missing =
        Camera::from_toml_file(std::path::Path::new("/nonexistent/camera.toml")).unwrap_err();
    assert!(matches!(missing, DepthError::CameraFile { .. }));
    let k = Camera::kinect_v1();
    assert!(
        k.with_pose(Matrix3::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), Vector3::zeros())
            .is_err()
    );
}

fn raw16(w: u32, h: u32, mm: &[u16], big_endian: bool, pad: usize) -> Vec<u8> {
    let mut b = vec![];
    for row in mm.chunks(w as usize) {
        for &x in row {
            b.extend_from_slice(&if big_endian { x.to_be_bytes() } else { x.to_le_bytes() });
        }
        b.extend(std::iter::repeat_n(0xAB, pad));
    }
    let _ = h;
    b
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// 16UC1: value mm/1000 when in range, else no reading; any step padding and byte order.
    #[test]
    fn mono16_decodes(w in 1u32..20, h in 1u32..20, seed in any::<u64>(), be in any::<bool>(), pad in 0usize..5) {
        let mut s = seed | 1;
        let mm: Vec<u16> = (0..w * h).map(|_| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; [0u16, 399, 400, 1234, 4000, 4001, 65535][(s % 7) as usize] }).collect();
        let bytes = raw16(w, h, &mm, be, pad);
        let raw = RawDepth { encoding: Encoding::Mono16Millimetres, width: w, height: h, step: 2 * w as usize + pad, big_endian: be, data: &bytes };
        let mut img = DepthImage::new(w, h).unwrap();
        img.decode(&raw, &DepthRange::KINECT_V1).unwrap();
        for v in 0..h {
            for u in 0..w {
                let x = mm[(v * w + u) as usize];
                let expect = (400..=4000).contains(&x).then_some(x as f32 * 1e-3);
                prop_assert_eq!(img.get(u, v), expect);
            }
        }
    }

    /// 32FC1: NaN, ±∞, ≤ 0 and out-of-range are no reading; others kept exactly.
    #[test]
    fn float32_decodes(vals in proptest::collection::vec(prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(0.0f32), -1.0f32..6.0], 12), be in any::<bool>()) {
        let (w, h) = (4u32, 3u32);
        let bytes: Vec<u8> = vals.iter().flat_map(|x| if be { x.to_be_bytes() } else { x.to_le_bytes() }).collect();
        let raw = RawDepth { encoding: Encoding::Float32Metres, width: w, height: h, step: 16, big_endian: be, data: &bytes };
        let mut img = DepthImage::new(w, h).unwrap();
        img.decode(&raw, &DepthRange::KINECT_V1).unwrap();
        for (k, &x) in vals.iter().enumerate() {
            let expect = (0.4..=4.0).contains(&x).then_some(x);
            prop_assert_eq!(img.get(k as u32 % w, k as u32 / w), expect);
        }
    }

    /// TUM PNG: encode → decode is the identity up to the 0.2 mm quantisation.
    #[test]
    fn tum_png_round_trip(vals in proptest::collection::vec(prop_oneof![Just(0.0f32), 0.4f32..4.0], 30)) {
        let (w, h) = (6u32, 5u32);
        let r = DepthRange::KINECT_V1;
        let mut img = DepthImage::new(w, h).unwrap();
        img.load_metres(&vals, &r).unwrap();
        let png = img.encode_tum_png().unwrap();
        let mut back = DepthImage::new(w, h).unwrap();
        back.decode_tum_png(&png, &r).unwrap();
        for (k, &x) in vals.iter().enumerate() {
            let got = back.get(k as u32 % w, k as u32 / w);
            match img.get(k as u32 % w, k as u32 / w) {
                None => prop_assert_eq!(got, None),
                Some(_) => {
                    let q = (x as f64 * 5000.0).round() / 5000.0;
                    // Quantised values just outside the range become no reading.
                    if r.contains(q) { prop_assert!((got.unwrap() as f64 - x as f64).abs() <= 1e-4 + 1e-6); }
                }
            }
        }
    }
}

/// The TUM convention itself, against PNG samples written by the `png` crate: 16-bit
/// greyscale, big-endian (the PNG byte order), 5000 units per metre, 0 = no reading. (The
/// round trip above would also pass with another scale or byte order used both ways.)
#[test]
fn tum_png_samples_are_big_endian_fifths_of_a_millimetre() {
    let samples = [0x13, 0x88, 0x4E, 0x20, 0x00, 0x00]; // 5000, 20000, 0
    let mut file = Vec::new();
    let mut enc = png::Encoder::new(&mut file, 3, 1);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let mut writer = enc.write_header().unwrap();
    writer.write_image_data(&samples).unwrap();
    writer.finish().unwrap();
    let r = DepthRange::KINECT_V1;
    let mut img = DepthImage::new(3, 1).unwrap();
    img.decode_tum_png(&file, &r).unwrap();
    assert_eq!((img.get(0, 0), img.get(1, 0), img.get(2, 0)), (Some(1.0), Some(4.0), None));
    // And the encoder writes those samples.
    let encoded = img.encode_tum_png().unwrap();
    let mut decoder = png::Decoder::new(std::io::Cursor::new(&encoded[..]));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().unwrap();
    let mut raw = vec![0u8; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut raw).unwrap();
    assert_eq!(
        (frame.bit_depth, frame.color_type),
        (png::BitDepth::Sixteen, png::ColorType::Grayscale)
    );
    assert_eq!(&raw[..6], &samples);
}

#[test]
fn bad_frames_are_rejected_and_leave_the_image_unchanged() {
    let (w, h) = (8u32, 4u32);
    let r = DepthRange::KINECT_V1;
    let mut img = DepthImage::new(w, h).unwrap();
    img.load_metres(&[1.0; 32], &r).unwrap();
    let before = img.clone();
    let good = vec![0u8; 2 * 32];
    let raw = |width, height, step, data| RawDepth {
        encoding: Encoding::Mono16Millimetres,
        width,
        height,
        step,
        big_endian: false,
        data,
    };
    assert!(matches!(img.decode(&raw(9, 4, 18, &good), &r), Err(DepthError::SizeMismatch { .. })));
    assert!(matches!(img.decode(&raw(8, 5, 16, &good), &r), Err(DepthError::SizeMismatch { .. })));
    assert!(matches!(
        img.decode(&raw(8, 4, 16, &good[..63]), &r),
        Err(DepthError::Truncated { needed: 64, got: 63 })
    ));
    assert!(matches!(img.decode(&raw(8, 4, 15, &good), &r), Err(DepthError::BadStep { .. })));
    let f32raw = RawDepth {
        encoding: Encoding::Float32Metres,
        width: 8,
        height: 4,
        step: 32,
        big_endian: false,
        data: &good,
    };
    assert!(matches!(img.decode(&f32raw, &r), Err(DepthError::Truncated { .. })));
    assert!(matches!(Encoding::from_ros_name("rgb8"), Err(DepthError::UnsupportedEncoding(_))));
    assert_eq!(Encoding::from_ros_name("16UC1"), Ok(Encoding::Mono16Millimetres));
    assert_eq!(Encoding::from_ros_name("mono16"), Ok(Encoding::Mono16Millimetres));
    assert_eq!(Encoding::from_ros_name("32FC1"), Ok(Encoding::Float32Metres));
    assert!(matches!(img.load_metres(&[1.0; 31], &r), Err(DepthError::LengthMismatch { .. })));

    // PNGs: wrong size, 8-bit, RGB, garbage, truncated.
    let png_of = |width, height, color, depth: png::BitDepth, bytes_per_px: usize| {
        let mut out = Vec::new();
        let mut e = png::Encoder::new(&mut out, width, height);
        e.set_color(color);
        e.set_depth(depth);
        let mut wr = e.write_header().unwrap();
        wr.write_image_data(&vec![7u8; (width * height) as usize * bytes_per_px]).unwrap();
        wr.finish().unwrap();
        out
    };
    let ok = png_of(8, 4, png::ColorType::Grayscale, png::BitDepth::Sixteen, 2);
    let mut tmp = img.clone();
    tmp.decode_tum_png(&ok, &r).unwrap();
    let cases: Vec<(Vec<u8>, Expect)> = vec![
        (png_of(9, 4, png::ColorType::Grayscale, png::BitDepth::Sixteen, 2), |e| {
            matches!(e, DepthError::SizeMismatch { .. })
        }),
        (png_of(8, 4, png::ColorType::Grayscale, png::BitDepth::Eight, 1), |e| {
            matches!(e, DepthError::UnsupportedEncoding(_))
        }),
        (png_of(8, 4, png::ColorType::Rgb, png::BitDepth::Sixteen, 6), |e| {
            matches!(e, DepthError::UnsupportedEncoding(_))
        }),
        (b"definitely not a png".to_vec(), |e| matches!(e, DepthError::Png(_))),
        (ok[..ok.len() - 20].to_vec(), |e| matches!(e, DepthError::Png(_))),
        (ok[..30].to_vec(), |e| matches!(e, DepthError::Png(_))),
        (Vec::new(), |e| matches!(e, DepthError::Png(_))),
    ];
    for (bytes, is_expected) in &cases {
        let err = img.decode_tum_png(bytes, &r).unwrap_err();
        assert!(is_expected(&err), "unexpected {err}");
    }
    assert_eq!(img, before, "a rejected frame must not change the image");
    assert!(DepthImage::new(0, 4).is_err());
    assert!(DepthImage::new(4, 9000).is_err());
}

#[test]
fn bad_evaluation_inputs_are_rejected() {
    let cam = Camera::kinect_v1();
    let engine = DistanceEngine::new(vec![cam.clone()]).unwrap();
    let frame = DepthImage::for_camera(&cam);
    let small = DepthImage::new(320, 240).unwrap();
    let p = Ball { p_world: Vector3::new(0.0, 0.0, 1.0), radius: 0.05 };
    let mut out = [PointDistance::default()];
    let ok = DistanceParams::default();
    assert!(engine.evaluate(&[&frame], &[p], &ok, &mut out).is_ok());
    assert!(matches!(
        engine.evaluate(&[], &[p], &ok, &mut out),
        Err(DepthError::LengthMismatch { .. })
    ));
    assert!(matches!(
        engine.evaluate(&[&frame, &frame], &[p], &ok, &mut out),
        Err(DepthError::LengthMismatch { .. })
    ));
    assert!(matches!(
        engine.evaluate(&[&small], &[p], &ok, &mut out),
        Err(DepthError::SizeMismatch { .. })
    ));
    assert!(matches!(
        engine.evaluate(&[&frame], &[p, p], &ok, &mut out),
        Err(DepthError::LengthMismatch { .. })
    ));
    for bad in [
        Ball { p_world: Vector3::new(f64::NAN, 0.0, 1.0), radius: 0.0 },
        Ball { p_world: Vector3::new(0.0, f64::INFINITY, 1.0), radius: 0.0 },
        Ball { p_world: Vector3::new(0.0, 0.0, 1.0), radius: -0.1 },
        Ball { p_world: Vector3::new(0.0, 0.0, 1.0), radius: f64::NAN },
    ] {
        assert!(matches!(
            engine.evaluate(&[&frame], &[bad], &ok, &mut out),
            Err(DepthError::InvalidGeometry(_))
        ));
    }
    for bad in [
        DistanceParams { rho: 0.0, ..ok },
        DistanceParams { rho: f64::NAN, ..ok },
        DistanceParams { alpha: -1.0, ..ok },
        DistanceParams { v_max_rep: f64::INFINITY, ..ok },
    ] {
        assert!(matches!(
            engine.evaluate(&[&frame], &[p], &bad, &mut out),
            Err(DepthError::InvalidParameter { .. })
        ));
    }
    assert!(DistanceEngine::new(vec![]).is_err());
    // Extreme but finite positions are valid input: nothing is near them.
    let mut wall = DepthImage::for_camera(&cam);
    wall.load_metres(&vec![2.0; 640 * 480], cam.range()).unwrap();
    for far in [
        Vector3::new(1e30, -1e30, 1e30),
        Vector3::new(0.0, 0.0, -1e300),
        Vector3::new(3e38, 0.0, 1.0),
    ] {
        let p = Ball { p_world: far, radius: 0.0 };
        engine.evaluate(&[&wall], &[p], &ok, &mut out).unwrap();
        assert_eq!(out[0], PointDistance::default());
    }
}

#[test]
fn risk_and_magnitude_follow_equations_13_and_21() {
    let cam = Camera::kinect_v1();
    let params = DistanceParams::default();
    // (21): f(0) ≈ 1, f(ρ/2) = ½, f(ρ) ≈ 0 (exactly 0 at and beyond ρ).
    assert!((params.risk(0.15) - 0.5).abs() < 1e-15);
    assert!((params.risk(0.0) - 1.0 / (1.0 + (-5.0f64).exp())).abs() < 1e-15);
    assert_eq!(params.risk(0.3), 0.0);
    let mut wall = DepthImage::for_camera(&cam);
    wall.load_metres(&vec![2.0; 640 * 480], cam.range()).unwrap();
    let mut out = [PointDistance::default(); 2];
    let pts = [
        Ball { p_world: Vector3::new(0.0, 0.0, 1.85), radius: 0.0 },
        Ball { p_world: Vector3::new(0.0, 0.0, 1.0), radius: 0.0 },
    ];
    DistanceEngine::new(vec![cam]).unwrap().evaluate(&[&wall], &pts, &params, &mut out).unwrap();
    let d = out[0].d_min.unwrap();
    assert!((d - 0.15).abs() < 1e-4); // the nearest pixel centre is ½ pixel off the axis
    assert!((out[0].risk - params.risk(d)).abs() < 1e-15);
    assert!((out[0].magnitude - 1.5 * params.risk(d)).abs() < 1e-15);
    assert!((out[0].u_min.unwrap() - Vector3::z()).norm() < 0.02);
    assert!((out[0].u_mean.unwrap() - Vector3::z()).norm() < 1e-5); // symmetric wall
    assert!((out[0].nearest.unwrap() - Vector3::new(0.0, 0.0, 2.0)).norm() < 3e-3);
    assert_eq!(out[1], PointDistance::default());
}
