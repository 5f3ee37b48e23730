//! The simulated robot: position-controlled at the control period (like KUKA FRI's joint
//! position mode): each cycle it moves to the commanded joint positions. It checks every joint
//! bound on the commanded motion — position, velocity `(q_{k+1} − q_k)/T`, acceleration
//! `(q_{k+1} − 2q_k + q_{k−1})/T²` — and counts violations; it never clips.

use tandem_model::{MAX_DOF, RobotModel};

/// Relative tolerance of the bound checks (floating-point rounding of the integration).
const TOLERANCE: f64 = 1e-6;

/// Counts of bound violations (joint-cycles).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Violations {
    /// Position outside `\[lower, upper\]`.
    pub position: u64,
    /// `|q̇| > v_max`.
    pub velocity: u64,
    /// `|q̈| > a_max`.
    pub acceleration: u64,
}

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// Wrong number of joints.
    #[error("command has {got} joints, the robot {expected}")]
    Length {
        /// The robot's joints.
        expected: usize,
        /// The command's.
        got: usize,
    },
    /// A NaN or infinite command (the robot holds its position, like a KRC that faults).
    #[error("non-finite joint command")]
    NotFinite,
}

/// The robot's state.
#[derive(Debug, Clone)]
pub struct SimRobot {
    n: usize,
    period: f64,
    lower: [f64; MAX_DOF],
    upper: [f64; MAX_DOF],
    v_max: [f64; MAX_DOF],
    a_max: [f64; MAX_DOF],
    q: [f64; MAX_DOF],
    v: [f64; MAX_DOF],
    violations: Violations,
}

impl SimRobot {
    /// A robot of `model` at rest at `q0`, stepped every `period`.
    pub fn new(model: &RobotModel, q0: &[f64], period: f64) -> Result<SimRobot, RobotError> {
        let n = model.dof();
        if q0.len() != n {
            return Err(RobotError::Length { expected: n, got: q0.len() });
        }
        let mut r = SimRobot {
            n,
            period,
            lower: [0.0; MAX_DOF],
            upper: [0.0; MAX_DOF],
            v_max: [0.0; MAX_DOF],
            a_max: [0.0; MAX_DOF],
            q: [0.0; MAX_DOF],
            v: [0.0; MAX_DOF],
            violations: Violations::default(),
        };
        for (j, joint) in model.joints.iter().enumerate() {
            let l = &joint.limits;
            (r.lower[j], r.upper[j], r.v_max[j], r.a_max[j]) = if joint.continuous {
                (f64::NEG_INFINITY, f64::INFINITY, l.velocity, l.acceleration)
            } else {
                (l.lower, l.upper, l.velocity, l.acceleration)
            };
        }
        r.q[..n].copy_from_slice(q0);
        Ok(r)
    }

    /// Joint positions.
    pub fn q(&self) -> &[f64] {
        &self.q[..self.n]
    }

    /// The last cycle's velocity `(q_k − q_{k−1})/T`.
    pub fn velocity(&self) -> &[f64] {
        &self.v[..self.n]
    }

    /// Violations so far.
    pub fn violations(&self) -> Violations {
        self.violations
    }

    /// Places the robot at `q` moving at `v` (an external robot's state after a re-sync):
    /// the next command is checked from there.
    pub fn resync(&mut self, q: &[f64], v: &[f64]) -> Result<(), RobotError> {
        if q.len() != self.n || v.len() != self.n {
            return Err(RobotError::Length { expected: self.n, got: q.len().min(v.len()) });
        }
        if !q.iter().chain(v).all(|x| x.is_finite()) {
            return Err(RobotError::NotFinite);
        }
        self.q[..self.n].copy_from_slice(q);
        self.v[..self.n].copy_from_slice(v);
        Ok(())
    }

    /// Moves to `command`, checking the bounds. Returns this cycle's violations.
    pub fn command(&mut self, command: &[f64]) -> Result<Violations, RobotError> {
        if command.len() != self.n {
            return Err(RobotError::Length { expected: self.n, got: command.len() });
        }
        if !command.iter().all(|x| x.is_finite()) {
            return Err(RobotError::NotFinite);
        }
        let mut now = Violations::default();
        let t = self.period;
        for (j, &c) in command.iter().enumerate() {
            let v = (c - self.q[j]) / t;
            let a = (v - self.v[j]) / t;
            let tol = |x: f64| x * (1.0 + TOLERANCE) + 1e-9;
            if c < self.lower[j] - 1e-9 || c > self.upper[j] + 1e-9 {
                now.position += 1;
            }
            if v.abs() > tol(self.v_max[j]) {
                now.velocity += 1;
            }
            if a.abs() > tol(self.a_max[j]) + 1e-6 / t {
                now.acceleration += 1;
            }
            self.q[j] = c;
            self.v[j] = v;
        }
        self.violations.position += now.position;
        self.violations.velocity += now.velocity;
        self.violations.acceleration += now.acceleration;
        Ok(now)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_of_violation_is_counted_and_nothing_clipped() {
        let model = RobotModel::builtin("lwr4").unwrap();
        let t = 0.005;
        let mut r = SimRobot::new(&model, &[0.0; 7], t).unwrap();
        // A feasible ramp: acceleration 1 rad/s² on joint 0.
        let mut q = 0.0;
        let mut v = 0.0;
        for _ in 0..100 {
            v += 1.0 * t;
            q += v * t;
            let c = [q, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
            assert_eq!(r.command(&c).unwrap(), Violations::default());
        }
        // A jump: velocity and acceleration violated, position kept as commanded.
        let jump = [q + 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let now = r.command(&jump).unwrap();
        assert_eq!((now.velocity, now.acceleration, now.position), (1, 1, 0));
        assert_eq!(r.q()[0], q + 0.1);
        // Past the position limit of joint 1 (±120°).
        let mut c = [q + 0.1, 2.1, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(r.command(&c).unwrap().position, 1);
        c[1] = f64::NAN;
        assert_eq!(r.command(&c), Err(RobotError::NotFinite));
        assert!(matches!(r.command(&[0.0; 3]), Err(RobotError::Length { .. })));
        assert_eq!(r.violations().position, 1);
    }
}
