//! What the server drives: a [`Session`] (the simulator, or the live runtime) run by one
//! driver thread, and the [`Hub`] through which connections reach it.
//!
//! The driver owns the session. Every tick it applies the queued requests (commands,
//! calibration), hands the latest head pose to the session, advances the session to the wall
//! clock and, at the state rate, publishes one snapshot that every page receives unchanged.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use tandem_control::{ControllerParams, Diagnostics, HeadSample, Mode, ParamError};
use tandem_model::RobotModel;

use crate::calibration::Calibration;
use crate::protocol::{Applied, ErrorCode, Rejection};
use crate::state::{StateBuilder, WireSolid};

/// What a session shows besides the controller's diagnostics.
#[derive(Debug, Clone, Default)]
pub struct View {
    /// The operator's body parts (simulated sessions).
    pub operator: Vec<WireSolid>,
    /// The obstacles.
    pub obstacles: Vec<WireSolid>,
    /// Decimated depth points in `W` with the risk (21) of each (0 far, 1 touching).
    pub depth_points: Vec<([f64; 3], f64)>,
    /// Control cycles that missed their deadline (or, simulated, ticks that fell behind real
    /// time).
    pub deadline_misses: u64,
    /// The robot link's live status, when the session drives the robot over one (e.g. KUKA
    /// FRI: quality, latency, jitter, misses).
    pub robot_link: Option<RobotLink>,
}

/// A robot link's live status as the page shows it.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RobotLink {
    /// The link's kind, e.g. `"fri"`.
    pub name: String,
    /// Commanding normally (no loss, late answers or poor quality since the last report).
    pub ok: bool,
    /// One line for the status panel.
    pub summary: String,
    /// Named figures.
    pub values: Vec<(String, String)>,
}

/// Why a session refused an operator choice or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The choice breaks a parameter rule (`θ_d` out of range); nothing was applied.
    #[error(transparent)]
    Parameters(#[from] ParamError),
    /// The control loop did not take the choice within the wait.
    #[error("the control loop did not take the command (is the robot state arriving?)")]
    NotApplied,
    /// The session's simulation, controller or robot link failed: it has stopped.
    #[error("{0}")]
    Stopped(Box<dyn std::error::Error + Send + Sync>),
}

impl SessionError {
    /// The session stopped because of `e`.
    pub fn stopped(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> SessionError {
        SessionError::Stopped(e.into())
    }
}

/// A controller with its robot and sensors, as the server drives it.
pub trait Session: Send {
    /// `"simulation"` or `"live"`.
    fn kind(&self) -> &'static str;
    /// The robot.
    fn model(&self) -> &RobotModel;
    /// The controller's parameters (current `θ_d` included).
    fn params(&self) -> ControllerParams;
    /// The controller's clock (s): head samples are stamped on it.
    fn now(&self) -> f64;
    /// Runs the session for the wall time elapsed since the last call (`dt`, s).
    fn advance(&mut self, dt: f64) -> Result<(), SessionError>;
    /// Applies an operator choice; returns the state after it.
    fn apply(
        &mut self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<Applied, SessionError>;
    /// Replaces the session's own head input with `head` (`None`: back to its own).
    fn set_head(&mut self, head: Option<HeadSample>);
    /// The latest diagnostics.
    fn diagnostics(&mut self) -> Diagnostics;
    /// Fills what the page shows besides the diagnostics.
    fn view(&mut self, out: &mut View);
    /// The calibration to use until the operator fits one.
    fn default_calibration(&self) -> Calibration;
}

/// A head pose as a connection received it (reference space), with the server's estimate of
/// when it was measured (s since the hub started).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XrPose {
    /// Viewer position.
    pub position: [f64; 3],
    /// Viewer orientation `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Measurement time, s since [`Hub::started`].
    pub measured: f64,
}

/// Requests that need the session and an answer.
pub(crate) enum Request {
    Command {
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
        reply: Sender<Result<Applied, Rejection>>,
    },
    CalibrationPoint {
        tip: Vector3<f64>,
        reply: Sender<Result<(usize, Option<f64>), Rejection>>,
    },
    CalibrationReset,
}

#[derive(Default)]
struct HeadSlot {
    owner: Option<u64>,
    pose: Option<XrPose>,
    seq: u64,
    released: bool,
}

/// The latest published snapshot.
#[derive(Clone, Default)]
pub struct Published {
    /// Increases with every snapshot.
    pub seq: u64,
    /// The `state` message.
    pub json: Arc<str>,
}

/// Shared between the driver and the connections.
pub struct Hub {
    /// The hub's clock origin.
    pub started: Instant,
    state: Mutex<Published>,
    head: Mutex<HeadSlot>,
    requests: Mutex<Sender<Request>>,
    ready: AtomicBool,
    shutdown: AtomicBool,
    /// Messages rejected on all connections (for tests and logs).
    pub rejected: AtomicU64,
    /// `"simulation"` or `"live"`.
    pub kind: &'static str,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicking holder cannot leave these plain values half-written: keep serving.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// How long a connection waits for the session to answer a request.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(2);

impl Hub {
    /// Whether the first snapshot is out.
    pub fn ready(&self) -> bool {
        self.ready.load(Ordering::Acquire)
    }
    /// Whether the server is stopping.
    pub fn stopping(&self) -> bool {
        self.shutdown.load(Ordering::Acquire)
    }
    /// Seconds since the hub started.
    pub fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
    /// The latest snapshot.
    pub fn state(&self) -> Published {
        lock(&self.state).clone()
    }

