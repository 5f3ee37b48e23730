//! `tandem run`: simulate a scenario and write its time series, summary, plots, recording and
//! report (crate `tandem-sim`). With `--fri-listen`, the simulated robot's place is taken by a
//! KUKA KRC (real, or `tandem krc-sim`) over FRI: the world, the sensors and the controller run
//! as in the simulator, one cycle per command packet, and the KRC's measured joint positions
//! close the loop (docs/fri.md, "Experiments through FRI").

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use std::sync::OnceLock;

use indicatif::ProgressBar;

use serde::Serialize;
use tandem_fri::cycle::CycleSource;
use tandem_fri::{Link, LinkConfig, Runner};
use tandem_sim::{RunOptions, Scenario, Simulation, Summary, output};

use crate::linked::{AtEnd, LinkedSimulation};

/// Arguments of `tandem run`.
#[derive(clap::Args)]
pub struct Args {
    /// A scenario file, or the name of a shipped scenario (experiment-1, experiment-2, …).
    #[arg(default_value = "experiment-1")]
    pub scenario: String,
    /// Output directory.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Seed of every random number (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulate only this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Skip the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Skip the MCAP recording.
    #[arg(long)]
    pub no_mcap: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Drive a KRC over FRI instead of the simulated robot: listen for its measurement packets
    /// here (e.g. 127.0.0.1:49938, with `tandem krc-sim` sending to it).
    #[arg(long, value_name = "ADDR:PORT")]
    pub fri_listen: Option<SocketAddr>,
    /// With `--fri-listen`: measurement timeout in cycles before the robot state is stale.
    #[arg(long, default_value_t = 3)]
    pub fri_stale_cycles: u32,
    /// With `--fri-listen`: end the run (outputs written, exit status 1) when the KRC has sent
    /// nothing for this many seconds after its first packet.
    #[arg(long, default_value_t = 2.0)]
    pub fri_timeout: f64,
    /// With `--fri-listen`: the link thread's scheduling (by default time-shared, on the first
    /// CPU when there are two or more, the render threads on the others).
    #[command(flatten)]
    pub cycle_thread: crate::cycle_thread::CycleThread,
}

/// Steps of the progress bar (per mille of the scenario).
const STEPS: u64 = 1000;

/// What the progress bar shows besides the bar and the times.
pub(crate) const PROGRESS: &str = "{percent:>3}% of the scenario";

/// The progress bar of the simulation (a static: the simulation's callback is a `fn`).
fn progress_bar() -> &'static ProgressBar {
    static BAR: OnceLock<ProgressBar> = OnceLock::new();
    BAR.get_or_init(|| crate::progress::bar(STEPS, PROGRESS))
}

/// The simulation's progress callback (a fraction of the scenario).
fn progress(fraction: f64) {
    progress_bar().set_position((fraction.clamp(0.0, 1.0) * STEPS as f64).round() as u64);
}

/// Runs `tandem run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::resolve(&args.scenario)?;
    if args.fri_listen.is_none() && args.cycle_thread.requested() {
        anyhow::bail!(
            "--rt-priority and --cpu schedule the FRI link's thread: they need --fri-listen"
        );
    }
    let loop_cpu = args.fri_listen.and(args.cycle_thread.cpu(true));
    let options = RunOptions {
        seed: args.seed,
        duration_s: args.duration,
        keep_frame_every: if args.no_mcap { 0 } else { 15 },
        // Through FRI the link's status line is the progress display.
        progress: (!args.quiet && args.fri_listen.is_none()).then_some(progress as fn(f64)),
        live: false,
        real_time: args.fri_listen.is_some(),
        loop_cpu,
    };
    let (record, link, ended_early) = match args.fri_listen {
        None => (tandem_sim::run(&scenario, &options).context("simulation")?, None, None),
        Some(addr) => {
            let fri = FriOptions {
                listen: addr,
                stale_cycles: args.fri_stale_cycles,
                timeout: Duration::from_secs_f64(args.fri_timeout.clamp(0.01, 3600.0)),
                live_status: !args.quiet,
                cycle_thread: args.cycle_thread.clone(),
                cpu: loop_cpu,
            };
            let (record, link, why) = run_through_fri(&scenario, &options, &fri)?;
            (record, Some(link), why)
        }
    };
    if !args.quiet && args.fri_listen.is_none() {
        progress_bar().finish();
    }
    let summary = Summary::of(&record);
    let what = output::Outputs { plots: !args.no_plots, mcap: !args.no_mcap };
    let files = output::write_all(&record, &summary, &args.out, what)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    let mut files = files;
    if let Some(link) = link {
        let json = serde_json::to_string_pretty(&link)?;
        std::fs::write(args.out.join("link.json"), json.clone() + "\n")?;
        files.push("link.json".to_owned());
        println!("{json}");
    }
    tracing::info!("wrote {} in {}", files.join(", "), args.out.display());
    match ended_early {
        Some(why) => anyhow::bail!("the run ended early at {:.3} s: {why}", record.sim_time_s()),
        None => Ok(()),
    }
}

