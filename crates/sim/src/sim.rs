//! The simulation loop: at every control period, deliver the sensors' data that is due (head
//! samples, depth frames rendered from their capture time on, with the scene and the robot's
//! configuration at that time), step the controller, command the robot, and record the cycle
//! with its ground truth.
//!
//! The simulator is a set of ports around the code that runs on a robot: the operator's
//! commands, the head tracker and the cameras publish into the hand-overs of the control loop
//! ([`tandem_control::runtime::hand_overs`]), the cycle is [`LoopEnds::cycle`] (as in
//! `tandem ros`, `tandem fri` and the operator interface's live session), its command leaves
//! through the port's guard ([`CommandStream`]), and frames are cleaned of the robot at its
//! configuration at their capture time from the perception stage's [`JointHistory`] and
//! [`RobotCapsules`] with the depth engine's [`tandem_depth::FrameProcessor`] (as
//! [`tandem_control::perception::SelfRemoval`] does) — on the render threads, in parallel.
//! Only the ports differ from a deployment; time is the simulated clock.

use std::time::Instant;

use nalgebra::Vector3;
use tandem_control::perception::{JointHistory, RobotCapsules};
use tandem_control::runtime::{LatestFrame, LoopEnds, OperatorCommand, RuntimeIo, hand_overs};
use tandem_control::{
    CommandStream, Controller, ControllerParams, HeadSample, Mode, ParamError, Perception,
    StepOutput, StepStatus,
};
use tandem_depth::{DepthImage, DistanceEngine, ProcessingParams};
use tandem_model::{KinematicsData, MAX_DOF, forward_kinematics};
use tandem_sns::Verdict;

use crate::frames::{FrameFarm, FrameJob, Placement};
use crate::geometry::Solid;
use crate::record::{Record, RecordedFrame, Row};
use crate::rng::Rng;
use crate::robot::SimRobot;
use crate::scenario::{FaultKind, Scenario};
use crate::tracker::{HeadTracker, TrackerFault};
use crate::world::{World, shape_solid};

