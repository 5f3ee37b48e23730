//! The simulated session (the default of `tandem serve`): a [`Simulation`] of a scenario —
//! simulated depth cameras, head tracker and robot — paced at real time by the driver. The
//! scenario loops: at its end a fresh simulation starts (robot back at its start, the
//! operator's script from the beginning) with the operator's menu choices carried over.

use nalgebra::Vector3;
use tandem_control::{ControllerParams, Diagnostics, HeadSample, Mode};
use tandem_depth::{Camera, DepthImage};
use tandem_model::RobotModel;
use tandem_sim::geometry::Solid;
use tandem_sim::world::BODY_PARTS;
use tandem_sim::{RunOptions, Scenario, SimError, Simulation, World};

use crate::calibration::Calibration;
use crate::protocol::Applied;
use crate::runtime_session::{OperatorScript, RuntimeSession};
use crate::session::{Session, SessionError, View};
use crate::state::{WireSolid, depth_risk};

/// The most depth points sent per snapshot (all cameras together).
pub const MAX_DEPTH_POINTS: usize = 4000;

/// The longest lag (s) the simulation catches up on; beyond it the lag is dropped and counted
/// as a deadline miss (the machine cannot run the scenario in real time).
const MAX_LAG_S: f64 = 0.1;

/// A scenario simulated in real time.
pub struct SimSession {
    scenario: Scenario,
    options: RunOptions,
    sim: Simulation,
    model: RobotModel,
    /// Simulated time owed to the wall clock (s).
    owed: f64,
    misses: u64,
    head: Option<HeadSample>,
    points: Vec<Vector3<f64>>,
    snapshot: SimSnapshot,
}

impl SimSession {
    /// A session of `scenario`.
    pub fn new(scenario: &Scenario) -> Result<SimSession, SimError> {
        let options = RunOptions { live: true, ..RunOptions::default() };
        let sim = Simulation::new(scenario, &options)?;
        Ok(SimSession {
            snapshot: SimSnapshot::of(&sim),
            model: sim.world().model.clone(),
            scenario: scenario.clone(),
            options,
            sim,
            owed: 0.0,
            misses: 0,
            head: None,
            points: Vec::new(),
        })
    }

    /// Starts the scenario again, keeping the operator's mode, `θ_d` and head override.
    fn restart(&mut self) -> Result<(), SessionError> {
        let (mode, theta) = self.sim.chosen();
        self.sim = Simulation::new(&self.scenario, &self.options).map_err(SessionError::stopped)?;
        self.sim.choose(Some(mode), Some(theta))?;
        // The old sample is stamped on the old clock: in the future now, so rejected until
        // the page's next pose.
        self.sim.set_head_override(self.head);
        Ok(())
    }
}

impl Session for SimSession {
    fn kind(&self) -> &'static str {
        "simulation"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn params(&self) -> ControllerParams {
        self.sim.controller().params().clone()
    }

    fn now(&self) -> f64 {
        self.sim.time()
    }

    fn advance(&mut self, dt: f64) -> Result<(), SessionError> {
        let period = self.sim.controller().params().period;
        self.owed += dt.max(0.0);
        if self.owed > MAX_LAG_S {
            self.misses += 1;
            self.owed = period;
        }
        while self.owed >= period {
            if !self.sim.step().map_err(SessionError::stopped)? {
                self.restart()?;
            }
            self.owed -= period;
        }
        Ok(())
    }

    fn apply(
        &mut self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<Applied, SessionError> {
        let (mode, theta_d_deg) = self.sim.choose(mode, theta_d_deg)?;
        Ok(Applied { mode, theta_d_deg })
    }

    fn set_head(&mut self, head: Option<HeadSample>) {
        self.head = head;
        self.sim.set_head_override(head);
    }

    fn diagnostics(&mut self) -> Diagnostics {
        *self.sim.controller().diagnostics()
    }

    fn view(&mut self, out: &mut View) {
        self.snapshot.fill(&self.sim);
        let params = self.sim.controller().params();
        simulation_view(&self.snapshot, &self.model, params, &mut self.points, out);
        out.deadline_misses = self.misses;
    }

    fn default_calibration(&self) -> Calibration {
        Calibration::standing_at(operator_origin(&self.scenario))
    }
}

/// What the page shows of a simulation, copied out of it: a session that steps the simulation
/// itself fills one before each view; one whose simulation is stepped on another thread (an FRI
/// link's) receives them through a hand-over, so that the page never holds the simulation.
/// Filling it again does not allocate once the frames have their size.
#[derive(Clone)]
pub struct SimSnapshot {
    /// Simulated time of the last cycle (s).
    pub t: f64,
    /// The control period (s).
    pub period: f64,
    /// `θ_d` in force (deg).
    pub theta_d_deg: f64,
    /// The last cycle's diagnostics.
    pub diagnostics: Diagnostics,
    /// The world's solids at the last cycle ([`Simulation::scene`]).
    pub scene: Vec<Solid>,
    /// How many of them are obstacles (after the body's parts).
    pub obstacles: usize,
    /// The cameras (fixed for a simulation).
    pub cameras: Vec<Camera>,
    /// The latest frame of each camera, and whether it has delivered one.
    pub frames: Vec<(DepthImage, bool)>,
}

impl SimSnapshot {
    /// A snapshot of `sim` now.
    pub fn of(sim: &Simulation) -> SimSnapshot {
        let cameras = sim.cameras().to_vec();
        let frames = cameras.iter().map(|c| (DepthImage::for_camera(c), false)).collect();
        let mut s = SimSnapshot {
            t: 0.0,
            period: 0.0,
            theta_d_deg: 0.0,
            diagnostics: Diagnostics::default(),
            scene: Vec::with_capacity(64),
            obstacles: 0,
            cameras,
            frames,
        };
        s.fill(sim);
        s
    }

