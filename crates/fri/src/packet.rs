//! FRI 1.x datagrams: the 916-byte measurement packet (KRC → remote, id 0x2006) and the
//! 376-byte command packet (remote → KRC, id 0x1005), written from the tables of docs/fri.md,
//! "Packets": little-endian, 4-byte packing, `f32` floats. Every field is read and written at an
//! explicit offset; no layout is borrowed from a Rust struct.

use thiserror::Error;

/// Number of joints (the LWR4's; FRI arrays are in the order A1 A2 E1 A3 A4 A5 A6).
pub const JOINTS: usize = 7;
/// Number of KRL user values of each kind (real, int) carried by both packets.
pub const KRL_VALUES: usize = 16;
/// Size of a measurement packet in bytes.
pub const MSR_SIZE: usize = 916;
/// Datagram id of a measurement packet.
pub const MSR_ID: u16 = 0x2006;
/// Size of a command packet in bytes.
pub const CMD_SIZE: usize = 376;
/// Datagram id of a command packet.
pub const CMD_ID: u16 = 0x1005;
/// FRI's default UDP port.
pub const DEFAULT_PORT: u16 = 49938;
/// Shortest sample time FRI allows (s) (docs/fri.md, "Packets": 1–100 ms).
pub const MIN_SAMPLE_TIME: f64 = 0.001;
/// Longest sample time FRI allows (s).
pub const MAX_SAMPLE_TIME: f64 = 0.1;

/// Command flag bits (docs/fri.md, "Packets": command packet offset 140).
pub mod flags {
    /// Joint positions are commanded.
    pub const JOINT_POSITION: u32 = 0x1;
    /// Additional joint torques are commanded.
    pub const JOINT_TORQUE: u32 = 0x4;
    /// Joint stiffness is commanded.
    pub const JOINT_STIFFNESS: u32 = 0x10;
    /// Joint damping is commanded.
    pub const JOINT_DAMPING: u32 = 0x20;
    /// The Cartesian pose is commanded.
    pub const CART_POSITION: u32 = 0x100;
    /// An additional TCP force/torque is commanded.
    pub const TCP_FORCE_TORQUE: u32 = 0x400;
    /// Cartesian stiffness is commanded.
    pub const CART_STIFFNESS: u32 = 0x1000;
    /// Cartesian damping is commanded.
    pub const CART_DAMPING: u32 = 0x2000;
}

/// Byte offsets of the measurement packet (docs/fri.md, "Packets").
mod msr {
    pub const KRL: usize = 8;
    pub const TIMESTAMP: usize = 140;
    pub const STATE: usize = 144;
    pub const QUALITY: usize = 146;
    pub const MSR_SAMPLE_TIME: usize = 148;
    pub const CMD_SAMPLE_TIME: usize = 152;
    pub const SAFETY_LIMITS: usize = 156;
    pub const STATS: usize = 160;
    pub const MISS_COUNTER: usize = 176;
    pub const ROBOT: usize = 180;
    pub const TEMPERATURE: usize = 188;
    pub const MSR_JNT_POS: usize = 216;
    pub const MSR_CART_POS: usize = 244;
    pub const CMD_JNT_POS: usize = 292;
    pub const CMD_JNT_POS_OFFSET: usize = 320;
    pub const CMD_CART_POS: usize = 348;
    pub const CMD_CART_POS_OFFSET: usize = 396;
    pub const MSR_JNT_TRQ: usize = 444;
    pub const EST_EXT_JNT_TRQ: usize = 472;
    pub const EST_EXT_TCP_FT: usize = 500;
    pub const JACOBIAN: usize = 524;
    pub const MASS_MATRIX: usize = 692;
    pub const GRAVITY: usize = 888;
}

/// Byte offsets of the command packet (docs/fri.md, "Packets").
mod cmd {
    pub const KRL: usize = 8;
    pub const FLAGS: usize = 140;
    pub const JNT_POS: usize = 144;
    pub const CART_POS: usize = 172;
    pub const ADD_JNT_TRQ: usize = 220;
    pub const ADD_TCP_FT: usize = 248;
    pub const JNT_STIFFNESS: usize = 272;
    pub const JNT_DAMPING: usize = 300;
    pub const CART_STIFFNESS: usize = 328;
    pub const CART_DAMPING: usize = 352;
}

