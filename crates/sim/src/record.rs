//! What a run records: one [`Row`] per control cycle (the columns of docs/scenarios.md, "Outputs":
//! the controller's diagnostics plus the simulator's ground truth), per-obstacle ground truth, kept
//! depth frames, and the totals.

use nalgebra::Vector3;
use tandem_control::{Diagnostics, MAX_CONTROL_POINTS};
use tandem_depth::DepthImage;

use crate::robot::Violations;
use crate::scenario::Scenario;
use crate::world::World;

/// One control cycle: the controller's record of it and the simulator's ground truth (SI
/// units, world frame). The controller's quantities are named once, in
/// [`tandem_control::columns::COLUMNS`]; the ground truth's here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// The controller's diagnostics of the cycle.
    pub diag: Diagnostics,
    /// The true headset position.
    pub head_true: Vector3<f64>,
    /// Ground truth: robot ↔ person \[m\].
    pub gt_human: f64,
    /// Ground truth: robot (moving links) ↔ other obstacles \[m\].
    pub gt_obstacles: f64,
    /// Ground truth of each control point's ball against the scene of the depth frame in use.
    pub cp_truth: [f64; MAX_CONTROL_POINTS],
    /// Ground truth of each control point's ball against the scene now \[m\].
    pub cp_now: [f64; MAX_CONTROL_POINTS],
    /// Whether that nearest scene point was visible to camera 0 in the frame.
    pub cp_visible: [bool; MAX_CONTROL_POINTS],
    /// An obstacle is within ρ of a control point (ground truth, now).
    pub obstructed: bool,
    /// The target is within the arm's reach from the shoulder.
    pub reachable: bool,
    /// The operator or an obstacle is moving.
    pub moving: bool,
    /// Wall time of the controller step \[s\].
    pub step_wall_s: f64,
}

impl Row {
    /// A row of the controller's diagnostics, its ground truth not yet filled in.
    pub fn new(diag: &Diagnostics) -> Row {
        Row {
            diag: *diag,
            head_true: Vector3::repeat(f64::NAN),
            gt_human: f64::INFINITY,
            gt_obstacles: f64::INFINITY,
            cp_truth: [f64::NAN; MAX_CONTROL_POINTS],
            cp_now: [f64::NAN; MAX_CONTROL_POINTS],
            cp_visible: [false; MAX_CONTROL_POINTS],
            obstructed: false,
            reachable: true,
            moving: false,
            step_wall_s: 0.0,
        }
    }
}

/// A kept depth frame, in millimetres (0 = no reading), binned 2 × 2 (the top-left pixel of
/// each block) to keep recordings small, for the recording.
#[derive(Debug, Clone)]
pub struct RecordedFrame {
    /// Capture time \[s\].
    pub t: f64,
    /// Width \[px\].
    pub width: u32,
    /// Height \[px\].
    pub height: u32,
    /// Row-major depth \[mm\].
    pub mm: Vec<u16>,
}

impl RecordedFrame {
    /// A frame from a processed image.
    pub fn from_image(t: f64, image: &DepthImage) -> RecordedFrame {
        let (w, h) = (image.width() / 2, image.height() / 2);
        let mut mm = Vec::with_capacity((w * h) as usize);
        for v in (0..2 * h).step_by(2) {
            for u in (0..2 * w).step_by(2) {
                let z = image.get(u, v).unwrap_or(f32::INFINITY);
                mm.push(if z.is_finite() {
                    (z * 1000.0).round().clamp(0.0, 65535.0) as u16
                } else {
                    0
                });
            }
        }
        RecordedFrame { t, width: w, height: h, mm }
    }
}

/// A whole run.
#[derive(Debug, Clone)]
pub struct Record {
    /// Scenario name.
    pub scenario: String,
    /// The built-in robot's name.
    pub robot: String,
    /// Simulated duration \[s\].
    pub duration_s: f64,
    /// Control period \[s\].
    pub period: f64,
    /// Joint count.
    pub n: usize,
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Control point names.
    pub control_points: Vec<String>,
    /// Ground-truth columns: `human`, then every obstacle by name.
    pub gt_names: Vec<String>,
    /// Danger threshold ρ \[m\].
    pub rho: f64,
    /// Reach of the arm from the shoulder, `tandem_model::reach` (docs/equations.md, C11) \[m\].
    pub reach: f64,
    /// One row per cycle.
    pub rows: Vec<Row>,
    /// `gt_names.len()` values per row.
    pub gt: Vec<f64>,
    /// Kept depth frames of camera 0.
    pub frames: Vec<RecordedFrame>,
    /// Bound violations the robot counted.
    pub violations: Violations,
    /// Cycles in which the robot port's command guard replaced the command by braking.
    pub guard_interventions: u64,
    /// Wall time of the run \[s\].
    pub wall_time_s: f64,
}

impl Record {
    /// An empty record for `steps` cycles.
    pub fn new(scenario: &Scenario, world: &World, steps: usize, duration_s: f64) -> Record {
        let model = &world.model;
        let mut gt_names = vec!["human".to_owned()];
        gt_names.extend(world.obstacles.iter().map(|o| o.name.clone()));
        let reach = tandem_model::reach(model);
        Record {
            scenario: scenario.name.clone(),
            robot: scenario.robot.name.clone(),
            duration_s,
            period: scenario.controller.period,
            n: model.dof(),
            joint_names: model.joint_names().map(str::to_owned).collect(),
            control_points: model.control_points.iter().map(|c| c.name.clone()).collect(),
            gt: vec![f64::INFINITY; steps * gt_names.len()],
            gt_names,
            rho: scenario.controller.rho,
            reach,
            rows: Vec::with_capacity(steps),
            frames: Vec::new(),
            violations: Violations::default(),
            guard_interventions: 0,
            wall_time_s: 0.0,
        }
    }

    /// The ground-truth values of cycle `k`.
    pub fn gt_row(&self, k: usize) -> &[f64] {
        let m = self.gt_names.len();
        &self.gt[k * m..(k + 1) * m]
    }

    /// Room for `steps` cycles in all (after a change of period), so that the tables do not
    /// grow in the loop.
    pub fn reserve_steps(&mut self, steps: usize) {
        self.rows.reserve(steps.saturating_sub(self.rows.len()));
        let m = self.gt_names.len();
        if self.gt.len() < steps * m {
            self.gt.resize(steps * m, f64::INFINITY);
        }
    }

    /// Mutable ground-truth values of cycle `k` (the table grows to hold it).
    pub fn gt_row_mut(&mut self, k: usize) -> &mut [f64] {
        let m = self.gt_names.len();
        if self.gt.len() < (k + 1) * m {
            self.gt.resize((k + 1) * m, f64::INFINITY);
        }
        &mut self.gt[k * m..(k + 1) * m]
    }

    /// Appends a cycle.
    pub fn push(&mut self, row: Row) {
        self.rows.push(row);
    }

    /// Simulated time covered \[s\].
    pub fn sim_time_s(&self) -> f64 {
        self.rows.len() as f64 * self.period
    }
}
