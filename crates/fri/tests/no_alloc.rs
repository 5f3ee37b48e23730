//! The link's hot path does not allocate in steady state: `Link::handle` on packets in memory,
//! and the whole UDP runner loop (recv → link → send → stats) on its own thread. A counting
//! global allocator (tandem-testkit) counts only on threads that switched counting on.

use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use tandem_fri::packet::{Header, MSR_SIZE, RobotStatus};
use tandem_fri::sources::Sinusoid;
use tandem_fri::{
    InterfaceState, JOINTS, JointCommandSource, KrcConfig, KrcSim, Link, LinkConfig, MeasuredState,
    MeasurementPacket, Quality, Runner,
};

#[global_allocator]
static ALLOCATOR: tandem_testkit::CountingAllocator = tandem_testkit::CountingAllocator;

fn counting(on: bool) {
    tandem_testkit::count_this_thread(on);
}

/// Both tests count on the same global: one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn link_handle_does_not_allocate() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut link = Link::new(LinkConfig::lwr4()).unwrap();
    let mut source = Sinusoid::new(0.1, 1.0);
    let mut buf = [0u8; MSR_SIZE];
    let t0 = Instant::now();
    let before = tandem_testkit::counted_thread_allocations();
    counting(true);
    for i in 0..5000u32 {
        let state =
            if (i / 500) % 2 == 0 { InterfaceState::Command } else { InterfaceState::Monitor };
        let p = MeasurementPacket {
            header: Header { send_seq: i as u16, reflected_seq: 0 },
            state,
            quality: Quality::Perfect,
            robot: RobotStatus { power: RobotStatus::ALL_DRIVES, ..Default::default() },
            msr_jnt_pos: [0.01 * (i % 100) as f32; JOINTS],
            ..MeasurementPacket::default()
        };
        p.encode(&mut buf);
        let now = t0 + Duration::from_millis(5 * u64::from(i));
        let answer = link.handle(&buf, now, &mut source);
        assert!(answer.is_ok());
        // malformed and duplicate paths too
        assert!(link.handle(&buf[..100], now, &mut source).is_err());
        assert!(link.handle(&buf, now, &mut source).is_err());
        link.record_latency(Duration::from_micros(u64::from(i % 50)));
        link.check_stale(now, &mut source);
    }
    counting(false);
    assert_eq!(tandem_testkit::counted_thread_allocations() - before, 0);
    assert!(link.stats().command_cycles > 2000 && link.stats().monitor_cycles > 2000);
}

/// Switches counting on for its thread (the runner's) after `warmup` calls.
struct CountAfter {
    inner: Sinusoid,
    calls: u32,
    warmup: u32,
}

impl JointCommandSource for CountAfter {
    fn on_measurement(&mut self, m: &MeasuredState) -> Option<[f64; JOINTS]> {
        self.calls += 1;
        if self.calls == self.warmup {
            counting(true);
        }
        self.inner.on_measurement(m)
    }
}

#[test]
fn the_udp_runner_loop_does_not_allocate() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let local: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let mut runner = Runner::bind(local, Link::new(LinkConfig::lwr4()).unwrap()).unwrap();
    let remote = runner.local_addr().unwrap();
    let handle = runner.handle();
    let before = tandem_testkit::counted_thread_allocations();
    let t = std::thread::spawn(move || {
        let mut source = CountAfter { inner: Sinusoid::new(0.1, 1.0), calls: 0, warmup: 20 };
        runner.run(&mut source).unwrap();
        counting(false);
        source.calls
    });
    let cfg = KrcConfig { cycles: Some(800), ..KrcConfig::lwr4(Duration::from_millis(2)) };
    let report =
        KrcSim::bind(local, remote, cfg).unwrap().run(&AtomicBool::new(false), |_| {}).unwrap();
    // A reader of the live statistics on this thread while the runner runs is fine too.
    assert!(handle.stats().accepted > 0);
    handle.stop();
    let calls = t.join().unwrap();
    assert!(calls > 250, "{calls} cycles handled");
    assert!(report.cmd_cycles > 0, "command mode was reached");
    assert_eq!(tandem_testkit::counted_thread_allocations() - before, 0);
}
