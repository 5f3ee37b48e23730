//! The run as an MCAP recording (the ROS 2 bag format: Foxglove, Lichtblick, Rerun open it),
//! messages in ROS 2 CDR with the standard schemas (`ros2msg` definitions embedded):
//!
//! | topic | type | rate |
//! |---|---|---|
//! | `/joint_states` | `sensor_msgs/msg/JointState` | 50 Hz |
//! | `/tf` | `tf2_msgs/msg/TFMessage` (world → every link) | 50 Hz |
//! | `/head/pose`, `/head/used`, `/target`, `/ee` | `geometry_msgs/msg/PoseStamped` | 50 Hz |
//! | `/distances` | `tandem_msgs/msg/ControlPointDistances` | 50 Hz |
//! | `/camera/depth/image_raw` | `sensor_msgs/msg/Image` (`16UC1`, mm) | the kept frames |

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use tandem_control::columns::{self, NAN3};
use tandem_model::{KinematicsData, RobotModel, forward_kinematics};

use crate::record::Record;

/// Every n-th cycle is published (200 Hz / 4 = 50 Hz).
const EVERY: usize = 4;

const HEADER_DEF: &str =
    "================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

const POSE_DEFS: &str =
    "================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
";

const TRANSFORM_DEFS: &str =
    "================================================================================
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
Transform transform
================================================================================
MSG: geometry_msgs/Transform
Vector3 translation
Quaternion rotation
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
";

const DIAGNOSTIC_DEFS: &str =
    "================================================================================
MSG: diagnostic_msgs/DiagnosticStatus
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3
byte level
string name
string message
string hardware_id
KeyValue[] values
================================================================================
MSG: diagnostic_msgs/KeyValue
string key
string value
";

/// The ROS 2 messages written, as serde types encoded by `cdr-encoding` — the CDR
/// serializer under the DDS stack of `tandem ros` (rustdds), so the recording and the wire
/// share one encoding. Field order is the `.msg` definitions'.
mod msg {
    use std::borrow::Cow;

    use serde::{Deserialize, Serialize};

    /// `builtin_interfaces/Time`.
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }

    impl Time {
        pub fn at(t: f64) -> Time {
            let ns = (t.max(0.0) * 1e9).round() as u64;
            Time { sec: (ns / 1_000_000_000) as i32, nanosec: (ns % 1_000_000_000) as u32 }
        }
    }

    /// `std_msgs/Header`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct Header<'a> {
        pub stamp: Time,
        pub frame_id: Cow<'a, str>,
    }

    impl<'a> Header<'a> {
        pub fn new(t: f64, frame_id: &'a str) -> Header<'a> {
            Header { stamp: Time::at(t), frame_id: Cow::Borrowed(frame_id) }
        }
    }

    /// `sensor_msgs/JointState`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct JointState<'a> {
        pub header: Header<'a>,
        pub name: Cow<'a, [String]>,
        pub position: Cow<'a, [f64]>,
        pub velocity: Cow<'a, [f64]>,
        pub effort: Cow<'a, [f64]>,
    }

    /// `geometry_msgs/Pose` (position, then the quaternion x, y, z, w).
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct Pose {
        pub position: [f64; 3],
        pub orientation: [f64; 4],
    }

    /// `geometry_msgs/PoseStamped`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct PoseStamped<'a> {
        pub header: Header<'a>,
        pub pose: Pose,
    }

    /// `geometry_msgs/TransformStamped` (a `Transform` has the layout of a `Pose`).
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct TransformStamped<'a> {
        pub header: Header<'a>,
        pub child_frame_id: Cow<'a, str>,
        pub transform: Pose,
    }

    /// `tf2_msgs/TFMessage`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct TfMessage<'a> {
        pub transforms: Vec<TransformStamped<'a>>,
    }

    /// `tandem_msgs/ControlPointDistances`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct ControlPointDistances<'a> {
        pub header: Header<'a>,
        pub name: Cow<'a, [String]>,
        pub d_min: Cow<'a, [f64]>,
        pub risk: Cow<'a, [f64]>,
        pub ground_truth: Cow<'a, [f64]>,
    }

    /// `diagnostic_msgs/KeyValue`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct KeyValue {
        pub key: String,
        pub value: String,
    }

    /// `diagnostic_msgs/DiagnosticStatus`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct DiagnosticStatus<'a> {
        pub level: u8,
        pub name: Cow<'a, str>,
        pub message: String,
        pub hardware_id: Cow<'a, str>,
        pub values: Vec<KeyValue>,
    }

    /// `diagnostic_msgs/DiagnosticArray`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct DiagnosticArray<'a> {
        pub header: Header<'a>,
        pub status: Vec<DiagnosticStatus<'a>>,
    }

    /// `sensor_msgs/Image`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    pub struct Image<'a> {
        pub header: Header<'a>,
        pub height: u32,
        pub width: u32,
        pub encoding: Cow<'a, str>,
        pub is_bigendian: u8,
        pub step: u32,
        /// `uint8[]`: a CDR byte sequence (length in bytes).
        #[serde(with = "bytes")]
        pub data: Vec<u8>,
    }

    /// `uint8[]` as one byte sequence rather than a sequence of numbers.
    mod bytes {
        pub fn serialize<S: serde::Serializer>(b: &[u8], s: S) -> Result<S::Ok, S::Error> {
            s.serialize_bytes(b)
        }
        pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
            serde::Deserialize::deserialize(d)
        }
    }
}

