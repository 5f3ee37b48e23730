//! A simulated KRC (FRI 1.x, docs/fri.md "The simulated KRC") to test a link against, over real
//! UDP.
//!
//! Every cycle, at deadlines `T` apart, the simulator
//! 1. judges the answer to the previous measurement (on time = arrived at the socket before
//!    this deadline, by the kernel's stamp, reflecting that packet's counter) and feeds the
//!    quality estimate;
//! 2. runs the monitor → command state machine: MON → CMD once the quality has been at least
//!    `enter_cmd_quality` for `cmd_delay_cycles` with all drives ready; CMD → MON with the robot
//!    stopped when the quality falls below `min_cmd_quality`, a drive reports an error, or a
//!    command leaves the joint position limits;
//! 3. applies the command (CMD only): a missed single answer is extrapolated, further misses
//!    hold; the robot follows the set-point at no more than its joint speed limits;
//! 4. sends the measurement packet, with the scheduled faults applied.
//!
//! A real KRC keeps its cycle in hard real time; this one runs on a general-purpose machine and
//! can itself wake late. So that its own lateness is not charged to the remote, an answer is
//! judged by when it arrived, not when the simulator got to read it, and a cycle that starts
//! more than `T/10` late re-bases the schedule (the next deadline is `T` after the late send,
//! the remote keeping a full cycle). How late it woke is reported (`wake_late`): the
//! machine's floor for any periodic thread, what `cyclictest` measures.
//!
//! The reported `cmd_jnt_pos` is the KRL position the robot was in when FRI opened; the FRI
//! offset is `set-point − cmd_jnt_pos`, so the mirror the remote must send is the set-point.

use std::collections::VecDeque;
use std::fmt;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use thiserror::Error;

use crate::packet::{
    CommandPacket, Header, InterfaceState, JOINTS, KrcStatistics, MAX_SAMPLE_TIME, MIN_SAMPLE_TIME,
    MSR_SIZE, MeasurementPacket, Quality, RobotStatus,
};
use crate::runner::is_transient;
use crate::stats::LatencyHistogram;

/// A fault the simulator can inject.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KrcFault {
    /// The measurement packet is lost on the wire (never sent).
    Drop,
    /// The measurement packet is held back and sent after the next one (late, out of order).
    Delay,
    /// The measurement packet is sent twice.
    Duplicate,
    /// A corrupted datagram is sent instead: by cycle number mod 4 truncated to 915 bytes, a
    /// wrong datagram id, a NaN measured joint position, or a wrong size field.
    Corrupt,
    /// Drive A1 reports an error: the robot stops, the KRC drops to MON.
    DriveError,
    /// The KRC rates the link UNACCEPTABLE: it drops to MON with the robot stopped.
    QualityDrop,
}

impl KrcFault {
    const NAMES: [(&'static str, KrcFault); 6] = [
        ("drop", KrcFault::Drop),
        ("delay", KrcFault::Delay),
        ("duplicate", KrcFault::Duplicate),
        ("corrupt", KrcFault::Corrupt),
        ("drive-error", KrcFault::DriveError),
        ("quality-drop", KrcFault::QualityDrop),
    ];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        Self::NAMES.iter().find(|(_, k)| *k == self).map_or("?", |(n, _)| n)
    }
}

/// A fault active in cycles `start .. start + len`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultWindow {
    /// What happens.
    pub kind: KrcFault,
    /// First cycle (0-based).
    pub start: u64,
    /// Number of cycles (≥ 1).
    pub len: u64,
}

impl FaultWindow {
    fn covers(&self, kind: KrcFault, k: u64) -> bool {
        self.kind == kind && k >= self.start && k - self.start < self.len
    }
}

/// A fault specification that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "fault `{0}`: expected KIND@START[+LEN], KIND one of drop, delay, duplicate, corrupt, drive-error, quality-drop"
)]
pub struct FaultParseError(String);

impl FromStr for FaultWindow {
    type Err = FaultParseError;

    /// `KIND@START[+LEN]`, e.g. `drop@200+10`; `LEN` defaults to 1.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || FaultParseError(s.to_owned());
        let (name, at) = s.split_once('@').ok_or_else(err)?;
        let kind =
            KrcFault::NAMES.iter().find(|(n, _)| *n == name).map(|(_, k)| *k).ok_or_else(err)?;
        let (start, len) = match at.split_once('+') {
            Some((a, b)) => (a.parse().map_err(|_| err())?, b.parse().map_err(|_| err())?),
            None => (at.parse().map_err(|_| err())?, 1),
        };
        if len == 0 {
            return Err(err());
        }
        Ok(Self { kind, start, len })
    }
}

