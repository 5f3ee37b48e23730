//! The link's state machine and safety rules on hand-built packets (no sockets).

use std::time::{Duration, Instant};

use tandem_fri::packet::{CMD_ID, CMD_SIZE, RobotStatus};
use tandem_fri::{
    CommandPacket, Dropped, InterfaceState, JOINTS, JointCommandSource, Link, LinkConfig,
    LinkPhase, MeasuredState, MeasurementPacket, PacketError, Quality,
};

const T: f64 = 0.005;

/// A measurement packet in `state` with all drives powered, measured = mirror = `q`.
fn msr(seq: u16, state: InterfaceState, q: [f32; JOINTS]) -> MeasurementPacket {
    MeasurementPacket {
        header: tandem_fri::packet::Header { send_seq: seq, reflected_seq: 0 },
        state,
        quality: Quality::Perfect,
        cmd_sample_time: T as f32,
        robot: RobotStatus { power: RobotStatus::ALL_DRIVES, ..Default::default() },
        msr_jnt_pos: q,
        cmd_jnt_pos: q,
        ..MeasurementPacket::default()
    }
}

fn bytes(p: &MeasurementPacket) -> Vec<u8> {
    let mut b = [0u8; tandem_fri::packet::MSR_SIZE];
    p.encode(&mut b);
    b.to_vec()
}

/// A source that replays a script of answers and records what it saw.
#[derive(Default)]
struct Script {
    answers: Vec<Option<[f64; JOINTS]>>,
    seen: Vec<MeasuredState>,
    stale: Vec<Duration>,
}

impl JointCommandSource for Script {
    fn on_measurement(&mut self, m: &MeasuredState) -> Option<[f64; JOINTS]> {
        self.seen.push(*m);
        if self.answers.is_empty() { None } else { self.answers.remove(0) }
    }
    fn on_stale(&mut self, age: Duration) {
        self.stale.push(age);
    }
}

struct Rig {
    link: Link,
    src: Script,
    t: Instant,
}

impl Rig {
    fn new() -> Self {
        Self {
            link: Link::new(LinkConfig::lwr4()).unwrap(),
            src: Script::default(),
            t: Instant::now(),
        }
    }

    /// Feeds one packet one cycle later; returns the decoded answer.
    fn feed(&mut self, p: &MeasurementPacket) -> Result<CommandPacket, Dropped> {
        self.t += Duration::from_secs_f64(T);
        let b = bytes(p);
        let a = self.link.handle(&b, self.t, &mut self.src)?;
        Ok(CommandPacket::decode(a).unwrap())
    }
}

fn f32s(v: [f64; JOINTS]) -> [f32; JOINTS] {
    v.map(|x| x as f32)
}

#[test]
fn monitor_mode_mirrors_commanded_plus_offset_and_ignores_the_source() {
    let mut r = Rig::new();
    let mut p = msr(1, InterfaceState::Monitor, [0.1, -0.2, 0.3, 1.0, -1.0, 0.5, 2.0]);
    p.msr_jnt_pos = [9.0; JOINTS]; // the mirror is not the measured position
    p.cmd_jnt_pos_offset = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, -0.07];
    r.src.answers = vec![Some([1.5; JOINTS])];
    let a = r.feed(&p).unwrap();
    let want = p.mirror().map(|x| x as f32);
    assert_eq!(a.jnt_pos, want);
    assert_eq!(a.flags, tandem_fri::packet::flags::JOINT_POSITION);
    assert_eq!(r.src.seen[0].phase, LinkPhase::Monitor);
    assert_eq!(r.src.seen[0].q, [9.0; JOINTS]);
    assert_eq!(r.link.stats().monitor_cycles, 1);
    assert_eq!(r.link.stats().command_cycles, 0);
}

#[test]
fn answer_header_counts_reflects_and_has_size_and_id() {
    let mut r = Rig::new();
    for (i, seq) in [65534u16, 65535, 0, 1].into_iter().enumerate() {
        let mut b = [0u8; CMD_SIZE];
        let p = msr(seq, InterfaceState::Monitor, [0.0; JOINTS]);
        let a = r.feed(&p).unwrap();
        a.encode(&mut b);
        assert_eq!(a.header.send_seq, i as u16 + 1, "own counter + 1");
        assert_eq!(a.header.reflected_seq, seq);
        assert_eq!(u16::from_le_bytes([b[4], b[5]]), CMD_SIZE as u16);
        assert_eq!(u16::from_le_bytes([b[6], b[7]]), CMD_ID);
    }
    assert_eq!(r.link.stats().lost, 0, "65535 → 0 is no gap");
}