/// Why a run cannot start or had to end.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario describes something the simulator cannot build.
    #[error("scenario: {0}")]
    Scenario(String),
    /// The controller refused to build or to step.
    #[error("controller: {0}")]
    Control(#[from] tandem_control::ControlError),
    /// A camera or the depth pipeline failed.
    #[error("depth: {0}")]
    Depth(#[from] tandem_depth::DepthError),
    /// The robot refused a command (wrong length, non-finite).
    #[error("robot: {0}")]
    Robot(#[from] crate::robot::RobotError),
    /// The command guard could not be built or started.
    #[error("command guard: {0}")]
    Guard(#[from] tandem_sns::GuardError),
    /// The control loop's hand-overs could not be made.
    #[error("control loop: {0}")]
    Loop(#[from] tandem_control::runtime::RuntimeError),
}

/// Options of one run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Seed (the scenario's when `None`).
    pub seed: Option<u64>,
    /// Stop after this simulated time (the scenario's duration when `None` or longer).
    pub duration_s: Option<f64>,
    /// Keep every n-th processed frame of camera 0 in the record (0 = none), for the MCAP.
    pub keep_frame_every: usize,
    /// Called with the fraction done, about every simulated second.
    pub progress: Option<fn(f64)>,
    /// An endless live session (e.g. behind the operator interface): only the latest row is
    /// kept, no frames.
    pub live: bool,
    /// Paced by the wall clock (an external robot, an operator interface): a depth frame that
    /// is not rendered by its delivery time is delivered when it is ready, as from a late
    /// camera driver, instead of stalling the cycle (runs are then not repeatable).
    pub real_time: bool,
    /// With `real_time`: the CPU the caller pinned the loop that steps the simulation to; the
    /// render threads keep off it ([`crate::frames::Placement::Background`]).
    pub loop_cpu: Option<usize>,
}

/// How long the joint history is kept \[s\] (frames are processed at their capture time).
const HISTORY_S: f64 = 2.0;

/// Samples of [`HISTORY_S`] at one per control period.
fn history_capacity(period: f64) -> usize {
    (HISTORY_S / period).ceil() as usize + 2
}

/// A camera's delivery state: frames launched (rendering) and the frame in use.
struct CameraSlot {
    rate: f64,
    latency: f64,
    /// Index of the next frame to launch (capture time `index / rate`).
    next_index: u64,
    /// Frames rendering, in capture order.
    pending: std::collections::VecDeque<u64>,
    /// The frame the controller reads (the last delivered).
    current: Option<FrameJob>,
    /// Changes with every delivery ([`LatestFrame::version`]).
    version: u64,
    /// Buffers for the next launches.
    spare: Vec<FrameJob>,
    /// A frame of the wrong size (fault injection).
    wrong: DepthImage,
    wrong_active: bool,
}

/// A scenario being simulated, one control period per [`Simulation::step`]: sensors deliver
/// what is due (head samples; depth frames rendered beside the loop since their capture time,
/// see [`crate::frames`]), the controller steps, the position-controlled robot follows and the
/// cycle is recorded with its ground truth. [`run`] runs one to the end; an external robot (a
/// real or simulated KRC through FRI) takes the simulated robot's place with
/// [`Simulation::step_measured`].
pub struct Simulation {
    scenario: Scenario,
    world: World,
    controller: Controller,
    robot: SimRobot,
    /// The simulated robot's port: the command guard and the commanded state.
    port: CommandStream,
    /// What the guard did in the cycle not recorded yet.
    verdict: Verdict,
    tracker: HeadTracker,
    head_override: Option<HeadSample>,
    /// The control loop's ends of the hand-overs: the cycle.
    ends: LoopEnds,
    /// The ports' ends: head samples, depth frames, operator commands.
    io: RuntimeIo,
    /// The operator's last command (the scenario's menu changes, or [`Simulation::choose`]).
    command: OperatorCommand,
    /// Whether a camera delivered since the depth frames were last published.
    depth_delivered: bool,
    farm: FrameFarm,
    cameras: Vec<CameraSlot>,
    processing_seed: u64,
    rng: Rng,
    record: Record,
    options: RunOptions,
    /// Cycles run.
    k: usize,
    /// Cycles of the scenario (its duration or the option's).
    steps: usize,
    next_mode: usize,
    /// The robot's joint positions of past cycles (its port's state; exact in the simulator),
    /// for its configuration at a frame's capture time: rendered there, and removed there.
    history: JointHistory,
    removal: RobotCapsules,
    render_kin: KinematicsData,
    now_scene: Vec<Solid>,
    last_progress: f64,
    wall: Instant,
    /// The last cycle's `(index, time, step wall time)`, not yet recorded (see
    /// [`Simulation::complete_cycle`]).
    unrecorded: Option<(usize, f64, f64)>,
}

impl Simulation {
    /// Builds the world, the sensors, the controller and the robot of `scenario`.
    pub fn new(scenario: &Scenario, options: &RunOptions) -> Result<Simulation, SimError> {
        let world = World::new(scenario)?;
        let model = world.model.clone();
        let n = model.dof();
        let params = scenario.controller.clone();
        let period = params.period;
        let duration =
            options.duration_s.map_or(scenario.duration_s, |d| d.min(scenario.duration_s));
        let seed = options.seed.unwrap_or(scenario.seed);
        let q0: Vec<f64> = scenario.robot.q0_deg.iter().map(|d| d.to_radians()).collect();
        if q0.len() != n {
            return Err(SimError::Scenario(format!(
                "robot.q0_deg has {} values, {} has {n} joints",
                q0.len(),
                model.name
            )));
        }
        if scenario.camera.len() > MAX_CAMERAS {
            return Err(SimError::Scenario(format!(
                "{} cameras; at most {MAX_CAMERAS}",
                scenario.camera.len()
            )));
        }
        let farm = FrameFarm::new(
            &scenario.camera,
            &world.static_solids(),
            ProcessingParams::default(),
            seed,
            if options.real_time {
                Placement::Background { loop_cpu: options.loop_cpu }
            } else {
                Placement::Foreground
            },
        )?;
        let mut cameras = Vec::new();
        for (i, (spec, cam)) in scenario.camera.iter().zip(farm.cameras()).enumerate() {
            let intr = *cam.intrinsics();
            // Frames in flight at once: up to latency × rate + 1, plus the one in use.
            let buffers = (spec.latency_s * spec.rate_hz).ceil().max(0.0) as usize + 2;
            cameras.push(CameraSlot {
                rate: spec.rate_hz,
                latency: spec.latency_s,
                next_index: 0,
                pending: Default::default(),
                current: None,
                version: 0,
                spare: (0..buffers).map(|_| FrameJob::for_camera(i, cam)).collect(),
                wrong: DepthImage::new(intr.width / 2, intr.height / 2)?,
                wrong_active: false,
            });
        }
        let perception = if cameras.is_empty() {
            Perception::Disabled
        } else {
            Perception::Depth(DistanceEngine::new(farm.cameras().to_vec())?)
        };
        let controller = Controller::new(model.clone(), params, perception)?;
        let robot = SimRobot::new(&model, &q0, period)?;
        let mut port = CommandStream::new(controller.joint_limits(), period)?;
        port.sync(&q0, &vec![0.0; n])?;
        let steps = (duration / period).round() as usize;
        let record = Record::new(scenario, &world, if options.live { 1 } else { steps }, duration);
        let size = farm.cameras().first().map_or((1, 1), |c| {
            let i = c.intrinsics();
            (i.width, i.height)
        });
        let (ends, io) = hand_overs(&controller, scenario.camera.len(), size)?;
        let command = OperatorCommand {
            seq: 0,
            mode: controller.requested_mode(),
            theta_d_deg: controller.params().theta_d_deg,
        };
        let mut history = JointHistory::new(n, history_capacity(period));
        history.push(0.0, &q0);
        Ok(Simulation {
            tracker: HeadTracker::new(&scenario.tracker),
            scenario: scenario.clone(),
            render_kin: KinematicsData::new(&model),
            world,
            controller,
            robot,
            port,
            verdict: Verdict::Passed,
            head_override: None,
            ends,
            io,
            command,
            depth_delivered: false,
            farm,
            cameras,
            processing_seed: seed,
            rng: Rng::new(seed),
            record,
            options: options.clone(),
            k: 0,
            steps,
            next_mode: 0,
            removal: RobotCapsules::new(&model),
            history,
            now_scene: Vec::with_capacity(64),
            last_progress: 0.0,
            wall: Instant::now(),
            unrecorded: None,
        })
    }

    /// Simulated time of the next cycle \[s\].
    pub fn time(&self) -> f64 {
        self.k as f64 * self.controller.params().period
    }

    /// Changes the control period before the first cycle (e.g. to the cycle time a KRC's
    /// packets dictate); the simulated duration stays.
    pub fn set_period(&mut self, period: f64) -> Result<(), SimError> {
        if self.k > 0 {
            return Err(SimError::Scenario(
                "the control period can change only before the first cycle".into(),
            ));
        }
        let old = self.controller.params().period;
        let params = ControllerParams { period, ..self.controller.params().clone() };
        self.controller
            .set_params(params)
            .map_err(|e| SimError::Scenario(format!("controller.period: {e}")))?;
        let q0: Vec<f64> = self.robot.q().to_vec();
        self.robot = SimRobot::new(&self.world.model, &q0, period)?;
        self.port = CommandStream::new(self.controller.joint_limits(), period)?;
        self.port.sync(&q0, &vec![0.0; q0.len()])?;
        self.steps = (self.steps as f64 * old / period).round() as usize;
        self.history = JointHistory::new(q0.len(), history_capacity(period));
        self.history.push(0.0, &q0);
        self.record.period = period;
        if !self.options.live {
            self.record.reserve_steps(self.steps);
        }
        Ok(())
    }

    /// Whether the scenario's duration has been simulated.
    pub fn finished(&self) -> bool {
        self.k >= self.steps
    }

    /// The controller (its diagnostics are the last cycle's).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The operator's latest choice: the mode and `θ_d` (deg) in force from the next cycle on.
    pub fn chosen(&self) -> (Mode, f64) {
        (self.command.mode, self.command.theta_d_deg)
    }

    /// An operator's choice (e.g. from the menu of the operator interface): the mode and/or
    /// `θ_d` (deg), handed to the control loop as any operator command is, and applied at the
    /// next cycle. Returns the mode and `θ_d` that will then be in force; a `θ_d` the
    /// controller's parameters refuse is an error and nothing is sent.
    pub fn choose(
        &mut self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<(Mode, f64), ParamError> {
        if let Some(th) = theta_d_deg {
            // Without allocating: this also runs on an FRI link's cycle.
            ControllerParams::check_theta_d(th)?;
        }
        let c = OperatorCommand {
            seq: self.command.seq + 1,
            mode: mode.unwrap_or(self.command.mode),
            theta_d_deg: theta_d_deg.unwrap_or(self.command.theta_d_deg),
        };
        self.command = c;
        self.io.command.publish(c);
        Ok((c.mode, c.theta_d_deg))
    }

    /// The simulated world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world's solids at the last cycle: the body's parts, the obstacles, the floor
    /// ([`World::scene`] order).
    pub fn scene(&self) -> &[Solid] {
        &self.now_scene
    }

    /// The calibrated cameras (scenario order).
    pub fn cameras(&self) -> &[tandem_depth::Camera] {
        self.farm.cameras()
    }

    /// The latest delivered depth frame of each camera (scenario order; `None` before its
    /// first).
    pub fn depth_frames(&self) -> impl Iterator<Item = Option<&DepthImage>> {
        self.cameras.iter().map(|slot| slot.current.as_ref().map(|f| &f.image))
    }

    /// Replaces the simulated head tracker's samples by `head` (e.g. a headset's own pose,
    /// stamped on this simulation's clock), or gives the tracker back (`None`). The
    /// controller's validity and staleness rules apply to it as to any head input.
    pub fn set_head_override(&mut self, head: Option<HeadSample>) {
        self.head_override = head;
    }

    /// The last recorded cycle.
    pub fn last_row(&self) -> Option<&Row> {
        self.record.rows.last()
    }

    /// The record so far.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// Ends the run: its record, with the wall time.
    pub fn finish(mut self) -> Record {
        self.complete_cycle();
        self.record.wall_time_s = self.wall.elapsed().as_secs_f64();
        self.record.violations = self.robot.violations();
        self.record
    }

    /// One control period against the simulated robot. `Ok(false)` once the scenario's
    /// duration has been simulated (nothing is done then).
    pub fn step(&mut self) -> Result<bool, SimError> {
        if self.finished() {
            return Ok(false);
        }
        // A position-controlled robot: the step starts from the previous command.
        let n = self.world.model.dof();
        let (mut q, mut qd) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
        let (pq, pqd) = self.port.state();
        q[..n].copy_from_slice(pq);
        qd[..n].copy_from_slice(pqd);
        let proposed = self.cycle(&q[..n], &qd[..n])?;
        let (command, verdict) = self.port.send(proposed.as_ref())?;
        let command = *command;
        self.verdict = verdict;
        self.complete_cycle();
        self.robot.command(command.q())?;
        self.end_cycle();
        Ok(true)
    }

    /// Records the last cycle (its ground truth and row) if that is still to be done:
    /// [`Simulation::step_measured`] leaves it for later so that a caller on a real-time link
    /// can send the command first and call this while it waits for the next measurement. The
    /// next cycle and [`Simulation::finish`] do it in any case.
    pub fn complete_cycle(&mut self) {
        if let Some((k, t, step_wall)) = self.unrecorded.take() {
            self.record_cycle(k, t, step_wall);
        }
    }

    /// One control period against an external robot: `q` and `qd` are its state at
    /// [`Simulation::time`] (measured, or the commanded state of a position-controlled
    /// robot); returns the command to send (`None`: the step failed, nothing to send). The
    /// command is also checked against the bounds as the simulated robot would (its
    /// violations count in the record). A state of the wrong length or not finite is refused
    /// (`SimError::Robot`) and no cycle is run.
    pub fn step_measured(&mut self, q: &[f64], qd: &[f64]) -> Result<Option<StepOutput>, SimError> {
        let n = self.world.model.dof();
        if q.len() != n || qd.len() != n {
            return Err(SimError::Robot(crate::robot::RobotError::Length {
                expected: n,
                got: q.len().min(qd.len()),
            }));
        }
        // A state that is not finite is refused before anything else: the comparison below
        // is false for a NaN, which would pass it on unchecked.
        if !q.iter().chain(qd).all(|x| x.is_finite()) {
            return Err(SimError::Robot(crate::robot::RobotError::NotFinite));
        }
        // A re-sync of the link moves the commanded state to the measured one: the bound
        // checks continue from there (they check the controller's commands, not the jump).
        if q.iter().zip(self.robot.q()).any(|(a, b)| (a - b).abs() > 1e-12) {
            self.robot.resync(q, qd)?;
        }
        let command = self.cycle(q, qd)?;
        if let Some(c) = &command {
            self.robot.command(c.q())?;
        }
        self.end_cycle();
        Ok(command)
    }

    fn end_cycle(&mut self) {
        let n = self.world.model.dof();
        let period = self.controller.params().period;
        let t = self.time();
        self.record.violations = self.robot.violations();
        self.history.push(t + period, &self.robot.q()[..n]);
        self.k += 1;
        if let Some(p) = self.options.progress
            && t - self.last_progress >= 1.0
        {
            self.last_progress = t;
            p(t / (self.steps as f64 * period));
        }
    }

    /// Operator commands, sensors and the control loop's cycle at [`Self::time`], with the
    /// robot at `q`, `qd` (`None`: the step failed); the cycle is recorded later.
    fn cycle(&mut self, q: &[f64], qd: &[f64]) -> Result<Option<StepOutput>, SimError> {
        self.complete_cycle();
        let t = self.time();
        self.operator_commands(t)?;
        self.head_samples(t);
        self.launch_frames(t)?;
        self.deliver_frames(t)?;
        self.io.head.publish(self.head_override.or(self.tracker.latest().copied()));
        if std::mem::take(&mut self.depth_delivered) {
            let cameras = &self.cameras;
            self.io.depth.publish_with(|d| {
                d.update_from(cameras.iter().map(|c| LatestFrame {
                    image: if c.wrong_active {
                        Some(&c.wrong)
                    } else {
                        c.current.as_ref().map(|f| &f.image)
                    },
                    version: c.version,
                    captured: c.current.as_ref().map_or(f64::NAN, |f| f.capture_time),
                }))
            });
        }
        let started = Instant::now();
        let out = self.ends.cycle(&mut self.controller, t, Some((q, qd)));
        if out.is_some() {
            self.ends.publish(&self.controller, false);
        }
        self.unrecorded = Some((self.k, t, started.elapsed().as_secs_f64()));
        Ok(out)
    }

    /// The scenario's menu changes due by `t`, as operator commands.
    fn operator_commands(&mut self, t: f64) -> Result<(), SimError> {
        while let Some(m) =
            self.scenario.mode_change.get(self.next_mode).filter(|m| m.t <= t + 1e-12)
        {
            let (mode, theta) = (m.mode, m.theta_d_deg);
            self.choose(mode, theta).map_err(|e| SimError::Scenario(e.to_string()))?;
            self.next_mode += 1;
        }
        Ok(())
    }

    fn fault(&self, kind: FaultKind, t: f64, camera: Option<usize>) -> bool {
        self.scenario
            .fault
            .iter()
            .any(|f| f.kind == kind && f.active(t) && camera.is_none_or(|c| c == f.camera))
    }

    /// Head samples measured by now.
    fn head_samples(&mut self, t: f64) {
        while self.tracker.due(t) {
            let tm = self.tracker.next_measurement();
            let f = if self.fault(FaultKind::TrackerDropout, tm, None) {
                TrackerFault::Dropout
            } else if self.fault(FaultKind::NanPose, tm, None) {
                TrackerFault::NanPose
            } else {
                TrackerFault::None
            };
            self.tracker.measure(&self.world.head(tm), f, &mut self.rng);
        }
    }

    /// Starts rendering every frame captured by now, with the scene and the robot's
    /// configuration at its capture time.
    fn launch_frames(&mut self, t: f64) -> Result<(), SimError> {
        let model = &self.world.model;
        let n = model.dof();
        let zero = [0.0; MAX_DOF];
        for ci in 0..self.cameras.len() {
            loop {
                let cam = &mut self.cameras[ci];
                let index = cam.next_index;
                let tc = index as f64 / cam.rate;
                if tc > t + 1e-12 {
                    break;
                }
                cam.next_index += 1;
                if self.fault(FaultKind::FrozenCamera, tc, Some(ci)) {
                    continue;
                }
                let cam = &mut self.cameras[ci];
                let mut frame = match cam.spare.pop() {
                    Some(f) => f,
                    // Paced by the wall clock with every buffer still rendering: the frame is
                    // dropped, as a camera driver drops frames its consumer is behind on (no
                    // allocation in the loop, no backlog that grows).
                    None if self.options.real_time => continue,
                    None => FrameJob::for_camera(ci, &self.farm.cameras()[ci]),
                };
                // Where the robot was at the capture time: rendered there (the world), and
                // removed from the frame there (the perception stage, from the same history).
                let mut qc = [0.0; MAX_DOF];
                self.history
                    .at(tc, &mut qc[..n])
                    .map_err(|e| SimError::Scenario(format!("frame at {tc} s: {e}")))?;
                forward_kinematics(model, &mut self.render_kin, &qc[..n], &zero[..n])
                    .map_err(|e| SimError::Scenario(format!("kinematics: {e}")))?;
                let removal = self
                    .removal
                    .at(model, &self.history, tc)
                    .map_err(|e| SimError::Scenario(format!("frame at {tc} s: {e}")))?;
                frame.robot.clear();
                frame.robot.extend_from_slice(removal);
                (frame.index, frame.capture_time) = (index, tc);
                frame.seed = crate::frames::frame_seed(self.processing_seed, ci, index);
                self.world.dynamic_scene(tc, &mut frame.scene);
                for i in 0..model.collision.len() {
                    frame.scene.push(shape_solid(&self.render_kin.collision_world(model, i)));
                }
                self.world.scene(tc, &mut frame.world);
                cam.pending.push_back(index);
                self.farm.launch(frame)?;
            }
        }
        Ok(())
    }

    /// Takes every frame due by now (capture time + latency) as the camera's current one.
    fn deliver_frames(&mut self, t: f64) -> Result<(), SimError> {
        for ci in 0..self.cameras.len() {
            while let Some(&index) = self.cameras[ci].pending.front() {
                let cam = &self.cameras[ci];
                let tc = index as f64 / cam.rate;
                if tc + cam.latency > t + 1e-12 {
                    break;
                }
                let frame = if self.options.real_time {
                    match self.farm.try_collect(ci, index)? {
                        Some(f) => f,
                        None => break,
                    }
                } else {
                    self.farm.collect(ci, index)?
                };
                let wrong = self.fault(FaultKind::WrongSizeFrame, tc, Some(ci));
                let keep = self.options.keep_frame_every;
                if ci == 0 && keep > 0 && index % keep as u64 == 0 && !self.options.live {
                    self.record.frames.push(RecordedFrame::from_image(tc, &frame.image));
                }
                let cam = &mut self.cameras[ci];
                cam.pending.pop_front();
                cam.wrong_active = wrong;
                cam.version += 1;
                self.depth_delivered = true;
                if let Some(old) = cam.current.replace(frame) {
                    cam.spare.push(old);
                }
            }
        }
        Ok(())
    }

    /// The cycle's row: the controller's diagnostics and the ground truth at `t`.
    fn record_cycle(&mut self, k: usize, t: f64, step_wall: f64) {
        let model = &self.world.model;
        let params = self.controller.params();
        let diag = self.controller.diagnostics();
        let kin = self.controller.kinematics();
        self.world.scene(t, &mut self.now_scene);
        let mut row = Row::new(diag);
        // The status bit for every braked cycle; the count by the port's rule (a cycle without
        // a proposal brakes but is no intervention).
        let verdict = std::mem::replace(&mut self.verdict, Verdict::Passed);
        if matches!(verdict, Verdict::Braked(_)) {
            row.diag.status |= StepStatus::GUARD_BRAKED;
        }
        if verdict.is_intervention() {
            self.record.guard_interventions += 1;
        }
        row.step_wall_s = step_wall;
        row.head_true = self.world.head(t).position;
        row.moving = self.world.moving(t);
        row.reachable = (diag.target - kin.shoulder(model)).norm() <= self.record.reach - 0.02;
        // Robot (at the state the controller was given) against the world.
        let k = if self.options.live { 0 } else { k };
        let gt = self.record.gt_row_mut(k);
        let (human, obstacles) = self.world.ground_truth(kin, &self.now_scene, gt);
        row.gt_human = human;
        row.gt_obstacles = obstacles;
        // Control points: clearance now (for "unobstructed") and against the scene of the
        // frame in use (for the depth-vs-truth check), with the visibility of the nearest point.
        let frame = self.cameras.first().and_then(|c| c.current.as_ref());
        let mut nearest_now = f64::INFINITY;
        for (i, cp) in model.control_points.iter().enumerate() {
            let ball = Solid::sphere(kin.control_points()[i].p_world, cp.radius);
            // The floor (last) is not an obstacle of the control points.
            let solids_now = &self.now_scene[..self.now_scene.len() - 1];
            let d_now = solids_now
                .iter()
                .map(|s| ball.separation(s).distance)
                .fold(f64::INFINITY, f64::min);
            nearest_now = nearest_now.min(d_now);
            row.cp_now[i] = d_now;
            if let Some(f) = frame {
                let best = f
                    .world
                    .iter()
                    .map(|s| ball.separation(s))
                    .min_by(|a, b| a.distance.total_cmp(&b.distance));
                if let Some(best) = best {
                    row.cp_truth[i] = best.distance;
                    row.cp_visible[i] = visible(&self.farm.cameras()[0], f, &best.on_second);
                }
            }
        }
        row.obstructed = nearest_now < params.rho;
        if self.options.live {
            self.record.rows.clear();
        }
        self.record.push(row);
    }
}

/// Runs a scenario to the end.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Result<Record, SimError> {
    let mut sim = Simulation::new(scenario, options)?;
    while sim.step()? {}
    Ok(sim.finish())
}

/// The most cameras a scenario may have (the controller's runtime limit).
pub const MAX_CAMERAS: usize = tandem_control::runtime::MAX_CAMERAS;

/// Whether world point `p` is what `camera` saw at its pixel in `frame`: the noiseless
/// render is within 2 cm of its depth (nothing in front) and the processed frame kept a
/// reading there (not removed as robot or speckle, not shadowed).
fn visible(camera: &tandem_depth::Camera, frame: &FrameJob, p: &Vector3<f64>) -> bool {
    let pc = camera.world_to_cam(p);
    if pc.z <= 0.0 {
        return false;
    }
    let intr = camera.intrinsics();
    let (u, v) = intr.project(&pc);
    let (u, v) = (u.round(), v.round());
    if u < 0.0 || v < 0.0 || u >= intr.width as f64 || v >= intr.height as f64 {
        return false;
    }
    let truth = frame.truth[v as usize * intr.width as usize + u as usize] as f64;
    (truth - pc.z).abs() < 0.02 && frame.image.get(u as u32, v as u32).is_some_and(f32::is_finite)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::SimCamera;
    use std::sync::atomic::Ordering;
    use tandem_control::perception::SelfRemoval;
    use tandem_sns::JointBounds;

    /// Every frame the simulator delivers is the one `tandem ros` makes of the same raw
    /// frame: rendered again (same scene, seed, noise table and static scene as the render
    /// thread's), then cleaned by one [`SelfRemoval`] (its occlusion memory fed the camera's
    /// frames in order, as the depth thread feeds it) with the simulation's joint history at
    /// each frame's capture time.
    #[test]
    fn a_frame_is_cleaned_as_tandem_ros_cleans_it() {
        let scenario = Scenario::resolve("experiment-1").unwrap();
        let options = RunOptions { duration_s: Some(2.0), ..RunOptions::default() };
        let mut sim = Simulation::new(&scenario, &options).unwrap();
        let spec = &scenario.camera[0];
        let mut camera = SimCamera::from_spec(spec).unwrap();
        camera.seed_noise(crate::frames::frame_seed(sim.processing_seed, 0, u64::MAX));
        camera.set_static(&sim.world.static_solids()).unwrap();
        let mut raw = DepthImage::for_camera(camera.camera());
        let model = sim.world.model.clone();
        let mut removal =
            SelfRemoval::new(model, sim.farm.cameras().to_vec(), ProcessingParams::default());
        let (mut version, mut restored) = (0, 0);
        while sim.time() < 1.5 {
            sim.step().unwrap();
            let slot = &sim.cameras[0];
            if slot.version == version {
                continue;
            }
            assert_eq!(slot.version, version + 1, "a delivered frame was not compared");
            version = slot.version;
            let frame = slot.current.as_ref().expect("camera 0 has delivered");
            camera.render(&frame.scene, &mut Rng::new(frame.seed), &mut raw).unwrap();
            let before = raw.valid_count();
            let stats = removal.process(0, &mut raw, frame.capture_time, &sim.history).unwrap();
            assert_eq!(raw, frame.image, "frame {}", frame.index);
            // The robot was in view: the cleaning removed readings.
            assert!(raw.valid_count() + 1000 < before, "{} of {before}", raw.valid_count());
            restored += stats.restored;
        }
        assert!(version > 30, "{version} frames");
        // The moving arm uncovers and covers the scene behind it: the memory was at work.
        assert!(restored > 0);
    }

    /// The guard between the controller and the simulated robot is counted: with a port whose
    /// bounds are a quarter of the controller's, the controller's commands break them, the
    /// guard brakes, and every braked cycle is a guard intervention in the record, a
    /// `GUARD_BRAKED` row and a count of the port's own counters; the robot's bound counter
    /// sees only what the guard let out (none).
    #[test]
    fn a_command_the_port_brakes_is_counted_as_a_guard_intervention() {
        let scenario = Scenario::resolve("experiment-1").unwrap();
        let options = RunOptions { duration_s: Some(3.0), ..RunOptions::default() };
        let mut sim = Simulation::new(&scenario, &options).unwrap();
        let tight: Vec<JointBounds> = sim
            .controller
            .joint_limits()
            .iter()
            .map(|b| JointBounds { v_max: b.v_max / 4.0, a_max: b.a_max / 4.0, ..*b })
            .collect();
        let period = sim.controller.params().period;
        sim.port = CommandStream::new(&tight, period).unwrap();
        let n = sim.world.model.dof();
        sim.port.sync(sim.robot.q(), &vec![0.0; n]).unwrap();
        while sim.step().unwrap() {}
        let counted = sim.port.counters().guard_interventions.load(Ordering::Relaxed);
        let record = sim.finish();
        let braked =
            record.rows.iter().filter(|r| r.diag.status.contains(StepStatus::GUARD_BRAKED)).count()
                as u64;
        assert!(record.guard_interventions > 10, "{}", record.guard_interventions);
        assert_eq!(record.guard_interventions, braked);
        assert_eq!(record.guard_interventions, counted);
        assert_eq!(record.violations, crate::robot::Violations::default());
    }
}