impl fmt::Display for FaultWindow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}@{}+{}", self.kind.name(), self.start, self.len)
    }
}

/// Configuration of the simulated KRC. Defaults: the LWR4 (`docs/equations.md`, "Robot: KUKA
/// LWR4"), 5 ms.
#[derive(Debug, Clone, PartialEq)]
pub struct KrcConfig {
    /// FRI cycle time, 1–100 ms.
    pub cycle: Duration,
    /// Stop after this many cycles (`None`: until the stop flag).
    pub cycles: Option<u64>,
    /// Joint positions when FRI opens (rad).
    pub q_init: [f64; JOINTS],
    /// Joint position limits (rad): a command outside drops to MON.
    pub q_min: [f64; JOINTS],
    /// Upper joint position limits (rad).
    pub q_max: [f64; JOINTS],
    /// Joint speed limits (rad/s) the robot moves at most with.
    pub v_max: [f64; JOINTS],
    /// Joint acceleration limits (rad/s²) the command stream is checked against (counted,
    /// not enforced: [`KrcReport::command_bound_violations`]).
    pub a_max: [f64; JOINTS],
    /// Quality the KRL program waits for before starting command mode.
    pub enter_cmd_quality: Quality,
    /// Below this quality command mode ends (docs/fri.md: commanding is allowed at ≥ BAD).
    pub min_cmd_quality: Quality,
    /// Cycles the quality must stay at `enter_cmd_quality` before command mode starts.
    pub cmd_delay_cycles: u32,
    /// Cycles the quality estimate looks back.
    pub quality_window: usize,
    /// Whether the KRL program starts command mode by itself (else the robot stays in MON).
    pub auto_command: bool,
    /// Scheduled faults.
    pub faults: Vec<FaultWindow>,
    /// Record one [`TraceRow`] per cycle in the report.
    pub record_trace: bool,
}

impl KrcConfig {
    /// LWR4 limits, the given cycle, start at `q = 0` except a bent elbow (A3 = 90°).
    pub fn lwr4(cycle: Duration) -> Self {
        let l = crate::link::LinkConfig::lwr4();
        let mut q_init = [0.0; JOINTS];
        q_init[3] = std::f64::consts::FRAC_PI_2;
        Self {
            cycle,
            cycles: None,
            q_init,
            q_min: l.q_min,
            q_max: l.q_max,
            v_max: l.v_max,
            a_max: l.a_max,
            enter_cmd_quality: Quality::Perfect,
            min_cmd_quality: Quality::Bad,
            cmd_delay_cycles: 50,
            quality_window: 50,
            auto_command: true,
            faults: Vec::new(),
            record_trace: false,
        }
    }

    /// Checks the cycle (1–100 ms), the limits, the start inside them and a non-empty window.
    pub fn validate(&self) -> Result<(), KrcError> {
        let t = self.cycle.as_secs_f64();
        if !(MIN_SAMPLE_TIME..=MAX_SAMPLE_TIME).contains(&t) {
            return Err(KrcError::Config("cycle must be 1-100 ms".into()));
        }
        for j in 0..JOINTS {
            let (lo, hi, q, v) = (self.q_min[j], self.q_max[j], self.q_init[j], self.v_max[j]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi && (lo..=hi).contains(&q)) {
                return Err(KrcError::Config(format!(
                    "joint {j}: need finite q_min <= q_init <= q_max, q_min < q_max"
                )));
            }
            if !(v.is_finite() && v > 0.0) {
                return Err(KrcError::Config(format!("joint {j}: v_max must be > 0")));
            }
            if !(self.a_max[j].is_finite() && self.a_max[j] > 0.0) {
                return Err(KrcError::Config(format!("joint {j}: a_max must be > 0")));
            }
        }
        if self.quality_window == 0 {
            return Err(KrcError::Config("quality_window must be >= 1".into()));
        }
        Ok(())
    }

    fn fault(&self, kind: KrcFault, k: u64) -> bool {
        self.faults.iter().any(|f| f.covers(kind, k))
    }
}

