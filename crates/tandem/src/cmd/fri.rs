//! `tandem fri`: Tandem as the FRI remote side of a KUKA LWR4 (or `tandem krc-sim`), the
//! controller answering every measurement packet (docs/fri.md).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use tandem_control::{Controller, ControllerParams, Perception};
use tandem_fri::controller::{ControllerSource, LiveController, NoInputs};
use tandem_fri::{Link, Runner};
use tandem_model::RobotModel;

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
}

/// Runs `tandem fri`: prints the link's and the controller's counters at the end.
pub fn run(args: Args) -> anyhow::Result<()> {
    let model =
        RobotModel::load(&args.robot).with_context(|| format!("loading robot `{}`", args.robot))?;
    let params = match &args.params {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            ControllerParams::from_toml_str(&text)
                .map_err(anyhow::Error::msg)
                .with_context(|| p.display().to_string())?
        }
        None => ControllerParams::default(),
    };
    // No head tracker or camera is connected to this command: the controller runs its
    // stop mode and holds the arm where the KRC hands it over.
    eprintln!(
        "tandem fri: no head tracker or camera is connected to this command: the controller holds the arm (stop mode) while the link runs"
    );
    let controller = Controller::new(model, params, Perception::Disabled)?;
    let mut source = ControllerSource::new(LiveController::new(controller, NoInputs))
        .map_err(anyhow::Error::msg)?;
    let link =
        Link::new(source.link_config(args.stale_cycles)).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut runner =
        Runner::bind(args.listen, link).with_context(|| format!("binding {}", args.listen))?;
    eprintln!("tandem fri: listening on {}", runner.local_addr()?);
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
                eprintln!("{}", h.stats().status_line());
            }
        }
    });
    runner.run(&mut source)?;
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
