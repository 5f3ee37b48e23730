//! The remote side of FRI ("the link"): one measurement packet in, one command packet out,
//! within the cycle, with the link's safety rules (issue 9; docs/fri.md, "The link").
//!
//! State machine, per accepted measurement:
//! - **Monitor** — the KRC is not in CMD, or a drive is unpowered or in error: answer the mirror
//!   `commanded joint positions + FRI offset` (no motion).
//! - **Resync** — the first cycle in which commanding is allowed (after Monitor, at start, or after
//!   a measurement timeout): answer the mirror again and tell the source to re-sync to the measured
//!   state; its output is not used in this cycle. When the KRC still holds the link's last
//!   command (it stayed in CMD through a measurement timeout), the answer is the guard's braking
//!   command from it instead, so that the stream on the wire has no velocity step.
//! - **Command** — the source's command through the command guard ([`tandem_sns::guard`],
//!   docs/controller.md "The guard at the port", (G1)–(G4)), with `Δt` the packet's command sample time: within the joint
//!   position bounds, within `v_max·Δt` of the previous *command*, its second difference within
//!   `a_max·Δt²`, and able to stop inside the bounds; otherwise — and for a missed cycle (`None`,
//!   or a non-finite command) — every joint brakes from the previous command at `a_max`, to rest,
//!   never extrapolated and never a velocity step. The guard re-starts at the mirror (at rest)
//!   in every Monitor and Resync cycle. On the wire the command is rounded to `f32` (inside the
//!   position bounds), so the bounds hold to `f32` resolution (≤ 2.4·10⁻⁷ rad).

use std::time::{Duration, Instant};

use thiserror::Error;

use tandem_sns::{CommandGuard, JointBounds, Verdict};

use crate::packet::{
    CMD_SIZE, CommandPacket, Header, InterfaceState, JOINTS, KrcStatistics, MeasurementPacket,
    PacketError, Quality, RobotStatus, flags,
};
use crate::stats::{Ewma, LatencyHistogram};

/// Joint-space bounds and timeouts of the link. Defaults: the LWR4's (`docs/equations.md`, "Robot:
/// KUKA LWR4").
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// Lower joint position bounds (rad).
    pub q_min: [f64; JOINTS],
    /// Upper joint position bounds (rad).
    pub q_max: [f64; JOINTS],
    /// Joint speed bounds (rad/s): a command never lies further than `v_max·Δt` from the
    /// previous command.
    pub v_max: [f64; JOINTS],
    /// Joint acceleration bounds (rad/s²): the second difference of the commands stays within
    /// `a_max·Δt²`.
    pub a_max: [f64; JOINTS],
    /// Measurement timeout, in cycles of the last packet's cycle time: after this long without
    /// a valid measurement the source is told the state is stale.
    pub stale_cycles: u32,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self::lwr4()
    }
}

impl LinkConfig {
    /// The LWR4 position, velocity and acceleration limits (docs/robot-description.md),
    /// timeout 3 cycles.
    pub fn lwr4() -> Self {
        let q = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0f64].map(f64::to_radians);
        Self {
            q_min: q.map(|x| -x),
            q_max: q,
            v_max: [110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0f64].map(f64::to_radians),
            a_max: [300.0f64.to_radians(); JOINTS],
            stale_cycles: 3,
        }
    }

    /// The bounds of a 7-joint robot, joint by joint (e.g. a controller's
    /// `joint_limits()`), timeout `stale_cycles`; checked ([`LinkConfig::validate`]).
    pub fn from_limits(limits: &[JointBounds], stale_cycles: u32) -> Result<Self, ConfigError> {
        if limits.len() != JOINTS {
            return Err(ConfigError::Joints { got: limits.len() });
        }
        let config = Self {
            q_min: std::array::from_fn(|j| limits[j].q_min),
            q_max: std::array::from_fn(|j| limits[j].q_max),
            v_max: std::array::from_fn(|j| limits[j].v_max),
            a_max: std::array::from_fn(|j| limits[j].a_max),
            stale_cycles,
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks every bound: finite, `q_min < q_max`, `v_max > 0`, `a_max > 0`,
    /// `stale_cycles ≥ 1`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for j in 0..JOINTS {
            let (lo, hi, v, a) = (self.q_min[j], self.q_max[j], self.v_max[j], self.a_max[j]);
            if !(lo.is_finite() && hi.is_finite()) || lo >= hi {
                return Err(ConfigError::PositionBounds { joint: j });
            }
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::VelocityBound { joint: j });
            }
            if !(a.is_finite() && a > 0.0) {
                return Err(ConfigError::AccelerationBound { joint: j });
            }
        }
        if self.stale_cycles == 0 {
            return Err(ConfigError::StaleCycles);
        }
        Ok(())
    }
}

