//! Campaign profiles: the versioned TOML distribution episodes are drawn from
//! (docs/validation.md). Unknown keys are errors; every range is checked when loaded.

use std::path::Path;

use serde::Deserialize;
use tandem_control::ControllerParams;

use crate::CampaignError;

/// The profile format this build reads.
pub const FORMAT: u32 = 1;

/// The shipped profiles, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    ("default", include_str!("../profiles/default.toml")),
    ("smoke", include_str!("../profiles/smoke.toml")),
];

/// A uniform range `[low, high]`.
pub type Range = [f64; 2];

/// A whole profile.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Format version, must be [`FORMAT`].
    pub format: u32,
    /// Name (recorded in `campaign.json`).
    pub name: String,
    /// Version of this distribution (bumped whenever it changes).
    pub version: u32,
    /// What it covers.
    #[serde(default)]
    pub description: String,
    /// Episode duration \[s\].
    pub duration_s: Range,
    /// Length of the quiet phase some episodes end with \[s\].
    pub quiet_tail_s: f64,
    /// Probability that an episode ends with the quiet phase.
    pub quiet_tail_probability: f64,
    /// Clearance below which a cycle is a near contact \[m\].
    pub near_contact_m: f64,
    /// The robots and their nominal starts.
    pub robot: Vec<RobotChoice>,
    /// How start configurations are drawn.
    pub start: StartSpec,
    /// Where the operator looks and the cameras aim.
    pub workspace: Workspace,
    /// Depth cameras.
    pub cameras: CamerasSpec,
    /// The head tracker.
    pub tracker: TrackerSpec,
    /// The operator and the script.
    pub operator: OperatorSpec,
    /// Obstacles near the arm.
    pub obstacles: ObstaclesSpec,
    /// Operator commands (the mixed-reality menu).
    pub menu: MenuSpec,
    /// Injected faults.
    pub faults: FaultsSpec,
    /// The controller's parameters in every episode (the scenario format's `[controller]`,
    /// docs/scenarios.md); keys left out keep the shipped defaults. Not drawn: a campaign
    /// judges one configuration.
    #[serde(default)]
    pub controller: ControllerParams,
}

/// A robot and its nominal start.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotChoice {
    /// A built-in robot.
    pub name: String,
    /// Nominal start \[deg\].
    pub q0_deg: Vec<f64>,
}

/// Start configurations.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Each joint within this of its nominal value \[deg\].
    pub spread_deg: f64,
    /// Kept this far inside the joint limits \[deg\].
    pub limit_margin_deg: f64,
}

/// An axis-aligned box of the world \[m\].
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Lower corner.
    pub min: [f64; 3],
    /// Upper corner.
    pub max: [f64; 3],
}

/// Depth cameras.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamerasSpec {
    /// How many.
    pub count: [usize; 2],
    /// Horizontal distance from the base \[m\].
    pub distance_m: Range,
    /// Azimuth about the base \[deg\].
    pub azimuth_deg: Range,
    /// Height above the table top \[m\].
    pub height_m: Range,
    /// The optical axis goes through the workspace's centre moved by up to this \[m\].
    pub look_at_jitter_m: f64,
    /// Horizontal distance kept from the operator's path \[m\].
    pub keep_off_operator_m: f64,
    /// Frame rate \[Hz\].
    pub rate_hz: Range,
    /// Latency \[s\].
    pub latency_s: Range,
    /// Depth noise coefficient \[1/m\].
    pub noise_per_m2: Range,
}

/// The head tracker.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerSpec {
    /// Horizontal distance of the sensor from the base \[m\].
    pub distance_m: Range,
    /// Its azimuth \[deg\].
    pub azimuth_deg: Range,
    /// Its height above the table top \[m\].
    pub height_m: Range,
    /// Sample rate \[Hz\].
    pub rate_hz: Range,
    /// Latency \[s\].
    pub latency_s: Range,
    /// Position noise σ \[m\].
    pub position_noise_m: Range,
    /// Rotation noise σ \[deg\].
    pub rotation_noise_deg: Range,
}

/// The operator.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorSpec {
    /// Body height \[m\].
    pub height_m: Range,
    /// Build.
    pub build: Range,
    /// Where they stand: horizontal distance from the base \[m\].
    pub distance_m: Range,
    /// Where they stand: azimuth \[deg\].
    pub azimuth_deg: Range,
    /// Pause between actions \[s\].
    pub pause_s: Range,
    /// Peak walking speed \[m/s\].
    pub walk_speed_mps: Range,
    /// Peak hand speed \[m/s\].
    pub hand_speed_mps: Range,
    /// How long a reaching hand stays \[s\].
    pub hold_s: Range,
    /// The hand's target is this far around the aimed link point \[m\].
    pub reach_jitter_m: f64,
    /// Weight of a walk.
    pub walk_weight: f64,
    /// Weight of a look somewhere else.
    pub look_weight: f64,
    /// Weight of a reach.
    pub reach_weight: f64,
    /// Probability that a reach uses both hands.
    pub two_hands_probability: f64,
}

