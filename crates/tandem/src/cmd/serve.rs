//! `tandem serve`: run a controller session and serve the operator interface (crate
//! `tandem-web`, docs/interface.md).

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use tandem_control::runtime::OperatorCommand;
use tandem_control::{ControllerParams, Diagnostics, HeadSample, Mode};
use tandem_fri::LinkConfig;
use tandem_fri::cycle::LinkThread;
use tandem_fri::{LinkStats, RunnerHandle};
use tandem_model::RobotModel;
use tandem_model::nalgebra::Vector3;
use tandem_sim::{RunOptions, Scenario, Simulation};
use tandem_web::protocol::Applied;
use tandem_web::session::{RobotLink, SessionError};
use tandem_web::{Calibration, Limits, Page, Server, ServerConfig, Session, Tls, TlsSource, View};

use crate::cycle_thread::CycleThread;
use crate::linked::{AtEnd, LinkedSimulation, SimPorts};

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
    /// The built page (default: the one built into the binary, else web/dist of the source
    /// tree).
    #[arg(long)]
    pub web_root: Option<PathBuf>,
    /// Serve HTTPS and WSS (a headset's browser allows WebXR only in a secure context): with
    /// `--cert/--key`, else a self-signed certificate generated once and kept under
    /// `$XDG_CONFIG_HOME/tandem/tls` (its fingerprint is printed).
    #[arg(long)]
    pub tls: bool,
    /// With `--tls`: the certificate chain (PEM, leaf first).
    #[arg(long, value_name = "FILE", requires = "tls", requires = "key")]
    pub cert: Option<PathBuf>,
    /// With `--tls`: the certificate's private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls", requires = "cert")]
    pub key: Option<PathBuf>,
    /// Run the controller under the real-time runtime (the live-inputs path) with the
    /// simulated robot as its robot port and the scenario's scripted operator, without depth
    /// sensing, instead of the full simulation.
    #[arg(long)]
    pub runtime: bool,
    /// Drive a KRC over FRI (`tandem krc-sim` or a real one) instead of the simulated robot:
    /// listen for its measurement packets here; the page shows the link's live status.
    #[arg(long, value_name = "ADDR:PORT", conflicts_with = "runtime")]
    pub fri_listen: Option<SocketAddr>,
    /// With `--fri-listen`: the link thread's scheduling (by default time-shared, on the first
    /// CPU when there are two or more, the render threads on the others).
    #[command(flatten)]
    pub cycle_thread: crate::cycle_thread::CycleThread,
}

/// Runs `tandem serve` until the process is stopped.
pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::resolve(&args.scenario)?;
    if args.fri_listen.is_none() && args.cycle_thread.requested() {
        anyhow::bail!(
            "--rt-priority and --cpu schedule the FRI link's thread: they need --fri-listen"
        );
    }
    let session: Box<dyn tandem_web::Session> = if let Some(listen) = args.fri_listen {
        Box::new(FriSession::start(&scenario, listen, &args.cycle_thread)?)
    } else if args.runtime {
        Box::new(tandem_web::sim_session::dry_run(&scenario)?)
    } else {
        Box::new(tandem_web::sim_session::SimSession::new(&scenario)?)
    };
    let tls = args.tls.then(|| tls_source(&args)).map(|s| Tls::load(&s).map(|t| (s, t)));
    let tls = tls.transpose().context("setting up TLS")?;
    let config = ServerConfig {
        bind: args.bind,
        page: args.web_root.map_or_else(Page::find, Page::Dir),
        tls: tls.as_ref().map(|(_, t)| t.clone()),
        limits: Limits::default(),
    };
    let page = config.page.describe();
    let server = Server::start(config, session).context("starting the server")?;
    let kind = match (args.fri_listen, args.runtime) {
        (Some(_), _) => "simulation, robot over FRI",
        (None, true) => "runtime, simulated robot",
        (None, false) => "simulation",
    };
    println!("tandem serve: {} ({kind}) on {}", scenario.name, server.url());
    if let Some(token) = server.token() {
        println!("tandem serve: token {token} (needed for commands and the head stream)");
    }
    if let Some((source, tls)) = &tls {
        let origin = match source {
            TlsSource::Files { cert, .. } => cert.display().to_string(),
            TlsSource::SelfSigned { dir, .. } => {
                let when = if tls.generated() { "generated now" } else { "kept from before" };
                format!("self-signed, {when}, in {}", dir.display())
            }
        };
        println!("tandem serve: certificate SHA-256 {} ({origin})", tls.fingerprint());
    }
    println!("tandem serve: page {page}");
    use std::io::Write;
    std::io::stdout().flush()?;
    loop {
        std::thread::park();
    }
}

/// Where `--tls` takes its certificate from.
fn tls_source(args: &Args) -> TlsSource {
    match (&args.cert, &args.key) {
        (Some(cert), Some(key)) => TlsSource::Files { cert: cert.clone(), key: key.clone() },
        _ => TlsSource::SelfSigned {
            dir: tandem_web::tls::default_dir(),
            extra_ips: vec![args.bind.ip()],
        },
    }
}

