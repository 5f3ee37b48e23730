//! Checked conversions between ROS messages and the controller's inputs: every incoming
//! message is validated here and either converted or rejected with a [`Rejection`] (the node
//! counts it, reports it in its diagnostics and keeps running).
//!
//! Time: the controller runs on the runtime's clock (seconds since it started); ROS stamps are
//! mapped onto it by a fixed offset ([`ClockMap`]), so the staleness rules apply to the time
//! a sample was *measured*, not to its arrival.

use nalgebra::{Matrix3, Quaternion as NQuaternion, UnitQuaternion, Vector3};
use tandem_control::{HeadSample, Mode};
use tandem_depth::{Camera, DepthImage, Encoding, RawDepth};
use tandem_model::MAX_DOF;

use crate::msg::{CameraInfo, Image, JointState, PoseStamped, Time};

/// Why a message was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// The header stamp is zero or invalid (Tandem needs the measurement time).
    #[error("header stamp {0:?} is not a valid time")]
    BadStamp(Time),
    /// The frame is not the expected one.
    #[error("frame_id `{got}`, expected `{expected}`")]
    WrongFrame {
        /// Expected frame.
        expected: String,
        /// The message's frame.
        got: String,
    },
    /// NaN or infinite pose values.
    #[error("pose contains non-finite values")]
    NonFinitePose,
    /// The quaternion is not of unit norm (within 1e-3).
    #[error("orientation quaternion has norm {0}, not 1")]
    NotUnitQuaternion(f64),
    /// Unsupported image encoding.
    #[error("image encoding `{0}` is not 16UC1, mono16 or 32FC1")]
    Encoding(String),
    /// Image size differs from the configured camera's.
    #[error("image is {got_w}×{got_h}, the camera is {w}×{h}")]
    ImageSize {
        /// Camera width.
        w: u32,
        /// Camera height.
        h: u32,
        /// Image width.
        got_w: u32,
        /// Image height.
        got_h: u32,
    },
    /// `step` smaller than a row, or `data` not `step × height` bytes.
    #[error("image step {step} and height {height} need {needed} bytes, data has {got}")]
    ImageData {
        /// Row stride.
        step: u32,
        /// Rows.
        height: u32,
        /// `step × height` (or the row size when the step is too small).
        needed: usize,
        /// Bytes in `data`.
        got: usize,
    },
    /// `is_bigendian` not 0 or 1.
    #[error("is_bigendian = {0}")]
    Endianness(u8),
    /// The camera info does not match the configured camera.
    #[error("camera info does not match the camera description: {0}")]
    CameraInfo(String),
    /// This camera's last camera info did not match: its images are refused.
    #[error("camera info mismatch: images of this camera are refused until a matching one")]
    CameraInconsistent,
    /// A joint name that is neither the robot's nor ignored.
    #[error("unknown joint name `{0}`")]
    UnknownJoint(String),
    /// A robot joint missing from the message.
    #[error("joint `{0}` missing")]
    MissingJoint(String),
    /// A joint given twice.
    #[error("joint `{0}` given twice")]
    DuplicateJoint(String),
    /// Array lengths that do not match the names.
    #[error("{what}: {got} values for {names} names")]
    Length {
        /// Which array.
        what: &'static str,
        /// Number of names.
        names: usize,
        /// Number of values.
        got: usize,
    },
    /// A stamp not newer than the newest accepted one (duplicate, equal, out of order).
    #[error("stamp {stamp:.6} s is not newer than the newest accepted {newest:.6} s")]
    NotNewer {
        /// The sample's stamp (runtime clock, s).
        stamp: f64,
        /// The newest accepted stamp (s).
        newest: f64,
    },
    /// A stamp too far ahead of the node's clock.
    #[error("stamp {ahead:.3} s in the future")]
    FutureStamp {
        /// How far ahead (s).
        ahead: f64,
    },
    /// NaN or infinite joint values.
    #[error("joint state contains non-finite values")]
    NonFiniteJoint,
    /// Not a mode name.
    #[error("unknown mode `{0}` (follow, circle, stop)")]
    UnknownMode(String),
    /// `θ_d` not a number in [0, 180] degrees.
    #[error("theta_d {0} deg outside [0, 180]")]
    ThetaD(f64),
    /// The sample's bytes are not a valid message of the topic's type.
    #[error("undecodable sample: {0}")]
    Undecodable(String),
    /// The depth engine or self-removal refused the frame.
    #[error("depth frame: {0}")]
    Depth(String),
}

