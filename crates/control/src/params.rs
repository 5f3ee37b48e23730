//! Controller parameters (`docs/equations.md`, "Parameters"), read from a
//! versioned TOML table; every default is the paper's value unless documented otherwise.

use serde::{Deserialize, Serialize};

/// The operator's mode (the mixed-reality menu).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The target is `d` in front of the face along the line of sight (2).
    Follow,
    /// The target runs a circle of radius `r` around the follow target, in the plane
    /// orthogonal to the line of sight (3)–(4).
    Circle,
    /// The target is frozen; avoidance stays active.
    Stop,
}

impl Mode {
    /// The mode's name as in files and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Follow => "follow",
            Mode::Circle => "circle",
            Mode::Stop => "stop",
        }
    }
}

/// ISO/TS 15066 speed and separation monitoring inputs (`docs/equations.md`, "SSM").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SsmParams {
    /// Human approach speed `v_h` (m/s) (1.6 when not measured).
    pub v_human: f64,
    /// Robot reaction time `T_r` (s): sensing + processing + communication + one cycle.
    pub t_reaction: f64,
    /// Robot stopping time `T_s` (s).
    pub t_stop: f64,
    /// Intrusion distance `C` (m) (ISO 13855).
    pub intrusion: f64,
    /// Person position uncertainty `Z_d` (m).
    pub z_person: f64,
    /// Robot position uncertainty `Z_r` (m).
    pub z_robot: f64,
    /// Cap the end-effector speed by the SSM speed limit at the measured clearance.
    pub limit_speed: bool,
}

impl Default for SsmParams {
    fn default() -> Self {
        SsmParams {
            v_human: 1.6,
            t_reaction: 0.1,
            t_stop: 0.3,
            intrusion: 0.2,
            z_person: 0.05,
            z_robot: 0.01,
            limit_speed: false,
        }
    }
}

/// Every parameter of the controller step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {
    /// Control period `T` (s) (5 ms; 1 ms–10 ms supported).
    pub period: f64,
    /// Danger threshold `ρ` (m) on a control point's clearance.
    pub rho: f64,
    /// Sigmoid shape `α` of (13) and (21).
    pub alpha: f64,
    /// Maximum repulsion magnitude `v_max,rep` (m/s) (13).
    pub v_max_rep: f64,
    /// Maximum Cartesian speed of the end-effector task `v_max` (m/s) (19).
    pub v_max: f64,
    /// Speed gain `k_p` of (19) (1/s).
    pub k_p: f64,
    /// Speed smoothing `k_d` of (19).
    pub k_d: f64,
    /// Task velocity → acceleration gain `k_v` of (20) (1/s).
    pub k_v: f64,
    /// Pointing gradient gain `k_g` of (28).
    pub k_g: f64,
    /// Self-motion damping `D` of (28) (1/s); `None` = `2 √k_g · max(sin θ_d, 0.05)`: critical
    /// damping of the gradient flow `q̈ = −D q̇ − k_g ∇H` at the cone, where the cost's
    /// curvature in θ is `sin² θ_d` (docs/controller.md).
    pub damping: Option<f64>,
    /// Target distance `d` in front of the head (m) (2). Default 0.3: see docs/controller.md.
    pub d: f64,
    /// Circle radius `r` (m) (4).
    pub circle_radius: f64,
    /// Circle period `T_circle` (s): `s(t) = 2π t / T_circle`.
    pub circle_period: f64,
    /// Task limit sphere radius `r_s` (m) (Algorithm 1), centred at the shoulder joint.
    pub sphere_radius: f64,
    /// Relaxed pointing half-angle `θ_d` (deg) (7): 5 for inspection, 90 to keep a tool away.
    pub theta_d_deg: f64,
    /// The mode at start.
    pub mode: Mode,
    /// The control point that is the end-effector (its repulsion enters (17); it is left out of
    /// the body bounds (22)–(23)).
    pub ee_point: String,
    /// A head sample older than this is stale (s).
    pub head_max_age: f64,
    /// How long the last valid target is kept when the head is lost, before stopping (s).
    pub head_grace: f64,
    /// The fastest a head can move (m/s); a sample implying more is an outlier.
    pub head_max_speed: f64,
    /// Allowance added to the outlier test (tracker noise) (m).
    pub head_jump_margin: f64,
    /// Depth data older than this triggers the monitored stop (s).
    pub depth_max_age: f64,
    /// `|J_cᵢᵀ u_min| ≤` this (m/rad): joint i does not move the control point toward the
    /// obstacle, its bound is not changed (23).
    pub influence_epsilon: f64,
    /// Contact margin `D_c` (m): at a clearance `D_min ≤ D_c` a body point's risk is 1, so the
    /// velocity bound toward its obstacle is 0 (23) instead of the sigmoid's `1 − f(D) > 0`,
    /// which lets an arm the task drags creep into what it touches (`docs/equations.md`, C10).
    /// Default 0.04: the self-removal padding (0.03, an obstacle that close to the robot is
    /// erased with it) + 0.01. 0.10 also covers the self-removal's depth margin: about half
    /// the contacts on the campaign, no avoidance by redundancy within 10 cm
    /// (`docs/validation.md`, "A wider contact margin, as a setting").
    pub contact_margin: f64,
    /// Relative rank tolerance of the SNS solver's pseudoinverse: task directions whose
    /// singular value is below this fraction of the largest are treated as lost (a singular
    /// arm), so the command stays bounded near singularities (docs/controller.md).
    pub rank_tolerance: f64,
    /// ISO/TS 15066 speed and separation monitoring.
    pub ssm: SsmParams,
}

