//! Experiment 1 through FRI, two real processes over loopback UDP: `tandem run --fri-listen`
//! (the simulated operator, cameras, tracker and the controller) drives `tandem krc-sim` (the
//! robot) at 5 ms and at 1 ms cycles. The late answers the KRC counts are allowed up to
//! `TANDEM_FRI_MISS_TOLERANCE` (default 0.10) of the cycles, as in crates/fri/tests/loopback.rs:
//! this machine runs other builds beside the tests; `TANDEM_FRI_MISS_TOLERANCE=0` on an idle
//! machine demands none. The link-side counts are asserted exactly. A KRC that goes silent
//! ends the run with an error, not a hang.

mod common;

use common::report_value;
use std::net::UdpSocket;
use std::process::{Command, Stdio};

struct Outcome {
    link: serde_json::Value,
    summary: serde_json::Value,
    krc: String,
    /// What the run said on stderr.
    said: String,
}

/// Serialises the tests that use loopback UDP with real-time expectations (held while it lives).
fn loopback_lock() -> std::fs::File {
    let lock =
        std::fs::File::create(std::env::temp_dir().join("tandem-fri-loopback.lock")).unwrap();
    lock.lock().unwrap();
    lock
}

/// A free loopback UDP address.
fn free_address() -> String {
    let port = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    format!("127.0.0.1:{port}")
}

/// Starts `tandem run experiment-1 … --fri-listen listen extra… --out out` and returns it once
/// it listens (it says so on stderr), with its stderr reader and what it said so far.
fn start_linked_run(
    listen: &str,
    out: &std::path::Path,
    extra: &[&str],
) -> (std::process::Child, std::io::BufReader<std::process::ChildStderr>, String) {
    let mut run = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["run", "experiment-1", "--quiet", "--no-plots", "--no-mcap", "--fri-listen", listen])
        .args(extra)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = std::io::BufReader::new(run.stderr.take().unwrap());
    let mut said = String::new();
    while !said.contains("waiting for the KRC") {
        let mut line = String::new();
        if std::io::BufRead::read_line(&mut stderr, &mut line).unwrap() == 0 {
            panic!("tandem run ended before listening: {said}");
        }
        said += &line;
    }
    (run, stderr, said)
}

fn experiment_through_fri(
    cycle_ms: u32,
    duration_s: f64,
    extra: &[&str],
    krc_extra: &[&str],
) -> Outcome {
    let _lock = loopback_lock();
    let listen = free_address();
    let out = std::env::temp_dir()
        .join(format!("tandem-fri-experiment-{cycle_ms}ms-{}", std::process::id()));
    let duration = duration_s.to_string();
    let args = [&["--duration", &duration][..], extra].concat();
    let (mut run, mut stderr, said) = start_linked_run(&listen, &out, &args);
    let rest = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut s).map(|_| s).unwrap_or_default()
    });
    // The KRC starts where the scenario's robot does and runs until the run has ended, then
    // stops on SIGTERM with its report.
    let krc = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["krc-sim", "--remote", &listen, "--quiet", "--q0-deg=0,-20,0,90,0,-40,0"])
        .arg(format!("--cycle-ms={cycle_ms}"))
        .args(krc_extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = run.wait().unwrap();
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(krc.id() as libc::pid_t, libc::SIGTERM) };
    let krc = krc.wait_with_output().unwrap();
    let said = said + &rest.join().unwrap();
    assert!(status.success(), "{said}");
    assert!(krc.status.success(), "{}", String::from_utf8_lossy(&krc.stderr));
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(name)).unwrap()).unwrap()
    };
    let outcome = Outcome {
        link: read("link.json"),
        summary: read("summary.json"),
        krc: String::from_utf8(krc.stdout).unwrap(),
        said,
    };
    let _ = std::fs::remove_dir_all(&out);
    eprintln!("{}\n{}", outcome.link, outcome.krc);
    outcome
}