/// Why a datagram was rejected. Every malformed datagram maps to one of these; none panics.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PacketError {
    /// The datagram does not have the packet's size.
    #[error("datagram of {got} bytes, expected {expected}")]
    Length {
        /// Bytes expected.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// The size field of the header disagrees with the packet type.
    #[error("header size field {got}, expected {expected}")]
    SizeField {
        /// Value expected.
        expected: u16,
        /// Value found.
        got: u16,
    },
    /// The datagram id is not the packet type's.
    #[error("datagram id {got:#06x}, expected {expected:#06x}")]
    DatagramId {
        /// Id expected.
        expected: u16,
        /// Id found.
        got: u16,
    },
    /// The interface state is not OFF 0, MON 1 or CMD 2.
    #[error("unknown interface state {0}")]
    State(u16),
    /// The communication quality is not 0–3.
    #[error("unknown communication quality {0}")]
    Quality(u16),
    /// A sample time is not finite or outside FRI's 1–100 ms.
    #[error("sample time {0} s is not within 1-100 ms")]
    SampleTime(f32),
    /// A float the link relies on is NaN or infinite.
    #[error("non-finite value in {field}[{index}]")]
    NonFinite {
        /// The field (its docs/fri.md name, snake case).
        field: &'static str,
        /// Element index within the field.
        index: usize,
    },
}

/// The four leading `u16`s of both packets (docs/fri.md, "Packets", offset 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    /// The sender's own sequence counter (wraps 65535 → 0).
    pub send_seq: u16,
    /// The last sequence counter received from the other side.
    pub reflected_seq: u16,
}

/// KRL user values exchanged with the KRL program (offset 8 in both packets).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KrlData {
    /// `$FRI_FRM_REA` / `$FRI_TO_REA` values.
    pub real: [f32; KRL_VALUES],
    /// `$FRI_FRM_INT` / `$FRI_TO_INT` values.
    pub int: [i32; KRL_VALUES],
    /// Boolean values, bit i = value i.
    pub bools: u16,
}

/// FRI interface state (measurement offset 144).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum InterfaceState {
    /// FRI closed.
    Off = 0,
    /// Monitor mode: the remote must mirror the KRC.
    Monitor = 1,
    /// Command mode: the remote's commands are applied.
    Command = 2,
}

/// Communication quality as rated by the KRC (measurement offset 146).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Quality {
    /// The KRC will not command.
    Unacceptable = 0,
    /// Lowest quality at which commanding is allowed.
    Bad = 1,
    /// Good.
    Ok = 2,
    /// Best.
    Perfect = 3,
}

impl InterfaceState {
    fn from_u16(v: u16) -> Result<Self, PacketError> {
        match v {
            0 => Ok(Self::Off),
            1 => Ok(Self::Monitor),
            2 => Ok(Self::Command),
            _ => Err(PacketError::State(v)),
        }
    }
}

impl Quality {
    fn from_u16(v: u16) -> Result<Self, PacketError> {
        match v {
            0 => Ok(Self::Unacceptable),
            1 => Ok(Self::Bad),
            2 => Ok(Self::Ok),
            3 => Ok(Self::Perfect),
            _ => Err(PacketError::Quality(v)),
        }
    }
}

/// Link statistics as computed by the KRC (measurement offsets 160–176).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KrcStatistics {
    /// Share of cycles answered in time, 0–1.
    pub answer_rate: f32,
    /// Mean answer latency (s).
    pub latency: f32,
    /// Latency jitter (s).
    pub jitter: f32,
    /// Share of missed answers, 0–1.
    pub miss_rate: f32,
    /// Total missed answers.
    pub miss_counter: u32,
}

/// Robot status words, one bit per drive (measurement offset 180).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RobotStatus {
    /// Drive powered, bit i = joint i.
    pub power: u16,
    /// Active control strategy (KUKA's code).
    pub control_strategy: u16,
    /// Drive error, bit i = joint i.
    pub error: u16,
    /// Drive warning, bit i = joint i.
    pub warning: u16,
}

impl RobotStatus {
    /// Bits of the seven drives.
    pub const ALL_DRIVES: u16 = (1 << JOINTS) - 1;

    /// All seven drives powered and none reporting an error (docs/fri.md, "The link", Phase).
    pub fn ready(&self) -> bool {
        self.power & Self::ALL_DRIVES == Self::ALL_DRIVES && self.error & Self::ALL_DRIVES == 0
    }
}