/// An invalid [`LinkConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ConfigError {
    /// Position bounds of a joint are not finite or empty.
    #[error("joint {joint}: position bounds must be finite with q_min < q_max")]
    PositionBounds {
        /// Joint index (0-based).
        joint: usize,
    },
    /// Velocity bound of a joint is not finite and positive.
    #[error("joint {joint}: velocity bound must be finite and positive")]
    VelocityBound {
        /// Joint index (0-based).
        joint: usize,
    },
    /// Acceleration bound of a joint is not finite and positive.
    #[error("joint {joint}: acceleration bound must be finite and positive")]
    AccelerationBound {
        /// Joint index (0-based).
        joint: usize,
    },
    /// The measurement timeout is zero cycles.
    #[error("stale_cycles must be at least 1")]
    StaleCycles,
    /// The robot does not have the 7 joints FRI drives.
    #[error("FRI drives 7 joints; the robot has {got}")]
    Joints {
        /// The robot's joints.
        got: usize,
    },
}

/// Where the link's state machine is (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinkPhase {
    /// No measurement accepted yet, or none since the measurement timeout.
    #[default]
    Waiting,
    /// Mirroring the KRC.
    Monitor,
    /// First commanding cycle: mirroring, the source re-syncs to the measured state.
    Resync,
    /// Sending the source's (safe) commands.
    Command,
}

/// What the command source sees of each accepted measurement, SI units, `f64`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredState {
    /// The KRC's sequence counter of this packet.
    pub seq: u16,
    /// Packets lost (sequence gap) just before this one.
    pub lost_before: u16,
    /// KRC time stamp (s).
    pub krc_time: f64,
    /// Cycle time taken from the packet (desired command sample time) (s).
    pub cycle: f64,
    /// The KRC's interface state.
    pub interface: InterfaceState,
    /// The KRC's quality rating.
    pub quality: Quality,
    /// Power and drive error words.
    pub robot: RobotStatus,
    /// The link's phase for this cycle; the source's output is used only in `Command`. In
    /// `Resync` the source must reset its state to `q`.
    pub phase: LinkPhase,
    /// Measured joint positions (rad).
    pub q: [f64; JOINTS],
    /// The KRC's current joint command (commanded + FRI offset) (rad).
    pub q_krc: [f64; JOINTS],
    /// Measured joint torques (Nm).
    pub tau: [f64; JOINTS],
    /// Estimated external joint torques (Nm).
    pub tau_ext: [f64; JOINTS],
    /// The command the link sent last, after its guard (rad), and that command's velocity
    /// (rad/s): where a source continues from when [`MeasuredState::last_braked`].
    pub q_sent: [f64; JOINTS],
    /// Velocity of the last command sent (rad/s).
    pub qd_sent: [f64; JOINTS],
    /// Whether the guard replaced the source's last command by braking (or the source missed
    /// it): the source must continue from `q_sent`, `qd_sent`, not from its own last output.
    pub last_braked: bool,
}

/// The controller's side of the link, called once per accepted measurement within the cycle.
pub trait JointCommandSource {
    /// Returns the joint position command (rad) for this cycle, or `None` for a missed cycle
    /// (the link's guard then brakes from the last command). Called in every phase so the source can track
    /// the robot; its output is used only when `m.phase == LinkPhase::Command`.
    fn on_measurement(&mut self, m: &MeasuredState) -> Option<[f64; JOINTS]>;

    /// Called once when no valid measurement arrived for the link's timeout: the robot state
    /// is stale and the source must stop its plan. The link re-syncs before commanding again.
    fn on_stale(&mut self, age: Duration) {
        let _ = age;
    }

    /// Called by the runner once the answer to a measurement has been sent: work that need not
    /// delay the answer (bookkeeping, recording) goes here, before the next measurement.
    fn after_answer(&mut self) {}
}