#[test]
fn commanding_needs_cmd_state_power_and_no_drive_error_and_starts_with_a_resync() {
    let mut r = Rig::new();
    let q = [0.5f32; JOINTS];
    // A step from rest within the acceleration bound (a_max·T² ≈ 1.3e-4 rad).
    let target = [0.5 + 5e-5; JOINTS];
    r.src.answers = vec![Some(target); 10];
    let mut seq = 0u16;
    let mut next = |state, robot: RobotStatus| {
        seq += 1;
        let mut p = msr(seq, state, q);
        p.robot = robot;
        p
    };
    let on = RobotStatus { power: RobotStatus::ALL_DRIVES, ..Default::default() };
    let cases = [
        (InterfaceState::Monitor, on, LinkPhase::Monitor),
        (InterfaceState::Command, RobotStatus { power: 0x3f, ..on }, LinkPhase::Monitor),
        (InterfaceState::Command, RobotStatus { error: 0x40, ..on }, LinkPhase::Monitor),
        (InterfaceState::Off, on, LinkPhase::Monitor),
        (InterfaceState::Command, on, LinkPhase::Resync),
        (InterfaceState::Command, on, LinkPhase::Command),
        (InterfaceState::Command, on, LinkPhase::Command),
        (InterfaceState::Command, RobotStatus { error: 0x01, ..on }, LinkPhase::Monitor),
        (InterfaceState::Command, on, LinkPhase::Resync),
        (InterfaceState::Command, on, LinkPhase::Command),
    ];
    for (i, (state, robot, phase)) in cases.into_iter().enumerate() {
        let a = r.feed(&next(state, robot)).unwrap();
        assert_eq!(r.src.seen[i].phase, phase, "case {i}");
        let expect = if phase == LinkPhase::Command { f32s(target) } else { q };
        assert_eq!(a.jnt_pos, expect, "case {i}");
    }
    assert_eq!(r.link.stats().resyncs, 2);
    assert_eq!(r.link.stats().command_cycles, 3);
}

/// Enters command mode at `q` (one resync cycle); returns the next sequence counter.
fn enter_command(r: &mut Rig, q: [f32; JOINTS]) -> u16 {
    r.src.answers.insert(0, None);
    r.feed(&msr(1, InterfaceState::Command, q)).unwrap();
    assert_eq!(r.src.seen.last().unwrap().phase, LinkPhase::Resync);
    2
}

/// `a_max·Δt²` at the packet's cycle time: the largest change of a command step.
fn accel_step(j: usize) -> f64 {
    let dt = T; // the link takes the packet's f32 sample time to the microsecond
    LinkConfig::lwr4().a_max[j] * dt * dt
}

#[test]
fn commands_pass_the_guard_relative_to_the_previous_command_or_the_arm_brakes() {
    let mut r = Rig::new();
    let cfg = LinkConfig::lwr4();
    let q = [0.0f32; JOINTS];
    let mut seq = enter_command(&mut r, q);
    // A far jump from rest: braked — from rest that is holding — and counted.
    r.src.answers.push(Some([1.0; JOINTS]));
    let a = r.feed(&msr(seq, InterfaceState::Command, q)).unwrap();
    seq += 1;
    assert_eq!(a.jnt_pos, q);
    assert_eq!(r.link.stats().guard_interventions, 1);
    // Accelerating at 0.9 a_max for 20 cycles passes unchanged (the measured position plays
    // no part: it stays at 0).
    let mut cmd = [0.0; JOINTS];
    let mut step = [0.0; JOINTS];
    for _ in 0..20 {
        for j in 0..JOINTS {
            step[j] += 0.9 * accel_step(j);
            cmd[j] += step[j];
        }
        r.src.answers.push(Some(cmd));
        let a = r.feed(&msr(seq, InterfaceState::Command, q)).unwrap();
        seq += 1;
        assert_eq!(a.jnt_pos, f32s(cmd));
    }
    assert_eq!(r.link.stats().guard_interventions, 1);
    // A velocity step (holding where it is) is braked: the arm decelerates at a_max.
    r.src.answers.push(Some(cmd));
    let a = r.feed(&msr(seq, InterfaceState::Command, q)).unwrap();
    seq += 1;
    for j in 0..JOINTS {
        let want = cmd[j] + step[j] - accel_step(j);
        assert!((f64::from(a.jnt_pos[j]) - want).abs() < 1e-6, "joint {j}");
    }
    assert_eq!(r.link.stats().guard_interventions, 2);
    // Beyond the position bound: braked, and the bound holds on the wire.
    let _ = seq;
    let mut r = Rig::new();
    let near = cfg.q_max.map(|x| (x - 1e-5) as f32);
    let seq = enter_command(&mut r, near);
    r.src.answers.push(Some(cfg.q_max.map(|x| x + 1e-5)));
    let a = r.feed(&msr(seq, InterfaceState::Command, near)).unwrap();
    assert_eq!(a.jnt_pos, near);
    assert!((0..JOINTS).all(|j| f64::from(a.jnt_pos[j]) <= cfg.q_max[j]), "bound holds in f32");
    assert_eq!(r.link.stats().guard_interventions, 1);
}