/// The measurement packet, KRC → remote, every field of docs/fri.md's table.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasurementPacket {
    /// Sequence counters (size and id are implied).
    pub header: Header,
    /// KRL values from the KRC.
    pub krl: KrlData,
    /// KRC time stamp (s).
    pub timestamp: f32,
    /// Interface state.
    pub state: InterfaceState,
    /// Communication quality.
    pub quality: Quality,
    /// Desired measurement sample time (s).
    pub msr_sample_time: f32,
    /// Desired command sample time (s): the cycle time.
    pub cmd_sample_time: f32,
    /// Safety limits (KUKA's scalar).
    pub safety_limits: f32,
    /// The KRC's link statistics.
    pub stats: KrcStatistics,
    /// Power, strategy, error and warning words.
    pub robot: RobotStatus,
    /// Drive temperatures.
    pub drive_temperature: [f32; JOINTS],
    /// Measured joint positions (rad).
    pub msr_jnt_pos: [f32; JOINTS],
    /// Measured Cartesian pose, 3×4 row-major.
    pub msr_cart_pos: [f32; 12],
    /// Commanded joint positions (KRL part) (rad).
    pub cmd_jnt_pos: [f32; JOINTS],
    /// FRI offset added to the commanded joint positions (rad).
    pub cmd_jnt_pos_offset: [f32; JOINTS],
    /// Commanded Cartesian pose, 3×4 row-major.
    pub cmd_cart_pos: [f32; 12],
    /// FRI offset of the commanded Cartesian pose, 3×4 row-major.
    pub cmd_cart_pos_offset: [f32; 12],
    /// Measured joint torques (Nm).
    pub msr_jnt_trq: [f32; JOINTS],
    /// Estimated external joint torques (Nm).
    pub est_ext_jnt_trq: [f32; JOINTS],
    /// Estimated external TCP force/torque, order Fx Fy Fz Tz Ty Tx.
    pub est_ext_tcp_ft: [f32; 6],
    /// Jacobian 6×7 row-major, rows X Y Z RZ RY RX.
    pub jacobian: [f32; 42],
    /// Mass matrix 7×7.
    pub mass_matrix: [f32; 49],
    /// Gravity torques (Nm).
    pub gravity: [f32; JOINTS],
}

/// The command packet, remote → KRC, every field of docs/fri.md's table.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CommandPacket {
    /// Sequence counters (size and id are implied).
    pub header: Header,
    /// KRL values to the KRC.
    pub krl: KrlData,
    /// Command flags, see [`flags`].
    pub flags: u32,
    /// Joint positions (rad).
    pub jnt_pos: [f32; JOINTS],
    /// Cartesian pose, 3×4 row-major.
    pub cart_pos: [f32; 12],
    /// Additional joint torques (Nm).
    pub add_jnt_trq: [f32; JOINTS],
    /// Additional TCP force/torque.
    pub add_tcp_ft: [f32; 6],
    /// Joint stiffness.
    pub jnt_stiffness: [f32; JOINTS],
    /// Joint damping.
    pub jnt_damping: [f32; JOINTS],
    /// Cartesian stiffness.
    pub cart_stiffness: [f32; 6],
    /// Cartesian damping.
    pub cart_damping: [f32; 6],
}

impl Default for MeasurementPacket {
    /// A zeroed packet in monitor mode, quality UNACCEPTABLE, 5 ms cycle.
    fn default() -> Self {
        Self {
            header: Header::default(),
            krl: KrlData::default(),
            timestamp: 0.0,
            state: InterfaceState::Monitor,
            quality: Quality::Unacceptable,
            msr_sample_time: 0.005,
            cmd_sample_time: 0.005,
            safety_limits: 0.0,
            stats: KrcStatistics::default(),
            robot: RobotStatus::default(),
            drive_temperature: [0.0; JOINTS],
            msr_jnt_pos: [0.0; JOINTS],
            msr_cart_pos: [0.0; 12],
            cmd_jnt_pos: [0.0; JOINTS],
            cmd_jnt_pos_offset: [0.0; JOINTS],
            cmd_cart_pos: [0.0; 12],
            cmd_cart_pos_offset: [0.0; 12],
            msr_jnt_trq: [0.0; JOINTS],
            est_ext_jnt_trq: [0.0; JOINTS],
            est_ext_tcp_ft: [0.0; 6],
            jacobian: [0.0; 42],
            mass_matrix: [0.0; 49],
            gravity: [0.0; JOINTS],
        }
    }
}

fn get_u16(b: &[u8], off: usize) -> u16 {
    u16::from_le_bytes([b[off], b[off + 1]])
}

fn get_u32(b: &[u8], off: usize) -> u32 {
    u32::from_le_bytes([b[off], b[off + 1], b[off + 2], b[off + 3]])
}

fn get_f32(b: &[u8], off: usize) -> f32 {
    f32::from_bits(get_u32(b, off))
}

fn get_f32s<const N: usize>(b: &[u8], off: usize) -> [f32; N] {
    let mut out = [0.0; N];
    for (x, c) in out.iter_mut().zip(b[off..off + 4 * N].chunks_exact(4)) {
        *x = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    }
    out
}