/// Obstacles near the arm.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstaclesSpec {
    /// How many (besides the table).
    pub count: [usize; 2],
    /// Probability that one moves.
    pub moving_probability: f64,
    /// Half extent or radius \[m\].
    pub size_m: Range,
    /// Clearance to the aimed link \[m\].
    pub clearance_m: Range,
    /// A moving one comes from this far \[m\].
    pub travel_m: Range,
    /// Its speed \[m/s\].
    pub speed_mps: Range,
    /// How long it stays \[s\].
    pub hold_s: Range,
}

/// Menu changes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MenuSpec {
    /// How many (bursts add to them).
    pub changes: [usize; 2],
    /// Probability that a change comes with 1–3 more within 0.5 s.
    pub burst_probability: f64,
    /// Probability of circle.
    pub circle_probability: f64,
    /// Probability of stop (follow otherwise).
    pub stop_probability: f64,
    /// Probability that a change sets θ_d too.
    pub theta_d_probability: f64,
    /// θ_d \[deg\].
    pub theta_d_deg: Range,
}

/// Faults.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsSpec {
    /// How many.
    pub count: [usize; 2],
    /// Duration \[s\].
    pub duration_s: Range,
    /// Probability that a fault starts inside the previous one.
    pub overlap_probability: f64,
}