/// Maps ROS time (seconds since the epoch, as the messages carry it) onto the runtime's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMap {
    /// ROS time at runtime time 0 (s).
    pub offset: f64,
}

impl ClockMap {
    /// The map that makes `ros_now` (s since the epoch) correspond to `runtime_now`.
    pub fn new(ros_now: f64, runtime_now: f64) -> ClockMap {
        ClockMap { offset: ros_now - runtime_now }
    }

    /// The runtime time of a message stamp; a zero or invalid stamp is rejected.
    pub fn to_runtime(&self, stamp: &Time) -> Result<f64, Rejection> {
        let s = stamp.seconds();
        if (stamp.sec == 0 && stamp.nanosec == 0) || !s.is_finite() {
            return Err(Rejection::BadStamp(*stamp));
        }
        Ok(s - self.offset)
    }

    /// The ROS stamp of a runtime time.
    pub fn to_ros(&self, t: f64) -> Time {
        Time::from_seconds(t + self.offset)
    }
}

fn check_frame(expected: &str, got: &str) -> Result<(), Rejection> {
    if expected.is_empty() || expected == got {
        Ok(())
    } else {
        Err(Rejection::WrongFrame { expected: expected.into(), got: got.into() })
    }
}

/// A head pose (in the world frame `world`; its orientation's z axis is the line of sight) as a
/// controller head sample (`docs/equations.md`, notation: `p_s`, `R_s`). The quaternion is
/// normalised when within 1e-3 of unit norm, refused otherwise.
pub fn head_sample(
    msg: &PoseStamped,
    world: &str,
    clock: &ClockMap,
) -> Result<HeadSample, Rejection> {
    check_frame(world, &msg.header.frame_id)?;
    let t = clock.to_runtime(&msg.header.stamp)?;
    let (p, o) = (&msg.pose.position, &msg.pose.orientation);
    let all = [p.x, p.y, p.z, o.x, o.y, o.z, o.w];
    if all.iter().any(|x| !x.is_finite()) {
        return Err(Rejection::NonFinitePose);
    }
    let q = NQuaternion::new(o.w, o.x, o.y, o.z);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(Rejection::NotUnitQuaternion(norm));
    }
    let rotation: Matrix3<f64> =
        UnitQuaternion::from_quaternion(q).to_rotation_matrix().into_inner();
    Ok(HeadSample { t, position: Vector3::new(p.x, p.y, p.z), rotation, valid: true })
}

/// Checks a camera info against the configured camera: size and the intrinsic matrix `K`
/// (`fx`, `fy`, `cx`, `cy` within 0.5 px, no skew), frame when `frame_id` is given.
pub fn check_camera_info(
    info: &CameraInfo,
    camera: &Camera,
    frame_id: &str,
) -> Result<(), Rejection> {
    check_frame(frame_id, &info.header.frame_id)?;
    let i = camera.intrinsics();
    let mismatch = |m: String| Err(Rejection::CameraInfo(m));
    if (info.width, info.height) != (i.width, i.height) {
        return mismatch(format!(
            "size {}×{}, described {}×{}",
            info.width, info.height, i.width, i.height
        ));
    }
    let k = &info.k;
    let expected = [i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0];
    let tol = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1e-9, 1e-9, 1e-9];
    if k.iter()
        .zip(expected)
        .zip(tol)
        .any(|((&a, b), t)| (a - b).abs().is_nan() || (a - b).abs() > t)
    {
        return mismatch(format!(
            "K {k:?}, described fx {} fy {} cx {} cy {}",
            i.fx, i.fy, i.cx, i.cy
        ));
    }
    Ok(())
}

