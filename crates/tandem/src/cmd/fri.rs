//! `tandem fri`: Tandem as the FRI remote side of a KUKA LWR4 (or `tandem krc-sim`), the
//! controller answering every measurement packet (docs/fri.md).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use tandem_control::runtime::PacedController;
use tandem_control::{Controller, ControllerParams, Perception};
use tandem_fri::cycle::CycleSource;
use tandem_fri::{Link, LinkConfig, Runner};
use tandem_model::RobotModel;
use tandem_ros::config::{Network, NodeConfig};
use tandem_ros::{FriLinkStatus, PacedStep, StatusPublisher};

/// Arguments of `tandem fri`.
#[derive(clap::Args)]
pub struct Args {
    /// Address to receive the KRC's measurement packets on (FRI's default port 49938).
    #[arg(long, default_value = "127.0.0.1:49938")]
    listen: SocketAddr,
    /// The robot: a built-in name or a .urdf/.toml (7 joints).
    #[arg(long, default_value = "lwr4")]
    robot: String,
    /// Controller parameters (TOML, docs/controller.md); the paper's defaults otherwise.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Measurement timeout in cycles before the robot state counts as stale.
    #[arg(long, default_value_t = 3)]
    stale_cycles: u32,
    /// Stop after this many seconds (0: until SIGINT or SIGTERM); the counters are printed
    /// at the end either way.
    #[arg(long, default_value_t = 0.0)]
    duration: f64,
    /// No live status line (phase, KRC quality, latency, jitter, misses) on stderr.
    #[arg(long)]
    quiet: bool,
    /// Also publish the link's status on ROS 2 `/diagnostics` (DiagnosticArray, 2 Hz) in this
    /// DDS domain, as node `tandem_fri` — DDS on loopback only unless `--ros-all-interfaces`.
    #[arg(long, value_name = "DOMAIN")]
    ros_domain: Option<u16>,
    /// With `--ros-domain`: DDS on every interface (multi-machine; docs/ros2.md).
    #[arg(long, requires = "ros_domain")]
    ros_all_interfaces: bool,
    #[command(flatten)]
    cycle_thread: crate::cycle_thread::CycleThread,
}

/// Runs `tandem fri`: prints the link's and the controller's counters at the end.
pub fn run(args: Args) -> anyhow::Result<()> {
    let model =
        RobotModel::load(&args.robot).with_context(|| format!("loading robot `{}`", args.robot))?;
    let params = match &args.params {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            ControllerParams::from_toml_str(&text).with_context(|| p.display().to_string())?
        }
        None => ControllerParams::default(),
    };
    // No head tracker or camera is connected to this command: the controller runs its
    // stop mode and holds the arm where the KRC hands it over.
    tracing::warn!(
        "tandem fri: no head tracker or camera is connected to this command: the controller holds the arm (stop mode) while the link runs"
    );
    let controller = Controller::new(model, params, Perception::Disabled)?;
    // Nobody writes the inputs' hand-overs: no head sample ever arrives.
    let config = LinkConfig::from_limits(controller.joint_limits(), args.stale_cycles)?;
    let (live, _inputs) = PacedController::new(controller, 0, (1, 1))?;
    let mut source = CycleSource::new(PacedStep(live));
    let link = Link::new(config)?;
    let mut runner =
        Runner::bind(args.listen, link).with_context(|| format!("binding {}", args.listen))?;
    tracing::info!("tandem fri: listening on {}", runner.local_addr()?);
    let handle = runner.handle();
    let (h, quiet) = (handle.clone(), args.quiet);
    let until =
        (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
    let interrupted = crate::signals::stop_on_interrupt();
    // Ends the link at the duration or on SIGINT/SIGTERM; the live status line every second.
    std::thread::spawn(move || {
        let mut shown = Instant::now();
        while !h.stopping() {
            std::thread::sleep(Duration::from_millis(10));
            if until.is_some_and(|u| Instant::now() >= u)
                || interrupted.load(std::sync::atomic::Ordering::Relaxed)
            {
                h.stop();
            }
            if !quiet && shown.elapsed() >= Duration::from_secs(1) {
                shown = Instant::now();
                tracing::info!("{}", h.stats().status_line());
            }
        }
    });
    let status = match args.ros_domain {
        Some(domain_id) => {
            let node = NodeConfig {
                name: "tandem_fri".into(),
                domain_id,
                network: if args.ros_all_interfaces { Network::All } else { Network::Loopback },
                ..NodeConfig::default()
            };
            let source = FriLinkStatus::new(handle.clone());
            let p = StatusPublisher::start(&node, "/diagnostics", 2.0, vec![Box::new(source)])
                .context("ROS 2 status publisher")?;
            tracing::info!("tandem fri: link status on ROS 2 /diagnostics, domain {domain_id}");
            Some(p)
        }
        None => None,
    };
    // The status and ROS 2 threads are started: they stay time-shared.
    let cpu = args.cycle_thread.cpu(false);
    args.cycle_thread.apply(cpu)?;
    tracing::info!("tandem fri: link thread {}", args.cycle_thread.describe(cpu));
    runner.run(&mut source)?;
    if let Some(p) = status {
        println!("ros_status_arrays: {}", p.stop());
    }
    let link = handle.stats();
    let s = source.stats;
    println!("accepted: {}", link.accepted);
    println!("answered: {}", link.answered);
    println!("malformed: {}", link.malformed);
    println!("controller_steps: {}", s.steps);
    println!("controller_failed_steps: {}", s.failed_steps);
    println!("resyncs: {}", s.resyncs);
    println!("stale: {}", s.stale);
    Ok(())
}
