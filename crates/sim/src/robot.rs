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
    use proptest::prelude::*;

    const T: f64 = 0.005;

    fn lwr4() -> (RobotModel, SimRobot) {
        let model = RobotModel::builtin("lwr4").unwrap();
        let r = SimRobot::new(&model, &[0.0; 7], T).unwrap();
        (model, r)
    }

    /// One command of joint `j` from the state `(q, v)`, the other joints at rest at 0.
    fn one(r: &mut SimRobot, j: usize, q: f64, v: f64, c: f64) -> Violations {
        let (mut qs, mut vs, mut cs) = ([0.0; 7], [0.0; 7], [0.0; 7]);
        (qs[j], vs[j], cs[j]) = (q, v, c);
        r.resync(&qs, &vs).unwrap();
        r.command(&cs).unwrap()
    }

    #[test]
    fn each_bound_is_counted_on_both_sides_just_beyond_it_and_not_just_inside() {
        let (model, mut r) = lwr4();
        let j = 3;
        let l = model.joints[j].limits;
        let (vm, am) = (l.velocity, l.acceleration);
        let kinds = |v: Violations| (v.position, v.velocity, v.acceleration);
        for side in [1.0, -1.0] {
            let edge = if side > 0.0 { l.upper } else { l.lower };
            // Position: from 10 µrad inside the limit, to 0.1 mrad beyond it (slow and smooth).
            assert_eq!(
                kinds(one(&mut r, j, edge - side * 1e-5, 0.0, edge + side * 1e-4)),
                (1, 0, 0)
            );
            assert_eq!(
                kinds(one(&mut r, j, edge - side * 1e-5, 0.0, edge - side * 1e-4)),
                (0, 0, 0)
            );
            // Velocity: moving at ±v_max, one step of (1 ± 10⁻³) v_max T (the acceleration
            // that takes, 10⁻³ v_max / T, is within its bound).
            for (f, count) in [(1.0 + 1e-3, 1), (1.0 - 1e-3, 0)] {
                let c = side * f * vm * T;
                assert_eq!(kinds(one(&mut r, j, 0.0, side * vm, c)), (0, count, 0), "{side} {f}");
            }
            // Acceleration: from rest, (1 ± 10⁻³) a_max T².
            for (f, count) in [(1.0 + 1e-3, 1), (1.0 - 1e-3, 0)] {
                let c = side * f * am * T * T;
                assert_eq!(kinds(one(&mut r, j, 0.0, 0.0, c)), (0, 0, count), "{side} {f}");
            }
        }
        // Nothing is clipped: the position is the command, also beyond the limit.
        one(&mut r, j, l.upper, 0.0, l.upper + 1e-4);
        assert_eq!(r.q()[j], l.upper + 1e-4);
        let mut c = [0.0; 7];
        c[1] = f64::NAN;
        assert_eq!(r.command(&c), Err(RobotError::NotFinite));
        assert!(matches!(r.command(&[0.0; 3]), Err(RobotError::Length { .. })));
    }

    proptest! {
        /// The counts over a random command sequence equal a brute-force count of the
        /// definitions written out here: the limits, `(q_{k+1} − q_k)/T` and
        /// `(q_{k+1} − 2q_k + q_{k−1})/T²` against the bounds. The steps are drawn away from
        /// every bound by 10⁻³ of it, so that the check's rounding tolerance plays no part.
        #[test]
        fn the_counts_are_the_definitions_counted_by_brute_force(
            steps in prop::collection::vec(prop::collection::vec(-1.6f64..1.6, 7), 1..200),
        ) {
            let (model, mut r) = lwr4();
            let mut history = vec![[0.0f64; 7], [0.0f64; 7]];
            let mut expected = Violations::default();
            for accel in &steps {
                let (q1, q0) = (history[history.len() - 1], history[history.len() - 2]);
                let mut c = [0.0; 7];
                for j in 0..7 {
                    let l = model.joints[j].limits;
                    // A random acceleration up to 1.6 a_max, then the same joint pulled back
                    // toward 0 when it runs far (so that all three kinds occur).
                    let a = accel[j] * l.acceleration - 20.0 * q1[j];
                    c[j] = 2.0 * q1[j] - q0[j] + a * T * T;
                    let v = (c[j] - q1[j]) / T;
                    let acc = (c[j] - 2.0 * q1[j] + q0[j]) / (T * T);
                    let near = |x: f64, b: f64| (x.abs() / b - 1.0).abs() < 1e-3;
                    prop_assume!(!near(v, l.velocity) && !near(acc, l.acceleration));
                    prop_assume!(!near(c[j], l.upper) && !near(c[j], l.lower));
                    expected.position += u64::from(c[j] > l.upper || c[j] < l.lower);
                    expected.velocity += u64::from(v.abs() > l.velocity);
                    expected.acceleration += u64::from(acc.abs() > l.acceleration);
                }
                r.command(&c).unwrap();
                history.push(c);
            }
            prop_assert_eq!(r.violations(), expected);
        }
    }
}
