//! The body's collision risk as joint velocity bounds, equations (21)–(23).

use nalgebra::Vector3;
use tandem_model::MAX_DOF;

/// The risk-shaped velocity bounds of one step, and the per-joint scaling factors the paper
/// plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiskBounds {
    /// Scale `1 − f` of the positive velocity bound, per joint (1 = unchanged).
    pub scale_positive: [f64; MAX_DOF],
    /// Scale `1 − f` of the negative velocity bound, per joint.
    pub scale_negative: [f64; MAX_DOF],
}

impl Default for RiskBounds {
    fn default() -> Self {
        RiskBounds { scale_positive: [1.0; MAX_DOF], scale_negative: [1.0; MAX_DOF] }
    }
}

impl RiskBounds {
    /// No reduction.
    pub fn reset(&mut self) {
        *self = RiskBounds::default();
    }

    /// Adds one control point's constraint: its position Jacobian columns `jacobian[..n]`, the
    /// direction toward its nearest obstacle `u_min` (world) and its risk `f` (21). With
    /// `h = J_cᵀ u_min f` (22): `h_i > 0` reduces the positive bound of joint i to
    /// `(1 − f)` of the robot's own, `h_i < 0` the negative one (23); `|J_cᵢᵀ u_min| ≤ ε`
    /// leaves joint i alone. Over several points the largest reduction wins.
    pub fn add_point(
        &mut self,
        jacobian: &[Vector3<f64>],
        u_min: &Vector3<f64>,
        risk: f64,
        epsilon: f64,
    ) {
        if risk.is_nan() || risk <= 0.0 {
            return;
        }
        let scale = (1.0 - risk).clamp(0.0, 1.0);
        for (i, column) in jacobian.iter().enumerate() {
            let influence = column.dot(u_min);
            if influence > epsilon {
                self.scale_positive[i] = self.scale_positive[i].min(scale);
            } else if influence < -epsilon {
                self.scale_negative[i] = self.scale_negative[i].min(scale);
            }
        }
    }

    /// Holds in both directions every joint that moves the arm where a body is inside a control
    /// point's ball (`columns`: the arm's velocity there per unit joint speed, norm above
    /// `epsilon`) unless it moves it away from `u_min` at velocity `qd` by more than `epsilon`
    /// per unit joint speed (C12): a turn that only slides the arm along the body is held. A
    /// joint moving it away may go on, not faster and not back: its bound in its direction is
    /// its current speed (of its limit `v_max`), the other one 0.
    pub fn freeze_point(
        &mut self,
        columns: &[Vector3<f64>],
        u_min: &Vector3<f64>,
        qd: &[f64],
        v_max: &[f64],
        epsilon: f64,
    ) {
        for (i, ((column, &v), &limit)) in columns.iter().zip(qd).zip(v_max).enumerate() {
            if column.norm() <= epsilon {
                continue;
            }
            let (positive, negative) = if column.dot(u_min) * v >= -epsilon * v.abs() {
                (0.0, 0.0)
            } else if v > 0.0 {
                ((v / limit).min(1.0), 0.0)
            } else {
                (0.0, (-v / limit).min(1.0))
            };
            self.scale_positive[i] = self.scale_positive[i].min(positive);
            self.scale_negative[i] = self.scale_negative[i].min(negative);
        }
    }

    /// The per-joint factor the paper plots as "joint limit scaling": the smaller of the two.
    pub fn scale(&self, i: usize) -> f64 {
        self.scale_positive[i].min(self.scale_negative[i])
    }

    /// The velocity bounds `[−Q̇max (1 − f⁻), Q̇max (1 − f⁺)]` of joint i.
    pub fn velocity_bounds(&self, i: usize, v_max: f64) -> (f64, f64) {
        (-v_max * self.scale_negative[i], v_max * self.scale_positive[i])
    }
}