    /// Copies `sim`'s state into this snapshot (of the same simulation's cameras).
    pub fn fill(&mut self, sim: &Simulation) {
        let c = sim.controller();
        self.t = sim.time();
        self.period = c.params().period;
        self.theta_d_deg = c.params().theta_d_deg;
        self.diagnostics = *c.diagnostics();
        self.scene.clear();
        self.scene.extend_from_slice(sim.scene());
        self.obstacles = sim.world().obstacles.len();
        for ((image, delivered), latest) in self.frames.iter_mut().zip(sim.depth_frames()) {
            *delivered = latest.is_some();
            if let Some(l) = latest {
                image.clone_from(l);
            }
        }
    }
}

/// What the page shows of a simulation besides the diagnostics: the operator's body, the
/// obstacles and the depth points of every camera, decimated to about [`MAX_DEPTH_POINTS`]
/// and coloured by risk, from a snapshot of it (`params`: the controller's). `points` is
/// scratch space.
pub fn simulation_view(
    snapshot: &SimSnapshot,
    model: &RobotModel,
    params: &ControllerParams,
    points: &mut Vec<Vector3<f64>>,
    out: &mut View,
) {
    let scene = &snapshot.scene;
    let parts = BODY_PARTS.min(scene.len());
    let obstacles = snapshot.obstacles.min(scene.len() - parts);
    out.operator.clear();
    out.operator.extend(scene[..parts].iter().map(wire));
    out.obstacles.clear();
    out.obstacles.extend(scene[parts..parts + obstacles].iter().map(wire));
    points.clear();
    let delivered = || {
        snapshot
            .cameras
            .iter()
            .zip(&snapshot.frames)
            .filter(|(_, (_, d))| *d)
            .map(|(c, (im, _))| (c, im))
    };
    let pixels: usize = delivered().map(|(_, im)| im.valid_count()).sum();
    let stride = ((pixels as f64 / MAX_DEPTH_POINTS as f64).sqrt().ceil() as u32).max(1);
    for (cam, image) in delivered() {
        let intr = cam.intrinsics();
        for v in (0..image.height()).step_by(stride as usize) {
            for u in (0..image.width()).step_by(stride as usize) {
                if let Some(z) = image.get(u, v) {
                    let p = intr.unproject(u as f64, v as f64, z as f64);
                    points.push(cam.cam_to_world(&p));
                }
            }
        }
    }
    out.depth_points.clear();
    depth_risk(points.iter().copied(), &snapshot.diagnostics, model, params, &mut out.depth_points);
}

/// The wire form of a simulator solid.
fn wire(s: &Solid) -> WireSolid {
    match *s {
        Solid::Capsule { a, b, radius } => {
            WireSolid::Capsule { a: a.into(), b: b.into(), r: radius }
        }
        Solid::Cuboid { center, rotation, half } => WireSolid::Box {
            center: center.into(),
            rotation: std::array::from_fn(|k| rotation[(k / 3, k % 3)]),
            half: half.into(),
        },
    }
}

/// The simulator's world playing the operator of a dry run.
struct WorldScript {
    world: World,
    duration_s: f64,
    scene: Vec<Solid>,
}

impl OperatorScript for WorldScript {
    fn duration_s(&self) -> f64 {
        self.duration_s
    }

    fn head(&self, t: f64) -> HeadSample {
        let pose = self.world.head(t);
        HeadSample { t, position: pose.position, rotation: pose.rotation, valid: true }
    }

    fn solids(&mut self, t: f64, operator: &mut Vec<WireSolid>, obstacles: &mut Vec<WireSolid>) {
        self.world.scene(t, &mut self.scene);
        let parts = BODY_PARTS.min(self.scene.len());
        let n = self.world.obstacles.len().min(self.scene.len() - parts);
        operator.extend(self.scene[..parts].iter().map(wire));
        obstacles.extend(self.scene[parts..parts + n].iter().map(wire));
    }
}

/// The operator's floor point at the start of `scenario`: where the default calibration puts
/// the headset's reference-space origin.
pub fn operator_origin(scenario: &Scenario) -> nalgebra::Vector3<f64> {
    let [x, y] = scenario.operator.keyframe.first().and_then(|k| k.position).unwrap_or([1.3, 0.0]);
    nalgebra::Vector3::new(x, y, scenario.world.floor_z)
}

/// A dry run: `scenario`'s robot, controller and scripted operator under the real-time
/// runtime, with the simulated robot as the robot port and no obstacle sensing
/// ([`tandem_control::Perception::Disabled`]: never near a person).
pub fn dry_run(scenario: &Scenario) -> Result<RuntimeSession, SimError> {
    let world = World::new(scenario)?;
    let model = world.model.clone();
    let params = scenario.controller.clone();
    let q0: Vec<f64> = scenario.robot.q0_deg.iter().map(|d| d.to_radians()).collect();
    let robot = tandem_sim::robot::SimRobot::new(&model, &q0, params.period)?;
    let controller = tandem_control::Controller::new(
        model.clone(),
        params.clone(),
        tandem_control::Perception::Disabled,
    )?;
    let port =
        tandem_sim::live::SimRobotPort::new(robot, controller.joint_limits(), params.period)?;
    let (runtime, io) = tandem_control::runtime::Runtime::start(controller, port, 0, (1, 1))?;
    let calibration = Calibration::standing_at(operator_origin(scenario));
    let script = WorldScript { world, duration_s: scenario.duration_s, scene: Vec::new() };
    Ok(RuntimeSession::new(runtime, io, model, params, Some(Box::new(script)), calibration))
}