/// Failure to start the simulator.
#[derive(Debug, Error)]
pub enum KrcError {
    /// The configuration is invalid.
    #[error("invalid KRC configuration: {0}")]
    Config(String),
    /// The socket could not be set up.
    #[error("socket: {0}")]
    Io(#[from] io::Error),
}

/// The KRC's rating of the link over the last `window` cycles (docs/fri.md, "The simulated KRC"):
/// - PERFECT: window full, ≤ 1 % misses, none in the last cycle, mean latency ≤ T/2, jitter
///   (mean absolute deviation of the latency) ≤ T/5;
/// - OK: ≤ 5 % misses, < 2 in a row, mean latency ≤ T;
/// - BAD: ≤ 20 % misses, < 5 in a row;
/// - UNACCEPTABLE otherwise.
#[derive(Debug, Clone)]
pub struct QualityEstimator {
    window: VecDeque<Option<f64>>,
    cap: usize,
    in_a_row: u32,
}

impl QualityEstimator {
    /// An empty estimate over `window` cycles (≥ 1).
    pub fn new(window: usize) -> Self {
        Self { window: VecDeque::with_capacity(window.max(1)), cap: window.max(1), in_a_row: 0 }
    }

    /// Adds one cycle: the answer's latency (s), or `None` for a miss.
    pub fn push(&mut self, latency: Option<f64>) {
        if self.window.len() == self.cap {
            self.window.pop_front();
        }
        self.window.push_back(latency);
        self.in_a_row = if latency.is_some() { 0 } else { self.in_a_row + 1 };
    }

    /// Answer rate, mean latency, jitter and miss rate over the window.
    pub fn statistics(&self) -> KrcStatistics {
        let n = self.window.len();
        let lat: Vec<f64> = self.window.iter().flatten().copied().collect();
        let answered = lat.len();
        let mean = if answered > 0 { lat.iter().sum::<f64>() / answered as f64 } else { 0.0 };
        let jitter = if answered > 0 {
            lat.iter().map(|l| (l - mean).abs()).sum::<f64>() / answered as f64
        } else {
            0.0
        };
        let rate = if n > 0 { answered as f64 / n as f64 } else { 0.0 };
        KrcStatistics {
            answer_rate: rate as f32,
            latency: mean as f32,
            jitter: jitter as f32,
            miss_rate: if n > 0 { 1.0 - rate as f32 } else { 0.0 },
            miss_counter: 0,
        }
    }

    /// The rating for cycle time `cycle` (s).
    pub fn quality(&self, cycle: f64) -> Quality {
        let n = self.window.len();
        if n == 0 {
            return Quality::Unacceptable;
        }
        let s = self.statistics();
        let miss = f64::from(s.miss_rate);
        let (lat, jit) = (f64::from(s.latency), f64::from(s.jitter));
        if n == self.cap
            && miss <= 0.01
            && self.in_a_row == 0
            && lat <= cycle / 2.0
            && jit <= cycle / 5.0
        {
            Quality::Perfect
        } else if miss <= 0.05 && self.in_a_row < 2 && lat <= cycle {
            Quality::Ok
        } else if miss <= 0.2 && self.in_a_row < 5 {
            Quality::Bad
        } else {
            Quality::Unacceptable
        }
    }
}

/// One simulated cycle, recorded when `record_trace` is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Cycle number.
    pub cycle: u64,
    /// Interface state sent in this cycle.
    pub state: InterfaceState,
    /// Quality sent in this cycle.
    pub quality: Quality,
    /// Whether the previous measurement was answered on time.
    pub answered: bool,
    /// Measured joint positions sent (rad).
    pub q: [f64; JOINTS],
    /// Set-point the robot moves to (rad).
    pub setpoint: [f64; JOINTS],
}