/// Why a datagram got no answer.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Dropped {
    /// Not a valid measurement packet.
    #[error("malformed: {0}")]
    Malformed(#[from] PacketError),
    /// Same sequence counter as the last accepted packet.
    #[error("duplicate of packet {0}")]
    Duplicate(u16),
    /// Older than the last accepted packet (u16 wrap-aware).
    #[error("packet {got} is older than {last}")]
    OutOfOrder {
        /// Its counter.
        got: u16,
        /// The last accepted counter.
        last: u16,
    },
}

/// Counters and timing of the link, cheap to copy for live display.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkStats {
    /// Datagrams handed to the link.
    pub received: u64,
    /// Measurements accepted (valid, in order).
    pub accepted: u64,
    /// Answers produced (one per accepted measurement).
    pub answered: u64,
    /// Datagrams rejected by the decoder.
    pub malformed: u64,
    /// The decoder's last complaint.
    pub last_error: Option<PacketError>,
    /// Duplicates dropped.
    pub duplicates: u64,
    /// Late (out-of-order) packets dropped.
    pub out_of_order: u64,
    /// Packets never seen (sequence gaps).
    pub lost: u64,
    /// Cycles in Monitor.
    pub monitor_cycles: u64,
    /// Re-sync cycles.
    pub resyncs: u64,
    /// Cycles in Command.
    pub command_cycles: u64,
    /// Command cycles in which the source returned `None` (held).
    pub source_misses: u64,
    /// Command cycles in which the source returned a non-finite value (held).
    pub invalid_commands: u64,
    /// Command cycles in which the command guard replaced the command by braking.
    pub guard_interventions: u64,
    /// Measurement timeouts reported to the source.
    pub stale_events: u64,
    /// Sends that failed (runner).
    pub send_errors: u64,
    /// Current phase.
    pub phase: LinkPhase,
    /// Cycle time of the last packet (s).
    pub cycle_s: f64,
    /// Last measurement-in to command-out latency (s) (runner).
    pub latency_last_s: f64,
    /// Largest such latency (s).
    pub latency_max_s: f64,
    /// Answers that left more than one cycle after their measurement arrived (runner).
    pub overruns: u64,
    /// Running mean of the latency (s).
    pub latency_mean_s: f64,
    /// Running mean absolute deviation of the packet inter-arrival time from the cycle (s).
    pub jitter_s: f64,
    /// Largest deviation of an inter-arrival time from the cycle (s).
    pub jitter_max_s: f64,
    /// Last interface state reported by the KRC.
    pub krc_state: Option<InterfaceState>,
    /// Last quality reported by the KRC.
    pub krc_quality: Option<Quality>,
    /// Last statistics reported by the KRC.
    pub krc_stats: KrcStatistics,
}