/// A message in CDR, little-endian, behind the `CDR_LE` encapsulation header.
fn cdr<T: serde::Serialize>(message: &T) -> std::io::Result<Vec<u8>> {
    let mut out = vec![0, 1, 0, 0];
    cdr_encoding::to_writer::<_, byteorder::LittleEndian, _>(&mut out, message).map_err(err)?;
    Ok(out)
}

fn pose(p: &Vector3<f64>, r: &Matrix3<f64>) -> msg::Pose {
    let q = UnitQuaternion::from_matrix(r);
    msg::Pose { position: [p.x, p.y, p.z], orientation: [q.i, q.j, q.k, q.w] }
}

fn err(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// Writes `run.mcap` into `dir`.
pub fn write(record: &Record, dir: &Path) -> std::io::Result<String> {
    let model = RobotModel::builtin(&record.robot).map_err(err)?;
    let file = BufWriter::new(std::fs::File::create(dir.join("run.mcap"))?);
    write_to(record, &model, file)?;
    Ok("run.mcap".to_owned())
}

fn write_to<W: Write + Seek>(record: &Record, model: &RobotModel, w: W) -> std::io::Result<()> {
    let mut mcap =
        mcap::WriteOptions::new().compression(None).profile("ros2").create(w).map_err(err)?;
    let meta = BTreeMap::new();
    let mut channel = |name: &str, def: String, topic: &str| -> std::io::Result<u16> {
        let schema = mcap.add_schema(name, "ros2msg", def.as_bytes()).map_err(err)?;
        mcap.add_channel(schema, topic, "cdr", &meta).map_err(err)
    };
    let joint_states = channel(
        "sensor_msgs/msg/JointState",
        format!(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n{HEADER_DEF}"
        ),
        "/joint_states",
    )?;
    let tf = channel(
        "tf2_msgs/msg/TFMessage",
        format!("geometry_msgs/TransformStamped[] transforms\n{TRANSFORM_DEFS}{HEADER_DEF}"),
        "/tf",
    )?;
    let pose_def =
        format!("std_msgs/Header header\ngeometry_msgs/Pose pose\n{POSE_DEFS}{HEADER_DEF}");
    let poses: Vec<u16> = ["/head/pose", "/head/used", "/target", "/ee"]
        .iter()
        .map(|t| channel("geometry_msgs/msg/PoseStamped", pose_def.clone(), t))
        .collect::<Result<_, _>>()?;
    let distances = channel(
        "tandem_msgs/msg/ControlPointDistances",
        format!(
            "# Per control point: depth-space clearance D_min [m] (inf: nothing within rho, nan: no fresh depth),\n\
             # risk f of (21), and the ground-truth clearance of the point's ball [m].\n\
             std_msgs/Header header\nstring[] name\nfloat64[] d_min\nfloat64[] risk\nfloat64[] ground_truth\n{HEADER_DEF}"
        ),
        "/distances",
    )?;
    let diagnostics = channel(
        "diagnostic_msgs/msg/DiagnosticArray",
        format!("std_msgs/Header header\nDiagnosticStatus[] status\n{HEADER_DEF}{DIAGNOSTIC_DEFS}"),
        "/diagnostics",
    )?;
    let image = channel(
        "sensor_msgs/msg/Image",
        format!(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n{HEADER_DEF}"
        ),
        "/camera/depth/image_raw",
    )?;

    let mut seq = 0u32;
    let mut put =
        |mcap: &mut mcap::Writer<W>, ch: u16, t: f64, data: &[u8]| -> std::io::Result<()> {
            seq += 1;
            let ns = (t.max(0.0) * 1e9).round() as u64;
            mcap.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: seq,
                    log_time: ns,
                    publish_time: ns,
                },
                data,
            )
            .map_err(err)
        };
    let mut kin = KinematicsData::new(model);
    let n = record.n;
    let zero = vec![0.0; n];
    let ncp = record.control_points.len();
    let mut frames = record.frames.iter().peekable();
    for r in record.rows.iter().step_by(EVERY) {
        while let Some(f) = frames.next_if(|f| f.t <= r.diag.t) {
            let message = msg::Image {
                header: msg::Header::new(f.t, "camera_depth_optical_frame"),
                height: f.height,
                width: f.width,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: f.width * 2,
                data: f.mm.iter().flat_map(|v| v.to_le_bytes()).collect(),
            };
            put(&mut mcap, image, f.t, &cdr(&message)?)?;
        }
        let message = msg::JointState {
            header: msg::Header::new(r.diag.t, ""),
            name: record.joint_names.as_slice().into(),
            position: r.diag.q[..n].into(),
            velocity: r.diag.qd[..n].into(),
            effort: (&[][..]).into(),
        };
        put(&mut mcap, joint_states, r.diag.t, &cdr(&message)?)?;
        if forward_kinematics(model, &mut kin, &r.diag.q[..n], &zero).is_ok() {
            let transforms = model
                .frames
                .iter()
                .map(|f| {
                    let p = kin.body_pose(f.body) * f.placement;
                    msg::TransformStamped {
                        header: msg::Header::new(r.diag.t, "world"),
                        child_frame_id: f.name.as_str().into(),
                        transform: pose(
                            &p.translation.vector,
                            p.rotation.to_rotation_matrix().matrix(),
                        ),
                    }
                })
                .collect();
            put(&mut mcap, tf, r.diag.t, &cdr(&msg::TfMessage { transforms })?)?;
        }
        for (ch, p) in poses.iter().zip([
            r.head_true,
            r.diag.head_used.unwrap_or(NAN3),
            r.diag.target,
            r.diag.ee_position,
        ]) {
            if p.iter().all(|x| x.is_finite()) {
                let message = msg::PoseStamped {
                    header: msg::Header::new(r.diag.t, "world"),
                    pose: pose(&p, &Matrix3::identity()),
                };
                put(&mut mcap, *ch, r.diag.t, &cdr(&message)?)?;
            }
        }
        let message = msg::ControlPointDistances {
            header: msg::Header::new(r.diag.t, "world"),
            name: record.control_points.as_slice().into(),
            d_min: r.diag.d_min[..ncp].into(),
            risk: r.diag.risk[..ncp].into(),
            ground_truth: r.cp_now[..ncp].into(),
        };
        put(&mut mcap, distances, r.diag.t, &cdr(&message)?)?;
        // The controller's record as `tandem ros` publishes it (the columns' key-values).
        let mut values = Vec::with_capacity(64);
        columns::key_values(&r.diag, &record.control_points, |key, value| {
            values.push(msg::KeyValue { key, value })
        });
        let message = msg::DiagnosticArray {
            header: msg::Header::new(r.diag.t, ""),
            status: vec![msg::DiagnosticStatus {
                level: columns::level(r.diag.status),
                name: "tandem: controller".into(),
                message: columns::message(r.diag.status),
                hardware_id: "".into(),
                values,
            }],
        };
        put(&mut mcap, diagnostics, r.diag.t, &cdr(&message)?)?;
    }
    mcap.finish().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use byteorder::LittleEndian;

    #[test]
    fn a_pose_stamped_has_the_ros2_cdr_layout() {
        let message = msg::PoseStamped {
            header: msg::Header::new(1.5, "world"),
            pose: pose(&Vector3::new(1.0, 2.0, 3.0), &Matrix3::identity()),
        };
        let d = cdr(&message).unwrap();
        // Written out from the CDR rules: encapsulation 4 bytes; sec, nanosec; the string's
        // length (with its NUL) and bytes; padding to 8 (payload offset 18 → 24); 7 doubles.
        let mut want = vec![0, 1, 0, 0];
        want.extend_from_slice(&1i32.to_le_bytes());
        want.extend_from_slice(&500_000_000u32.to_le_bytes());
        want.extend_from_slice(&6u32.to_le_bytes());
        want.extend_from_slice(b"world\0\0\0\0\0\0\0");
        for x in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            want.extend_from_slice(&x.to_le_bytes());
        }
        assert_eq!(d, want);
    }

    /// The recording's messages and the ROS 2 node's (`tandem_ros::msg`, what `tandem ros`
    /// puts on the DDS wire through rustdds, whose CDR serializer is `cdr-encoding`) encode
    /// to the same bytes.
    #[test]
    fn the_recording_and_the_ros_node_encode_a_message_alike() {
        use tandem_ros::msg as ros;
        let (t, names, q) = (12.25, vec!["a1".to_owned(), "a2".to_owned()], [0.5, -1.0]);
        let ours = msg::JointState {
            header: msg::Header::new(t, "base"),
            name: names.as_slice().into(),
            position: q[..].into(),
            velocity: q[..].into(),
            effort: (&[][..]).into(),
        };
        let stamp = ros::Time { sec: 12, nanosec: 250_000_000 };
        let header = ros::Header { stamp, frame_id: "base".into() };
        let theirs = ros::JointState {
            header: header.clone(),
            name: names.clone(),
            position: q.to_vec(),
            velocity: q.to_vec(),
            effort: vec![],
        };
        assert_eq!(cdr(&ours).unwrap(), cdr(&theirs).unwrap());
        let ours = msg::PoseStamped {
            header: msg::Header::new(t, "base"),
            pose: pose(&Vector3::new(1.0, 2.0, 3.0), &Matrix3::identity()),
        };
        let p = ros::Point { x: 1.0, y: 2.0, z: 3.0 };
        let theirs = ros::PoseStamped {
            header: header.clone(),
            pose: ros::Pose { position: p, orientation: ros::Quaternion::default() },
        };
        assert_eq!(cdr(&ours).unwrap(), cdr(&theirs).unwrap());
        let ours = msg::Image {
            header: msg::Header::new(t, "base"),
            height: 1,
            width: 3,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: 6,
            data: vec![1, 2, 3, 4, 5, 6],
        };
        let theirs = ros::Image {
            header,
            height: 1,
            width: 3,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: 6,
            data: ros::Bytes(vec![1, 2, 3, 4, 5, 6]),
        };
        assert_eq!(cdr(&ours).unwrap(), cdr(&theirs).unwrap());
    }

    #[test]
    fn recorded_messages_decode_with_the_dds_stacks_cdr_crate() {
        let scenario = crate::Scenario::resolve("experiment-1").unwrap();
        let options = crate::RunOptions {
            duration_s: Some(0.2),
            keep_frame_every: 15,
            ..crate::RunOptions::default()
        };
        let record = crate::run(&scenario, &options).unwrap();
        let model = RobotModel::builtin(&record.robot).unwrap();
        let mut bytes = std::io::Cursor::new(Vec::new());
        write_to(&record, &model, &mut bytes).unwrap();
        let bytes = bytes.into_inner();
        let (mut joints, mut images, mut tfs, mut diagnostics) = (0, 0, 0, 0);
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(&m.data[..4], &[0, 1, 0, 0], "CDR_LE");
            let payload = &m.data[4..];
            match m.channel.topic.as_str() {
                "/joint_states" => {
                    let (js, used) =
                        cdr_encoding::from_bytes::<msg::JointState, LittleEndian>(payload).unwrap();
                    assert_eq!(used, payload.len());
                    let row = &record.rows[joints * EVERY];
                    assert_eq!(js.header.stamp, msg::Time::at(row.diag.t));
                    assert_eq!(&*js.name, record.joint_names.as_slice());
                    assert_eq!(&*js.position, &row.diag.q[..record.n]);
                    assert!(js.effort.is_empty());
                    joints += 1;
                }
                "/camera/depth/image_raw" => {
                    let (im, _) =
                        cdr_encoding::from_bytes::<msg::Image, LittleEndian>(payload).unwrap();
                    let f = &record.frames[images];
                    assert_eq!((im.width, im.height, &*im.encoding), (f.width, f.height, "16UC1"));
                    assert_eq!(im.data.len(), f.mm.len() * 2);
                    assert_eq!(u16::from_le_bytes([im.data[2], im.data[3]]), f.mm[1]);
                    images += 1;
                }
                "/tf" => {
                    let (tf, _) =
                        cdr_encoding::from_bytes::<msg::TfMessage, LittleEndian>(payload).unwrap();
                    assert_eq!(tf.transforms.len(), model.frames.len());
                    let q = tf.transforms[0].transform.orientation;
                    assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9);
                    tfs += 1;
                }
                // The controller's record, decoded as the ROS 2 node's message type: what
                // `tandem ros` publishes for the same cycle, key for key.
                "/diagnostics" => {
                    let (d, used) = cdr_encoding::from_bytes::<
                        tandem_ros::msg::DiagnosticArray,
                        LittleEndian,
                    >(payload)
                    .unwrap();
                    assert_eq!(used, payload.len());
                    let row = &record.rows[diagnostics * EVERY];
                    let published =
                        tandem_ros::publish::controller_status(&row.diag, &record.control_points);
                    assert_eq!(d.status, vec![published]);
                    diagnostics += 1;
                }
                _ => {}
            }
        }
        assert_eq!(joints, record.rows.len().div_ceil(EVERY));
        assert_eq!(diagnostics, joints);
        assert!(images > 0 && tfs > 0, "{images} images, {tfs} tf");
    }
}