/// What the simulator saw.
#[derive(Debug, Clone, Default)]
pub struct KrcReport {
    /// Cycles simulated.
    pub cycles: u64,
    /// Measurement datagrams sent (duplicates and corrupted ones included).
    pub sent: u64,
    /// Measurements answered on time.
    pub answered: u64,
    /// Measurements with no answer on time (dropped and corrupted ones included).
    pub missed: u64,
    /// Answers that arrived after the deadline of their measurement (reflecting an older
    /// counter, or read after the deadline had passed).
    pub late_answers: u64,
    /// Second answers to the same measurement.
    pub duplicate_answers: u64,
    /// Answers that did not decode.
    pub malformed_answers: u64,
    /// Datagrams from an address other than the remote's.
    pub foreign_datagrams: u64,
    /// Answers in MON that were not the mirror (beyond f32 rounding).
    pub mirror_mismatches: u64,
    /// Commands outside the joint position limits (each dropped to MON).
    pub limit_violations: u64,
    /// Cycles in which a joint speed limit capped the robot's motion.
    pub speed_limited: u64,
    /// Joint-cycles in which the commands received in consecutive CMD cycles broke a bound
    /// of the stream (docs/controller.md, "The guard at the port"): a step beyond
    /// `v_max·T` or a second difference beyond `a_max·T²`, to `f32` resolution (10⁻⁶ rad).
    pub command_bound_violations: u64,
    /// Entries into CMD.
    pub cmd_entries: u64,
    /// Drops from CMD to MON.
    pub mon_drops: u64,
    /// Cycles in CMD.
    pub cmd_cycles: u64,
    /// Cycles in MON.
    pub mon_cycles: u64,
    /// Largest joint motion in any cycle spent in MON (rad) (must be 0).
    pub max_monitor_motion: f64,
    /// Robot joint positions at the end (rad).
    pub final_q: [f64; JOINTS],
    /// Interface state at the end.
    pub final_state: Option<InterfaceState>,
    /// Round trip: measurement sent → answer received.
    pub round_trip: LatencyHistogram,
    /// How late each cycle started after its deadline `start + k·T`: the simulator's own
    /// scheduling, the machine's floor for any periodic thread on it (what `cyclictest`
    /// measures).
    pub wake_late: LatencyHistogram,
    /// Cycles that started more than a tenth of the cycle late (each re-based the schedule).
    pub late_wakes: u64,
    /// Of those, the ones that started more than a whole cycle late: a remote on this machine
    /// held as long would have missed its answer.
    pub wakes_a_cycle_late: u64,
    /// Per-cycle trace (empty unless `record_trace`).
    pub trace: Vec<TraceRow>,
}

impl fmt::Display for KrcReport {
    /// `key: value` lines, stable for scripts.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let us = |d: Option<Duration>| d.map_or(0, |d| d.as_micros());
        let rt = &self.round_trip;
        writeln!(f, "cycles: {}", self.cycles)?;
        writeln!(f, "sent: {}", self.sent)?;
        writeln!(f, "answered: {}", self.answered)?;
        writeln!(f, "missed: {}", self.missed)?;
        writeln!(f, "late_answers: {}", self.late_answers)?;
        writeln!(f, "duplicate_answers: {}", self.duplicate_answers)?;
        writeln!(f, "malformed_answers: {}", self.malformed_answers)?;
        writeln!(f, "foreign_datagrams: {}", self.foreign_datagrams)?;
        writeln!(f, "mirror_mismatches: {}", self.mirror_mismatches)?;
        writeln!(f, "limit_violations: {}", self.limit_violations)?;
        writeln!(f, "speed_limited: {}", self.speed_limited)?;
        writeln!(f, "command_bound_violations: {}", self.command_bound_violations)?;
        writeln!(f, "cmd_entries: {}", self.cmd_entries)?;
        writeln!(f, "mon_drops: {}", self.mon_drops)?;
        writeln!(f, "cmd_cycles: {}", self.cmd_cycles)?;
        writeln!(f, "mon_cycles: {}", self.mon_cycles)?;
        writeln!(f, "max_monitor_motion_rad: {:e}", self.max_monitor_motion)?;
        writeln!(f, "final_q_rad: {:?}", self.final_q)?;
        writeln!(f, "round_trip_median_us: {}", us(rt.quantile(0.5)))?;
        writeln!(f, "round_trip_p99_us: {}", us(rt.quantile(0.99)))?;
        writeln!(f, "round_trip_max_us: {}", rt.max().as_micros())?;
        let w = &self.wake_late;
        writeln!(f, "late_wakes: {}", self.late_wakes)?;
        writeln!(f, "wakes_a_cycle_late: {}", self.wakes_a_cycle_late)?;
        writeln!(f, "wake_late_median_us: {}", us(w.quantile(0.5)))?;
        writeln!(f, "wake_late_p99_us: {}", us(w.quantile(0.99)))?;
        write!(f, "wake_late_max_us: {}", w.max().as_micros())
    }
}

/// The measurement awaiting its answer.
#[derive(Debug, Clone, Copy)]
struct Pending {
    seq: u16,
    sent_at: Instant,
    answer: Option<(Duration, [f64; JOINTS])>,
}