impl LinkStats {
    /// The figures of a live report as named values (ROS 2 diagnostics, the operator
    /// interface): phase, the KRC's state, quality, answer rate and miss counter, the cycle,
    /// the counters and the timing (µs).
    pub fn key_values(&self) -> Vec<(String, String)> {
        let us = |x: f64| format!("{:.1}", x * 1e6);
        let opt = |x: Option<String>| x.unwrap_or_else(|| "-".to_owned());
        [
            ("phase", format!("{:?}", self.phase)),
            ("krc_state", opt(self.krc_state.map(|x| format!("{x:?}")))),
            ("krc_quality", opt(self.krc_quality.map(|x| format!("{x:?}")))),
            ("krc_answer_rate", format!("{:.4}", self.krc_stats.answer_rate)),
            ("krc_miss_counter", self.krc_stats.miss_counter.to_string()),
            ("cycle_ms", format!("{:.3}", self.cycle_s * 1e3)),
            ("accepted", self.accepted.to_string()),
            ("answered", self.answered.to_string()),
            ("lost", self.lost.to_string()),
            ("malformed", self.malformed.to_string()),
            ("out_of_order", self.out_of_order.to_string()),
            ("late_answers", self.overruns.to_string()),
            ("held_cycles", (self.source_misses + self.invalid_commands).to_string()),
            ("guard_interventions", self.guard_interventions.to_string()),
            ("stale_events", self.stale_events.to_string()),
            ("latency_last_us", us(self.latency_last_s)),
            ("latency_mean_us", us(self.latency_mean_s)),
            ("latency_max_us", us(self.latency_max_s)),
            ("jitter_us", us(self.jitter_s)),
            ("jitter_max_us", us(self.jitter_max_s)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect()
    }

    /// Whether the link needs attention compared with `earlier` (the previous report): no
    /// measurement yet or since a timeout, the KRC rating it below good, or answers lost,
    /// late or held since then.
    pub fn degraded_since(&self, earlier: &LinkStats) -> bool {
        self.phase == LinkPhase::Waiting
            || matches!(self.krc_quality, Some(Quality::Unacceptable | Quality::Bad))
            || self.lost > earlier.lost
            || self.overruns > earlier.overruns
            || self.source_misses + self.invalid_commands
                > earlier.source_misses + earlier.invalid_commands
            || self.guard_interventions > earlier.guard_interventions
    }

    /// One line for a live display: phase, the KRC's state and quality (and its own view of
    /// the link: answer rate, miss counter), in→out latency, arrival jitter, and what went
    /// wrong so far.
    pub fn status_line(&self) -> String {
        let krc = match (self.krc_state, self.krc_quality) {
            (Some(s), Some(q)) => format!("KRC {s:?}/{q:?}"),
            _ => "KRC -".to_owned(),
        };
        format!(
            "link {:?} | {krc} answered {:.1} % misses {} | in→out {:.0} µs (mean {:.0}, max {:.0}) | jitter {:.0} µs (max {:.0}) | lost {} late {} malformed {} held {} stale {}",
            self.phase,
            self.krc_stats.answer_rate * 100.0,
            self.krc_stats.miss_counter,
            self.latency_last_s * 1e6,
            self.latency_mean_s * 1e6,
            self.latency_max_s * 1e6,
            self.jitter_s * 1e6,
            self.jitter_max_s * 1e6,
            self.lost,
            self.overruns,
            self.malformed,
            self.source_misses + self.invalid_commands,
            self.stale_events,
        )
    }
}

/// The link: owns its answer buffer and statistics; never allocates after [`Link::new`].
#[derive(Debug, Clone)]
pub struct Link {
    config: LinkConfig,
    phase: LinkPhase,
    last_seq: Option<u16>,
    own_seq: u16,
    last_cmd: [f64; JOINTS],
    guard: CommandGuard,
    last_braked: bool,
    stale: bool,
    last_valid_at: Option<Instant>,
    stats: LinkStats,
    latency: LatencyHistogram,
    latency_ewma: Ewma,
    arrival_ewma: Ewma,
    packet: CommandPacket,
    answer: [u8; CMD_SIZE],
}

impl Link {
    /// A link with validated bounds.
    pub fn new(config: LinkConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let limits: [JointBounds; JOINTS] = std::array::from_fn(|j| JointBounds {
            q_min: config.q_min[j],
            q_max: config.q_max[j],
            v_max: config.v_max[j],
            a_max: config.a_max[j],
        });
        // Validated limits and a positive period: the guard accepts them.
        let guard = CommandGuard::new(&limits, 0.005).expect("validated limits");
        Ok(Self {
            guard,
            last_braked: false,
            config,
            phase: LinkPhase::Waiting,
            last_seq: None,
            own_seq: 0,
            last_cmd: [0.0; JOINTS],
            stale: false,
            last_valid_at: None,
            stats: LinkStats::default(),
            latency: LatencyHistogram::new(),
            latency_ewma: Ewma::default(),
            arrival_ewma: Ewma::default(),
            packet: CommandPacket { flags: flags::JOINT_POSITION, ..CommandPacket::default() },
            answer: [0; CMD_SIZE],
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    /// Counters and timing so far.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Histogram of the measurement-in to command-out latency recorded by the runner.
    pub fn latency(&self) -> &LatencyHistogram {
        &self.latency
    }

    /// The last joint command sent (rad).
    pub fn last_command(&self) -> &[f64; JOINTS] {
        &self.last_cmd
    }

    /// Handles one received datagram at time `now`: validates it, runs the state machine and
    /// the source, and returns the encoded answer (376 bytes) to send back, or why the datagram
    /// is dropped unanswered.
    pub fn handle<S: JointCommandSource + ?Sized>(
        &mut self,
        datagram: &[u8],
        now: Instant,
        source: &mut S,
    ) -> Result<&[u8; CMD_SIZE], Dropped> {
        self.stats.received += 1;
        let p = match MeasurementPacket::decode(datagram) {
            Ok(p) => p,
            Err(e) => {
                self.stats.malformed += 1;
                self.stats.last_error = Some(e);
                return Err(e.into());
            }
        };
        let seq = p.header.send_seq;
        let mut lost_before = 0;
        if let Some(last) = self.last_seq {
            let d = seq.wrapping_sub(last) as i16;
            if d == 0 {
                self.stats.duplicates += 1;
                return Err(Dropped::Duplicate(seq));
            }
            if d < 0 {
                self.stats.out_of_order += 1;
                return Err(Dropped::OutOfOrder { got: seq, last });
            }
            lost_before = (d - 1) as u16;
            self.stats.lost += u64::from(lost_before);
        }
        self.last_seq = Some(seq);
        self.stats.accepted += 1;

        let cycle = cycle_time(p.cmd_sample_time);
        if let (Some(prev), false) = (self.last_valid_at, self.stale) {
            // Inter-arrival deviation, per cycle elapsed (a gap of n packets spans n+1 cycles);
            // the silence before a measurement timeout is not jitter.
            let interval = now.saturating_duration_since(prev).as_secs_f64();
            let dev = (interval - cycle * f64::from(lost_before + 1)).abs();
            self.arrival_ewma.add(dev);
            self.stats.jitter_s = self.arrival_ewma.mean;
            self.stats.jitter_max_s = self.stats.jitter_max_s.max(dev);
        }
        self.last_valid_at = Some(now);

        self.stale = false;
        let allowed = p.state == InterfaceState::Command && p.robot.ready();
        self.phase = match (allowed, self.phase) {
            (false, _) => LinkPhase::Monitor,
            (true, LinkPhase::Resync | LinkPhase::Command) => LinkPhase::Command,
            (true, LinkPhase::Waiting | LinkPhase::Monitor) => LinkPhase::Resync,
        };

        let m = MeasuredState {
            seq,
            lost_before,
            krc_time: f64::from(p.timestamp),
            cycle,
            interface: p.state,
            quality: p.quality,
            robot: p.robot,
            phase: self.phase,
            q: p.msr_jnt_pos.map(f64::from),
            q_krc: p.mirror(),
            tau: p.msr_jnt_trq.map(f64::from),
            tau_ext: p.est_ext_jnt_trq.map(f64::from),
            q_sent: self.last_cmd,
            qd_sent: {
                let mut v = [0.0; JOINTS];
                self.guard.velocity(&mut v);
                v
            },
            last_braked: self.last_braked,
        };
        let wanted = source.on_measurement(&m);

        match self.phase {
            LinkPhase::Command => {
                let c = match wanted {
                    Some(c) if c.iter().all(|x| x.is_finite()) => Some(c),
                    Some(_) => {
                        self.stats.invalid_commands += 1;
                        None
                    }
                    None => {
                        self.stats.source_misses += 1;
                        None
                    }
                };
                // A cycle time the guard refuses (not finite, ≤ 0) keeps the previous one.
                let _ = self.guard.set_period(cycle);
                match self.guard.admit(c.as_ref().map(|c| &c[..])) {
                    Ok((safe, verdict)) => {
                        for j in 0..JOINTS {
                            self.last_cmd[j] =
                                f32_within(safe[j], self.config.q_min[j], self.config.q_max[j]);
                        }
                        self.last_braked = matches!(verdict, Verdict::Braked(_));
                        self.stats.guard_interventions +=
                            u64::from(self.last_braked && c.is_some());
                    }
                    // Not started: cannot happen after a Resync cycle; hold the mirror.
                    Err(_) => self.last_cmd = m.q_krc,
                }
                self.stats.command_cycles += 1;
            }
            LinkPhase::Resync => {
                if self.krc_holds_last_command(&m.q_krc) {
                    // The KRC applied the link's last command (it stayed in CMD through a
                    // measurement timeout): re-starting at rest there would be a velocity step;
                    // brake from that command instead (the source re-bases on `q_sent`).
                    let _ = self.guard.set_period(cycle);
                    if let Ok((safe, _)) = self.guard.admit(None) {
                        for j in 0..JOINTS {
                            self.last_cmd[j] =
                                f32_within(safe[j], self.config.q_min[j], self.config.q_max[j]);
                        }
                        self.last_braked = true;
                    }
                } else {
                    self.resync_guard(&m.q_krc, cycle);
                }
                self.stats.resyncs += 1;
            }
            LinkPhase::Monitor | LinkPhase::Waiting => {
                self.resync_guard(&m.q_krc, cycle);
                self.stats.monitor_cycles += 1;
            }
        }

        self.own_seq = self.own_seq.wrapping_add(1);
        self.packet.header = Header { send_seq: self.own_seq, reflected_seq: seq };
        self.packet.jnt_pos = self.last_cmd.map(|x| x as f32);
        self.packet.encode(&mut self.answer);

        let s = &mut self.stats;
        s.answered += 1;
        s.phase = self.phase;
        s.cycle_s = cycle;
        s.krc_state = Some(p.state);
        s.krc_quality = Some(p.quality);
        s.krc_stats = p.stats;
        Ok(&self.answer)
    }

    /// Whether the KRC's commanded position `q_krc` is the link's last command (to `f32`
    /// resolution) while the guard runs: the command stream on the wire is unbroken.
    fn krc_holds_last_command(&self, q_krc: &[f64; JOINTS]) -> bool {
        /// Two `f32` roundings of a joint position (rad).
        const F32_TOLERANCE: f64 = 1e-6;
        self.guard.is_started()
            && q_krc.iter().zip(&self.last_cmd).all(|(a, b)| (a - b).abs() <= F32_TOLERANCE)
    }

    /// Answers the mirror `q_krc` and re-starts the command guard there, at rest: what the
    /// KRC holds is where the next command stream begins.
    fn resync_guard(&mut self, q_krc: &[f64; JOINTS], cycle: f64) {
        self.last_cmd = *q_krc;
        self.last_braked = false;
        let _ = self.guard.set_period(cycle);
        // A non-finite mirror (a malformed packet decodes only finite values) keeps the guard.
        let _ = self.guard.reset(q_krc, &[0.0; JOINTS]);
    }

    /// When the measurement timeout expires if nothing valid arrives (`None` before the first
    /// measurement and while already stale).
    pub fn stale_deadline(&self) -> Option<Instant> {
        if self.stale {
            return None;
        }
        let t = self.last_valid_at?;
        let cycle = if self.stats.cycle_s > 0.0 {
            self.stats.cycle_s
        } else {
            crate::packet::MAX_SAMPLE_TIME
        };
        Some(t + Duration::from_secs_f64(cycle * f64::from(self.config.stale_cycles)))
    }

    /// Checks the measurement timeout at `now`; on expiry tells the source (once), forgets the
    /// sequence counter (a restarted KRC is accepted) and goes back to `Waiting`, so that a
    /// re-sync precedes any further command.
    /// Returns whether the timeout expired now.
    pub fn check_stale<S: JointCommandSource + ?Sized>(
        &mut self,
        now: Instant,
        source: &mut S,
    ) -> bool {
        match (self.stale_deadline(), self.last_valid_at) {
            (Some(deadline), Some(t)) if now >= deadline => {
                self.stale = true;
                self.last_seq = None;
                self.phase = LinkPhase::Waiting;
                self.stats.phase = LinkPhase::Waiting;
                self.stats.stale_events += 1;
                source.on_stale(now.saturating_duration_since(t));
                true
            }
            _ => false,
        }
    }

    /// Records one measurement-in to command-out latency (the runner measures it around
    /// receive and send).
    pub fn record_latency(&mut self, d: Duration) {
        self.latency.record(d);
        let s = d.as_secs_f64();
        self.latency_ewma.add(s);
        self.stats.latency_last_s = s;
        self.stats.latency_max_s = self.stats.latency_max_s.max(s);
        self.stats.overruns += u64::from(s > self.stats.cycle_s);
        self.stats.latency_mean_s = self.latency_ewma.mean;
    }

    /// Counts a failed send (runner).
    pub fn record_send_error(&mut self) {
        self.stats.send_errors += 1;
    }
}

/// `x` (inside `[lo, hi]`) as the nearest `f32` that is still inside, so that the bound holds on
/// the wire and not only in `f64`.
/// The packet's command sample time (s), an `f32`, taken to the microsecond: `0.005f32` is
/// `0.004999999888…`, and a controller stepping at `0.005` would then break the guard's
/// `v_max·Δt` and `a_max·Δt²` by that rounding whenever it rides a bound. A cycle that is not
/// finite or not positive stays as it is (the guard refuses it and keeps its period).
fn cycle_time(sample_time: f32) -> f64 {
    let t = f64::from(sample_time);
    let us = (t * 1e6).round() / 1e6;
    if us > 0.0 { us } else { t }
}

fn f32_within(x: f64, lo: f64, hi: f64) -> f64 {
    let mut y = x as f32;
    if f64::from(y) > hi {
        y = y.next_down();
    } else if f64::from(y) < lo {
        y = y.next_up();
    }
    f64::from(y)
}