    fn ask<T>(
        &self,
        make: impl FnOnce(Sender<Result<T, Rejection>>) -> Request,
    ) -> Result<T, Rejection> {
        let (tx, rx) = channel();
        let sent = lock(&self.requests).send(make(tx));
        if sent.is_err() {
            return Err(Rejection::new(ErrorCode::NotApplied, "the session has stopped"));
        }
        rx.recv_timeout(REQUEST_TIMEOUT).unwrap_or_else(|_| {
            Err(Rejection::new(ErrorCode::NotApplied, "the session did not answer in time"))
        })
    }

    /// Applies an operator choice; the answer carries the state after it.
    pub fn command(
        &self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<Applied, Rejection> {
        self.ask(|reply| Request::Command { mode, theta_d_deg, reply })
    }

    /// Pairs the controller tip `tip` (reference space) with the robot's tool tip now.
    pub fn calibration_point(&self, tip: Vector3<f64>) -> Result<(usize, Option<f64>), Rejection> {
        self.ask(|reply| Request::CalibrationPoint { tip, reply })
    }

    /// Back to the session's default calibration.
    pub fn calibration_reset(&self) {
        let _ = lock(&self.requests).send(Request::CalibrationReset);
    }

    /// Takes a head pose from connection `conn`; refused while another connection streams.
    pub fn head(&self, conn: u64, pose: XrPose) -> Result<(), Rejection> {
        let mut slot = lock(&self.head);
        match slot.owner {
            Some(o) if o != conn => Err(Rejection::new(
                ErrorCode::HeadOwned,
                format!("connection {o} streams the head"),
            )),
            _ => {
                slot.owner = Some(conn);
                slot.pose = Some(pose);
                slot.seq += 1;
                slot.released = false;
                Ok(())
            }
        }
    }

    /// Connection `conn` stops streaming (or has closed): the session's own head input resumes.
    pub fn release_head(&self, conn: u64) {
        let mut slot = lock(&self.head);
        if slot.owner == Some(conn) {
            *slot = HeadSlot { seq: slot.seq + 1, released: true, ..HeadSlot::default() };
        }
    }
}

/// The driver thread and its hub.
pub struct Driver {
    /// Shared with the connections.
    pub hub: Arc<Hub>,
    thread: Option<JoinHandle<()>>,
}

/// The driver's tick.
const TICK: Duration = Duration::from_millis(5);

impl Driver {
    /// Starts driving `session`, publishing snapshots at `state_hz`.
    pub fn start(session: Box<dyn Session>, state_hz: f64) -> std::io::Result<Driver> {
        let (tx, rx) = channel();
        let hub = Arc::new(Hub {
            started: Instant::now(),
            state: Mutex::new(Published::default()),
            head: Mutex::new(HeadSlot::default()),
            requests: Mutex::new(tx),
            ready: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
            rejected: AtomicU64::new(0),
            kind: session.kind(),
        });
        let h = hub.clone();
        let thread = std::thread::Builder::new()
            .name("tandem-web-session".into())
            .spawn(move || drive(session, h, rx, state_hz))?;
        Ok(Driver { hub, thread: Some(thread) })
    }

