//! The ROS 2 node: one DDS participant (loopback only unless configured otherwise), the
//! controller's [`Runtime`] with a [`RobotPort`](tandem_control::runtime::RobotPort) over ROS ([`crate::port::RosRobot`]) — or, with `[fri]`, the controller
//! stepped once per packet of a KUKA FRI link ([`LinkThread`]) — and three threads around it:
//!
//! - *inputs*: head pose, joint states, mode and `θ_d` → the runtime's hand-overs;
//! - *depth*: depth images and camera info, cleaned of the robot at each frame's capture time
//!   ([`SelfRemoval`] with a joint history the input
//!   thread feeds, or the FRI link's states) → the runtime's depth hand-over;
//! - *outputs*: the joint commands of every cycle, and at `publish.status_rate` the
//!   diagnostics, target, clearances and markers.
//!
//! Nothing here runs in the control loop: the port only copies the latest joint state and
//! hands the command over (a bounded channel, never blocking).
//!
//! By role, in `node/`: `entities.rs` (QoS and the DDS topics), `inputs.rs` (the input thread
//! and its counters), `depth.rs` (the depth thread), `outputs.rs` (the output thread),
//! `link.rs` (the controller on an FRI link); this module sets them up and owns the node.

mod depth;
mod entities;
mod inputs;
mod link;
mod outputs;

use std::net::IpAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::{Context, Node};
use ros2_client::{NodeName, NodeOptions};
use tandem_control::handover::{Reader, Writer, handover};
use tandem_control::perception::{JointHistory, SelfRemoval};
use tandem_control::runtime::{OperatorCommand, PacedController, Runtime, RuntimeIo, RuntimeStats};
use tandem_control::{Controller, ControllerParams, Perception, StepOutput};
use tandem_depth::{Camera, DistanceEngine, ProcessingParams};
use tandem_fri::LinkConfig;
use tandem_fri::cycle::LinkThread;
use tandem_model::{KinematicsData, RobotModel};

use crate::config::RosConfig;
use crate::convert::{ClockMap, JointMap, JointSample};
use crate::fri_step::PacedStep;
use crate::msg::{
    CameraInfo, DiagnosticArray, Float64, Float64MultiArray, Image, JointState, JointTrajectory,
    MarkerArray, PointStamped, PoseStamped, StringMsg,
};
use crate::port::{PortLimits, RosRobot};
use crate::publish::{FriLinkStatus, InputCount, RobotPortStatus, StatusSource};

use depth::{DepthThread, JointSource};
use entities::{Endpoints, qos};
use inputs::InputThread;
pub use inputs::{Input, InputStats};
use link::LinkStepper;
use outputs::{OutputThread, Outputs};

/// Why the node could not start.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Robot, parameters or camera files.
    #[error("{0}")]
    Setup(String),
    /// DDS participant, topic, publisher or subscription.
    #[error("ROS 2 / DDS: {0}")]
    Dds(String),
    /// The control loop could not start.
    #[error(transparent)]
    Control(#[from] tandem_control::runtime::RuntimeError),
    /// The FRI link could not start.
    #[error("the FRI link: {0}")]
    Link(#[from] tandem_fri::cycle::LinkThreadError),
}

fn dds<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> NodeError + '_ {
    move |e| NodeError::Dds(format!("{what}: {e:?}"))
}

/// What paces the node's controller: the runtime's timer with the robot on ROS topics, or the
/// packets of an FRI link.
enum ControlLoop {
    Timed(Runtime),
    Link {
        link: LinkThread<LinkStepper>,
        stats: Arc<RuntimeStats>,
        /// The controller's clock: zero then.
        epoch: Instant,
        /// Held so that the output thread's command channel stays open (and empty).
        _commands: SyncSender<StepOutput>,
    },
}

impl ControlLoop {
    /// Seconds on the controller's clock.
    fn now(&self) -> f64 {
        match self {
            ControlLoop::Timed(r) => r.now(),
            ControlLoop::Link { epoch, .. } => epoch.elapsed().as_secs_f64(),
        }
    }

    fn stats(&self) -> &Arc<RuntimeStats> {
        match self {
            ControlLoop::Timed(r) => &r.stats,
            ControlLoop::Link { stats, .. } => stats,
        }
    }

    fn stop(self) {
        match self {
            ControlLoop::Timed(r) => {
                r.stop();
            }
            ControlLoop::Link { link, .. } => {
                if let Err(e) = link.stop() {
                    tracing::warn!("tandem ros: the FRI link ended: {e}");
                }
            }
        }
    }
}

