//! `tandem run`: simulate a scenario and write its time series, summary, plots, recording and
//! report (crate `tandem-sim`).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use tandem_sim::{RunOptions, Scenario, Summary, output};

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
}

fn progress(fraction: f64) {
    let width = 40;
    let done = ((fraction.clamp(0.0, 1.0)) * width as f64) as usize;
    eprint!("\r[{}{}] {:5.1}%", "#".repeat(done), " ".repeat(width - done), fraction * 100.0);
    let _ = std::io::stderr().flush();
}

/// Runs `tandem run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::resolve(&args.scenario)?;
    let options = RunOptions {
        seed: args.seed,
        duration_s: args.duration,
        keep_frame_every: if args.no_mcap { 0 } else { 15 },
        progress: (!args.quiet).then_some(progress as fn(f64)),
        live: false,
    };
    let record = tandem_sim::run(&scenario, &options).context("simulation")?;
    if !args.quiet {
        progress(1.0);
        eprintln!();
    }
    let summary = Summary::of(&record);
    let what = output::Outputs { plots: !args.no_plots, mcap: !args.no_mcap };
    let files = output::write_all(&record, &summary, &args.out, what)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    eprintln!("wrote {} in {}", files.join(", "), args.out.display());
    Ok(())
}