/// The simulated world with the robot on an FRI link: the link's thread owns and steps the
/// simulation once per command packet; the page reaches it through its hand-overs only
/// ([`SimPorts`]: choices and head poses in, the clock and snapshots out), so the link never
/// waits for the page.
struct FriSession {
    ports: SimPorts,
    model: RobotModel,
    /// The controller's parameters as the page last set them (`θ_d`; the period from the
    /// snapshots).
    params: ControllerParams,
    scenario: Scenario,
    handle: RunnerHandle,
    link: Option<LinkThread<LinkedSimulation>>,
    ended: Option<String>,
    last: LinkStats,
    points: Vec<Vector3<f64>>,
    /// The menu state last sent to the link's thread.
    choice: OperatorCommand,
}

impl FriSession {
    fn start(
        scenario: &Scenario,
        listen: SocketAddr,
        cycle_thread: &CycleThread,
    ) -> anyhow::Result<FriSession> {
        let cpu = cycle_thread.cpu(true);
        let options =
            RunOptions { live: true, real_time: true, loop_cpu: cpu, ..RunOptions::default() };
        let sim = Simulation::new(scenario, &options).context("simulation")?;
        let model = sim.controller().model().clone();
        let params = sim.controller().params().clone();
        let (mode, theta_d_deg) = sim.chosen();
        let choice = OperatorCommand { seq: 0, mode, theta_d_deg };
        let at_end = AtEnd::Restart(Box::new((scenario.clone(), options)));
        let scheduling = cycle_thread.scheduling(cpu);
        let mut ports = None;
        let config = LinkConfig::from_limits(sim.controller().joint_limits(), 3)?;
        let link = LinkThread::start(config, listen, scheduling, |handle| {
            let (linked, p) = LinkedSimulation::new(sim, handle, at_end);
            ports = Some(p);
            linked
        })
        .with_context(|| format!("the FRI link on {listen}"))?;
        let ports = ports.context("the link made no simulation")?;
        tracing::info!("tandem serve: waiting for the KRC's packets on {}", link.local_addr());
        tracing::info!("tandem serve: link thread {}", scheduling.describe());
        Ok(FriSession {
            ports,
            model,
            params,
            scenario: scenario.clone(),
            handle: link.handle().clone(),
            link: Some(link),
            ended: None,
            last: LinkStats::default(),
            points: Vec::new(),
            choice,
        })
    }
}

impl Session for FriSession {
    fn kind(&self) -> &'static str {
        "simulation"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn params(&self) -> ControllerParams {
        self.params.clone()
    }

    fn now(&self) -> f64 {
        self.ports.now()
    }

    fn advance(&mut self, _dt: f64) -> Result<(), SessionError> {
        // The link's thread steps the simulation; this only reports its end.
        if self.link.as_ref().is_some_and(|l| l.is_finished()) {
            let result = self.link.take().map(LinkThread::stop);
            let error = match result {
                Some(Ok(source)) => source.into_stepper().error.map(|e| e.to_string()),
                Some(Err(e)) => Some(e.to_string()),
                None => None,
            };
            self.ended =
                Some(error.map_or("the FRI link ended".to_owned(), |e| {
                    format!("the FRI link ended: {e}")
                }));
        }
        self.ended.clone().map_or(Ok(()), |e| Err(SessionError::stopped(e)))
    }

    fn apply(
        &mut self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<Applied, SessionError> {
        let mut next = self.params.clone();
        if let Some(th) = theta_d_deg {
            next.theta_d_deg = th;
            next.validate_for(&self.model)?;
        }
        // The whole menu state, so that a newer choice carries the older one's other half.
        self.choice = OperatorCommand {
            seq: self.choice.seq + 1,
            mode: mode.unwrap_or(self.choice.mode),
            theta_d_deg: next.theta_d_deg,
        };
        self.ports.choices.publish(self.choice);
        self.params = next;
        Ok(Applied { mode: self.choice.mode, theta_d_deg: self.params.theta_d_deg })
    }

    fn set_head(&mut self, head: Option<HeadSample>) {
        self.ports.head.publish(head);
    }

    fn diagnostics(&mut self) -> Diagnostics {
        self.ports.request_snapshot();
        let snapshot = self.ports.snapshot.latest().0;
        self.params.period = snapshot.period;
        snapshot.diagnostics
    }

    fn view(&mut self, out: &mut View) {
        let snapshot = self.ports.snapshot.latest().0;
        tandem_web::sim_session::simulation_view(
            snapshot,
            &self.model,
            &self.params,
            &mut self.points,
            out,
        );
        let s = self.handle.stats();
        out.robot_link = Some(RobotLink {
            name: "fri".into(),
            ok: !s.degraded_since(&self.last),
            summary: s.status_line(),
            values: s.key_values(),
        });
        self.last = s;
    }

    fn default_calibration(&self) -> Calibration {
        Calibration::standing_at(tandem_web::sim_session::operator_origin(&self.scenario))
    }
}