/// Decodes a depth image of `camera` into `out` (metres, the camera's range applied) after
/// checking encoding, size, step and data length; returns the capture time. On error `out`
/// is unchanged.
pub fn depth_image(
    msg: &Image,
    camera: &Camera,
    frame_id: &str,
    clock: &ClockMap,
    out: &mut DepthImage,
) -> Result<f64, Rejection> {
    check_frame(frame_id, &msg.header.frame_id)?;
    let t = clock.to_runtime(&msg.header.stamp)?;
    let encoding = Encoding::from_ros_name(&msg.encoding)
        .map_err(|_| Rejection::Encoding(msg.encoding.clone()))?;
    let i = camera.intrinsics();
    if (msg.width, msg.height) != (i.width, i.height) {
        return Err(Rejection::ImageSize {
            w: i.width,
            h: i.height,
            got_w: msg.width,
            got_h: msg.height,
        });
    }
    let bpp = match encoding {
        Encoding::Mono16Millimetres => 2,
        Encoding::Float32Metres => 4,
    };
    let row = msg.width as usize * bpp;
    let needed = msg.step as usize * msg.height as usize;
    let got = msg.data.0.len();
    if (msg.step as usize) < row || got != needed {
        return Err(Rejection::ImageData {
            step: msg.step,
            height: msg.height,
            needed: needed.max(row * msg.height as usize),
            got,
        });
    }
    if msg.is_bigendian > 1 {
        return Err(Rejection::Endianness(msg.is_bigendian));
    }
    let raw = RawDepth {
        encoding,
        width: msg.width,
        height: msg.height,
        step: msg.step as usize,
        big_endian: msg.is_bigendian == 1,
        data: &msg.data.0,
    };
    out.decode(&raw, camera.range()).map_err(|e| Rejection::Depth(e.to_string()))?;
    Ok(t)
}

/// Where each name of the robot driver's joint-state messages goes.
#[derive(Debug, Clone)]
pub struct JointMap {
    names: Vec<String>,
    ignore: Vec<String>,
}

/// One joint-state sample in the model's joint order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample {
    /// Measurement time (runtime clock); NaN for "none yet".
    pub t: f64,
    /// Positions.
    pub q: [f64; MAX_DOF],
    /// Velocities.
    pub qd: [f64; MAX_DOF],
    /// Whether the message carried velocities (otherwise `qd` is the filtered estimate of
    /// [`JointStateFilter`]).
    pub measured_velocity: bool,
}

impl JointSample {
    /// No sample yet.
    pub const NONE: JointSample = JointSample {
        t: f64::NAN,
        q: [0.0; MAX_DOF],
        qd: [0.0; MAX_DOF],
        measured_velocity: false,
    };
}

impl JointMap {
    /// A map for the robot's joints `names` (model order), ignoring the names in `ignore`.
    pub fn new(names: Vec<String>, ignore: Vec<String>) -> JointMap {
        JointMap { names, ignore }
    }

    /// The robot's joint names in model order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Converts a joint state to the model's order. Every robot joint must be present once,
    /// every other name must be ignored; positions (and velocities when given) must match the
    /// names in number and be finite. Without velocities, `qd` is 0 here
    /// ([`JointStateFilter`] estimates it).
    pub fn convert(&self, msg: &JointState, clock: &ClockMap) -> Result<JointSample, Rejection> {
        let t = clock.to_runtime(&msg.header.stamp)?;
        let k = msg.name.len();
        if msg.position.len() != k {
            return Err(Rejection::Length { what: "position", names: k, got: msg.position.len() });
        }
        let has_velocity = !msg.velocity.is_empty();
        if has_velocity && msg.velocity.len() != k {
            return Err(Rejection::Length { what: "velocity", names: k, got: msg.velocity.len() });
        }
        let mut out = JointSample { t, measured_velocity: has_velocity, ..JointSample::NONE };
        let mut seen = [false; MAX_DOF];
        for (m, name) in msg.name.iter().enumerate() {
            let Some(j) = self.names.iter().position(|n| n == name) else {
                if self.ignore.iter().any(|n| n == name) {
                    continue;
                }
                return Err(Rejection::UnknownJoint(name.clone()));
            };
            if seen[j] {
                return Err(Rejection::DuplicateJoint(name.clone()));
            }
            seen[j] = true;
            out.q[j] = msg.position[m];
            out.qd[j] = if has_velocity { msg.velocity[m] } else { 0.0 };
        }
        let n = self.names.len();
        if let Some(j) = (0..n).find(|&j| !seen[j]) {
            return Err(Rejection::MissingJoint(self.names[j].clone()));
        }
        if out.q[..n].iter().chain(&out.qd[..n]).any(|x| !x.is_finite()) {
            return Err(Rejection::NonFiniteJoint);
        }
        Ok(out)
    }
}

/// The shortest interval (s) a joint velocity is differenced over when a joint state carries
/// none: two samples closer than this (timer jitter, bursts) never make an estimate.
pub const MIN_DIFFERENCE_INTERVAL: f64 = 0.004;

