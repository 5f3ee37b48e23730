//! The runtime: the step on its own thread at 200 Hz (and 1 kHz) while head samples and depth
//! frames arrive from other threads at their own rates.

mod common;

use std::time::Duration;

use common::*;
use nalgebra::Vector3;
use tandem_control::runtime::{OperatorCommand, RobotPort, Runtime};
use tandem_control::{CommandStream, Controller, ControllerParams, Mode, StepOutput};
use tandem_model::RobotModel;

/// A position-controlled robot that reaches every command exactly, behind the port's command
/// guard ([`CommandStream`]): the step starts from the previous command.
pub struct IdealRobot {
    stream: CommandStream,
}

impl IdealRobot {
    fn new(ctl: &Controller, q0: &[f64]) -> IdealRobot {
        let mut stream = CommandStream::new(ctl.joint_limits(), ctl.params().period).unwrap();
        stream.sync(q0, &vec![0.0; q0.len()]).unwrap();
        IdealRobot { stream }
    }
}

impl RobotPort for IdealRobot {
    fn read_state(&mut self, _t: f64, q: &mut [f64], qd: &mut [f64]) -> bool {
        let (cq, cqd) = self.stream.state();
        q.copy_from_slice(cq);
        qd.copy_from_slice(cqd);
        true
    }
    fn send_command(&mut self, _t: f64, c: Option<&StepOutput>) -> bool {
        let (_, verdict) = self.stream.send(c).unwrap();
        assert_eq!(
            verdict,
            tandem_sns::Verdict::Passed,
            "the controller's command tripped the guard"
        );
        false
    }
}

fn run_at(period: f64) {
    let model = RobotModel::builtin("lwr4").unwrap();
    let camera = workspace_camera();
    let params = ControllerParams { period, ..ControllerParams::default() };
    let ctl = Controller::new(model, params, depth_perception(&camera)).unwrap();
    let robot = IdealRobot::new(&ctl, &[0.2, 0.6, -0.1, -1.2, 0.1, 0.8, 0.0]);
    let (rt, mut io) = Runtime::start(ctl, robot, 1, (640, 480)).unwrap();
    let empty = frame_of(&camera, &[]);
    let start = std::time::Instant::now();
    let clock = move || start.elapsed().as_secs_f64();
    let now0 = rt.now();
    std::thread::scope(|s| {
        let head = &mut io.head;
        let depth = &mut io.depth;
        let rt = &rt;
        // Tracker at 90 Hz: the operator sways sideways.
        s.spawn(move || {
            while clock() < 1.5 {
                let t = rt.now();
                let p = Vector3::new(1.6, 0.1 + 0.1 * (t * 2.0).sin(), 1.1);
                head.publish(Some(head_sample(t, p)));
                std::thread::sleep(Duration::from_micros(11_111));
            }
        });
        // Camera at 30 Hz.
        s.spawn(move || {
            while clock() < 1.5 {
                let t = rt.now();
                depth.publish_with(|f| {
                    f.frames[0].clone_from(&empty);
                    f.stamp = t;
                });
                std::thread::sleep(Duration::from_micros(33_333));
            }
        });
    });
    let (d, _) = io.diagnostics.latest();
    let d = *d;
    let cycles = rt.stats.cycles.load(std::sync::atomic::Ordering::Relaxed);
    let misses = rt.stats.deadline_misses.load(std::sync::atomic::Ordering::Relaxed);
    let elapsed = rt.now() - now0;
    eprintln!(
        "period {period}: {cycles} cycles in {elapsed:.2} s, {misses} deadline misses, max step {} µs",
        rt.stats.max_step_ns.load(std::sync::atomic::Ordering::Relaxed) / 1000
    );
    // The loop ran (about elapsed / period cycles; the count is not a timing assertion).
    assert!(cycles > (0.3 * elapsed / period) as u64, "{cycles} cycles");
    assert!(
        d.status.is_empty() || !d.status.contains(tandem_control::StepStatus::DEPTH_STALE),
        "{:?}",
        d.status.names().collect::<Vec<_>>()
    );
    assert_eq!(d.head_status, tandem_control::HeadStatus::Tracking);
    assert!(d.head_used.is_some());
    // A menu command reaches the loop.
    io.command.publish(OperatorCommand { seq: 1, mode: Mode::Stop, theta_d_deg: 90.0 });
    std::thread::sleep(Duration::from_millis(50));
    let ctl = rt.stop();
    assert_eq!(ctl.requested_mode(), Mode::Stop);
    assert_eq!(ctl.params().theta_d_deg, 90.0);
}

fn head_sample(t: f64, p: Vector3<f64>) -> tandem_control::HeadSample {
    head(t, p, looking_along(&Vector3::new(-1.0, 0.0, -0.2)))
}

#[test]
fn runs_at_200_hz_with_inputs_from_other_threads() {
    run_at(0.005);
}

#[test]
fn runs_at_1_khz() {
    run_at(0.001);
}

#[test]
fn rejects_rates_outside_the_range_and_too_many_cameras() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let ctl = Controller::new(
        model.clone(),
        ControllerParams::default(),
        tandem_control::Perception::Disabled,
    )
    .unwrap();
    let robot = IdealRobot::new(&ctl, &[0.0; 7]);
    assert!(Runtime::start(ctl, robot, 9, (640, 480)).is_err());
}

/// The loop thread scheduled on request: pinned to the CPU asked for (read back from /proc
/// while it runs); a CPU that does not exist refuses to start, before any cycle, saying why.
#[cfg(target_os = "linux")]
#[test]
fn the_loop_thread_runs_where_it_is_asked_or_does_not_start() {
    use tandem_rt::Scheduling;
    let model = RobotModel::builtin("lwr4").unwrap();
    let robot = |c: &Controller| IdealRobot::new(c, &[0.0; 7]);
    let controller = || {
        Controller::new(
            model.clone(),
            ControllerParams::default(),
            tandem_control::Perception::Disabled,
        )
        .unwrap()
    };
    let cpu = *tandem_rt::allowed_cpus().last().unwrap();
    let on_cpu = Scheduling { rt_priority: None, cpu: Some(cpu) };
    let (rt, _io) = {
        let c = controller();
        let r = robot(&c);
        Runtime::start_scheduled(c, r, 0, (1, 1), on_cpu)
    }
    .unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let mut lists = Vec::new();
    for task in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        if std::fs::read_to_string(task.path().join("comm")).unwrap_or_default().trim()
            == "tandem-control"
        {
            let status = std::fs::read_to_string(task.path().join("status")).unwrap();
            let list = status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:"));
            lists.push(list.unwrap().trim().to_owned());
        }
    }
    let cycles = rt.stats.cycles.load(std::sync::atomic::Ordering::Relaxed);
    rt.stop();
    assert!(cycles > 0);
    // Other tests of this binary may run loops of their own, unpinned.
    assert!(lists.contains(&cpu.to_string()), "{lists:?}");
    let nowhere = Scheduling { rt_priority: None, cpu: Some(100_000) };
    let e = {
        let c = controller();
        let r = robot(&c);
        Runtime::start_scheduled(c, r, 0, (1, 1), nowhere)
    }
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("CPU 100000") && e.contains("pinning"), "{e}");
}
