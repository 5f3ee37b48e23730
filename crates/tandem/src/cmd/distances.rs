//! `tandem distances`: control-point clearances against one recorded depth frame, one JSON
//! object per point (docs/depth.md). Thin: the work is `tandem_depth::inspect_frame`.

use std::path::PathBuf;

use anyhow::Context;
use serde_json::{Value, json};
use tandem_depth::nalgebra::Vector3;
use tandem_depth::{
    Ball, Camera, Capsule, DepthImage, DistanceParams, PointDistance, ProcessingParams,
    SpeckleParams,
};

/// Arguments of `tandem distances`.
#[derive(clap::Args)]
pub struct Args {
    /// Depth frame: 16-bit greyscale PNG, TUM convention (5000 = 1 m, 0 = no reading).
    #[arg(long, value_name = "FRAME.png")]
    depth: PathBuf,
    /// Camera description (TOML, docs/depth.md); default: Kinect v1 at the world origin
    /// looking along +z.
    #[arg(long, value_name = "FILE.toml")]
    camera: Option<PathBuf>,
    /// Danger threshold ρ, metres.
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    rho: f64,
    /// Sigmoid shape α of (13) and (21).
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    alpha: f64,
    /// Maximum repulsion magnitude v_max,rep of (13), m/s.
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    v_max_rep: f64,
    /// Radius of every control point, metres (subtracted from distances).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    radius: f64,
    /// Apply the pixel-frustum correction.
    #[arg(long)]
    frustum: bool,
    /// Do not apply the minimum-support speckle filter (on by default, as in the controller).
    #[arg(long)]
    no_speckle_filter: bool,
    /// A control point in the world frame, metres (repeat for more).
    #[arg(long = "point", num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true, required_unless_present = "robot")]
    points: Vec<f64>,
    /// Evaluate this robot's own control points (after the `--point`s, in the order of its
    /// description), with the robot removed from the frame: a built-in name or a .urdf/.toml.
    #[arg(long, requires = "q")]
    robot: Option<String>,
    /// The robot's joint positions at the frame's time (n numbers, blanks or commas), rad.
    #[arg(long, requires = "robot", allow_hyphen_values = true)]
    q: Option<String>,
}

/// The robot's collision capsules and control points (world frame) at `q`.
fn robot_at(spec: &str, q: &str) -> anyhow::Result<(Vec<Capsule>, Vec<Ball>)> {
    use tandem_model::{KinematicsData, RobotModel, forward_kinematics};
    let model = RobotModel::load(spec).with_context(|| format!("loading robot `{spec}`"))?;
    let q: Vec<f64> = q
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f64>().with_context(|| format!("--q: `{t}` is not a number")))
        .collect::<anyhow::Result<_>>()?;
    let mut data = KinematicsData::new(&model);
    forward_kinematics(&model, &mut data, &q, &vec![0.0; q.len()])
        .with_context(|| format!("--q for `{}`", model.name))?;
    let capsules = (0..model.collision.len())
        .map(|i| {
            let (a, b, radius) = data.collision_world(&model, i).segment();
            Capsule { a: a.coords, b: b.coords, radius }
        })
        .collect();
    let points = model
        .control_points
        .iter()
        .zip(data.control_points())
        .map(|(cp, k)| Ball { p_world: k.p_world, radius: cp.radius })
        .collect();
    Ok((capsules, points))
}

/// Runs `tandem distances`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let camera = match &args.camera {
        Some(path) => Camera::from_toml_file(path)?,
        None => Camera::kinect_v1(),
    };
    let bytes =
        std::fs::read(&args.depth).with_context(|| format!("reading {}", args.depth.display()))?;
    let mut image = DepthImage::for_camera(&camera);
    image
        .decode_tum_png(&bytes, camera.range())
        .with_context(|| format!("decoding {}", args.depth.display()))?;
    let mut points: Vec<Ball> = args
        .points
        .chunks_exact(3)
        .map(|p| Ball { p_world: Vector3::new(p[0], p[1], p[2]), radius: args.radius })
        .collect();
    let robot = match (&args.robot, &args.q) {
        (Some(spec), Some(q)) => {
            let (capsules, own) = robot_at(spec, q)?;
            points.extend(own);
            capsules
        }
        _ => Vec::new(),
    };
    let params = DistanceParams {
        rho: args.rho,
        alpha: args.alpha,
        v_max_rep: args.v_max_rep,
        frustum_correction: args.frustum,
    };
    let processing = ProcessingParams {
        speckle: SpeckleParams { enabled: !args.no_speckle_filter, ..SpeckleParams::default() },
        ..ProcessingParams::default()
    };
    print_distances(&camera, &mut image, &robot, &processing, &points, &params)
}

/// Evaluates `points` against `image` after removing `robot` (world-frame capsules; none for a
/// frame without self-removal) and prints one JSON object per point.
pub fn print_distances(
    camera: &Camera,
    image: &mut DepthImage,
    robot: &[Capsule],
    processing: &ProcessingParams,
    points: &[Ball],
    params: &DistanceParams,
) -> anyhow::Result<()> {
    let results = tandem_depth::inspect_frame(camera, image, robot, processing, points, params)?;
    for (p, r) in points.iter().zip(&results) {
        println!("{}", to_json(p, r));
    }
    Ok(())
}

/// `{"point":[3],"d_min":m|null,"nearest":[3]|null,"u_min":[3]|null,"u_mean":[3]|null,"h":n,"f":x}`,
/// keys in this order.
fn to_json(p: &Ball, r: &PointDistance) -> String {
    let v = |x: &Vector3<f64>| json!([x.x, x.y, x.z]);
    let fields: [(&str, Value); 7] = [
        ("point", v(&p.p_world)),
        ("d_min", json!(r.d_min)),
        ("nearest", json!(r.nearest.as_ref().map(v))),
        ("u_min", json!(r.u_min.as_ref().map(v))),
        ("u_mean", json!(r.u_mean.as_ref().map(v))),
        ("h", json!(r.h)),
        ("f", json!(r.risk)),
    ];
    let body: Vec<String> = fields.iter().map(|(k, x)| format!("{}:{x}", json!(k))).collect();
    format!("{{{}}}", body.join(","))
}