impl Profile {
    /// Parses and checks a profile; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Profile, CampaignError> {
        let p: Profile = toml::from_str(text).map_err(|e| CampaignError::Profile {
            origin: origin.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        p.check()
            .map_err(|message| CampaignError::Profile { origin: origin.to_owned(), message })?;
        Ok(p)
    }

    /// A profile file if it exists, else a shipped profile by name.
    pub fn resolve(name_or_path: &str) -> Result<Profile, CampaignError> {
        let path = Path::new(name_or_path);
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| CampaignError::Profile {
                origin: path.display().to_string(),
                message: e.to_string(),
            })?;
            return Profile::from_toml_str(&text, &path.display().to_string());
        }
        match BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, text)) => Profile::from_toml_str(text, &format!("profile `{n}`")),
            None => Err(CampaignError::Profile {
                origin: name_or_path.to_owned(),
                message: format!(
                    "no such file or shipped profile (shipped: {})",
                    BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
                ),
            }),
        }
    }

    fn check(&self) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "format {} is not supported (this build reads {FORMAT})",
                self.format
            ));
        }
        let ranges: [(&str, Range, f64); 31] = [
            ("duration_s", self.duration_s, 0.1),
            ("cameras.distance_m", self.cameras.distance_m, 0.0),
            ("cameras.azimuth_deg", self.cameras.azimuth_deg, -360.0),
            ("cameras.height_m", self.cameras.height_m, -10.0),
            ("cameras.rate_hz", self.cameras.rate_hz, 1.0),
            ("cameras.latency_s", self.cameras.latency_s, 0.0),
            ("cameras.noise_per_m2", self.cameras.noise_per_m2, 0.0),
            ("tracker.distance_m", self.tracker.distance_m, 0.0),
            ("tracker.azimuth_deg", self.tracker.azimuth_deg, -360.0),
            ("tracker.height_m", self.tracker.height_m, -10.0),
            ("tracker.rate_hz", self.tracker.rate_hz, 1.0),
            ("tracker.latency_s", self.tracker.latency_s, 0.0),
            ("tracker.position_noise_m", self.tracker.position_noise_m, 0.0),
            ("tracker.rotation_noise_deg", self.tracker.rotation_noise_deg, 0.0),
            ("operator.height_m", self.operator.height_m, 1.0),
            ("operator.build", self.operator.build, 0.6),
            ("operator.distance_m", self.operator.distance_m, 0.0),
            ("operator.azimuth_deg", self.operator.azimuth_deg, -360.0),
            ("operator.pause_s", self.operator.pause_s, 0.05),
            ("operator.walk_speed_mps", self.operator.walk_speed_mps, 0.01),
            ("operator.hand_speed_mps", self.operator.hand_speed_mps, 0.01),
            ("operator.hold_s", self.operator.hold_s, 0.0),
            ("obstacles.size_m", self.obstacles.size_m, 0.001),
            ("obstacles.clearance_m", self.obstacles.clearance_m, 0.0),
            ("obstacles.travel_m", self.obstacles.travel_m, 0.0),
            ("obstacles.speed_mps", self.obstacles.speed_mps, 0.001),
            ("obstacles.hold_s", self.obstacles.hold_s, 0.0),
            ("menu.theta_d_deg", self.menu.theta_d_deg, 0.0),
            ("faults.duration_s", self.faults.duration_s, 0.001),
            ("workspace.x", [self.workspace.min[0], self.workspace.max[0]], -10.0),
            ("workspace.y", [self.workspace.min[1], self.workspace.max[1]], -10.0),
        ];
        for (key, [a, b], floor) in ranges {
            if !(a.is_finite() && b.is_finite() && floor <= a && a <= b) {
                return Err(format!("`{key}` = [{a}, {b}]: needs {floor} ≤ low ≤ high, finite"));
            }
        }
        let probabilities = [
            ("quiet_tail_probability", self.quiet_tail_probability),
            ("operator.two_hands_probability", self.operator.two_hands_probability),
            ("obstacles.moving_probability", self.obstacles.moving_probability),
            ("menu.burst_probability", self.menu.burst_probability),
            ("menu.circle_probability", self.menu.circle_probability),
            ("menu.stop_probability", self.menu.stop_probability),
            ("menu.theta_d_probability", self.menu.theta_d_probability),
            ("faults.overlap_probability", self.faults.overlap_probability),
        ];
        for (key, p) in probabilities {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("`{key}` = {p}: a probability is in [0, 1]"));
            }
        }
        if self.menu.circle_probability + self.menu.stop_probability > 1.0 {
            return Err("`menu.circle_probability` + `menu.stop_probability` exceed 1".into());
        }
        let weights =
            [self.operator.walk_weight, self.operator.look_weight, self.operator.reach_weight];
        if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            || weights.iter().sum::<f64>() <= 0.0
        {
            return Err("`operator.*_weight`: finite, ≥ 0, not all 0".into());
        }
        for (key, [a, b]) in [
            ("cameras.count", self.cameras.count),
            ("obstacles.count", self.obstacles.count),
            ("menu.changes", self.menu.changes),
            ("faults.count", self.faults.count),
        ] {
            if a > b {
                return Err(format!("`{key}` = [{a}, {b}]: low > high"));
            }
        }
        if self.cameras.count[1] > tandem_sim::sim::MAX_CAMERAS {
            return Err(format!("`cameras.count`: at most {}", tandem_sim::sim::MAX_CAMERAS));
        }
        if self.robot.is_empty() {
            return Err("`robot`: at least one".into());
        }
        for r in &self.robot {
            let model = tandem_model::RobotModel::builtin(&r.name)
                .map_err(|e| format!("`robot` `{}`: {e}", r.name))?;
            if r.q0_deg.len() != model.dof() {
                return Err(format!("`robot` `{}`: q0_deg needs {} values", r.name, model.dof()));
            }
            self.controller
                .validate_for(&model)
                .map_err(|e| format!("`controller` for `{}`: {e}", r.name))?;
        }
        let scalars = [
            ("quiet_tail_s", self.quiet_tail_s),
            ("near_contact_m", self.near_contact_m),
            ("start.spread_deg", self.start.spread_deg),
            ("start.limit_margin_deg", self.start.limit_margin_deg),
            ("cameras.look_at_jitter_m", self.cameras.look_at_jitter_m),
            ("cameras.keep_off_operator_m", self.cameras.keep_off_operator_m),
            ("operator.reach_jitter_m", self.operator.reach_jitter_m),
        ];
        for (key, v) in scalars {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("`{key}` = {v}: finite and ≥ 0"));
            }
        }
        if self.duration_s[0] - self.quiet_tail_s < 1.0 {
            return Err("`duration_s`: leaves less than 1 s before the quiet phase".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_profiles_load_and_bad_ones_are_named() {
        for (name, _) in BUILTIN {
            Profile::resolve(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        let text = BUILTIN[0].1.replace("near_contact_m = 0.01", "near_contact_mm = 10");
        let e = Profile::from_toml_str(&text, "x.toml").unwrap_err().to_string();
        assert!(e.contains("near_contact_mm"), "{e}");
        let text = BUILTIN[0].1.replace("size_m = [0.04, 0.12]", "size_m = [0.12, 0.04]");
        let e = Profile::from_toml_str(&text, "x.toml").unwrap_err().to_string();
        assert!(e.contains("obstacles.size_m"), "{e}");
        for (table, needle) in [
            ("[controller]\ncontact_margin = 0.5\n", "contact_margin"),
            ("[controller]\nee_point = \"nose\"\n", "nose"),
            ("[controller]\ncontact_margn = 0.1\n", "contact_margn"),
        ] {
            let text = format!("{}\n{table}", BUILTIN[0].1);
            let e = Profile::from_toml_str(&text, "x.toml").unwrap_err().to_string();
            assert!(e.contains(needle), "{table}: {e}");
        }
    }
}