#[test]
fn a_missed_or_non_finite_cycle_brakes_from_the_last_command_and_never_extrapolates() {
    let mut r = Rig::new();
    let q = [0.2f32; JOINTS];
    let seq = enter_command(&mut r, q);
    // 20 cycles speeding up at 0.9·a_max (a step of 18·a_max·T² at the end), so that braking
    // at a_max (17, 16, … a_max·T²) differs from stopping dead and from holding on.
    const RAMP: usize = 20;
    let c = |k: f64| -> [f64; JOINTS] {
        std::array::from_fn(|j| f64::from(q[j]) + 0.9 * accel_step(j) * k * (k + 1.0) / 2.0)
    };
    let ramp: Vec<[f64; JOINTS]> = (1..=RAMP).map(|k| c(k as f64)).collect();
    let last = ramp[RAMP - 1];
    let mut nan = last;
    nan[3] = f64::NAN;
    let mut inf = last;
    inf[0] = f64::INFINITY;
    r.src.answers.extend(ramp.iter().map(|c| Some(*c)));
    r.src.answers.extend([None, None, Some(nan), Some(inf)]);
    let mut sent = Vec::new();
    for i in 0..(RAMP + 4) as u16 {
        sent.push(r.feed(&msr(seq + i, InterfaceState::Command, q)).unwrap().jnt_pos);
    }
    for (k, c) in ramp.iter().enumerate() {
        assert_eq!(sent[k], f32s(*c), "cycle {k}: the source's command within the bounds");
    }
    // After the last good command each step is the previous one less a_max·T²: braking from
    // the last command, not held (step 0) and not extrapolated (the same step again).
    for j in 0..JOINTS {
        let mut prev_step = last[j] - ramp[RAMP - 2][j];
        let mut prev = f64::from(sent[RAMP - 1][j]);
        for s in &sent[RAMP..] {
            let x = f64::from(s[j]);
            let step = x - prev;
            let want = (prev_step - accel_step(j)).max(0.0);
            assert!((step - want).abs() < 1e-6, "joint {j}: step {step}, braking gives {want}");
            assert!(step > 0.0, "joint {j}: stopped dead");
            prev_step = step;
            prev = x;
        }
    }
    let s = r.link.stats();
    assert_eq!((s.source_misses, s.invalid_commands, s.command_cycles), (2, 2, RAMP as u64 + 4));
}