fn put_u16(b: &mut [u8], off: usize, v: u16) {
    b[off..off + 2].copy_from_slice(&v.to_le_bytes());
}

fn put_u32(b: &mut [u8], off: usize, v: u32) {
    b[off..off + 4].copy_from_slice(&v.to_le_bytes());
}

fn put_f32s(b: &mut [u8], off: usize, v: &[f32]) {
    for (i, x) in v.iter().enumerate() {
        put_u32(b, off + 4 * i, x.to_bits());
    }
}

/// Checks length, size field and id; returns the sequence counters.
fn get_header(b: &[u8], size: usize, id: u16) -> Result<Header, PacketError> {
    if b.len() != size {
        return Err(PacketError::Length { expected: size, got: b.len() });
    }
    let size_field = get_u16(b, 4);
    if usize::from(size_field) != size {
        return Err(PacketError::SizeField { expected: size as u16, got: size_field });
    }
    let got = get_u16(b, 6);
    if got != id {
        return Err(PacketError::DatagramId { expected: id, got });
    }
    Ok(Header { send_seq: get_u16(b, 0), reflected_seq: get_u16(b, 2) })
}

fn put_header(b: &mut [u8], h: &Header, size: usize, id: u16) {
    put_u16(b, 0, h.send_seq);
    put_u16(b, 2, h.reflected_seq);
    put_u16(b, 4, size as u16);
    put_u16(b, 6, id);
}

/// KRL block: real[16] at +0, int[16] at +64, bools at +128, fill u16 at +130.
fn get_krl(b: &[u8], off: usize) -> KrlData {
    KrlData {
        real: get_f32s(b, off),
        int: std::array::from_fn(|i| get_u32(b, off + 64 + 4 * i) as i32),
        bools: get_u16(b, off + 128),
    }
}

/// Writes the KRL block; the fill word is written as zero.
fn put_krl(b: &mut [u8], off: usize, k: &KrlData) {
    put_f32s(b, off, &k.real);
    for (i, v) in k.int.iter().enumerate() {
        put_u32(b, off + 64 + 4 * i, *v as u32);
    }
    put_u16(b, off + 128, k.bools);
    put_u16(b, off + 130, 0);
}

fn check_finite(field: &'static str, v: &[f32]) -> Result<(), PacketError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(PacketError::NonFinite { field, index }),
        None => Ok(()),
    }
}

fn check_sample_time(t: f32) -> Result<(), PacketError> {
    // f32 rounding of 1 ms and 100 ms is within 1e-6 relative.
    let ok = t.is_finite()
        && f64::from(t) >= MIN_SAMPLE_TIME * (1.0 - 1e-6)
        && f64::from(t) <= MAX_SAMPLE_TIME * (1.0 + 1e-6);
    if ok { Ok(()) } else { Err(PacketError::SampleTime(t)) }
}