/// The simulated KRC on a UDP socket.
#[derive(Debug)]
pub struct KrcSim {
    socket: UdpSocket,
    remote: SocketAddr,
    cfg: KrcConfig,
    state: InterfaceState,
    quality: QualityEstimator,
    good_streak: u32,
    seq: u16,
    reflected: u16,
    pending: Option<Pending>,
    held: Option<[u8; MSR_SIZE]>,
    q: [f64; JOINTS],
    setpoint: [f64; JOINTS],
    last_step: [f64; JOINTS],
    /// The commands received in the last two consecutive CMD cycles (newest first).
    stream: [Option<[f64; JOINTS]>; 2],
    misses_in_a_row: u32,
    error_bits: u16,
    report: KrcReport,
}

impl KrcSim {
    /// Binds `bind` (port 0: any free port) and sends measurements to `remote`.
    pub fn bind(bind: SocketAddr, remote: SocketAddr, cfg: KrcConfig) -> Result<Self, KrcError> {
        cfg.validate()?;
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        tandem_rt::enable_arrival_stamps(&socket)?;
        Ok(Self {
            socket,
            remote,
            state: InterfaceState::Monitor,
            quality: QualityEstimator::new(cfg.quality_window),
            good_streak: 0,
            seq: 0,
            reflected: 0,
            pending: None,
            held: None,
            q: cfg.q_init,
            setpoint: cfg.q_init,
            last_step: [0.0; JOINTS],
            stream: [None, None],
            misses_in_a_row: 0,
            error_bits: 0,
            report: KrcReport::default(),
            cfg,
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Runs until `cfg.cycles` cycles are done or `stop` is set; `progress` sees the report
    /// about once a second.
    pub fn run(
        mut self,
        stop: &AtomicBool,
        mut progress: impl FnMut(&KrcReport),
    ) -> io::Result<KrcReport> {
        tandem_rt::precise_timers();
        let t = self.cfg.cycle;
        let mut deadline = Instant::now();
        let every = (1.0 / t.as_secs_f64()).round().max(1.0) as u64;
        let mut k = 0u64;
        while self.cfg.cycles.is_none_or(|n| k < n) && !stop.load(Ordering::Relaxed) {
            self.receive_until(deadline)?;
            let late = deadline.elapsed();
            self.report.wake_late.record(late);
            if late > t / 10 {
                self.report.late_wakes += 1;
                self.report.wakes_a_cycle_late += u64::from(late > t);
                deadline = Instant::now();
            }
            self.cycle(k)?;
            deadline += t;
            k += 1;
            if k.is_multiple_of(every) {
                progress(&self.report);
            }
        }
        // The last measurement gets its cycle to be answered.
        self.receive_until(deadline)?;
        self.judge_answer();
        self.report.final_q = self.q;
        self.report.final_state = Some(self.state);
        Ok(self.report)
    }

    /// Waits for the deadline, taking in every datagram as it arrives: the thread blocks on
    /// the socket with a high-resolution timeout ([`tandem_rt::wait_readable`]) until a datagram comes or the
    /// deadline passes, so an answer is seen within microseconds and the cycle starts on time.
    fn receive_until(&mut self, deadline: Instant) -> io::Result<()> {
        let mut buf = [0u8; 2048];
        loop {
            loop {
                match tandem_rt::recv_stamped(&self.socket, &mut buf) {
                    Ok(r) => self.on_datagram(&buf[..r.len], r.from, r.arrived, deadline),
                    Err(e) if is_transient(&e) => break,
                    Err(e) => return Err(e),
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            tandem_rt::wait_readable(&self.socket, deadline - now)?;
        }
    }

    /// One datagram that arrived at `at`, read while waiting for `deadline`.
    fn on_datagram(&mut self, b: &[u8], from: SocketAddr, at: Instant, deadline: Instant) {
        if from != self.remote {
            self.report.foreign_datagrams += 1;
            return;
        }
        let Ok(cmd) = CommandPacket::decode(b) else {
            self.report.malformed_answers += 1;
            return;
        };
        self.reflected = cmd.header.send_seq;
        match &mut self.pending {
            Some(p) if p.seq == cmd.header.reflected_seq && at <= deadline => {
                if p.answer.is_some() {
                    self.report.duplicate_answers += 1;
                } else {
                    let rt = at.saturating_duration_since(p.sent_at);
                    p.answer = Some((rt, cmd.jnt_pos.map(f64::from)));
                    self.report.round_trip.record(rt);
                }
            }
            _ => self.report.late_answers += 1,
        }
    }

    /// Step 1: the answer to the previous measurement, into the quality estimate.
    fn judge_answer(&mut self) -> Option<[f64; JOINTS]> {
        let p = self.pending.take()?;
        match p.answer {
            Some((rt, cmd)) => {
                self.report.answered += 1;
                self.quality.push(Some(rt.as_secs_f64()));
                self.misses_in_a_row = 0;
                Some(cmd)
            }
            None => {
                self.report.missed += 1;
                self.quality.push(None);
                self.misses_in_a_row += 1;
                None
            }
        }
    }

    /// Counts the bounds `c` breaks against the commands of the cycles before (consecutive
    /// answered CMD cycles only).
    fn check_stream(&mut self, c: &[f64; JOINTS], dt: f64) {
        const F32: f64 = 1e-6;
        if let Some(prev) = self.stream[0] {
            for j in 0..JOINTS {
                let step = c[j] - prev[j];
                let mut bad = step.abs() > self.cfg.v_max[j] * dt + F32;
                if let Some(before) = self.stream[1] {
                    let second = step - (prev[j] - before[j]);
                    bad |= second.abs() > self.cfg.a_max[j] * dt * dt + F32;
                }
                self.report.command_bound_violations += u64::from(bad);
            }
        }
        self.stream = [Some(*c), self.stream[0]];
    }

    fn stop_robot(&mut self) {
        self.setpoint = self.q;
        self.last_step = [0.0; JOINTS];
    }

    fn cycle(&mut self, k: u64) -> io::Result<()> {
        let dt = self.cfg.cycle.as_secs_f64();
        let cmd = self.judge_answer();
        let answered = cmd.is_some();
        let robot = RobotStatus {
            power: RobotStatus::ALL_DRIVES,
            error: self.error_bits,
            ..RobotStatus::default()
        };
        let quality = if self.cfg.fault(KrcFault::QualityDrop, k) {
            Quality::Unacceptable
        } else {
            self.quality.quality(dt)
        };

        // Step 2: the state machine (on the error bits the robot reported last cycle).
        let mut violated = false;
        match self.state {
            InterfaceState::Command => {
                if let Some(c) = cmd {
                    violated = (0..JOINTS)
                        .any(|j| !(self.cfg.q_min[j]..=self.cfg.q_max[j]).contains(&c[j]));
                    self.report.limit_violations += u64::from(violated);
                }
                if quality < self.cfg.min_cmd_quality || !robot.ready() || violated {
                    self.state = InterfaceState::Monitor;
                    self.report.mon_drops += 1;
                    self.stop_robot();
                }
            }
            _ => {
                if let Some(c) = cmd {
                    let tol = 1e-5;
                    if (0..JOINTS).any(|j| (c[j] - self.setpoint[j]).abs() > tol) {
                        self.report.mirror_mismatches += 1;
                    }
                }
                let good =
                    self.cfg.auto_command && quality >= self.cfg.enter_cmd_quality && robot.ready();
                self.good_streak = if good { self.good_streak + 1 } else { 0 };
                if self.good_streak >= self.cfg.cmd_delay_cycles {
                    self.state = InterfaceState::Command;
                    self.report.cmd_entries += 1;
                    self.good_streak = 0;
                    self.stop_robot();
                }
            }
        }

        // A drive error appears: the robot stops at once; the state follows next cycle.
        self.error_bits = if self.cfg.fault(KrcFault::DriveError, k) { 0x1 } else { 0 };
        let commanding = self.state == InterfaceState::Command && self.error_bits == 0;
        if self.error_bits != 0 {
            self.stop_robot();
        }

        // Step 3: the set-point (CMD only), then the robot moves towards it at no more than its
        // speed limits, in every state: in MON it stands still only because the set-point is
        // held where the robot stopped.
        let q_before = self.q;
        if commanding {
            match cmd {
                Some(c) => {
                    self.check_stream(&c, dt);
                    self.last_step = std::array::from_fn(|j| c[j] - self.setpoint[j]);
                    self.setpoint = c;
                }
                None if self.misses_in_a_row == 1 => {
                    self.stream = [None, None];
                    for j in 0..JOINTS {
                        self.setpoint[j] = (self.setpoint[j] + self.last_step[j])
                            .clamp(self.cfg.q_min[j], self.cfg.q_max[j]);
                    }
                }
                None => {
                    self.stream = [None, None];
                    self.last_step = [0.0; JOINTS];
                }
            }
            self.report.cmd_cycles += 1;
        } else {
            self.stream = [None, None];
            self.report.mon_cycles += 1;
        }
        let mut limited = false;
        for j in 0..JOINTS {
            let step = self.cfg.v_max[j] * dt;
            let d = self.setpoint[j] - self.q[j];
            limited |= d.abs() > step + 1e-6; // beyond f32 rounding of the command
            self.q[j] += d.clamp(-step, step);
        }
        self.report.speed_limited += u64::from(limited);
        if !commanding {
            let moved = (0..JOINTS).map(|j| (self.q[j] - q_before[j]).abs()).fold(0.0, f64::max);
            self.report.max_monitor_motion = self.report.max_monitor_motion.max(moved);
        }

        // Step 4: the measurement packet.
        let krl_pos = self.cfg.q_init;
        let stats =
            KrcStatistics { miss_counter: self.report.missed as u32, ..self.quality.statistics() };
        let p = MeasurementPacket {
            header: Header { send_seq: self.seq, reflected_seq: self.reflected },
            timestamp: (k as f64 * dt) as f32,
            state: self.state,
            quality,
            msr_sample_time: dt as f32,
            cmd_sample_time: dt as f32,
            stats,
            robot: RobotStatus { error: self.error_bits, ..robot },
            msr_jnt_pos: self.q.map(|x| x as f32),
            cmd_jnt_pos: krl_pos.map(|x| x as f32),
            cmd_jnt_pos_offset: std::array::from_fn(|j| (self.setpoint[j] - krl_pos[j]) as f32),
            ..MeasurementPacket::default()
        };
        if self.cfg.record_trace {
            self.report.trace.push(TraceRow {
                cycle: k,
                state: self.state,
                quality,
                answered,
                q: self.q,
                setpoint: self.setpoint,
            });
        }
        self.send_measurement(k, &p)?;
        self.seq = self.seq.wrapping_add(1);
        self.report.cycles += 1;
        Ok(())
    }

    fn send_measurement(&mut self, k: u64, p: &MeasurementPacket) -> io::Result<()> {
        let mut buf = [0u8; MSR_SIZE];
        p.encode(&mut buf);
        self.pending =
            Some(Pending { seq: p.header.send_seq, sent_at: Instant::now(), answer: None });
        let late = self.held.take();
        let fault = |kind| self.cfg.fault(kind, k);
        let duplicate = fault(KrcFault::Duplicate);
        if fault(KrcFault::Drop) {
            // lost on the wire
        } else if fault(KrcFault::Delay) {
            self.held = Some(buf);
        } else if fault(KrcFault::Corrupt) {
            match k % 4 {
                0 => self.send(&buf[..MSR_SIZE - 1])?,
                1 => {
                    buf[6] ^= 0xff;
                    self.send(&buf)?;
                }
                2 => {
                    buf[216..220].copy_from_slice(&f32::NAN.to_le_bytes());
                    self.send(&buf)?;
                }
                _ => {
                    buf[4] ^= 0x01;
                    self.send(&buf)?;
                }
            }
        } else {
            self.send(&buf)?;
            if duplicate {
                self.send(&buf)?;
            }
        }
        if let Some(b) = late {
            self.send(&b)?;
        }
        Ok(())
    }

    fn send(&mut self, b: &[u8]) -> io::Result<()> {
        match self.socket.send_to(b, self.remote) {
            Ok(_) => {
                self.report.sent += 1;
                Ok(())
            }
            // No remote listening yet: the packet is lost like on a real wire.
            Err(e) if is_transient(&e) => Ok(()),
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_windows_parse_and_print() {
        let f: FaultWindow = "drop@200+10".parse().unwrap();
        assert_eq!(f, FaultWindow { kind: KrcFault::Drop, start: 200, len: 10 });
        assert_eq!(f.to_string(), "drop@200+10");
        let f: FaultWindow = "quality-drop@7".parse().unwrap();
        assert_eq!(f, FaultWindow { kind: KrcFault::QualityDrop, start: 7, len: 1 });
        for (name, kind) in KrcFault::NAMES {
            let w: FaultWindow = format!("{name}@1+2").parse().unwrap();
            assert_eq!(w.kind, kind);
        }
        for bad in ["", "drop", "drop@", "drop@x", "drop@1+0", "drop@1+", "spill@3", "drop@-1"] {
            assert!(bad.parse::<FaultWindow>().is_err(), "{bad}");
        }
        assert!(f.covers(KrcFault::QualityDrop, 7));
        assert!(!f.covers(KrcFault::QualityDrop, 8));
        assert!(!f.covers(KrcFault::Drop, 7));
    }

    /// The rating's thresholds, case by case (T = 5 ms, window 100).
    #[test]
    fn quality_follows_misses_latency_and_jitter() {
        let t = 0.005;
        let mut q = QualityEstimator::new(100);
        assert_eq!(q.quality(t), Quality::Unacceptable);
        for _ in 0..99 {
            q.push(Some(0.0002));
        }
        assert_eq!(q.quality(t), Quality::Ok, "window not yet full");
        q.push(Some(0.0002));
        assert_eq!(q.quality(t), Quality::Perfect);
        q.push(None);
        assert_eq!(q.quality(t), Quality::Ok, "a miss in the last cycle");
        q.push(Some(0.0002));
        assert_eq!(q.quality(t), Quality::Perfect, "1 % misses");
        q.push(None);
        q.push(None);
        assert_eq!(q.quality(t), Quality::Bad, "two in a row");
        for _ in 0..3 {
            q.push(None);
        }
        assert_eq!(q.quality(t), Quality::Unacceptable, "five in a row");
        let s = q.statistics();
        // 106 cycles pushed, the window keeps the last 100: 6 misses.
        assert!((s.miss_rate - 0.06).abs() < 1e-6 && (s.answer_rate - 0.94).abs() < 1e-6);

        let mut q = QualityEstimator::new(10);
        for _ in 0..10 {
            q.push(Some(0.004)); // latency above T/2
        }
        assert_eq!(q.quality(t), Quality::Ok);
        for i in 0..10 {
            q.push(Some(if i % 2 == 0 { 0.0 } else { 0.0045 })); // jitter 2.25 ms > T/5
        }
        assert_eq!(q.quality(t), Quality::Ok);
        assert!((q.statistics().jitter - 0.00225).abs() < 1e-7);
    }

    #[test]
    fn invalid_configurations_are_rejected() {
        let ok = KrcConfig::lwr4(Duration::from_millis(5));
        assert!(ok.validate().is_ok());
        let bad = [
            KrcConfig { cycle: Duration::from_micros(500), ..ok.clone() },
            KrcConfig { cycle: Duration::from_millis(101), ..ok.clone() },
            KrcConfig { q_init: [3.0; JOINTS], ..ok.clone() },
            KrcConfig { v_max: [0.0; JOINTS], ..ok.clone() },
            KrcConfig { q_max: [f64::NAN; JOINTS], ..ok.clone() },
            KrcConfig { quality_window: 0, ..ok.clone() },
        ];
        for c in bad {
            assert!(matches!(c.validate(), Err(KrcError::Config(_))), "{c:?}");
        }
    }

    /// An answer counts by when it arrived at the socket: one that arrived before the deadline
    /// is on time even if the simulator reads it later (its own lateness), one that arrived
    /// after it is late; a second answer to the same measurement is a duplicate.
    #[test]
    fn an_answer_is_judged_by_its_arrival_not_by_when_it_is_read() {
        let remote: SocketAddr = "127.0.0.1:9".parse().unwrap();
        let cfg = KrcConfig::lwr4(Duration::from_millis(1));
        let mut krc = KrcSim::bind("127.0.0.1:0".parse().unwrap(), remote, cfg).unwrap();
        let sent = Instant::now();
        let deadline = sent + Duration::from_millis(1);
        let mut b = [0u8; crate::packet::CMD_SIZE];
        let answer = CommandPacket {
            header: Header { send_seq: 1, reflected_seq: 5 },
            ..CommandPacket::default()
        };
        answer.encode(&mut b);
        let us = Duration::from_micros(1);
        krc.pending = Some(Pending { seq: 5, sent_at: sent, answer: None });
        krc.on_datagram(&b, remote, deadline + us, deadline);
        assert_eq!(krc.report.late_answers, 1);
        assert!(krc.pending.unwrap().answer.is_none());
        krc.on_datagram(&b, remote, deadline - us, deadline);
        assert_eq!(krc.pending.unwrap().answer.map(|(rt, _)| rt), Some(deadline - us - sent));
        krc.on_datagram(&b, remote, deadline - us, deadline);
        assert_eq!((krc.report.duplicate_answers, krc.report.late_answers), (1, 1));
        krc.on_datagram(&b, "127.0.0.1:10".parse().unwrap(), deadline - us, deadline);
        assert_eq!(krc.report.foreign_datagrams, 1);
    }
}