#[test]
fn duplicates_out_of_order_and_malformed_packets_are_dropped_and_counted() {
    let mut r = Rig::new();
    let q = [0.0f32; JOINTS];
    assert!(r.feed(&msr(10, InterfaceState::Monitor, q)).is_ok());
    assert_eq!(r.feed(&msr(10, InterfaceState::Monitor, q)), Err(Dropped::Duplicate(10)));
    assert!(r.feed(&msr(13, InterfaceState::Monitor, q)).is_ok());
    assert_eq!(
        r.feed(&msr(12, InterfaceState::Monitor, q)),
        Err(Dropped::OutOfOrder { got: 12, last: 13 })
    );
    // Wrap-aware: 65535 is "before" 13 + a few, 14 after it.
    assert!(matches!(
        r.feed(&msr(65535, InterfaceState::Monitor, q)),
        Err(Dropped::OutOfOrder { .. })
    ));
    assert!(r.feed(&msr(14, InterfaceState::Monitor, q)).is_ok());
    let good = bytes(&msr(15, InterfaceState::Monitor, q));
    let t = r.t;
    let e = r.link.handle(&good[..100], t, &mut r.src).unwrap_err();
    assert_eq!(e, Dropped::Malformed(PacketError::Length { expected: 916, got: 100 }));
    let mut bad = good.clone();
    bad[216..220].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(matches!(
        r.link.handle(&bad, t, &mut r.src),
        Err(Dropped::Malformed(PacketError::NonFinite { .. }))
    ));
    let s = *r.link.stats();
    assert_eq!(s.received, 8);
    assert_eq!((s.accepted, s.answered), (3, 3));
    assert_eq!((s.duplicates, s.out_of_order, s.malformed, s.lost), (1, 2, 2, 2));
    assert!(matches!(s.last_error, Some(PacketError::NonFinite { .. })));
    assert_eq!(r.src.seen.len(), 3, "dropped packets never reach the source");
}

#[test]
fn a_measurement_timeout_is_reported_once_and_forces_a_resync() {
    let mut r = Rig::new();
    let q = [0.3f32; JOINTS];
    let seq = enter_command(&mut r, q);
    r.src.answers.push(Some([0.3; JOINTS]));
    r.feed(&msr(seq, InterfaceState::Command, q)).unwrap();
    let deadline = r.link.stale_deadline().unwrap();
    assert_eq!(deadline - r.t, Duration::from_secs_f64(3.0 * T));
    assert!(!r.link.check_stale(deadline - Duration::from_micros(1), &mut r.src));
    assert!(r.link.check_stale(deadline, &mut r.src));
    assert!(!r.link.check_stale(deadline + Duration::from_secs(1), &mut r.src), "once");
    assert_eq!(r.src.stale.len(), 1);
    assert_eq!(r.link.stats().stale_events, 1);
    assert_eq!(r.link.stats().phase, LinkPhase::Waiting);
    // The KRC comes back, even with a restarted (older) counter: re-sync first.
    r.t = deadline;
    r.src.answers.push(Some([0.31; JOINTS]));
    let a = r.feed(&msr(0, InterfaceState::Command, q)).unwrap();
    assert_eq!(r.src.seen.last().unwrap().phase, LinkPhase::Resync);
    assert_eq!(a.jnt_pos, q);
    // From rest at the mirror: a step within a_max·T² passes.
    let next = f64::from(0.3f32) + 5e-5;
    r.src.answers.push(Some([next; JOINTS]));
    let a = r.feed(&msr(1, InterfaceState::Command, q)).unwrap();
    assert_eq!(a.jnt_pos, [next as f32; JOINTS]);
    // Packets arrived exactly once a cycle apart, the silence aside: no jitter.
    assert!(r.link.stats().jitter_max_s < 1e-6, "{}", r.link.stats().jitter_max_s);
}

#[test]
fn cycle_time_is_taken_from_the_packet() {
    let mut r = Rig::new();
    let mut p = msr(1, InterfaceState::Command, [0.0; JOINTS]);
    p.cmd_sample_time = 0.001;
    // A step from rest of twice a_max·Δt² at Δt = 1 ms: within the bound at 5 ms (25 times
    // larger), beyond it at the packet's 1 ms: braked, the arm held.
    let x = 2.0 * LinkConfig::lwr4().a_max[0] * 1e-6;
    r.src.answers = vec![None, Some([x; JOINTS])];
    r.feed(&p).unwrap();
    p.header.send_seq = 2;
    let a = r.feed(&p).unwrap();
    assert_eq!(a.jnt_pos, [0.0; JOINTS]);
    assert_eq!(r.link.stats().guard_interventions, 1);
    // The f32 sample time (0.001f32 = 0.00100000005) is taken to the microsecond, the period
    // a controller stepping at 1 ms uses too.
    assert_ne!(f64::from(0.001f32), 0.001);
    assert_eq!(r.src.seen[1].cycle, 0.001);
    assert_eq!(r.link.stats().cycle_s, 0.001);
}