/// How `tandem run --fri-listen` meets the KRC.
struct FriOptions {
    listen: SocketAddr,
    stale_cycles: u32,
    timeout: Duration,
    /// The link's status line on stderr every second.
    live_status: bool,
    /// The link thread's scheduling, and its CPU.
    cycle_thread: crate::cycle_thread::CycleThread,
    cpu: Option<usize>,
}

/// The link's figures of a run through FRI (`link.json`).
#[derive(Serialize)]
struct LinkReport {
    accepted: u64,
    answered: u64,
    lost: u64,
    malformed: u64,
    out_of_order: u64,
    duplicates: u64,
    command_cycles: u64,
    monitor_cycles: u64,
    resyncs: u64,
    source_misses: u64,
    guard_interventions: u64,
    stale_events: u64,
    overruns: u64,
    cycle_s: f64,
    latency_median_s: Option<f64>,
    latency_p99_s: Option<f64>,
    latency_max_s: f64,
    jitter_s: f64,
    jitter_max_s: f64,
    controller_resyncs: u64,
    controller_failed_steps: u64,
}

/// Runs `scenario` with the KRC on the other end of the link; the reason when it ended before
/// the scenario did (the KRC went silent, or SIGINT/SIGTERM).
fn run_through_fri(
    scenario: &Scenario,
    options: &RunOptions,
    fri: &FriOptions,
) -> anyhow::Result<(tandem_sim::Record, LinkReport, Option<&'static str>)> {
    let sim = Simulation::new(scenario, options).context("simulation")?;
    let config = LinkConfig::from_limits(sim.controller().joint_limits(), fri.stale_cycles)?;
    let link = Link::new(config).map_err(|e| anyhow::anyhow!("{e}"))?;
    let listen = fri.listen;
    let mut runner = Runner::bind(listen, link)
        .with_context(|| format!("binding {listen} for the KRC's packets"))?;
    // Nobody else drives this run: the simulation's other ends stay unused.
    let (world, _ports) = LinkedSimulation::new(sim, runner.handle(), AtEnd::Stop);
    let mut source = CycleSource::new(world);
    tracing::info!("tandem run: waiting for the KRC's packets on {}", runner.local_addr()?);
    let (handle, timeout, live) = (runner.handle(), fri.timeout, fri.live_status);
    let interrupted = crate::signals::stop_on_interrupt();
    let watchdog = std::thread::spawn(move || {
        let (mut seen, mut since, mut shown) = (0, Instant::now(), Instant::now());
        while !handle.stopping() {
            std::thread::sleep(Duration::from_millis(20));
            let stats = handle.stats();
            if live && shown.elapsed() >= Duration::from_secs(1) {
                shown = Instant::now();
                tracing::info!("{}", stats.status_line());
            }
            let received = stats.received;
            let why = if interrupted.load(std::sync::atomic::Ordering::Relaxed) {
                Some("interrupted")
            } else if received != seen {
                (seen, since) = (received, Instant::now());
                None
            } else {
                (seen > 0 && since.elapsed() > timeout).then_some("the KRC stopped sending")
            };
            if why.is_some() {
                handle.stop();
                return why;
            }
        }
        None
    });
    // The watchdog is started: it stays time-shared.
    fri.cycle_thread.apply(fri.cpu)?;
    tracing::info!("tandem run: link thread {}", fri.cycle_thread.describe(fri.cpu));
    runner.run(&mut source)?;
    let ended_early = watchdog.join().unwrap_or(Some("the watchdog failed"));
    let stats = source.stats;
    let link = runner.into_link();
    let mut world = source.into_stepper();
    if let Some(e) = world.error.take() {
        return Err(e).context("simulation");
    }
    let s = *link.stats();
    let h = link.latency();
    let report = LinkReport {
        accepted: s.accepted,
        answered: s.answered,
        lost: s.lost,
        malformed: s.malformed,
        out_of_order: s.out_of_order,
        duplicates: s.duplicates,
        command_cycles: s.command_cycles,
        monitor_cycles: s.monitor_cycles,
        resyncs: s.resyncs,
        source_misses: s.source_misses,
        guard_interventions: s.guard_interventions,
        stale_events: s.stale_events,
        overruns: s.overruns,
        cycle_s: s.cycle_s,
        latency_median_s: h.quantile(0.5).map(|d| d.as_secs_f64()),
        latency_p99_s: h.quantile(0.99).map(|d| d.as_secs_f64()),
        latency_max_s: h.max().as_secs_f64(),
        jitter_s: s.jitter_s,
        jitter_max_s: s.jitter_max_s,
        controller_resyncs: stats.resyncs,
        controller_failed_steps: stats.failed_steps,
    };
    Ok((world.into_simulation().finish(), report, ended_early))
}