/// Seconds since the Unix epoch (the clock ROS stamps use).
fn ros_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The figures of a finished run.
#[derive(Debug, Clone)]
pub struct Summary {
    /// Control cycles run.
    pub cycles: u64,
    /// Cycles whose step missed its deadline.
    pub deadline_misses: u64,
    /// Cycles skipped (no fresh joint state, or a step error).
    pub skipped: u64,
    /// Longest step (µs).
    pub max_step_us: f64,
    /// Mean step (µs).
    pub mean_step_us: f64,
    /// Per input: received and rejected.
    pub inputs: Vec<(&'static str, InputCount)>,
}

/// A running Tandem ROS 2 node.
pub struct RosNode {
    control: Option<ControlLoop>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    inputs: Arc<InputStats>,
    _node: Node,
    _context: Context,
}

/// Everything the threads share.
struct Shared {
    stop: Arc<AtomicBool>,
    inputs: Arc<InputStats>,
    clock: ClockMap,
    world: String,
}

impl Shared {
    /// Now, on the controller's clock (what message stamps are mapped to).
    fn now(&self) -> f64 {
        ros_now() - self.clock.offset
    }
}

impl RosNode {
    /// Loads robot, parameters and cameras, joins the DDS domain and starts the controller.
    /// `extra` statuses are appended to every diagnostics array.
    pub fn start(
        config: &RosConfig,
        extra: Vec<Box<dyn StatusSource>>,
    ) -> Result<RosNode, NodeError> {
        let setup = |m: String| NodeError::Setup(m);
        let Loaded { model, names, cameras, controller, period, history_len } = load(config)?;
        let operator = OperatorCommand {
            seq: 0,
            mode: controller.requested_mode(),
            theta_d_deg: controller.params().theta_d_deg,
        };

        let (context, mut node) = join_domain(config)?;
        let t = &config.topics;
        let depth = config.qos.depth;
        let (sensor, command, status) = (
            qos(config.qos.sensor, depth),
            qos(config.qos.command, depth),
            qos(config.qos.status, depth),
        );
        let mut ep = Endpoints { node: &mut node };
        let head_sub = ep.subscribe::<PoseStamped>(&t.head, &sensor)?;
        let joint_sub = ep.subscribe::<JointState>(&t.joint_states, &sensor)?;
        let mode_sub = if t.mode.is_empty() {
            None
        } else {
            Some(ep.subscribe::<StringMsg>(&t.mode, &command)?)
        };
        let theta_sub = if t.theta_d.is_empty() {
            None
        } else {
            Some(ep.subscribe::<Float64>(&t.theta_d, &command)?)
        };
        let mut camera_subs = Vec::new();
        for c in &config.camera {
            let img = ep.subscribe::<Image>(&c.image_topic, &sensor)?;
            let info = if c.info_topic.is_empty() {
                None
            } else {
                Some(ep.subscribe::<CameraInfo>(&c.info_topic, &sensor)?)
            };
            camera_subs.push((img, info, c.frame_id.clone()));
        }
        let outputs = Outputs {
            position: ep.publisher::<Float64MultiArray>(&t.position_command, &command)?,
            trajectory: ep.publisher::<JointTrajectory>(&t.trajectory_command, &command)?,
            diagnostics: ep.publisher::<DiagnosticArray>(&t.diagnostics, &status)?,
            target: ep.publisher::<PointStamped>(&t.target, &status)?,
            clearances: ep.publisher::<Float64MultiArray>(&t.clearances, &status)?,
            markers: ep.publisher::<MarkerArray>(&t.markers, &status)?,
        };

        let size =
            cameras.first().map_or((1, 1), |c| (c.intrinsics().width, c.intrinsics().height));
        let mut extra = extra;
        let Control { control, io, link_joints, state: state_w, commands: cmd_rx } =
            start_control(config, controller, period, cameras.len(), size, &mut extra)?;
        let RuntimeIo { head, depth: depth_w, command: command_w, diagnostics } = io;
        let shared = Arc::new(Shared {
            stop: Arc::new(AtomicBool::new(false)),
            inputs: Arc::new(InputStats::default()),
            clock: ClockMap::new(ros_now(), control.now()),
            world: config.frames.world.clone(),
        });
        let control_points: Vec<String> =
            model.control_points.iter().map(|c| c.name.clone()).collect();
        let map = JointMap::new(names.clone(), config.robot.ignore_joints.clone());
        let mut threads = Vec::new();
        let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new().name(name.into()).spawn(f).map_err(|e| setup(e.to_string()))
        };
        let (depth_link_joints, published_joints) = link_joints.unzip();
        // The depth thread's joint history: the FRI link's states, or every joint state the
        // input thread accepts (one subscription, one filter).
        let (history_tx, depth_joints) = match (cameras.is_empty(), depth_link_joints) {
            (true, _) => (None, None),
            (false, Some(r)) => (None, Some(JointSource::Link(r))),
            (false, None) => {
                let (tx, rx) = sync_channel(history_len);
                (Some(tx), Some(JointSource::Topic(rx)))
            }
        };
        let input = InputThread {
            shared: shared.clone(),
            head_sub,
            joint_sub,
            mode_sub,
            theta_sub,
            head,
            state: state_w,
            history: history_tx,
            command: command_w,
            map,
            operator,
        };
        threads.push(spawn("tandem-ros-inputs", Box::new(move || input.run()))?);
        if let Some(joints) = depth_joints {
            let mut history = JointHistory::new(model.dof(), history_len);
            history.max_extrapolation = config.depth.max_extrapolation;
            let depth_thread = DepthThread {
                shared: shared.clone(),
                joints,
                cameras: camera_subs,
                removal: SelfRemoval::new(
                    model.clone(),
                    cameras.clone(),
                    ProcessingParams::default(),
                ),
                history,
                n: model.dof(),
                writer: depth_w,
            };
            threads.push(spawn("tandem-ros-depth", Box::new(move || depth_thread.run()))?);
        }
        let tfs = config.publish.trajectory_time_from_start;
        let output = OutputThread {
            shared: shared.clone(),
            outputs,
            commands: cmd_rx,
            diagnostics,
            stats: control.stats().clone(),
            status_period: Duration::from_secs_f64(1.0 / config.publish.status_rate),
            joint_names: names,
            control_points,
            time_from_start: if tfs > 0.0 { tfs } else { period },
            kin: KinematicsData::new(&model),
            model,
            extra,
            link_joints: match published_joints {
                Some(r) => Some((ep.publisher::<JointState>(&t.joint_states, &sensor)?, r)),
                None => None,
            },
        };
        threads.push(spawn("tandem-ros-outputs", Box::new(move || output.run()))?);
        tracing::info!(
            "tandem ros: node {}/{} on domain {} ({}), {} camera(s)",
            config.node.namespace.trim_end_matches('/'),
            config.node.name,
            config.node.domain_id,
            match config.node.network.only_addresses() {
                None => "all interfaces".to_owned(),
                Some(a) => format!("only {a:?}"),
            },
            cameras.len()
        );
        Ok(RosNode {
            control: Some(control),
            stop: shared.stop.clone(),
            threads,
            inputs: shared.inputs.clone(),
            _node: node,
            _context: context,
        })
    }

