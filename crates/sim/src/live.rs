//! Glue for running the simulated robot under the real-time runtime
//! ([`tandem_control::runtime::Runtime`]): the live-inputs path of `tandem serve` without
//! hardware.

use std::sync::Arc;

use tandem_control::runtime::RobotPort;
use tandem_control::{CommandStream, PortCounters, StepOutput};
use tandem_sns::{GuardError, JointBounds, Verdict};

use crate::robot::SimRobot;

/// The simulated position-controlled robot as a runtime [`RobotPort`], like any
/// position-controlled arm: the step starts from the previous command, every command passes
/// the port's guard ([`CommandStream`]) and moves the robot. A command the robot still
/// refuses (wrong length) leaves it where it is, and is counted.
pub struct SimRobotPort {
    robot: SimRobot,
    stream: CommandStream,
    /// Commands the robot refused.
    pub refused: u64,
}

impl SimRobotPort {
    /// Wraps `robot`, whose joints have `limits` (the controller's), at `period` (s); the
    /// command stream starts where the robot is, at rest.
    pub fn new(robot: SimRobot, limits: &[JointBounds], period: f64) -> Result<Self, GuardError> {
        let mut stream = CommandStream::new(limits, period)?;
        let rest = [0.0; tandem_model::MAX_DOF];
        stream.sync(robot.q(), &rest[..robot.q().len()])?;
        Ok(SimRobotPort { robot, stream, refused: 0 })
    }

    /// The port's live counters (guard interventions).
    pub fn counters(&self) -> Arc<PortCounters> {
        self.stream.counters().clone()
    }

    /// The simulated robot.
    pub fn robot(&self) -> &SimRobot {
        &self.robot
    }
}

impl RobotPort for SimRobotPort {
    fn read_state(&mut self, _t: f64, q: &mut [f64], qd: &mut [f64]) -> bool {
        let (cq, cqd) = self.stream.state();
        if q.len() != cq.len() || qd.len() != q.len() {
            return false;
        }
        q.copy_from_slice(cq);
        qd.copy_from_slice(cqd);
        true
    }

    fn send_command(&mut self, _t: f64, command: Option<&StepOutput>) -> bool {
        let Ok((sent, verdict)) = self.stream.send(command) else { return false };
        if self.robot.command(sent.q()).is_err() {
            self.refused += 1;
        }
        matches!(verdict, Verdict::Braked(_))
    }
}

#[cfg(test)]
mod tests {
    use tandem_control::{Controller, ControllerParams, Perception};
    use tandem_model::RobotModel;

    use super::*;

    fn port(q0: &[f64; 7]) -> SimRobotPort {
        let model = RobotModel::builtin("lwr4").unwrap();
        let c = Controller::new(model.clone(), ControllerParams::default(), Perception::Disabled)
            .unwrap();
        SimRobotPort::new(SimRobot::new(&model, q0, 0.005).unwrap(), c.joint_limits(), 0.005)
            .unwrap()
    }

    #[test]
    fn port_steps_from_its_command_and_guards_what_moves_the_robot() {
        let q0 = [0.1, -0.3, 0.0, 1.5, 0.0, -0.6, 0.0];
        let mut port = port(&q0);
        let (mut q, mut qd) = ([0.0; 7], [1.0; 7]);
        assert!(port.read_state(0.0, &mut q, &mut qd));
        assert_eq!((q, qd), (q0, [0.0; 7]));
        assert!(!port.read_state(0.0, &mut [0.0; 6], &mut [0.0; 6]));
        // A small, smooth command passes and moves the robot.
        let mut cmd = StepOutput { n: 7, ..StepOutput::default() };
        cmd.q[..7].copy_from_slice(&q0);
        cmd.q[0] += 1e-5;
        cmd.qd[0] = 2e-3;
        assert!(!port.send_command(0.0, Some(&cmd)));
        port.read_state(0.005, &mut q, &mut qd);
        assert_eq!((q[0], qd[0]), (q0[0] + 1e-5, 2e-3));
        assert_eq!(port.robot().q()[0], q0[0] + 1e-5);
        // A NaN or a jump is braked, never sent: the robot counts no violation.
        cmd.q[1] = f64::NAN;
        assert!(port.send_command(0.005, Some(&cmd)));
        cmd.q[1] = q0[1] + 0.5;
        assert!(port.send_command(0.01, Some(&cmd)));
        assert!(port.send_command(0.015, None), "a missed cycle brakes too");
        assert_eq!(port.robot().violations(), Default::default());
        assert_eq!(port.refused, 0);
        assert_eq!(
            port.counters().guard_interventions.load(std::sync::atomic::Ordering::Relaxed),
            2
        );
    }
}
