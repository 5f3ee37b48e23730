//! `tandem serve`: run a controller session and serve the operator interface (crate
//! `tandem-web`, docs/interface.md).

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use tandem_sim::Scenario;
use tandem_web::{Limits, Server, ServerConfig};

/// Arguments of `tandem serve`.
#[derive(clap::Args)]
pub struct Args {
    /// A scenario file, or the name of a shipped scenario (experiment-1, experiment-2, …).
    #[arg(default_value = "experiment-1")]
    pub scenario: String,
    /// Address and port to listen on (port 0: any free port). A non-loopback address requires
    /// the printed token for commands and the head stream.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// The built page (default: web/dist of the source tree).
    #[arg(long)]
    pub web_root: Option<PathBuf>,
    /// Run the controller under the real-time runtime (the live-inputs path) with the
    /// simulated robot as its robot port and the scenario's scripted operator, without depth
    /// sensing, instead of the full simulation.
    #[arg(long)]
    pub runtime: bool,
}

/// Runs `tandem serve` until the process is stopped.
pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::resolve(&args.scenario)?;
    let session: Box<dyn tandem_web::Session> = if args.runtime {
        Box::new(tandem_web::runtime_session::dry_run(&scenario).map_err(anyhow::Error::msg)?)
    } else {
        Box::new(tandem_web::sim_session::SimSession::new(&scenario).map_err(anyhow::Error::msg)?)
    };
    let config = ServerConfig {
        bind: args.bind,
        web_root: args.web_root.unwrap_or_else(tandem_web::default_web_root),
        limits: Limits::default(),
    };
    let server = Server::start(config, session).context("starting the server")?;
    let kind = if args.runtime { "runtime, simulated robot" } else { "simulation" };
    println!("tandem serve: {} ({kind}) on {}", scenario.name, server.url());
    if let Some(token) = server.token() {
        println!("tandem serve: token {token} (needed for commands and the head stream)");
    }
    use std::io::Write;
    std::io::stdout().flush()?;
    loop {
        std::thread::park();
    }
}