#[test]
fn a_controller_riding_its_acceleration_bound_at_the_packet_period_passes_the_guard() {
    // Accelerating at exactly a_max with the nominal period (what the controller's box allows):
    // with the raw f32 sample time (0.005f32 < 0.005) every such step broke the guard by the
    // rounding and was braked.
    let mut r = Rig::new();
    let mut p = msr(1, InterfaceState::Command, [0.0; JOINTS]);
    p.cmd_sample_time = 0.005;
    r.src.answers.push(None);
    r.feed(&p).unwrap();
    let a = LinkConfig::lwr4().a_max[0];
    let (mut q, mut v) = (0.0, 0.0);
    for k in 0..50u16 {
        q += v * 0.005 + 0.5 * a * 0.005 * 0.005;
        v += a * 0.005;
        r.src.answers.push(Some([q; JOINTS]));
        p.header.send_seq = 2 + k;
        r.feed(&p).unwrap();
    }
    assert_eq!(r.link.stats().guard_interventions, 0);
}

#[test]
fn invalid_link_configurations_are_rejected() {
    use tandem_fri::ConfigError;
    let ok = LinkConfig::lwr4();
    let mut c = ok.clone();
    c.q_min[2] = c.q_max[2];
    assert_eq!(Link::new(c).unwrap_err(), ConfigError::PositionBounds { joint: 2 });
    let mut c = ok.clone();
    c.q_max[0] = f64::NAN;
    assert_eq!(Link::new(c).unwrap_err(), ConfigError::PositionBounds { joint: 0 });
    let mut c = ok.clone();
    c.v_max[6] = -1.0;
    assert_eq!(Link::new(c).unwrap_err(), ConfigError::VelocityBound { joint: 6 });
    let mut c = ok.clone();
    c.a_max[4] = 0.0;
    assert_eq!(Link::new(c).unwrap_err(), ConfigError::AccelerationBound { joint: 4 });
    let c = LinkConfig { stale_cycles: 0, ..ok };
    assert_eq!(Link::new(c).unwrap_err(), ConfigError::StaleCycles);
}

/// A robot's joint bounds become the link's; FRI drives 7 joints, and the bounds are checked.
#[test]
fn link_bounds_come_from_a_seven_joint_robots_limits() {
    use tandem_fri::ConfigError;
    use tandem_sns::JointBounds;
    let lwr4 = LinkConfig::lwr4();
    let limits: Vec<JointBounds> = (0..JOINTS)
        .map(|j| JointBounds {
            q_min: lwr4.q_min[j],
            q_max: lwr4.q_max[j],
            v_max: lwr4.v_max[j],
            a_max: lwr4.a_max[j],
        })
        .collect();
    assert_eq!(LinkConfig::from_limits(&limits, 3).unwrap(), lwr4);
    assert_eq!(
        LinkConfig::from_limits(&limits[..2], 3).unwrap_err(),
        ConfigError::Joints { got: 2 }
    );
    let mut bad = limits.clone();
    bad[5].v_max = f64::INFINITY;
    assert_eq!(
        LinkConfig::from_limits(&bad, 3).unwrap_err(),
        ConfigError::VelocityBound { joint: 5 }
    );
}

#[test]
fn latency_records_count_overruns_of_the_cycle() {
    let mut r = Rig::new();
    r.feed(&msr(1, InterfaceState::Monitor, [0.0; JOINTS])).unwrap();
    r.link.record_latency(Duration::from_micros(40));
    r.link.record_latency(Duration::from_millis(6)); // longer than the 5 ms cycle
    let s = r.link.stats();
    assert_eq!(s.overruns, 1);
    assert_eq!(s.latency_last_s, 0.006);
    assert_eq!(s.latency_max_s, 0.006);
    assert_eq!(r.link.latency().count(), 2);
    assert_eq!(r.link.latency().quantile(0.5), Some(Duration::from_micros(40)));
}

#[test]
fn the_live_status_line_shows_phase_krc_state_timing_and_faults() {
    let mut r = Rig::new();
    assert!(r.link.stats().status_line().starts_with("link Waiting | KRC -"));
    for seq in 1..=3 {
        r.feed(&msr(seq, InterfaceState::Monitor, [0.0; JOINTS])).unwrap();
    }
    // A gap of two packets.
    r.feed(&msr(6, InterfaceState::Monitor, [0.0; JOINTS])).unwrap();
    let line = r.link.stats().status_line();
    assert!(line.starts_with("link Monitor | KRC Monitor/Perfect"), "{line}");
    assert!(line.contains("lost 2 "), "{line}");
    assert!(line.contains("malformed 0"), "{line}");
}