    /// The control loop's live figures.
    pub fn stats(&self) -> &RuntimeStats {
        self.control.as_ref().expect("running").stats()
    }

    /// The input counters.
    pub fn inputs(&self) -> &InputStats {
        &self.inputs
    }

    /// Stops the control loop, then the threads, and returns the run's figures. In this order
    /// no command is counted after the output thread has gone: it publishes every command the
    /// loop handed over, then a last status (the first order left the last commands unpublished
    /// while `/diagnostics` had counted them; `tests/ros2/test_port_guard.py` caught it).
    pub fn stop(mut self) -> Summary {
        let control = self.control.take().expect("running");
        let s = control.stats().clone();
        control.stop();
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        let cycles = s.cycles.load(Ordering::Relaxed);
        Summary {
            cycles,
            deadline_misses: s.deadline_misses.load(Ordering::Relaxed),
            skipped: s.skipped.load(Ordering::Relaxed),
            max_step_us: s.max_step_ns.load(Ordering::Relaxed) as f64 * 1e-3,
            mean_step_us: s.total_step_ns.load(Ordering::Relaxed) as f64 * 1e-3
                / cycles.max(1) as f64,
            inputs: self.inputs.snapshot(),
        }
    }
}

/// How long a thread waits for DDS events before checking the stop flag.
const POLL_TIMEOUT: Duration = Duration::from_millis(50);

/// What the node is built from: robot, joint names, cameras and the controller.
struct Loaded {
    model: RobotModel,
    names: Vec<String>,
    cameras: Vec<Camera>,
    controller: Controller,
    period: f64,
    /// Room for joint states at up to 1 kHz over `depth.history`.
    history_len: usize,
}