fn miss_tolerance(cycles: f64) -> u64 {
    let share: f64 = std::env::var("TANDEM_FRI_MISS_TOLERANCE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.10);
    (share * cycles).floor() as u64
}

/// The KRC's start (`--q0-deg`), the scenario's `q0_deg`.
const Q0_DEG: [f64; 7] = [0.0, -20.0, 0.0, 90.0, 0.0, -40.0, 0.0];

fn check(o: &Outcome, cycle_ms: u32, duration_s: f64) {
    let link = |k: &str| o.link[k].as_u64().unwrap_or_else(|| panic!("{k} in {}", o.link));
    let krc = |k: &str| report_value(&o.krc, k).parse::<f64>().unwrap();
    let steps = (duration_s * 1000.0 / cycle_ms as f64).round();
    // Every measurement the link accepted was answered; nothing lost, malformed or reordered.
    assert_eq!(link("answered"), link("accepted"));
    assert_eq!((link("lost"), link("malformed"), link("out_of_order")), (0, 0, 0));
    // One simulated cycle per command packet: the whole scenario ran in command mode, at the
    // KRC's cycle time taken from the packets.
    assert!(link("command_cycles") as f64 >= steps, "{}", o.link);
    assert!((o.link["cycle_s"].as_f64().unwrap() - cycle_ms as f64 / 1000.0).abs() < 1e-6);
    let sim_time = o.summary["sim_time_s"].as_f64().unwrap();
    assert!((sim_time - duration_s).abs() < 1e-6, "simulated {sim_time} s");
    // The robot: no bound exceeded by the controller's commands, none outside the KRC's joint
    // limits, no motion in monitor mode, the mirror exact.
    let v = &o.summary["bound_violations"];
    assert_eq!(
        (v["position"].as_u64(), v["velocity"].as_u64(), v["acceleration"].as_u64()),
        (Some(0), Some(0), Some(0))
    );
    assert_eq!(krc("limit_violations") + krc("mirror_mismatches"), 0.0);
    assert_eq!(krc("max_monitor_motion_rad"), 0.0);
    // Every command on the wire within the bounds of the one before (the link's guard).
    assert_eq!(krc("command_bound_violations"), 0.0, "{}", o.krc);
    // Late answers within the tolerance of the KRC's cycles, plus one for each cycle the KRC
    // simulator itself woke a whole cycle late: such a stall of the machine holds the link
    // (same two cores) as long, and is the machine's, not the link's.
    let allowed = miss_tolerance(krc("cycles")) + krc("wakes_a_cycle_late") as u64;
    assert!(krc("late_answers") as u64 <= allowed, "{}", o.krc);
    // The controller drove the arm: the KRC's joints left the start...
    let q_end: Vec<f64> = report_value(&o.krc, "final_q_rad")
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect();
    let moved =
        q_end.iter().zip(Q0_DEG).map(|(q, d)| (q - d.to_radians()).abs()).fold(0.0, f64::max);
    assert!(moved > 0.05, "the arm did not move: {q_end:?}");
    // ...and followed the operator as the same scenario does in process (the wire's f32
    // positions and the link's timing aside): the position error's RMS over the
    // unobstructed, reachable cycles within 20 % + 5 mm of the in-process run's.
    let rms = |s: &serde_json::Value| s["position_error"]["rms_unobstructed_m"].as_f64();
    let linked = rms(&o.summary).filter(|e| e.is_finite()).expect("unobstructed cycles");
    let scenario = tandem_sim::Scenario::resolve("experiment-1").unwrap();
    let options = tandem_sim::RunOptions { duration_s: Some(duration_s), ..Default::default() };
    let mut sim = tandem_sim::Simulation::new(&scenario, &options).unwrap();
    sim.set_period(cycle_ms as f64 / 1000.0).unwrap();
    while sim.step().unwrap() {}
    let reference = tandem_sim::Summary::of(&sim.finish());
    let in_process = reference.position_error.rms_unobstructed_m;
    assert!(
        (linked - in_process).abs() <= 0.2 * in_process + 0.005,
        "linked {linked} m, in process {in_process} m"
    );
}

#[test]
fn experiment_1_drives_the_simulated_krc_at_5_ms() {
    // The link thread on the last allowed CPU, asked for by --cpu (the render threads then
    // keep off it).
    let cpu = tandem_rt::allowed_cpus().last().copied().unwrap_or(0).to_string();
    let o = experiment_through_fri(5, 12.0, &["--cpu", &cpu], &[]);
    check(&o, 5, 12.0);
    assert!(o.said.contains(&format!("link thread time-shared, CPU {cpu}")), "{}", o.said);
}

#[test]
fn experiment_1_drives_the_simulated_krc_at_1_ms() {
    let o = experiment_through_fri(1, 4.0, &[], &[]);
    check(&o, 1, 4.0);
}

/// The KRC misbehaves the way a real link does — dropped, delayed, duplicated and corrupted
/// measurements, a drive error, a quality drop to MON and back — while the controller drives
/// the arm: every command it receives in consecutive CMD cycles stays within the joint bounds
/// of the one before, none leaves the limits, nothing moves in MON.
#[test]
fn a_misbehaving_krc_never_receives_a_command_outside_the_bounds() {
    let faults = [
        "--fault=drop@900+3",
        "--fault=delay@1100+4",
        "--fault=duplicate@1300+10",
        "--fault=corrupt@1500+3",
        "--fault=drive-error@1700+1",
        "--fault=quality-drop@2000+40",
    ];
    let o = experiment_through_fri(5, 14.0, &[], &faults);
    let krc = |k: &str| report_value(&o.krc, k).parse::<f64>().unwrap();
    assert_eq!(krc("command_bound_violations"), 0.0, "{}", o.krc);
    assert_eq!(krc("limit_violations") + krc("mirror_mismatches"), 0.0, "{}", o.krc);
    assert_eq!(krc("max_monitor_motion_rad"), 0.0);
    // The faults happened: the KRC left CMD and came back.
    assert!(krc("mon_drops") >= 1.0 && krc("cmd_entries") >= 2.0, "{}", o.krc);
    let link = |k: &str| o.link[k].as_u64().unwrap_or_else(|| panic!("{k} in {}", o.link));
    assert!(link("resyncs") >= 2, "{}", o.link);
    let v = &o.summary["bound_violations"];
    assert_eq!(
        (v["position"].as_u64(), v["velocity"].as_u64(), v["acceleration"].as_u64()),
        (Some(0), Some(0), Some(0))
    );
}

#[test]
fn a_krc_that_goes_silent_ends_the_run_with_an_error() {
    let _lock = loopback_lock();
    let listen = free_address();
    let out = std::env::temp_dir().join(format!("tandem-fri-silent-{}", std::process::id()));
    let (mut run, mut stderr, _) = start_linked_run(&listen, &out, &["--fri-timeout", "0.5"]);
    // 600 cycles of a KRC (3 s: monitor, then command mode), then silence.
    let krc = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["krc-sim", "--remote", &listen, "--quiet", "--cycles=600", "--cycle-ms=5"])
        .output()
        .unwrap();
    assert!(krc.status.success());
    let status = run.wait().unwrap();
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    assert!(!status.success(), "the run must fail: {rest}");
    assert!(rest.contains("the KRC stopped sending"), "{rest}");
    // The partial run's outputs are written.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let t = summary["sim_time_s"].as_f64().unwrap();
    assert!(t > 0.2 && t < 3.0, "simulated {t} s");
    let _ = std::fs::remove_dir_all(&out);
}