#[test]
fn after_a_timeout_in_cmd_the_link_brakes_from_its_last_command_instead_of_stopping_dead() {
    let mut r = Rig::new();
    let q = [0.1f32; JOINTS];
    let mut seq = enter_command(&mut r, q);
    // Accelerate at 0.9 a_max for 30 cycles: the KRC holds every command (cmd_jnt_pos).
    let mut cmd = q.map(f64::from);
    let mut step = [0.0; JOINTS];
    let mut sent = q;
    for _ in 0..30 {
        for j in 0..JOINTS {
            step[j] += 0.9 * accel_step(j);
            cmd[j] += step[j];
        }
        r.src.answers.push(Some(cmd));
        sent = r.feed(&msr(seq, InterfaceState::Command, sent)).unwrap().jnt_pos;
        seq += 1;
    }
    let moving: Vec<f64> = (0..JOINTS).map(|j| f64::from(sent[j])).collect();
    // Silence past the timeout; the KRC stays in CMD holding the last command.
    let deadline = r.link.stale_deadline().unwrap();
    assert!(r.link.check_stale(deadline, &mut r.src));
    r.t = deadline;
    r.src.answers.push(None);
    let a = r.feed(&msr(seq, InterfaceState::Command, sent)).unwrap();
    assert_eq!(r.src.seen.last().unwrap().phase, LinkPhase::Resync);
    for j in 0..JOINTS {
        let s = f64::from(a.jnt_pos[j]) - moving[j];
        // Still moving on (braking by at most a_max·T²), not held at the last command.
        assert!(s > 0.0, "joint {j}: a velocity step to rest");
        assert!((s - step[j]).abs() <= accel_step(j) + 1e-6, "joint {j}: {s} vs {}", step[j]);
    }
    // The next measurement tells the source that the link braked, and from where.
    r.src.answers.push(None);
    r.feed(&msr(seq + 1, InterfaceState::Command, a.jnt_pos)).unwrap();
    let next = r.src.seen.last().unwrap();
    assert!(next.last_braked, "the source was not told that the link braked");
    assert_eq!(next.q_sent, a.jnt_pos.map(f64::from));
    // With the KRC elsewhere (it moved the set-point itself), the link re-starts at its mirror.
    let mut r2 = Rig::new();
    let mut seq2 = enter_command(&mut r2, q);
    r2.src.answers.push(Some(q.map(|x| f64::from(x) + 1e-5)));
    r2.feed(&msr(seq2, InterfaceState::Command, q)).unwrap();
    seq2 += 1;
    let deadline = r2.link.stale_deadline().unwrap();
    assert!(r2.link.check_stale(deadline, &mut r2.src));
    r2.t = deadline;
    let elsewhere = q.map(|x| x + 0.01);
    let a = r2.feed(&msr(seq2, InterfaceState::Command, elsewhere)).unwrap();
    assert_eq!(a.jnt_pos, elsewhere);
}

/// A commanded position and an FRI offset that are each a finite `f32` but sum beyond the
/// type's range (found by the `link` fuzz target, 2026-12-22; its input is the target's seed
/// `crates/fri/fuzz/seeds/link/mirror-beyond-f32`): the link answered that mirror as ±∞ on the
/// wire in monitor mode. Such a measurement is malformed and never answered; just inside the
/// range it is answered with finite values.
#[test]
fn a_mirror_beyond_the_f32_range_is_malformed_and_never_answered() {
    let mut r = Rig::new();
    let q = [0.1f32; JOINTS];
    assert!(r.feed(&msr(1, InterfaceState::Monitor, q)).is_ok());
    let mut p = msr(2, InterfaceState::Monitor, q);
    p.cmd_jnt_pos[0] = f32::MAX;
    p.cmd_jnt_pos_offset[0] = f32::MAX;
    let field = "cmd_jnt_pos + cmd_jnt_pos_offset";
    assert_eq!(
        MeasurementPacket::decode(&bytes(&p)),
        Err(tandem_fri::packet::PacketError::NonFinite { field, index: 0 })
    );
    assert!(matches!(r.feed(&p), Err(Dropped::Malformed(_))));
    // The largest sum that still is an f32: answered, finite.
    p.cmd_jnt_pos_offset[0] = 0.0;
    let a = r.feed(&p).unwrap();
    assert!(a.jnt_pos.iter().all(|x| x.is_finite()), "{:?}", a.jnt_pos);
}
