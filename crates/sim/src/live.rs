//! Glue for running the simulated robot under the real-time runtime
//! ([`tandem_control::runtime::Runtime`]): the live-inputs path of `tandem serve` without
//! hardware.

use tandem_control::StepOutput;
use tandem_control::runtime::RobotPort;

use crate::robot::SimRobot;

/// The simulated position-controlled robot as a runtime [`RobotPort`]: the measured state is
/// the robot's, every command moves it. A command it refuses (wrong length, non-finite) leaves
/// it where it is, and is counted.
pub struct SimRobotPort {
    robot: SimRobot,
    /// Commands the robot refused.
    pub refused: u64,
}

impl SimRobotPort {
    /// Wraps `robot`.
    pub fn new(robot: SimRobot) -> SimRobotPort {
        SimRobotPort { robot, refused: 0 }
    }
}

impl RobotPort for SimRobotPort {
    fn read_state(&mut self, _t: f64, q: &mut [f64], qd: &mut [f64]) -> bool {
        if q.len() != self.robot.q().len() || qd.len() != q.len() {
            return false;
        }
        q.copy_from_slice(self.robot.q());
        qd.copy_from_slice(self.robot.velocity());
        true
    }

    fn send_command(&mut self, _t: f64, command: &StepOutput) {
        if self.robot.command(command.q()).is_err() {
            self.refused += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use tandem_model::RobotModel;

    use super::*;

    #[test]
    fn port_reports_the_robot_state_and_moves_it() {
        let model = RobotModel::builtin("lwr4").unwrap();
        let q0 = [0.1, -0.3, 0.0, 1.5, 0.0, -0.6, 0.0];
        let mut port = SimRobotPort::new(SimRobot::new(&model, &q0, 0.005).unwrap());
        let (mut q, mut qd) = ([0.0; 7], [1.0; 7]);
        assert!(port.read_state(0.0, &mut q, &mut qd));
        assert_eq!(q, q0);
        assert_eq!(qd, [0.0; 7]);
        assert!(!port.read_state(0.0, &mut [0.0; 6], &mut [0.0; 6]));
        let mut cmd = StepOutput { n: 7, ..StepOutput::default() };
        cmd.q[..7].copy_from_slice(&q0);
        cmd.q[0] += 1e-4;
        port.send_command(0.0, &cmd);
        port.read_state(0.005, &mut q, &mut qd);
        assert_eq!(q[0], q0[0] + 1e-4);
        assert!((qd[0] - 1e-4 / 0.005).abs() < 1e-12);
        cmd.q[1] = f64::NAN;
        port.send_command(0.005, &cmd);
        assert_eq!(port.refused, 1);
        port.read_state(0.01, &mut q, &mut qd);
        assert_eq!(q[1], q0[1]);
    }
}