impl Default for ControllerParams {
    fn default() -> Self {
        ControllerParams {
            period: 0.005,
            rho: 0.3,
            alpha: 5.0,
            v_max_rep: 1.5,
            v_max: 0.4,
            k_p: 0.5,
            k_d: 0.05,
            k_v: 200.0,
            k_g: 10.0,
            damping: None,
            d: 0.3,
            circle_radius: 0.2,
            circle_period: 8.0,
            sphere_radius: 1.0,
            theta_d_deg: 5.0,
            mode: Mode::Follow,
            ee_point: "tool_tip".into(),
            head_max_age: 0.1,
            head_grace: 1.0,
            head_max_speed: 3.0,
            head_jump_margin: 0.05,
            depth_max_age: 0.1,
            influence_epsilon: 1e-3,
            contact_margin: 0.04,
            rank_tolerance: 1e-3,
            ssm: SsmParams::default(),
        }
    }
}

/// A parameter outside its valid range, or naming what the robot does not have.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A number outside its range.
    #[error("controller parameter `{name}` = {value}: {why}")]
    Range {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        why: &'static str,
    },
    /// `ee_point` names no control point of the robot (the end-effector repulsion would be
    /// silently off).
    #[error(
        "controller parameter `ee_point` = \"{name}\": the robot has no control point of that name (it has: {known})"
    )]
    UnknownControlPoint {
        /// The name given.
        name: String,
        /// The robot's control points, comma-separated.
        known: String,
    },
    /// The TOML text does not parse, or names an unknown key (the parser's message, with the
    /// line).
    #[error("controller parameters: {0}")]
    Toml(String),
}

impl ParamError {
    /// The parameter's key (`ee_point`, `ssm.t_stop`, …).
    pub fn key(&self) -> &str {
        match self {
            ParamError::Range { name, .. } => name,
            ParamError::UnknownControlPoint { .. } => "ee_point",
            ParamError::Toml(_) => "",
        }
    }
}

impl ControllerParams {
    /// The damping `D` in use.
    pub fn damping(&self) -> f64 {
        let curvature = self.theta_d_deg.to_radians().sin().max(0.05);
        self.damping.unwrap_or(2.0 * self.k_g.sqrt() * curvature)
    }

    /// Checks every value; a step is only ever run with validated parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("period", self.period),
            ("rho", self.rho),
            ("alpha", self.alpha),
            ("v_max", self.v_max),
            ("k_p", self.k_p),
            ("k_v", self.k_v),
            ("circle_period", self.circle_period),
            ("sphere_radius", self.sphere_radius),
            ("head_max_age", self.head_max_age),
            ("head_max_speed", self.head_max_speed),
            ("depth_max_age", self.depth_max_age),
            ("ssm.t_reaction", self.ssm.t_reaction),
            ("ssm.t_stop", self.ssm.t_stop),
            ("rank_tolerance", self.rank_tolerance),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError::Range { name, value, why: "must be finite and > 0" });
            }
        }
        let non_negative = [
            ("v_max_rep", self.v_max_rep),
            ("k_d", self.k_d),
            ("k_g", self.k_g),
            ("damping", self.damping()),
            ("d", self.d),
            ("circle_radius", self.circle_radius),
            ("head_grace", self.head_grace),
            ("head_jump_margin", self.head_jump_margin),
            ("influence_epsilon", self.influence_epsilon),
            ("contact_margin", self.contact_margin),
            ("ssm.v_human", self.ssm.v_human),
            ("ssm.intrusion", self.ssm.intrusion),
            ("ssm.z_person", self.ssm.z_person),
            ("ssm.z_robot", self.ssm.z_robot),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ParamError::Range { name, value, why: "must be finite and ≥ 0" });
            }
        }
        if !(0.001..=0.01).contains(&self.period) {
            return Err(ParamError::Range {
                name: "period",
                value: self.period,
                why: "must be 1–10 ms",
            });
        }
        Self::check_theta_d(self.theta_d_deg)?;
        if self.contact_margin >= self.rho {
            return Err(ParamError::Range {
                name: "contact_margin",
                value: self.contact_margin,
                why: "must be < rho",
            });
        }
        if self.k_d >= 1.0 {
            return Err(ParamError::Range {
                name: "k_d",
                value: self.k_d,
                why: "must be < 1 (19) ",
            });
        }
        Ok(())
    }

    /// [`Self::validate`], and that every name refers to something `model` has (`ee_point`):
    /// what the controller checks when it is built and when its parameters are replaced.
    pub fn validate_for(&self, model: &tandem_model::RobotModel) -> Result<(), ParamError> {
        self.validate()?;
        if !model.control_points.iter().any(|c| c.name == self.ee_point) {
            let known: Vec<&str> = model.control_points.iter().map(|c| c.name.as_str()).collect();
            return Err(ParamError::UnknownControlPoint {
                name: self.ee_point.clone(),
                known: known.join(", "),
            });
        }
        Ok(())
    }

    /// Checks a relaxed pointing half-angle `θ_d` (deg): in [0, 180] (the rule
    /// [`ControllerParams::validate`] applies), without building a parameter set.
    pub fn check_theta_d(theta_d_deg: f64) -> Result<(), ParamError> {
        if !(0.0..=180.0).contains(&theta_d_deg) {
            return Err(ParamError::Range {
                name: "theta_d_deg",
                value: theta_d_deg,
                why: "must be in [0, 180] degrees",
            });
        }
        Ok(())
    }

    /// Parses a TOML table of parameters (unknown keys are errors, with the line).
    pub fn from_toml_str(text: &str) -> Result<Self, ParamError> {
        let p: ControllerParams =
            toml::from_str(text).map_err(|e| ParamError::Toml(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }
}
