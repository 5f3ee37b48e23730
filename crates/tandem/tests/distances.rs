//! `tandem distances` end to end: a PNG frame generated here (a wall at 2 m and a sphere),
//! evaluated by the binary; the JSON lines are checked against the geometry.

use std::process::Command;

use serde_json::Value;
use tandem_depth::nalgebra::Vector3;
use tandem_depth::{Camera, Capsule, DepthImage, render_capsules};

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tandem")).arg("distances").args(args).output().unwrap()
}

#[test]
fn distances_prints_one_json_object_per_point() {
    let dir = std::env::temp_dir().join(format!("tandem-distances-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cam = Camera::kinect_v1();
    let mut img = DepthImage::for_camera(&cam);
    img.load_metres(&vec![2.0; 640 * 480], cam.range()).unwrap();
    render_capsules(&cam, &[Capsule::sphere(Vector3::new(0.3, 0.0, 1.2), 0.1)], 0.0, &mut img)
        .unwrap();
    let png = dir.join("frame.png");
    std::fs::write(&png, img.encode_tum_png().unwrap()).unwrap();
    let png = png.to_str().unwrap();

    let out = run(&[
        "--depth", png, "--point", "0", "0", "1.8", "--point", "-0.5", "0.2", "1.0", "--point",
        "0.3", "0", "0.95",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    // 0.2 m in front of the wall.
    let a = &lines[0];
    assert_eq!(a["point"], serde_json::json!([0.0, 0.0, 1.8]));
    assert!((a["d_min"].as_f64().unwrap() - 0.2).abs() < 1e-3);
    assert!((a["nearest"][2].as_f64().unwrap() - 2.0).abs() < 1e-3);
    assert!((a["u_min"][2].as_f64().unwrap() - 1.0).abs() < 1e-3);
    assert!(a["h"].as_u64().unwrap() > 100);
    let f = a["f"].as_f64().unwrap();
    assert!((f - 1.0 / (1.0 + ((0.2f64 * 2.0 / 0.3 - 1.0) * 5.0).exp())).abs() < 1e-2);
    // 1 m in front of the wall: nothing within ρ.
    let b = &lines[1];
    for key in ["d_min", "nearest", "u_min", "u_mean"] {
        assert!(b[key].is_null(), "{key} should be null: {b}");
    }
    assert_eq!(b["h"], 0);
    assert_eq!(b["f"], 0.0);
    // 15 cm in front of the sphere's front (1.1 m).
    let c = &lines[2];
    assert!((c["d_min"].as_f64().unwrap() - 0.15).abs() < 2e-3, "{c}");

    // A camera file, ρ and the radius are honoured.
    let toml = dir.join("cam.toml");
    std::fs::write(&toml, include_str!("../../depth/data/kinect-default.toml")).unwrap();
    let out = run(&[
        "--depth",
        png,
        "--camera",
        toml.to_str().unwrap(),
        "--rho",
        "0.1",
        "--radius",
        "0.05",
        "--point",
        "0",
        "0",
        "1.8",
    ]);
    assert!(out.status.success());
    let v: Value = serde_json::from_str(String::from_utf8(out.stdout).unwrap().trim()).unwrap();
    assert!(v["d_min"].is_null(), "0.2 − 0.05 > ρ = 0.1: {v}");

    // Bad input: clear errors, non-zero exit, no panic.
    for (args, msg) in [
        (vec!["--depth", "/nonexistent.png", "--point", "0", "0", "1"], "reading"),
        (vec!["--depth", toml.to_str().unwrap(), "--point", "0", "0", "1"], "PNG"),
        (vec!["--depth", png, "--rho", "-1", "--point", "0", "0", "1"], "rho"),
        (vec!["--depth", png, "--camera", png, "--point", "0", "0", "1"], "camera file"),
    ] {
        let out = run(&args);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(msg) && !err.contains("panicked"), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--robot --q`: a camera sees the LWR4 (its own collision geometry rendered) and a hand next
/// to the forearm; with self-removal the arm's own control points see only the hand.
#[test]
fn distances_with_the_robot_removes_the_arm_and_keeps_the_hand() {
    use tandem_model::{KinematicsData, RobotModel, forward_kinematics};
    let dir = std::env::temp_dir().join(format!("tandem-distances-robot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The paper's camera: 1.5 m in front of the base, 1.2 m high, looking at the workspace.
    let p = Vector3::new(1.5, 0.0, 1.2);
    let z = (Vector3::new(0.0, 0.0, 0.6) - p).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let rows = |v: [Vector3<f64>; 3]| {
        format!(
            "[[{}, {}, {}], [{}, {}, {}], [{}, {}, {}]]",
            v[0].x, v[1].x, v[2].x, v[0].y, v[1].y, v[2].y, v[0].z, v[1].z, v[2].z
        )
    };
    let toml = format!(
        "[intrinsics]\nwidth = 640\nheight = 480\nfx = 525.0\nfy = 525.0\ncx = 319.5\ncy = 239.5\n[range]\nmin_m = 0.4\nmax_m = 4.0\n[pose]\ntranslation = [1.5, 0.0, 1.2]\nrotation = {}\n",
        rows([x, y, z])
    );
    let cam_file = dir.join("camera.toml");
    std::fs::write(&cam_file, &toml).unwrap();
    let cam = Camera::from_toml_str(&toml).unwrap();

    let model = RobotModel::builtin("lwr4").unwrap();
    let q = [0.3, 0.7, -0.2, -1.1, 0.2, 0.9, 0.0];
    let mut data = KinematicsData::new(&model);
    forward_kinematics(&model, &mut data, &q, &[0.0; 7]).unwrap();
    let mut scene: Vec<Capsule> = (0..model.collision.len())
        .map(|i| {
            let (a, b, r) = data.collision_world(&model, i).segment();
            Capsule { a: a.coords, b: b.coords, radius: r }
        })
        .collect();
    // A hand 8 cm from the forearm's middle surface, beside it as the camera sees it.
    let fore = data.control_points()[5].p_world;
    let along = (data.joint_origin(5) - data.joint_origin(3)).normalize();
    let side = along.cross(&(p - fore)).normalize();
    let hand = fore + side * (0.07 + 0.04 + 0.08);
    scene.push(Capsule::sphere(hand, 0.04));
    let mut img = DepthImage::for_camera(&cam);
    img.fill_no_reading();
    render_capsules(&cam, &scene, 0.0, &mut img).unwrap();
    let png = dir.join("frame.png");
    std::fs::write(&png, img.encode_tum_png().unwrap()).unwrap();

    let q_arg = q.map(|v| v.to_string()).join(" ");
    let out = run(&[
        "--depth",
        png.to_str().unwrap(),
        "--camera",
        cam_file.to_str().unwrap(),
        "--robot",
        "lwr4",
        "--q",
        &q_arg,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), model.control_points.len(), "one line per control point of the LWR4");
    // The forearm's middle sees the hand at about 8 cm; nothing sees the arm itself.
    let d = lines[5]["d_min"].as_f64().expect("the hand is within ρ");
    assert!((d - 0.08).abs() < 0.02, "forearm clearance {d}");
    // What the points see is the hand's pixels only (the arm's would be thousands more).
    let mut hand_only = DepthImage::for_camera(&cam);
    hand_only.fill_no_reading();
    render_capsules(&cam, &[Capsule::sphere(hand, 0.04)], 0.0, &mut hand_only).unwrap();
    for (i, l) in lines.iter().enumerate() {
        let h = l["h"].as_u64().unwrap() as usize;
        assert!(
            h <= hand_only.valid_count(),
            "point {i} sees {h} pixels, the hand has {}: {l}",
            hand_only.valid_count()
        );
    }
    // Without --robot the arm sees itself.
    let points: Vec<String> = (4..8)
        .flat_map(|i| {
            let p = data.control_points()[i].p_world;
            [p.x.to_string(), p.y.to_string(), p.z.to_string()]
        })
        .collect();
    let mut args = vec![
        "--depth",
        png.to_str().unwrap(),
        "--camera",
        cam_file.to_str().unwrap(),
        "--radius",
        "0.07",
    ];
    for c in points.chunks(3) {
        args.extend(["--point", &c[0], &c[1], &c[2]]);
    }
    let out = run(&args);
    let lines: Vec<Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        lines.iter().any(|l| l["d_min"].as_f64().is_some_and(|d| d < 0.01)),
        "the arm should see itself"
    );
    // Bad --q: wrong count, not a number.
    let out = run(&["--depth", png.to_str().unwrap(), "--robot", "lwr4", "--q", "0 0 0"]);
    assert!(!out.status.success());
    let out = run(&["--depth", png.to_str().unwrap(), "--robot", "lwr4", "--q", "0 0 0 0 0 0 x"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("`x`"));
}
