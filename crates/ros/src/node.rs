//! The ROS 2 node: one DDS participant (loopback only unless configured otherwise), the
//! controller's [`Runtime`] with a [`RobotPort`](tandem_control::runtime::RobotPort) over ROS ([`crate::port::RosRobot`]) — or, with `[fri]`, the controller
//! stepped once per packet of a KUKA FRI link ([`LinkThread`]) — and three threads around it:
//!
//! - *inputs*: head pose, joint states, mode and `θ_d` → the runtime's hand-overs;
//! - *depth*: depth images and camera info, cleaned of the robot at each frame's capture time
//!   ([`SelfRemoval`] with its own joint-state history) → the runtime's depth hand-over;
//! - *outputs*: the joint commands of every cycle, and at `publish.status_rate` the
//!   diagnostics, target, clearances and markers.
//!
//! Nothing here runs in the control loop: the port only copies the latest joint state and
//! hands the command over (a bounded channel, never blocking).

use std::net::IpAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::fri_step::PacedStep;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::qos::{Durability, History, Reliability as QosReliability, WhenFull};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use tandem_control::handover::{Reader, Writer, handover};
use tandem_control::perception::{JointHistory, SelfRemoval};
use tandem_control::runtime::{
    DepthFrames, LatestFrame, OperatorCommand, PacedController, Runtime, RuntimeIo, RuntimeStats,
    set_stamp,
};
use tandem_control::{Controller, ControllerParams, Diagnostics, Perception, StepOutput};
use tandem_depth::{Camera, DepthImage, DistanceEngine, ProcessingParams};
use tandem_fri::JOINTS;
use tandem_fri::LinkConfig;
use tandem_fri::cycle::{CycleStep, JointTarget, LinkThread};
use tandem_model::{KinematicsData, RobotModel};

use crate::config::{Reliability, RosConfig};
use crate::convert::{self, ClockMap, JointMap, JointSample, JointStateFilter, Rejection};
use crate::msg::{
    CameraInfo, DiagnosticArray, Float64, Float64MultiArray, Header, Image, JointState,
    JointTrajectory, MarkerArray, PointStamped, PoseStamped, RosType, StringMsg,
};
use crate::port::{PortLimits, RosRobot};
use crate::publish::{self, FriLinkStatus, InputCount, RobotPortStatus, StatusSource};

/// Why the node could not start.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Robot, parameters or camera files.
    #[error("{0}")]
    Setup(String),
    /// DDS participant, topic, publisher or subscription.
    #[error("ROS 2 / DDS: {0}")]
    Dds(String),
}

fn dds<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> NodeError + '_ {
    move |e| NodeError::Dds(format!("{what}: {e:?}"))
}

/// The inputs the node counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// Head poses.
    Head,
    /// Joint states (as the robot port takes them).
    JointStates,
    /// Depth images.
    Depth,
    /// Camera infos.
    CameraInfo,
    /// Mode commands.
    Mode,
    /// `θ_d` commands.
    ThetaD,
}

impl Input {
    const ALL: [Input; 6] = [
        Input::Head,
        Input::JointStates,
        Input::Depth,
        Input::CameraInfo,
        Input::Mode,
        Input::ThetaD,
    ];

    /// The name in diagnostics.
    pub fn name(self) -> &'static str {
        match self {
            Input::Head => "head",
            Input::JointStates => "joint_states",
            Input::Depth => "depth",
            Input::CameraInfo => "camera_info",
            Input::Mode => "mode",
            Input::ThetaD => "theta_d",
        }
    }
}

/// Received and rejected counters of every input, and the last rejection.
#[derive(Debug, Default)]
pub struct InputStats {
    counts: [(AtomicU64, AtomicU64); 6],
    last: Mutex<String>,
}

impl InputStats {
    fn received(&self, i: Input) {
        self.counts[i as usize].0.fetch_add(1, Ordering::Relaxed);
    }