/// Set-up: loads the robot, the controller's parameters and the cameras of `config`, checks
/// the joint names and builds the controller.
fn load(config: &RosConfig) -> Result<Loaded, NodeError> {
    let setup = |m: String| NodeError::Setup(m);
    let model = RobotModel::load(&config.robot.model)
        .map_err(|e| setup(format!("loading robot `{}`: {e}", config.robot.model)))?;
    let params = match &config.robot.params {
        Some(p) => {
            let p = config.resolve(p);
            let text = std::fs::read_to_string(&p)
                .map_err(|e| setup(format!("reading {}: {e}", p.display())))?;
            ControllerParams::from_toml_str(&text)
                .map_err(|e| setup(format!("{}: {e}", p.display())))?
        }
        None => ControllerParams::default(),
    };
    let names: Vec<String> = if config.robot.joint_names.is_empty() {
        model.joint_names().map(String::from).collect()
    } else {
        config.robot.joint_names.clone()
    };
    if names.len() != model.dof() {
        return Err(setup(format!(
            "{} joint names for a robot of {} joints",
            names.len(),
            model.dof()
        )));
    }
    let cameras = config
        .camera
        .iter()
        .map(|c| Camera::from_toml_file(&config.resolve(&c.file)).map_err(|e| setup(e.to_string())))
        .collect::<Result<Vec<Camera>, NodeError>>()?;
    let perception = if cameras.is_empty() {
        Perception::Disabled
    } else {
        Perception::Depth(DistanceEngine::new(cameras.clone()).map_err(|e| setup(e.to_string()))?)
    };
    let period = params.period;
    let history_len = (config.depth.history / 0.001).ceil() as usize;
    let controller =
        Controller::new(model.clone(), params, perception).map_err(|e| setup(e.to_string()))?;
    Ok(Loaded { model, names, cameras, controller, period, history_len })
}

/// DDS: one participant, restricted to the configured interfaces, and the node.
fn join_domain(config: &RosConfig) -> Result<(Context, Node), NodeError> {
    let mut builder = DomainParticipantBuilder::new(config.node.domain_id);
    if let Some(addrs) = config.node.network.only_addresses() {
        builder = builder.with_only_networks(addrs.into_iter().collect::<Vec<IpAddr>>());
    }
    let participant = builder.build().map_err(dds("participant"))?;
    let context = Context::from_domain_participant(participant).map_err(dds("context"))?;
    let node = context
        .new_node(
            NodeName::new(&config.node.namespace, &config.node.name).map_err(dds("node name"))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(dds("node"))?;
    Ok((context, node))
}

/// A started control loop and the node's ends of it.
struct Control {
    control: ControlLoop,
    io: RuntimeIo,
    /// With `[fri]`: each cycle's state, for the depth thread and for `/joint_states`.
    link_joints: Option<(Reader<JointSample>, Reader<JointSample>)>,
    /// Without `[fri]`: the robot port's joint states, written by the input thread.
    state: Option<Writer<JointSample>>,
    /// The commands for the output thread to publish.
    commands: Receiver<StepOutput>,
}

/// The control loop and its robot port: the timed runtime with the robot on ROS topics, or the
/// controller stepped by an FRI link (`[fri]`); its status joins `extra`.
fn start_control(
    config: &RosConfig,
    controller: Controller,
    period: f64,
    cameras: usize,
    size: (u32, u32),
    extra: &mut Vec<Box<dyn StatusSource>>,
) -> Result<Control, NodeError> {
    let setup = |m: String| NodeError::Setup(m);
    let scheduling = config.control_thread.scheduling();
    Ok(match &config.fri {
        None => {
            let limits = PortLimits {
                max_age: config.robot.joint_state_max_age,
                max_tracking_error: config.robot.max_tracking_error,
            };
            let (robot, state_w, cmd_rx) = RosRobot::new(controller.joint_limits(), period, limits)
                .map_err(|e| setup(e.to_string()))?;
            extra.push(Box::new(RobotPortStatus::new(robot.counters())));
            let (runtime, io) =
                Runtime::start_scheduled(controller, robot, cameras, size, scheduling)?;
            Control {
                control: ControlLoop::Timed(runtime),
                io,
                link_joints: None,
                state: Some(state_w),
                commands: cmd_rx,
            }
        }
        Some(fri) => {
            let link_config = LinkConfig::from_limits(controller.joint_limits(), fri.stale_cycles)
                .map_err(|e| setup(e.to_string()))?;
            let (live, io) = PacedController::new(controller, cameras, size)?;
            let (joints_w, joints_r) = handover(JointSample::NONE);
            let (published_w, published_r) = handover(JointSample::NONE);
            let stats = live.stats();
            let epoch = Instant::now() - Duration::from_secs_f64(live.now());
            let stepper =
                LinkStepper { live: PacedStep(live), joints: joints_w, published: published_w };
            let link = LinkThread::start(link_config, fri.listen, scheduling, |_| stepper)?;
            tracing::info!(
                "tandem ros: the robot on an FRI link, listening on {}",
                link.local_addr()
            );
            extra.push(Box::new(FriLinkStatus::new(link.handle().clone())));
            // Nothing is commanded over ROS: the output thread's channel stays empty.
            let (cmd_tx, cmd_rx) = sync_channel(1);
            let loop_ = ControlLoop::Link { link, stats, epoch, _commands: cmd_tx };
            Control {
                control: loop_,
                io,
                link_joints: Some((joints_r, published_r)),
                state: None,
                commands: cmd_rx,
            }
        }
    })
}