    /// Stops the driver (and the session with it).
    pub fn stop(&mut self) {
        self.hub.shutdown.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Calibrator {
    current: Calibration,
    pairs: Vec<(Vector3<f64>, Vector3<f64>)>,
    rms: Option<f64>,
}

fn drive(mut session: Box<dyn Session>, hub: Arc<Hub>, rx: Receiver<Request>, state_hz: f64) {
    let mut builder = StateBuilder::new(session.model().clone());
    let mut view = View::default();
    let mut cal =
        Calibrator { current: session.default_calibration(), pairs: Vec::new(), rms: None };
    let mut head_seq = 0;
    let mut head_source = "session";
    let mut last = Instant::now();
    let mut last_publish: Option<Instant> = None;
    let publish_every = Duration::from_secs_f64(1.0 / state_hz.clamp(1.0, 120.0));
    let mut error: Option<String> = None;
    while !hub.stopping() {
        {
            let slot = lock(&hub.head);
            if slot.seq != head_seq {
                head_seq = slot.seq;
                match (slot.pose, slot.released) {
                    (Some(p), _) => {
                        // Stamp on the controller's clock: now minus the pose's age.
                        let age = (hub.elapsed() - p.measured).max(0.0);
                        let t = session.now() - age;
                        session.set_head(Some(cal.current.head_sample(
                            t,
                            p.position,
                            p.orientation,
                        )));
                        head_source = "xr";
                    }
                    (None, true) => {
                        session.set_head(None);
                        head_source = "session";
                    }
                    (None, false) => {}
                }
            }
        }
        let now = Instant::now();
        let dt = (now - last).as_secs_f64();
        last = now;
        if error.is_none()
            && let Err(e) = session.advance(dt)
        {
            tracing::error!("tandem serve: the session stopped: {e}");
            error = Some(e.to_string());
        }
        if last_publish.is_none_or(|t| now - t >= publish_every) {
            last_publish = Some(now);
            let diag = session.diagnostics();
            session.view(&mut view);
            let params = session.params();
            let json = builder.build(&crate::state::Inputs {
                kind: session.kind(),
                diag: &diag,
                params: &params,
                view: &view,
                calibration: &cal.current,
                calibration_points: cal.pairs.len(),
                calibration_rms: cal.rms,
                head_source,
                session_error: error.as_deref(),
            });
            let mut st = lock(&hub.state);
            *st = Published { seq: st.seq + 1, json: json.into() };
            drop(st);
            hub.ready.store(true, Ordering::Release);
        }
        // Until the next tick, answer requests as they arrive (a page's command is applied
        // within microseconds, not at the tick).
        let next = now + TICK;
        loop {
            let left = next.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(req) => handle(&mut *session, &mut cal, req),
                Err(RecvTimeoutError::Timeout) => break,
                Err(RecvTimeoutError::Disconnected) => {
                    std::thread::sleep(left);
                    break;
                }
            }
        }
    }
}

fn handle(session: &mut dyn Session, cal: &mut Calibrator, req: Request) {
    match req {
        Request::Command { mode, theta_d_deg, reply } => {
            let r = session
                .apply(mode, theta_d_deg)
                .map_err(|e| Rejection::new(ErrorCode::Invalid, e.to_string()));
            let _ = reply.send(r);
        }
        Request::CalibrationPoint { tip, reply } => {
            let ee = session.diagnostics().ee_position;
            cal.pairs.push((tip, ee));
            let n = cal.pairs.len();
            let r = if n < 3 {
                Ok((n, None))
            } else {
                match Calibration::fit(&cal.pairs) {
                    Ok((c, rms)) => {
                        cal.current = c;
                        cal.rms = Some(rms);
                        Ok((n, Some(rms)))
                    }
                    Err(e) => {
                        cal.pairs.pop();
                        Err(Rejection::new(ErrorCode::Invalid, e.to_string()))
                    }
                }
            };
            let _ = reply.send(r);
        }
        Request::CalibrationReset => {
            *cal =
                Calibrator { current: session.default_calibration(), pairs: Vec::new(), rms: None };
        }
    }
}