impl MeasurementPacket {
    /// Decodes and validates a measurement datagram: exact length 916, size field 916, id
    /// 0x2006, known state and quality, sample times finite within 1–100 ms, and finite joint
    /// positions (measured, commanded, offset, and their sum as `f32`) and timestamp — the
    /// values the link acts on.
    /// Other floats are passed through bit-exact, unchecked.
    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        let header = get_header(b, MSR_SIZE, MSR_ID)?;
        let p = Self {
            header,
            krl: get_krl(b, msr::KRL),
            timestamp: get_f32(b, msr::TIMESTAMP),
            state: InterfaceState::from_u16(get_u16(b, msr::STATE))?,
            quality: Quality::from_u16(get_u16(b, msr::QUALITY))?,
            msr_sample_time: get_f32(b, msr::MSR_SAMPLE_TIME),
            cmd_sample_time: get_f32(b, msr::CMD_SAMPLE_TIME),
            safety_limits: get_f32(b, msr::SAFETY_LIMITS),
            stats: KrcStatistics {
                answer_rate: get_f32(b, msr::STATS),
                latency: get_f32(b, msr::STATS + 4),
                jitter: get_f32(b, msr::STATS + 8),
                miss_rate: get_f32(b, msr::STATS + 12),
                miss_counter: get_u32(b, msr::MISS_COUNTER),
            },
            robot: RobotStatus {
                power: get_u16(b, msr::ROBOT),
                control_strategy: get_u16(b, msr::ROBOT + 2),
                error: get_u16(b, msr::ROBOT + 4),
                warning: get_u16(b, msr::ROBOT + 6),
            },
            drive_temperature: get_f32s(b, msr::TEMPERATURE),
            msr_jnt_pos: get_f32s(b, msr::MSR_JNT_POS),
            msr_cart_pos: get_f32s(b, msr::MSR_CART_POS),
            cmd_jnt_pos: get_f32s(b, msr::CMD_JNT_POS),
            cmd_jnt_pos_offset: get_f32s(b, msr::CMD_JNT_POS_OFFSET),
            cmd_cart_pos: get_f32s(b, msr::CMD_CART_POS),
            cmd_cart_pos_offset: get_f32s(b, msr::CMD_CART_POS_OFFSET),
            msr_jnt_trq: get_f32s(b, msr::MSR_JNT_TRQ),
            est_ext_jnt_trq: get_f32s(b, msr::EST_EXT_JNT_TRQ),
            est_ext_tcp_ft: get_f32s(b, msr::EST_EXT_TCP_FT),
            jacobian: get_f32s(b, msr::JACOBIAN),
            mass_matrix: get_f32s(b, msr::MASS_MATRIX),
            gravity: get_f32s(b, msr::GRAVITY),
        };
        check_sample_time(p.msr_sample_time)?;
        check_sample_time(p.cmd_sample_time)?;
        check_finite("timestamp", &[p.timestamp])?;
        check_finite("msr_jnt_pos", &p.msr_jnt_pos)?;
        check_finite("cmd_jnt_pos", &p.cmd_jnt_pos)?;
        check_finite("cmd_jnt_pos_offset", &p.cmd_jnt_pos_offset)?;
        // The mirror the link answers in monitor mode must be a finite `f32` on the wire too:
        // two finite positions near the `f32` range sum beyond it (found by the `link` fuzz
        // target: the answer carried ±∞).
        let mirror = p.mirror().map(|x| x as f32);
        check_finite("cmd_jnt_pos + cmd_jnt_pos_offset", &mirror)?;
        Ok(p)
    }

    /// Encodes into `b` (size 916, id 0x2006, fill words zero). Does not validate: the
    /// simulated KRC uses it to build corrupted packets too.
    pub fn encode(&self, b: &mut [u8; MSR_SIZE]) {
        put_header(b, &self.header, MSR_SIZE, MSR_ID);
        put_krl(b, msr::KRL, &self.krl);
        put_f32s(b, msr::TIMESTAMP, &[self.timestamp]);
        put_u16(b, msr::STATE, self.state as u16);
        put_u16(b, msr::QUALITY, self.quality as u16);
        put_f32s(
            b,
            msr::MSR_SAMPLE_TIME,
            &[self.msr_sample_time, self.cmd_sample_time, self.safety_limits],
        );
        let s = &self.stats;
        put_f32s(b, msr::STATS, &[s.answer_rate, s.latency, s.jitter, s.miss_rate]);
        put_u32(b, msr::MISS_COUNTER, s.miss_counter);
        let r = &self.robot;
        put_u16(b, msr::ROBOT, r.power);
        put_u16(b, msr::ROBOT + 2, r.control_strategy);
        put_u16(b, msr::ROBOT + 4, r.error);
        put_u16(b, msr::ROBOT + 6, r.warning);
        put_f32s(b, msr::TEMPERATURE, &self.drive_temperature);
        put_f32s(b, msr::MSR_JNT_POS, &self.msr_jnt_pos);
        put_f32s(b, msr::MSR_CART_POS, &self.msr_cart_pos);
        put_f32s(b, msr::CMD_JNT_POS, &self.cmd_jnt_pos);
        put_f32s(b, msr::CMD_JNT_POS_OFFSET, &self.cmd_jnt_pos_offset);
        put_f32s(b, msr::CMD_CART_POS, &self.cmd_cart_pos);
        put_f32s(b, msr::CMD_CART_POS_OFFSET, &self.cmd_cart_pos_offset);
        put_f32s(b, msr::MSR_JNT_TRQ, &self.msr_jnt_trq);
        put_f32s(b, msr::EST_EXT_JNT_TRQ, &self.est_ext_jnt_trq);
        put_f32s(b, msr::EST_EXT_TCP_FT, &self.est_ext_tcp_ft);
        put_f32s(b, msr::JACOBIAN, &self.jacobian);
        put_f32s(b, msr::MASS_MATRIX, &self.mass_matrix);
        put_f32s(b, msr::GRAVITY, &self.gravity);
    }

    /// The mirror command of monitor mode (docs/fri.md, "The link", Monitor): commanded joint
    /// positions + FRI offset, summed in `f64`.
    pub fn mirror(&self) -> [f64; JOINTS] {
        std::array::from_fn(|i| {
            f64::from(self.cmd_jnt_pos[i]) + f64::from(self.cmd_jnt_pos_offset[i])
        })
    }
}