/// Time constant (s) of the low-pass filter on differenced joint velocities.
pub const VELOCITY_FILTER_TAU: f64 = 0.02;

/// How far (s) a joint state may be stamped ahead of the node's clock (clock skew between
/// machines); later than that it is rejected.
pub const MAX_FUTURE_STAMP: f64 = 0.05;

/// Joint states in, checked samples out: the map ([`JointMap::convert`]), then the stamp rules
/// and the velocity estimate of docs/ros2.md ("The robot port"):
///
/// * a sample must be newer than the last one accepted (equal stamps, duplicates and
///   out-of-order samples are rejected) and not stamped more than [`MAX_FUTURE_STAMP`] ahead of
///   `now`; a rejected sample never moves what counts as the newest;
/// * without velocities in the message, `q̇` is differenced against the last sample it was
///   differenced from, only once at least [`MIN_DIFFERENCE_INTERVAL`] has passed, and low-pass
///   filtered (`q̇ ← q̇ + α(Δq/Δt − q̇)`, `α = Δt/(τ + Δt)`, `τ` = [`VELOCITY_FILTER_TAU`]);
///   before the first such interval it is 0.
#[derive(Debug, Clone)]
pub struct JointStateFilter {
    map: JointMap,
    newest: JointSample,
    anchor: Option<(f64, [f64; MAX_DOF])>,
}

impl JointStateFilter {
    /// A filter for the robot's joints `map`.
    pub fn new(map: JointMap) -> JointStateFilter {
        JointStateFilter { map, newest: JointSample::NONE, anchor: None }
    }

    /// The newest accepted sample (`JointSample::NONE` before the first).
    pub fn newest(&self) -> &JointSample {
        &self.newest
    }

    /// Checks `msg` at the node's time `now` (runtime clock) and returns the accepted sample.
    pub fn accept(
        &mut self,
        msg: &JointState,
        clock: &ClockMap,
        now: f64,
    ) -> Result<JointSample, Rejection> {
        let mut s = self.map.convert(msg, clock)?;
        if s.t > now + MAX_FUTURE_STAMP {
            return Err(Rejection::FutureStamp { ahead: s.t - now });
        }
        if self.newest.t.is_finite() && s.t <= self.newest.t {
            return Err(Rejection::NotNewer { stamp: s.t, newest: self.newest.t });
        }
        let n = self.map.names().len();
        if !s.measured_velocity {
            s.qd = self.newest.qd;
            match self.anchor {
                None => self.anchor = Some((s.t, s.q)),
                Some((ta, qa)) if s.t - ta >= MIN_DIFFERENCE_INTERVAL => {
                    let dt = s.t - ta;
                    let alpha = dt / (VELOCITY_FILTER_TAU + dt);
                    for j in 0..n {
                        let raw = (s.q[j] - qa[j]) / dt;
                        s.qd[j] += alpha * (raw - s.qd[j]);
                    }
                    // Finite positions far apart can difference to an infinity: rejected like
                    // a non-finite joint, before anything is kept (found by fuzzing).
                    if s.qd[..n].iter().any(|v| !v.is_finite()) {
                        return Err(Rejection::NonFiniteJoint);
                    }
                    self.anchor = Some((s.t, s.q));
                }
                Some(_) => {}
            }
        } else {
            self.anchor = Some((s.t, s.q));
        }
        self.newest = s;
        Ok(s)
    }
}

/// A mode name (`follow`, `circle`, `stop`, case-insensitive, surrounding blanks ignored).
pub fn mode(text: &str) -> Result<Mode, Rejection> {
    match text.trim().to_ascii_lowercase().as_str() {
        "follow" => Ok(Mode::Follow),
        "circle" => Ok(Mode::Circle),
        "stop" => Ok(Mode::Stop),
        _ => Err(Rejection::UnknownMode(text.into())),
    }
}