    fn rejected(&self, i: Input, why: &Rejection) {
        let n = self.counts[i as usize].1.fetch_add(1, Ordering::Relaxed) + 1;
        let text = format!("{}: {why}", i.name());
        // Log the first rejections of each input, then every 100th.
        if n <= 10 || n.is_multiple_of(100) {
            tracing::warn!("tandem ros: rejected {text} ({n} so far)");
        }
        *self.last.lock().unwrap_or_else(|p| p.into_inner()) = text;
    }

    /// The counters of every input.
    pub fn snapshot(&self) -> Vec<(&'static str, InputCount)> {
        Input::ALL
            .iter()
            .map(|&i| {
                let (r, j) = &self.counts[i as usize];
                (
                    i.name(),
                    InputCount {
                        received: r.load(Ordering::Relaxed),
                        rejected: j.load(Ordering::Relaxed),
                    },
                )
            })
            .collect()
    }

    /// The last rejection (`input: reason`), empty if none.
    pub fn last_rejection(&self) -> String {
        self.last.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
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

/// The node's controller on an FRI link: the live controller (inputs through the hand-overs)
/// and, for the depth thread's self-removal, the state of every cycle.
struct LinkStepper {
    live: PacedStep,
    joints: Writer<JointSample>,
    /// The same, for the output thread's `/joint_states`.
    published: Writer<JointSample>,
}

impl CycleStep for LinkStepper {
    fn follow_cycle(&mut self, cycle: f64) -> bool {
        self.live.follow_cycle(cycle)
    }

    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<JointTarget> {
        let mut sample = JointSample { t: self.live.0.now(), ..JointSample::NONE };
        sample.q[..JOINTS].copy_from_slice(q);
        sample.qd[..JOINTS].copy_from_slice(qd);
        self.joints.publish(sample);
        self.published.publish(sample);
        self.live.step(q, qd)
    }
}

fn qos(r: Reliability, depth: usize) -> QosProfile {
    let base = QosProfile::subscription_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth });
    match r {
        Reliability::BestEffort => base.reliability(QosReliability::BestEffort),
        Reliability::Reliable => {
            base.reliability_reliable(WhenFull::Wait(Duration::from_millis(20)))
        }
    }
}

struct Endpoints<'a> {
    node: &'a mut Node,
}