impl CommandPacket {
    /// Decodes and validates a command datagram: exact length 376, size field 376, id 0x1005,
    /// finite joint positions. Other floats are passed through bit-exact, unchecked.
    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        let header = get_header(b, CMD_SIZE, CMD_ID)?;
        let p = Self {
            header,
            krl: get_krl(b, cmd::KRL),
            flags: get_u32(b, cmd::FLAGS),
            jnt_pos: get_f32s(b, cmd::JNT_POS),
            cart_pos: get_f32s(b, cmd::CART_POS),
            add_jnt_trq: get_f32s(b, cmd::ADD_JNT_TRQ),
            add_tcp_ft: get_f32s(b, cmd::ADD_TCP_FT),
            jnt_stiffness: get_f32s(b, cmd::JNT_STIFFNESS),
            jnt_damping: get_f32s(b, cmd::JNT_DAMPING),
            cart_stiffness: get_f32s(b, cmd::CART_STIFFNESS),
            cart_damping: get_f32s(b, cmd::CART_DAMPING),
        };
        check_finite("jnt_pos", &p.jnt_pos)?;
        Ok(p)
    }

    /// Encodes into `b` (size 376, id 0x1005, fill word zero).
    pub fn encode(&self, b: &mut [u8; CMD_SIZE]) {
        put_header(b, &self.header, CMD_SIZE, CMD_ID);
        put_krl(b, cmd::KRL, &self.krl);
        put_u32(b, cmd::FLAGS, self.flags);
        put_f32s(b, cmd::JNT_POS, &self.jnt_pos);
        put_f32s(b, cmd::CART_POS, &self.cart_pos);
        put_f32s(b, cmd::ADD_JNT_TRQ, &self.add_jnt_trq);
        put_f32s(b, cmd::ADD_TCP_FT, &self.add_tcp_ft);
        put_f32s(b, cmd::JNT_STIFFNESS, &self.jnt_stiffness);
        put_f32s(b, cmd::JNT_DAMPING, &self.jnt_damping);
        put_f32s(b, cmd::CART_STIFFNESS, &self.cart_stiffness);
        put_f32s(b, cmd::CART_DAMPING, &self.cart_damping);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A measurement buffer built by hand from docs/fri.md's offsets, each field a distinct value.
    fn hand_built_msr() -> [u8; MSR_SIZE] {
        let mut b = [0u8; MSR_SIZE];
        let w16 = |b: &mut [u8], o: usize, v: u16| b[o..o + 2].copy_from_slice(&v.to_le_bytes());
        let w32 = |b: &mut [u8], o: usize, v: u32| b[o..o + 4].copy_from_slice(&v.to_le_bytes());
        let wf = |b: &mut [u8], o: usize, n: usize, base: f32| {
            for i in 0..n {
                b[o + 4 * i..o + 4 * i + 4].copy_from_slice(&(base + i as f32).to_le_bytes());
            }
        };
        w16(&mut b, 0, 65535);
        w16(&mut b, 2, 17);
        w16(&mut b, 4, 916);
        w16(&mut b, 6, 0x2006);
        wf(&mut b, 8, 16, 100.0);
        for i in 0..16 {
            w32(&mut b, 72 + 4 * i, (-(i as i32) - 1) as u32);
        }
        w16(&mut b, 136, 0b1010_0000_0000_0101);
        wf(&mut b, 140, 1, 12.5);
        w16(&mut b, 144, 2);
        w16(&mut b, 146, 3);
        b[148..152].copy_from_slice(&0.005f32.to_le_bytes());
        b[152..156].copy_from_slice(&0.002f32.to_le_bytes());
        wf(&mut b, 156, 1, 7.0);
        wf(&mut b, 160, 4, 0.25);
        w32(&mut b, 176, 123_456);
        w16(&mut b, 180, 0x7f);
        w16(&mut b, 182, 10);
        w16(&mut b, 184, 0x04);
        w16(&mut b, 186, 0x40);
        wf(&mut b, 188, 7, 30.0);
        wf(&mut b, 216, 7, 0.5);
        wf(&mut b, 244, 12, 1000.0);
        wf(&mut b, 292, 7, -3.0);
        wf(&mut b, 320, 7, 0.125);
        wf(&mut b, 348, 12, 2000.0);
        wf(&mut b, 396, 12, 3000.0);
        wf(&mut b, 444, 7, 40.0);
        wf(&mut b, 472, 7, 50.0);
        wf(&mut b, 500, 6, 60.0);
        wf(&mut b, 524, 42, 4000.0);
        wf(&mut b, 692, 49, 5000.0);
        wf(&mut b, 888, 7, 70.0);
        assert_eq!(888 + 7 * 4, MSR_SIZE);
        b
    }

    fn seq(base: f32) -> impl Fn(usize) -> f32 {
        move |i| base + i as f32
    }

    #[test]
    fn measurement_decodes_every_field_at_its_offset() {
        let b = hand_built_msr();
        let p = MeasurementPacket::decode(&b).unwrap();
        assert_eq!(p.header, Header { send_seq: 65535, reflected_seq: 17 });
        assert_eq!(p.krl.real, std::array::from_fn(seq(100.0)));
        assert_eq!(p.krl.int, std::array::from_fn(|i| -(i as i32) - 1));
        assert_eq!(p.krl.bools, 0b1010_0000_0000_0101);
        assert_eq!(p.timestamp, 12.5);
        assert_eq!(p.state, InterfaceState::Command);
        assert_eq!(p.quality, Quality::Perfect);
        assert_eq!(p.msr_sample_time, 0.005);
        assert_eq!(p.cmd_sample_time, 0.002);
        assert_eq!(p.safety_limits, 7.0);
        assert_eq!(
            p.stats,
            KrcStatistics {
                answer_rate: 0.25,
                latency: 1.25,
                jitter: 2.25,
                miss_rate: 3.25,
                miss_counter: 123_456
            }
        );
        assert_eq!(
            p.robot,
            RobotStatus { power: 0x7f, control_strategy: 10, error: 0x04, warning: 0x40 }
        );
        assert_eq!(p.drive_temperature, std::array::from_fn(seq(30.0)));
        assert_eq!(p.msr_jnt_pos, std::array::from_fn(seq(0.5)));
        assert_eq!(p.msr_cart_pos, std::array::from_fn(seq(1000.0)));
        assert_eq!(p.cmd_jnt_pos, std::array::from_fn(seq(-3.0)));
        assert_eq!(p.cmd_jnt_pos_offset, std::array::from_fn(seq(0.125)));
        assert_eq!(p.cmd_cart_pos, std::array::from_fn(seq(2000.0)));
        assert_eq!(p.cmd_cart_pos_offset, std::array::from_fn(seq(3000.0)));
        assert_eq!(p.msr_jnt_trq, std::array::from_fn(seq(40.0)));
        assert_eq!(p.est_ext_jnt_trq, std::array::from_fn(seq(50.0)));
        assert_eq!(p.est_ext_tcp_ft, std::array::from_fn(seq(60.0)));
        assert_eq!(p.jacobian, std::array::from_fn(seq(4000.0)));
        assert_eq!(p.mass_matrix, std::array::from_fn(seq(5000.0)));
        assert_eq!(p.gravity, std::array::from_fn(seq(70.0)));
        let mut out = [0u8; MSR_SIZE];
        p.encode(&mut out);
        assert_eq!(out, b, "re-encoding reproduces the hand-built bytes");
    }

    /// A command buffer built by hand from docs/fri.md's offsets.
    #[test]
    fn command_round_trips_byte_exact() {
        let mut b = [0u8; CMD_SIZE];
        let wf = |b: &mut [u8], o: usize, n: usize, base: f32| {
            for i in 0..n {
                b[o + 4 * i..o + 4 * i + 4].copy_from_slice(&(base + i as f32).to_le_bytes());
            }
        };
        b[0..2].copy_from_slice(&9u16.to_le_bytes());
        b[2..4].copy_from_slice(&65535u16.to_le_bytes());
        b[4..6].copy_from_slice(&376u16.to_le_bytes());
        b[6..8].copy_from_slice(&0x1005u16.to_le_bytes());
        wf(&mut b, 8, 16, -8.0);
        for i in 0..16 {
            b[72 + 4 * i..76 + 4 * i].copy_from_slice(&(i32::MIN + i as i32).to_le_bytes());
        }
        b[136..138].copy_from_slice(&0xffffu16.to_le_bytes());
        b[140..144].copy_from_slice(&0x2531u32.to_le_bytes());
        wf(&mut b, 144, 7, 0.1);
        wf(&mut b, 172, 12, 10.0);
        wf(&mut b, 220, 7, 20.0);
        wf(&mut b, 248, 6, 30.0);
        wf(&mut b, 272, 7, 40.0);
        wf(&mut b, 300, 7, 50.0);
        wf(&mut b, 328, 6, 60.0);
        wf(&mut b, 352, 6, 70.0);
        assert_eq!(352 + 6 * 4, CMD_SIZE);
        let p = CommandPacket::decode(&b).unwrap();
        assert_eq!(p.header, Header { send_seq: 9, reflected_seq: 65535 });
        assert_eq!(p.krl.real, std::array::from_fn(seq(-8.0)));
        assert_eq!(p.krl.int, std::array::from_fn(|i| i32::MIN + i as i32));
        assert_eq!(p.krl.bools, 0xffff);
        assert_eq!(p.flags, 0x2531);
        assert_eq!(p.jnt_pos, std::array::from_fn(seq(0.1)));
        assert_eq!(p.cart_pos, std::array::from_fn(seq(10.0)));
        assert_eq!(p.add_jnt_trq, std::array::from_fn(seq(20.0)));
        assert_eq!(p.add_tcp_ft, std::array::from_fn(seq(30.0)));
        assert_eq!(p.jnt_stiffness, std::array::from_fn(seq(40.0)));
        assert_eq!(p.jnt_damping, std::array::from_fn(seq(50.0)));
        assert_eq!(p.cart_stiffness, std::array::from_fn(seq(60.0)));
        assert_eq!(p.cart_damping, std::array::from_fn(seq(70.0)));
        let mut out = [0u8; CMD_SIZE];
        p.encode(&mut out);
        assert_eq!(out, b);
    }

    #[test]
    fn wrong_length_size_or_id_is_rejected() {
        let b = hand_built_msr();
        assert_eq!(
            MeasurementPacket::decode(&b[..915]),
            Err(PacketError::Length { expected: 916, got: 915 })
        );
        assert_eq!(
            MeasurementPacket::decode(&[]),
            Err(PacketError::Length { expected: 916, got: 0 })
        );
        let mut long = b.to_vec();
        long.push(0);
        assert!(matches!(MeasurementPacket::decode(&long), Err(PacketError::Length { .. })));
        let mut c = b;
        c[4] = 0x95; // 917
        assert_eq!(
            MeasurementPacket::decode(&c),
            Err(PacketError::SizeField { expected: 916, got: 0x395 })
        );
        let mut c = b;
        c[6..8].copy_from_slice(&CMD_ID.to_le_bytes());
        assert_eq!(
            MeasurementPacket::decode(&c),
            Err(PacketError::DatagramId { expected: MSR_ID, got: CMD_ID })
        );
        // A measurement is not a command and vice versa.
        assert!(matches!(CommandPacket::decode(&b), Err(PacketError::Length { .. })));
    }

    #[test]
    fn unknown_state_quality_and_bad_floats_are_rejected() {
        let b = hand_built_msr();
        let mut c = b;
        c[144] = 3;
        assert_eq!(MeasurementPacket::decode(&c), Err(PacketError::State(3)));
        let mut c = b;
        c[146] = 4;
        assert_eq!(MeasurementPacket::decode(&c), Err(PacketError::Quality(4)));
        for (off, t) in [(148, 0.0f32), (152, 0.2), (152, f32::NAN), (148, 0.0005)] {
            let mut c = b;
            c[off..off + 4].copy_from_slice(&t.to_le_bytes());
            assert!(matches!(MeasurementPacket::decode(&c), Err(PacketError::SampleTime(_))));
        }
        for (off, field) in [
            (216 + 4 * 3, "msr_jnt_pos"),
            (292, "cmd_jnt_pos"),
            (320 + 4 * 6, "cmd_jnt_pos_offset"),
            (140, "timestamp"),
        ] {
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let mut c = b;
                c[off..off + 4].copy_from_slice(&bad.to_le_bytes());
                match MeasurementPacket::decode(&c) {
                    Err(PacketError::NonFinite { field: f, .. }) => assert_eq!(f, field),
                    other => panic!("{field}: {other:?}"),
                }
            }
        }
        // Unchecked fields pass through bit-exact, NaN payload included.
        let mut c = b;
        c[524..528].copy_from_slice(&0x7fc0_1234u32.to_le_bytes());
        let p = MeasurementPacket::decode(&c).unwrap();
        assert_eq!(p.jacobian[0].to_bits(), 0x7fc0_1234);

        let mut cmd = [0u8; CMD_SIZE];
        CommandPacket::default().encode(&mut cmd);
        cmd[144 + 8..148 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(
            CommandPacket::decode(&cmd),
            Err(PacketError::NonFinite { field: "jnt_pos", index: 2 })
        );
    }

    #[test]
    fn ready_needs_all_drives_powered_and_no_error() {
        let on = RobotStatus { power: 0x7f, ..Default::default() };
        assert!(on.ready());
        assert!(!RobotStatus { power: 0x3f, ..on }.ready());
        assert!(!RobotStatus { error: 0x10, ..on }.ready());
        // Bits above the seventh drive are ignored.
        assert!(RobotStatus { error: 0x80, ..on }.ready());
    }
}