/// A pointing half-angle `θ_d` in degrees, [0, 180].
pub fn theta_d(deg: f64) -> Result<f64, Rejection> {
    if (0.0..=180.0).contains(&deg) { Ok(deg) } else { Err(Rejection::ThetaD(deg)) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Bytes, Header, Point, Pose, Quaternion};

    const CLOCK: ClockMap = ClockMap { offset: 1000.0 };

    fn header(t: f64, frame: &str) -> Header {
        Header { stamp: Time::from_seconds(t), frame_id: frame.into() }
    }

    fn pose(q: Quaternion, p: Point) -> PoseStamped {
        PoseStamped { header: header(1001.5, "world"), pose: Pose { position: p, orientation: q } }
    }

    #[test]
    fn head_pose_maps_stamp_and_rotation() {
        // 90° about x: the head's z axis (line of sight) points along −y in W.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let msg = pose(Quaternion { x: h, y: 0.0, z: 0.0, w: h }, Point { x: 1.0, y: 2.0, z: 3.0 });
        let s = head_sample(&msg, "world", &CLOCK).unwrap();
        assert!((s.t - 1.5).abs() < 1e-9);
        assert_eq!(s.position, Vector3::new(1.0, 2.0, 3.0));
        let z = s.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12, "{z}");
        assert!(s.valid);
    }

    #[test]
    fn head_pose_rejections() {
        let ok = pose(Quaternion::default(), Point::default());
        assert!(head_sample(&ok, "world", &CLOCK).is_ok());
        let mut nan = ok.clone();
        nan.pose.position.y = f64::NAN;
        assert_eq!(head_sample(&nan, "world", &CLOCK), Err(Rejection::NonFinitePose));
        let mut nanq = ok.clone();
        nanq.pose.orientation.w = f64::INFINITY;
        assert_eq!(head_sample(&nanq, "world", &CLOCK), Err(Rejection::NonFinitePose));
        let mut zero = ok.clone();
        zero.pose.orientation = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 };
        assert_eq!(head_sample(&zero, "world", &CLOCK), Err(Rejection::NotUnitQuaternion(0.0)));
        // The norm tolerance, 1e-3, probed on both sides of both bounds (a quaternion of a
        // general rotation, scaled to the norm).
        let unit = NQuaternion::new(0.5, 0.5, -0.5, 0.5);
        for (norm, accepted) in
            [(0.9989, false), (0.9991, true), (1.0009, true), (1.0011, false), (1.0, true)]
        {
            let q = unit * norm;
            let mut m = ok.clone();
            m.pose.orientation = Quaternion { x: q.i, y: q.j, z: q.k, w: q.w };
            match head_sample(&m, "world", &CLOCK) {
                Ok(s) => {
                    assert!(accepted, "norm {norm} accepted");
                    let r = UnitQuaternion::from_quaternion(unit).to_rotation_matrix();
                    assert!((s.rotation - r.matrix()).norm() < 1e-12, "norm {norm} normalised");
                }
                Err(Rejection::NotUnitQuaternion(n)) => {
                    assert!(!accepted, "norm {norm} rejected");
                    assert!((n - norm).abs() < 1e-12, "{n} reported for {norm}");
                }
                Err(e) => panic!("norm {norm}: {e}"),
            }
        }
        let mut frame = ok.clone();
        frame.header.frame_id = "map".into();
        assert!(matches!(head_sample(&frame, "world", &CLOCK), Err(Rejection::WrongFrame { .. })));
        let mut stamp = ok.clone();
        stamp.header.stamp = Time::default();
        assert!(matches!(head_sample(&stamp, "world", &CLOCK), Err(Rejection::BadStamp(_))));
        stamp.header.stamp = Time { sec: 5, nanosec: 2_000_000_000 };
        assert!(matches!(head_sample(&stamp, "world", &CLOCK), Err(Rejection::BadStamp(_))));
    }

    #[test]
    fn nearly_unit_quaternions_are_normalised() {
        let msg = pose(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0005 }, Point::default());
        let r = head_sample(&msg, "world", &CLOCK).unwrap().rotation;
        assert!((r - Matrix3::identity()).norm() < 1e-12);
    }

    fn camera() -> Camera {
        Camera::kinect_v1()
    }

    fn image(encoding: &str, bpp: u32, fill: &[u8]) -> Image {
        let (w, h) = (640u32, 480u32);
        let data: Vec<u8> = fill.iter().copied().cycle().take((w * h * bpp) as usize).collect();
        Image {
            header: header(1002.0, "cam"),
            height: h,
            width: w,
            encoding: encoding.into(),
            is_bigendian: 0,
            step: w * bpp,
            data: Bytes(data),
        }
    }

    #[test]
    fn depth_images_decode_in_both_encodings() {
        let cam = camera();
        let mut out = DepthImage::for_camera(&cam);
        let mm = image("16UC1", 2, &1500u16.to_le_bytes());
        assert!((depth_image(&mm, &cam, "cam", &CLOCK, &mut out).unwrap() - 2.0).abs() < 1e-9);
        assert!((out.get(10, 10).unwrap() - 1.5).abs() < 1e-6);
        let m = image("32FC1", 4, &2.25f32.to_le_bytes());
        depth_image(&m, &cam, "", &CLOCK, &mut out).unwrap();
        assert_eq!(out.get(639, 479), Some(2.25));
        let mut be = image("32FC1", 4, &3.0f32.to_be_bytes());
        be.is_bigendian = 1;
        depth_image(&be, &cam, "cam", &CLOCK, &mut out).unwrap();
        assert_eq!(out.get(0, 0), Some(3.0));
        assert_eq!(out.get(639, 479), Some(3.0));
        // 16UC1 big-endian: 0x0B 0xB8 is 3000 mm (read little-endian it would be 47115 mm,
        // beyond the camera's 4 m: no reading).
        let mut be16 = image("16UC1", 2, &3000u16.to_be_bytes());
        be16.is_bigendian = 1;
        depth_image(&be16, &cam, "cam", &CLOCK, &mut out).unwrap();
        all_pixels(&out, 3.0);
    }

    /// Every pixel of `out` is `expected` (m, within f32 rounding of millimetres).
    fn all_pixels(out: &DepthImage, expected: f32) {
        for v in 0..480 {
            for u in 0..640 {
                let d = out.get(u, v);
                assert!(d.is_some_and(|d| (d - expected).abs() < 1e-6), "pixel ({u}, {v}): {d:?}");
            }
        }
    }

    #[test]
    fn a_padded_step_is_honoured_in_both_encodings() {
        // Each row holds its 640 pixels, then 64 bytes of padding filled with 0xFF (65535 mm or
        // a NaN: no reading, if read as pixels). Every pixel must decode to its row's value:
        // rows read at the width's stride instead of `step` would start in the padding.
        let cam = camera();
        let mut out = DepthImage::for_camera(&cam);
        for (encoding, bpp, pixel) in [
            ("16UC1", 2usize, 1000u16.to_le_bytes().to_vec()),
            ("32FC1", 4, 1.0f32.to_le_bytes().to_vec()),
        ] {
            let step = 640 * bpp + 64;
            let mut data = Vec::with_capacity(step * 480);
            for _ in 0..480 {
                for _ in 0..640 {
                    data.extend_from_slice(&pixel);
                }
                data.resize(data.len() + 64, 0xFF);
            }
            let mut padded = image(encoding, bpp as u32, &pixel);
            padded.step = step as u32;
            padded.data = Bytes(data);
            out.fill_no_reading();
            depth_image(&padded, &cam, "cam", &CLOCK, &mut out).unwrap();
            all_pixels(&out, 1.0);
        }
    }

    #[test]
    fn bad_depth_images_are_rejected_and_leave_the_frame_unchanged() {
        let cam = camera();
        let mut out = DepthImage::for_camera(&cam);
        depth_image(&image("16UC1", 2, &1500u16.to_le_bytes()), &cam, "cam", &CLOCK, &mut out)
            .unwrap();
        let before = out.clone();
        let mut cases = vec![];
        cases.push(image("rgb8", 3, &[1, 2, 3]));
        let mut short = image("16UC1", 2, &[0, 1]);
        short.data.0.pop();
        cases.push(short);
        let mut long = image("16UC1", 2, &[0, 1]);
        long.data.0.push(0);
        cases.push(long);
        let mut small_step = image("16UC1", 2, &[0, 1]);
        small_step.step = 639 * 2;
        cases.push(small_step);
        let mut size = image("16UC1", 2, &[0, 1]);
        size.width = 320;
        size.step = 640;
        size.data.0.truncate(320 * 480 * 2);
        cases.push(size);
        let mut endian = image("16UC1", 2, &[0, 1]);
        endian.is_bigendian = 2;
        cases.push(endian);
        let mut frame = image("16UC1", 2, &[0, 1]);
        frame.header.frame_id = "other".into();
        cases.push(frame);
        let mut stamp = image("16UC1", 2, &[0, 1]);
        stamp.header.stamp = Time::default();
        cases.push(stamp);
        for (k, msg) in cases.iter().enumerate() {
            assert!(depth_image(msg, &cam, "cam", &CLOCK, &mut out).is_err(), "case {k}");
            assert!(out == before, "case {k} changed the frame");
        }
    }

    #[test]
    fn camera_info_must_match_the_description() {
        let cam = camera();
        let i = cam.intrinsics();
        let mut info = CameraInfo {
            header: header(1.0, "cam"),
            width: 640,
            height: 480,
            k: [i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0],
            ..CameraInfo::default()
        };
        check_camera_info(&info, &cam, "cam").unwrap();
        info.k[0] += 0.4;
        check_camera_info(&info, &cam, "cam").unwrap();
        info.k[0] += 1.0;
        assert!(check_camera_info(&info, &cam, "cam").is_err());
        info.k[0] = f64::NAN;
        assert!(check_camera_info(&info, &cam, "cam").is_err());
        info.k[0] = i.fx;
        info.width = 320;
        assert!(check_camera_info(&info, &cam, "cam").is_err());
    }

    fn joints(names: &[&str], q: &[f64], qd: &[f64], t: f64) -> JointState {
        JointState {
            header: header(t, ""),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: q.to_vec(),
            velocity: qd.to_vec(),
            effort: vec![],
        }
    }

    fn map() -> JointMap {
        JointMap::new(vec!["a".into(), "b".into(), "c".into()], vec!["finger".into()])
    }

    #[test]
    fn joint_states_are_reordered_by_name() {
        let msg = joints(
            &["c", "finger", "a", "b"],
            &[3.0, 9.0, 1.0, 2.0],
            &[0.3, 9.0, 0.1, 0.2],
            1001.0,
        );
        let s = map().convert(&msg, &CLOCK).unwrap();
        assert_eq!(&s.q[..3], &[1.0, 2.0, 3.0]);
        assert_eq!(&s.qd[..3], &[0.1, 0.2, 0.3]);
        assert!((s.t - 1.0).abs() < 1e-9);
        assert!(s.measured_velocity);
    }

    fn js(q: &[f64], t: f64) -> JointState {
        joints(&["a", "b", "c"], q, &[], 1000.0 + t)
    }

    #[test]
    fn velocity_is_differenced_over_the_minimum_interval_and_filtered() {
        let mut f = JointStateFilter::new(map());
        let first = f.accept(&js(&[0.0; 3], 1.0), &CLOCK, 1.0).unwrap();
        assert_eq!(&first.qd[..3], &[0.0; 3]);
        // 10 µs later (a burst): accepted, but no estimate from so short an interval.
        let burst = f.accept(&js(&[0.001, 0.0, 0.0], 1.00001), &CLOCK, 1.0).unwrap();
        assert_eq!(&burst.qd[..3], &[0.0; 3], "a raw difference would be 100 rad/s");
        // 10 ms after the first: differenced over 10 ms, filtered with α = 10/30.
        let s = f.accept(&js(&[0.01, -0.02, 0.0], 1.01), &CLOCK, 1.01).unwrap();
        let alpha = 0.01 / (VELOCITY_FILTER_TAU + 0.01);
        for (v, raw) in s.qd[..3].iter().zip([1.0, -2.0, 0.0]) {
            assert!((v - alpha * raw).abs() < 1e-6, "{v} vs {}", alpha * raw);
        }
        assert!(!s.measured_velocity);
        // A constant velocity is approached geometrically.
        let mut v = s.qd[0];
        for k in 2..40 {
            let t = 1.0 + 0.01 * k as f64;
            v = f.accept(&js(&[0.01 * k as f64, 0.0, 0.0], t), &CLOCK, t).unwrap().qd[0];
        }
        assert!((v - 1.0).abs() < 1e-3, "{v}");
    }

    /// Found by the `ros_messages` fuzz target (docs/validation.md, "Fuzzing"): finite
    /// positions 10 ms apart that difference to an infinite velocity (here joint c from
    /// 1.685e307 to −1.685e307 rad) were handed on; now rejected, and nothing is kept.
    #[test]
    fn positions_that_difference_to_an_infinite_velocity_are_rejected() {
        let mut f = JointStateFilter::new(map());
        let q = [-1.2731974746e-313, -0.0, 1.6853373139334212e307];
        let first = f.accept(&js(&q, 1.0), &CLOCK, 1.0).unwrap();
        let negated = [-q[0], -q[1], -q[2]];
        assert_eq!(f.accept(&js(&negated, 1.01), &CLOCK, 1.01), Err(Rejection::NonFiniteJoint));
        assert_eq!(f.newest().t, first.t);
        // The next plausible sample is differenced against the first one.
        let s = f.accept(&js(&q, 1.02), &CLOCK, 1.02).unwrap();
        assert!(s.qd[..3].iter().all(|v| v.is_finite()), "{s:?}");
    }

    #[test]
    fn equal_old_and_future_stamps_are_rejected_and_never_move_the_newest() {
        let mut f = JointStateFilter::new(map());
        f.accept(&js(&[0.0; 3], 1.0), &CLOCK, 1.0).unwrap();
        assert!(matches!(
            f.accept(&js(&[0.5; 3], 1.0), &CLOCK, 1.0),
            Err(Rejection::NotNewer { .. })
        ));
        assert!(matches!(
            f.accept(&js(&[0.5; 3], 0.9), &CLOCK, 1.0),
            Err(Rejection::NotNewer { .. })
        ));
        // One sample stamped 30 s ahead: rejected, and the next valid one is accepted.
        assert!(matches!(
            f.accept(&js(&[0.5; 3], 31.0), &CLOCK, 1.005),
            Err(Rejection::FutureStamp { .. })
        ));
        let s = f.accept(&js(&[0.001; 3], 1.01), &CLOCK, 1.01).unwrap();
        assert_eq!(f.newest().t, s.t);
        // Slight clock skew is tolerated: up to 50 ms ahead (docs/ros2.md, MAX_FUTURE_STAMP),
        // probed 1 ms outside (rejected, the newest unchanged) then 1 ms inside (accepted).
        let now = 1.02;
        match f.accept(&js(&[0.001; 3], now + 0.051), &CLOCK, now) {
            Err(Rejection::FutureStamp { ahead }) => {
                assert!((ahead - 0.051).abs() < 1e-6, "{ahead}")
            }
            r => panic!("51 ms ahead: {r:?}"),
        }
        assert_eq!(f.newest().t, s.t);
        let s = f.accept(&js(&[0.001; 3], now + 0.049), &CLOCK, now).unwrap();
        assert!((s.t - (now + 0.049)).abs() < 1e-6);
        assert_eq!(f.newest().t, s.t);
    }

    #[test]
    fn joint_state_rejections() {
        let m = map();
        let cases = [
            (joints(&["a", "b", "x"], &[0.0; 3], &[], 1001.0), Rejection::UnknownJoint("x".into())),
            (joints(&["a", "b"], &[0.0; 2], &[], 1001.0), Rejection::MissingJoint("c".into())),
            (
                joints(&["a", "b", "c", "a"], &[0.0; 4], &[], 1001.0),
                Rejection::DuplicateJoint("a".into()),
            ),
            (
                joints(&["a", "b", "c"], &[0.0; 2], &[], 1001.0),
                Rejection::Length { what: "position", names: 3, got: 2 },
            ),
            (
                joints(&["a", "b", "c"], &[0.0; 3], &[0.0], 1001.0),
                Rejection::Length { what: "velocity", names: 3, got: 1 },
            ),
            (
                joints(&["a", "b", "c"], &[0.0, f64::NAN, 0.0], &[], 1001.0),
                Rejection::NonFiniteJoint,
            ),
            (
                joints(&["a", "b", "c"], &[0.0; 3], &[0.0, 0.0, f64::INFINITY], 1001.0),
                Rejection::NonFiniteJoint,
            ),
            (joints(&["a", "b", "c"], &[0.0; 3], &[], 0.0), Rejection::BadStamp(Time::default())),
        ];
        for (msg, expected) in cases {
            assert_eq!(m.convert(&msg, &CLOCK), Err(expected));
        }
    }

    #[test]
    fn modes_and_theta_d() {
        assert_eq!(mode(" Follow\n"), Ok(Mode::Follow));
        assert_eq!(mode("circle"), Ok(Mode::Circle));
        assert_eq!(mode("stop"), Ok(Mode::Stop));
        assert!(mode("dance").is_err());
        assert_eq!(theta_d(5.0), Ok(5.0));
        for bad in [f64::NAN, -1.0, 181.0, f64::INFINITY] {
            assert!(theta_d(bad).is_err());
        }
    }

    #[test]
    fn clock_round_trips() {
        let c = ClockMap::new(1.7e9, 2.0);
        let t = c.to_runtime(&c.to_ros(3.25)).unwrap();
        assert!((t - 3.25).abs() < 1e-6);
    }
}