impl Endpoints<'_> {
    fn topic<M: RosType>(
        &mut self,
        name: &str,
        q: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, NodeError> {
        let n = Name::parse(name).map_err(dds(name))?;
        self.node.create_topic(&n, MessageTypeName::new(M::PACKAGE, M::NAME), q).map_err(dds(name))
    }

    fn subscribe<M: RosType>(
        &mut self,
        name: &str,
        q: &QosProfile,
    ) -> Result<Subscription<M>, NodeError> {
        let t = self.topic::<M>(name, q)?;
        self.node.create_subscription(&t, None).map_err(dds(name))
    }

    fn publisher<M: RosType>(
        &mut self,
        name: &str,
        q: &QosProfile,
    ) -> Result<Option<Publisher<M>>, NodeError> {
        if name.is_empty() {
            return Ok(None);
        }
        let t = self.topic::<M>(name, q)?;
        self.node.create_publisher(&t, None).map(Some).map_err(dds(name))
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
            .map(|c| {
                Camera::from_toml_file(&config.resolve(&c.file)).map_err(|e| setup(e.to_string()))
            })
            .collect::<Result<Vec<Camera>, NodeError>>()?;
        let perception = if cameras.is_empty() {
            Perception::Disabled
        } else {
            Perception::Depth(
                DistanceEngine::new(cameras.clone()).map_err(|e| setup(e.to_string()))?,
            )
        };
        let period = params.period;
        // Room for joint states at up to 1 kHz over `depth.history`.
        let history_len = (config.depth.history / 0.001).ceil() as usize;
        let controller =
            Controller::new(model.clone(), params, perception).map_err(|e| setup(e.to_string()))?;
        let operator = OperatorCommand {
            seq: 0,
            mode: controller.requested_mode(),
            theta_d_deg: controller.params().theta_d_deg,
        };

        // DDS: one participant, restricted to the configured interfaces.
        let mut builder = DomainParticipantBuilder::new(config.node.domain_id);
        if let Some(addrs) = config.node.network.only_addresses() {
            builder = builder.with_only_networks(addrs.into_iter().collect::<Vec<IpAddr>>());
        }
        let participant = builder.build().map_err(dds("participant"))?;
        let context = Context::from_domain_participant(participant).map_err(dds("context"))?;
        let mut node = context
            .new_node(
                NodeName::new(&config.node.namespace, &config.node.name)
                    .map_err(dds("node name"))?,
                NodeOptions::new().enable_rosout(false),
            )
            .map_err(dds("node"))?;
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
        let depth_joint_sub = if cameras.is_empty() {
            None
        } else {
            Some(ep.subscribe::<JointState>(&t.joint_states, &sensor)?)
        };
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
        let scheduling = config.control_thread.scheduling();
        let mut extra = extra;
        let (control, io, link_joints, state_w, cmd_rx) = match &config.fri {
            None => {
                let limits = PortLimits {
                    max_age: config.robot.joint_state_max_age,
                    max_tracking_error: config.robot.max_tracking_error,
                };
                let (robot, state_w, cmd_rx) =
                    RosRobot::new(controller.joint_limits(), period, limits)
                        .map_err(|e| setup(e.to_string()))?;
                extra.push(Box::new(RobotPortStatus::new(robot.counters())));
                let (runtime, io) =
                    Runtime::start_scheduled(controller, robot, cameras.len(), size, scheduling)
                        .map_err(setup)?;
                (ControlLoop::Timed(runtime), io, None, Some(state_w), cmd_rx)
            }
            Some(fri) => {
                let link_config =
                    LinkConfig::from_limits(controller.joint_limits(), fri.stale_cycles)
                        .map_err(|e| setup(e.to_string()))?;
                let (live, io) =
                    PacedController::new(controller, cameras.len(), size).map_err(setup)?;
                let (joints_w, joints_r) = handover(JointSample::NONE);
                let (published_w, published_r) = handover(JointSample::NONE);
                let stats = live.stats();
                let epoch = Instant::now() - Duration::from_secs_f64(live.now());
                let stepper =
                    LinkStepper { live: PacedStep(live), joints: joints_w, published: published_w };
                let link = LinkThread::start(link_config, fri.listen, scheduling, |_| stepper)
                    .map_err(setup)?;
                tracing::info!(
                    "tandem ros: the robot on an FRI link, listening on {}",
                    link.local_addr()
                );
                extra.push(Box::new(FriLinkStatus::new(link.handle().clone())));
                // Nothing is commanded over ROS: the output thread's channel stays empty.
                let (cmd_tx, cmd_rx) = sync_channel(1);
                let loop_ = ControlLoop::Link { link, stats, epoch, _commands: cmd_tx };
                (loop_, io, Some((joints_r, published_r)), None, cmd_rx)
            }
        };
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
        let input = InputThread {
            shared: shared.clone(),
            head_sub,
            joint_sub,
            mode_sub,
            theta_sub,
            head,
            state: state_w,
            command: command_w,
            map: map.clone(),
            operator,
        };
        threads.push(spawn("tandem-ros-inputs", Box::new(move || input.run()))?);
        let (depth_link_joints, published_joints) = link_joints.unzip();
        if let Some(joint_sub) = depth_joint_sub {
            let joints = match depth_link_joints {
                Some(r) => JointSource::Link(r),
                None => JointSource::Topic(Box::new(joint_sub)),
            };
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
                map,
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

    /// Stops the threads and the control loop and returns the run's figures.
    pub fn stop(mut self) -> Summary {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        let control = self.control.take().expect("running");
        let s = control.stats().clone();
        control.stop();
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

/// The output thread's period for `/joint_states` with the robot on an FRI link (100 Hz).
const LINK_JOINT_STATES: Duration = Duration::from_millis(10);

/// How long a thread waits for DDS events before checking the stop flag.
const POLL_TIMEOUT: Duration = Duration::from_millis(50);

/// Takes every queued message of `sub`, handing each to `f`.
/// A sample that does not deserialize is rejected (counted under `input` when given); the
/// rest of the queue is taken at the next wake-up.
fn drain<M: RosType>(
    sub: &Subscription<M>,
    stats: &InputStats,
    input: Option<Input>,
    mut f: impl FnMut(M),
) {
    loop {
        match sub.take() {
            Ok(Some((m, _))) => f(m),
            Ok(None) => break,
            Err(e) => {
                if let Some(i) = input {
                    stats.received(i);
                    stats.rejected(i, &Rejection::Undecodable(format!("{e:?}")));
                }
                break;
            }
        }
    }
}

struct InputThread {
    shared: Arc<Shared>,
    head_sub: Subscription<PoseStamped>,
    joint_sub: Subscription<JointState>,
    mode_sub: Option<Subscription<StringMsg>>,
    theta_sub: Option<Subscription<Float64>>,
    head: Writer<Option<tandem_control::HeadSample>>,
    /// The robot port's joint states (none with the robot on an FRI link).
    state: Option<Writer<JointSample>>,
    command: Writer<OperatorCommand>,
    map: JointMap,
    operator: OperatorCommand,
}

impl InputThread {
    fn run(self) {
        let InputThread {
            shared: s,
            mut head_sub,
            mut joint_sub,
            mut mode_sub,
            mut theta_sub,
            mut head,
            mut state,
            mut command,
            map,
            mut operator,
        } = self;
        let Ok(mut poll) = Poll::new() else { return };
        let reg = poll.registry();
        let ok = reg.register(&mut head_sub, Token(0), Interest::READABLE).is_ok()
            && reg.register(&mut joint_sub, Token(1), Interest::READABLE).is_ok()
            && mode_sub
                .as_mut()
                .is_none_or(|s| reg.register(s, Token(2), Interest::READABLE).is_ok())
            && theta_sub
                .as_mut()
                .is_none_or(|s| reg.register(s, Token(3), Interest::READABLE).is_ok());
        if !ok {
            tracing::error!("tandem ros: cannot poll the input subscriptions");
            return;
        }
        let mut events = Events::with_capacity(16);
        let mut filter = JointStateFilter::new(map);
        while !s.stop.load(Ordering::Relaxed) {
            if poll.poll(&mut events, Some(POLL_TIMEOUT)).is_err() {
                continue;
            }
            drain(&head_sub, &s.inputs, Some(Input::Head), |m| {
                s.inputs.received(Input::Head);
                match convert::head_sample(&m, &s.world, &s.clock) {
                    Ok(h) => head.publish(Some(h)),
                    Err(e) => s.inputs.rejected(Input::Head, &e),
                }
            });
            drain(&joint_sub, &s.inputs, Some(Input::JointStates), |m| {
                s.inputs.received(Input::JointStates);
                match filter.accept(&m, &s.clock, s.now()) {
                    Ok(j) => {
                        if let Some(state) = &mut state {
                            state.publish(j);
                        }
                    }
                    Err(e) => s.inputs.rejected(Input::JointStates, &e),
                }
            });
            if let Some(sub) = &mode_sub {
                drain(sub, &s.inputs, Some(Input::Mode), |m| {
                    s.inputs.received(Input::Mode);
                    match convert::mode(&m.data) {
                        Ok(mode) => {
                            operator.seq += 1;
                            operator.mode = mode;
                            command.publish(operator);
                        }
                        Err(e) => s.inputs.rejected(Input::Mode, &e),
                    }
                });
            }
            if let Some(sub) = &theta_sub {
                drain(sub, &s.inputs, Some(Input::ThetaD), |m| {
                    s.inputs.received(Input::ThetaD);
                    match convert::theta_d(m.data) {
                        Ok(deg) => {
                            operator.seq += 1;
                            operator.theta_d_deg = deg;
                            command.publish(operator);
                        }
                        Err(e) => s.inputs.rejected(Input::ThetaD, &e),
                    }
                });
            }
        }
    }
}

struct DepthThread {
    shared: Arc<Shared>,
    joints: JointSource,
    cameras: Vec<(Subscription<Image>, Option<Subscription<CameraInfo>>, String)>,
    removal: SelfRemoval,
    history: JointHistory,
    map: JointMap,
    writer: Writer<DepthFrames>,
}

/// Where the depth thread's joint history comes from.
enum JointSource {
    /// The joint-state topic.
    Topic(Box<Subscription<JointState>>),
    /// The FRI link: the state of each control cycle (read when the thread wakes, ≥ 30 Hz
    /// with a camera).
    Link(Reader<JointSample>),
}

impl DepthThread {
    fn run(self) {
        let DepthThread {
            shared: s,
            mut joints,
            mut cameras,
            mut removal,
            mut history,
            map,
            mut writer,
        } = self;
        let Ok(mut poll) = Poll::new() else { return };
        let reg = poll.registry();
        let mut ok = match &mut joints {
            JointSource::Topic(sub) => {
                reg.register(sub.as_mut(), Token(0), Interest::READABLE).is_ok()
            }
            JointSource::Link(_) => true,
        };
        for (i, (img, info, _)) in cameras.iter_mut().enumerate() {
            ok &= reg.register(img, Token(1 + 2 * i), Interest::READABLE).is_ok();
            if let Some(info) = info {
                ok &= reg.register(info, Token(2 + 2 * i), Interest::READABLE).is_ok();
            }
        }
        if !ok {
            tracing::error!("tandem ros: cannot poll the depth subscriptions");
            return;
        }
        let cams: Vec<Camera> = removal.cameras().to_vec();
        let mut frames: Vec<DepthImage> = cams.iter().map(DepthImage::for_camera).collect();
        let mut stamps = vec![f64::NAN; cams.len()];
        let mut versions = vec![0_u64; cams.len()];
        let mut consistent = vec![true; cams.len()];
        let mut events = Events::with_capacity(16);
        let n = map.names().len();
        let mut filter = JointStateFilter::new(map);
        while !s.stop.load(Ordering::Relaxed) {
            if poll.poll(&mut events, Some(POLL_TIMEOUT)).is_err() {
                continue;
            }
            match &mut joints {
                JointSource::Topic(sub) => drain(sub, &s.inputs, None, |m| {
                    // Counted (and rejections reported) by the input thread, which sees the same.
                    if let Ok(j) = filter.accept(&m, &s.clock, s.now()) {
                        history.push(j.t, &j.q[..n]);
                    }
                }),
                JointSource::Link(r) => {
                    let (j, fresh) = r.latest();
                    if fresh && j.t.is_finite() {
                        history.push(j.t, &j.q[..n]);
                    }
                }
            }
            let mut fresh = false;
            for (i, (img, info, frame_id)) in cameras.iter().enumerate() {
                if let Some(info) = info {
                    drain(info, &s.inputs, Some(Input::CameraInfo), |m| {
                        s.inputs.received(Input::CameraInfo);
                        consistent[i] = match convert::check_camera_info(&m, &cams[i], frame_id) {
                            Ok(()) => true,
                            Err(e) => {
                                s.inputs.rejected(Input::CameraInfo, &e);
                                false
                            }
                        };
                    });
                }
                drain(img, &s.inputs, Some(Input::Depth), |m| {
                    s.inputs.received(Input::Depth);
                    let result = if consistent[i] {
                        convert::depth_image(&m, &cams[i], frame_id, &s.clock, &mut frames[i])
                            .and_then(|t| {
                                removal
                                    .process(i, &mut frames[i], t, &history)
                                    .map(|_| t)
                                    .map_err(|e| Rejection::Depth(e.to_string()))
                            })
                    } else {
                        Err(Rejection::CameraInconsistent)
                    };
                    match result {
                        Ok(t) => {
                            stamps[i] = t;
                            versions[i] += 1;
                            fresh = true;
                        }
                        Err(e) => s.inputs.rejected(Input::Depth, &e),
                    }
                });
            }
            if fresh && set_stamp(&stamps).is_some() {
                writer.publish_with(|d| {
                    d.update_from(frames.iter().zip(&versions).zip(&stamps).map(
                        |((image, &version), &captured)| LatestFrame {
                            image: Some(image),
                            version,
                            captured,
                        },
                    ))
                });
            }
        }
    }
}

struct Outputs {
    position: Option<Publisher<Float64MultiArray>>,
    trajectory: Option<Publisher<JointTrajectory>>,
    diagnostics: Option<Publisher<DiagnosticArray>>,
    target: Option<Publisher<PointStamped>>,
    clearances: Option<Publisher<Float64MultiArray>>,
    markers: Option<Publisher<MarkerArray>>,
}

struct OutputThread {
    /// With the robot on an FRI link: `/joint_states` of every cycle it read (at most every
    /// [`LINK_JOINT_STATES`]).
    link_joints: Option<(Option<Publisher<JointState>>, Reader<JointSample>)>,
    shared: Arc<Shared>,
    outputs: Outputs,
    commands: Receiver<StepOutput>,
    diagnostics: Reader<Diagnostics>,
    stats: Arc<RuntimeStats>,
    status_period: Duration,
    joint_names: Vec<String>,
    control_points: Vec<String>,
    time_from_start: f64,
    model: RobotModel,
    kin: KinematicsData,
    extra: Vec<Box<dyn StatusSource>>,
}

fn send<M: serde::Serialize>(p: &Option<Publisher<M>>, m: impl FnOnce() -> M) {
    if let Some(p) = p
        && let Err(e) = p.publish(m())
    {
        tracing::warn!("tandem ros: publishing failed: {e}");
    }
}

impl OutputThread {
    fn run(mut self) {
        let s = self.shared.clone();
        let mut next_status = Instant::now();
        while !s.stop.load(Ordering::Relaxed) {
            let poll = if self.link_joints.is_some() { LINK_JOINT_STATES } else { POLL_TIMEOUT };
            let wait = next_status.saturating_duration_since(Instant::now()).min(poll);
            match self.commands.recv_timeout(wait) {
                Ok(first) => {
                    // Every command, in order: the guard's bounds hold between consecutive
                    // commands, so none may be skipped (a backlog goes out back to back).
                    let mut next = Some(first);
                    while let Some(out) = next {
                        send(&self.outputs.position, || publish::position_command(&out));
                        send(&self.outputs.trajectory, || {
                            publish::trajectory_command(
                                &out,
                                &self.joint_names,
                                self.time_from_start,
                            )
                        });
                        next = self.commands.try_recv().ok();
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if let Some((publisher, joints)) = &mut self.link_joints {
                let (j, fresh) = joints.latest();
                if fresh && j.t.is_finite() {
                    let n = self.joint_names.len();
                    send(publisher, || JointState {
                        header: Header { stamp: s.clock.to_ros(j.t), frame_id: String::new() },
                        name: self.joint_names.clone(),
                        position: j.q[..n].to_vec(),
                        velocity: j.qd[..n].to_vec(),
                        effort: Vec::new(),
                    });
                }
            }
            let now = Instant::now();
            if now >= next_status {
                // Re-phase after a slow publication rather than publishing back to back.
                next_status = (next_status + self.status_period).max(now);
                self.publish_status();
            }
        }
    }

    fn publish_status(&mut self) {
        let d = *self.diagnostics.latest().0;
        let s = &self.shared;
        let header = Header { stamp: s.clock.to_ros(d.t), frame_id: s.world.clone() };
        let inputs = s.inputs.snapshot();
        let last = s.inputs.last_rejection();
        send(&self.outputs.diagnostics, || {
            publish::diagnostic_array(
                header.clone(),
                &d,
                &self.control_points,
                &inputs,
                &last,
                &self.stats,
                &mut self.extra,
            )
        });
        send(&self.outputs.target, || publish::target(&d, header.clone()));
        send(&self.outputs.clearances, || publish::clearances(&d));
        send(&self.outputs.markers, || publish::markers(&header, &d, &self.model, &mut self.kin));
    }
}
