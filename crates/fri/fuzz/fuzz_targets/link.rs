//! The link on a stream of arbitrary datagrams (split at 0xFF 0xFE markers), with the header
//! forced valid half of the time so the state machine is reached: no panic, every answer
//! decodes, and every command sent in command mode stays within v_max·Δt of the link's
//! previous answer and within the position limits, or no farther outside them than that
//! answer (the guard's promise; an earlier version
//! asserted the distance to the measured position, which an absurd measurement breaks while
//! the link rightly holds its command).
#![no_main]

use std::time::{Duration, Instant};

use libfuzzer_sys::fuzz_target;
use tandem_fri::packet::MSR_SIZE;
use tandem_fri::{
    CommandPacket, JOINTS, JointCommandSource, Link, LinkConfig, LinkPhase, MeasuredState,
    MeasurementPacket,
};

struct Wild(u32);

impl JointCommandSource for Wild {
    fn on_measurement(&mut self, m: &MeasuredState) -> Option<[f64; JOINTS]> {
        self.0 = self.0.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        match self.0 % 4 {
            0 => None,
            1 => Some([f64::NAN; JOINTS]),
            2 => Some(m.q.map(|q| q + 10.0)),
            _ => Some(m.q_krc),
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let cfg = LinkConfig::lwr4();
    let mut link = Link::new(cfg.clone()).unwrap();
    let mut src = Wild(7);
    let mut t = Instant::now();
    let mut prev: Option<[f32; JOINTS]> = None;
    for (i, chunk) in data.split(|&b| b == 0xFF).enumerate() {
        let mut buf = [0u8; MSR_SIZE];
        let n = chunk.len().min(MSR_SIZE);
        buf[..n].copy_from_slice(&chunk[..n]);
        let dgram: &[u8] = if i % 2 == 0 {
            buf[4..6].copy_from_slice(&(MSR_SIZE as u16).to_le_bytes());
            buf[6..8].copy_from_slice(&0x2006u16.to_le_bytes());
            &buf
        } else {
            chunk
        };
        t += Duration::from_millis(u64::from(chunk.first().copied().unwrap_or(1) % 8));
        let dt = MeasurementPacket::decode(dgram).ok().map(|p| p.cmd_sample_time);
        if let Ok(answer) = link.handle(dgram, t, &mut src) {
            let a = CommandPacket::decode(answer).expect("the link's answer decodes");
            // The guard's promise: a command stays within v_max·Δt of the link's previous one
            // (not of the measurement, which a lagging arm or a bad packet puts anywhere), and
            // within the position limits.
            if let (LinkPhase::Command, Some(dt), Some(prev)) = (link.stats().phase, dt, prev) {
                for j in 0..JOINTS {
                    let (x, p) = (f64::from(a.jnt_pos[j]), f64::from(prev[j]));
                    let step = cfg.v_max[j] * f64::from(dt);
                    // (+ two f32 spacings at p: the wire's resolution, 0.25 rad at 3·10⁶ rad.)
                    let ulps = 2.0 * f64::from(f32::EPSILON) * p.abs();
                    assert!(
                        (x - p).abs() <= step * (1.0 + 1e-6) + 1e-6 + ulps,
                        "joint {j}: {p} -> {x}"
                    );
                    // Within the limits, or (after a re-sync at a KRC already outside them)
                    // no farther outside than the previous command.
                    let out = |v: f64| (cfg.q_min[j] - v).max(v - cfg.q_max[j]).max(0.0);
                    assert!(out(x) <= out(p), "joint {j}: {p} -> {x} leaves the limits");
                }
            }
            prev = Some(a.jnt_pos);
        }
        link.check_stale(t, &mut src);
    }
});
