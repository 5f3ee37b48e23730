//! Every protocol rule against the real running server: a dry-run session (experiment-1's
//! controller and scripted operator under the real-time runtime), real sockets, a real
//! WebSocket client. Loopback only; the non-loopback token rule runs in a private network
//! namespace the test creates (`unshare -rn`).

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tandem_web::{Limits, Page, Server, ServerConfig};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

fn web_root() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tandem-web-test-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("assets")).unwrap();
    std::fs::write(dir.join("index.html"), "<!doctype html><title>t</title>").unwrap();
    std::fs::write(dir.join("assets/app.js"), "console.log(1)").unwrap();
    dir
}

fn start(bind: &str) -> Server {
    let scenario = tandem_sim::Scenario::resolve("experiment-1").unwrap();
    start_with(bind, Box::new(tandem_web::sim_session::dry_run(&scenario).unwrap()))
}

fn start_with(bind: &str, session: Box<dyn tandem_web::Session>) -> Server {
    start_limited(bind, session, Limits::default())
}

fn start_limited(bind: &str, session: Box<dyn tandem_web::Session>, limits: Limits) -> Server {
    start_config(
        ServerConfig {
            bind: bind.parse().unwrap(),
            page: Page::Dir(web_root()),
            tls: None,
            limits,
        },
        session,
    )
}

fn start_config(config: ServerConfig, session: Box<dyn tandem_web::Session>) -> Server {
    let server = Server::start(config, session).unwrap();
    let t0 = Instant::now();
    while !server.hub().ready() {
        assert!(t0.elapsed() < Duration::from_secs(10), "server never ready");
        std::thread::sleep(Duration::from_millis(10));
    }
    server
}

fn http(addr: SocketAddr, request: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut bytes = Vec::new();
    // A server that refuses a request may close before reading all of it (a reset): keep
    // what arrived.
    let _ = s.read_to_end(&mut bytes);
    let out = String::from_utf8_lossy(&bytes).to_string();
    let code = out.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = out.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    (code, body)
}

fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    http(addr, &format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n"))
}

fn connect(addr: SocketAddr) -> Client {
    let (ws, _) = tungstenite::connect(format!("ws://{addr}/ws")).unwrap();
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    }
    ws
}

fn send<S: Read + Write>(ws: &mut WebSocket<S>, v: Value) {
    ws.send(Message::text(v.to_string())).unwrap();
}

/// The next message that is not a `state` (or the next `state` when `want_state`), within 5 s.
fn next<S: Read + Write>(ws: &mut WebSocket<S>, want_state: bool) -> Value {
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(5), "no message");
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if (v["type"] == "state") == want_state {
                    return v;
                }
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => panic!("read: {e}"),
        }
    }
}

fn reply<S: Read + Write>(ws: &mut WebSocket<S>) -> Value {
    next(ws, false)
}

/// The first `state` satisfying `pred` within `secs`.
fn state_where(ws: &mut Client, secs: f64, pred: impl Fn(&Value) -> bool) -> Value {
    let t0 = Instant::now();
    loop {
        let s = next(ws, true);
        if pred(&s) {
            return s;
        }
        assert!(t0.elapsed().as_secs_f64() < secs, "no state matched; last: {s}");
    }
}

fn greeted(addr: SocketAddr) -> Client {
    let mut ws = connect(addr);
    send(&mut ws, json!({"type": "hello", "version": 1}));
    let w = reply(&mut ws);
    assert_eq!(w["type"], "welcome", "{w}");
    ws
}

#[test]
fn http_serves_the_page_health_and_nothing_outside_the_root() {
    let server = start("127.0.0.1:0");
    let addr = server.local_addr();
    assert_eq!(get(addr, "/healthz"), (200, "ok\n".into()));
    let (code, body) = get(addr, "/");
    assert_eq!(code, 200);
    assert!(body.contains("<title>t</title>"));
    assert_eq!(get(addr, "/assets/app.js").0, 200);
    assert_eq!(get(addr, "/missing.js").0, 404);
    assert_eq!(get(addr, "/../Cargo.toml").0, 404);
    assert_eq!(get(addr, "/%2e%2e/Cargo.toml").0, 404);
    assert_eq!(http(addr, "POST / HTTP/1.1\r\nHost: x\r\n\r\n").0, 405);
    assert_eq!(http(addr, "garbage\r\n\r\n").0, 400);
    assert_eq!(get(addr, "/ws").0, 400, "a plain GET of /ws is not an upgrade");
    // A request head larger than the limit is refused, and the server still answers.
    let huge = format!("GET / HTTP/1.1\r\nX: {}\r\n\r\n", "a".repeat(20_000));
    assert_eq!(http(addr, &huge).0, 400);
    assert_eq!(get(addr, "/healthz").0, 200);
    assert!(server.url().starts_with("http://127.0.0.1:"));
    assert!(server.token().is_none(), "loopback binds need no token");
}

#[test]
fn hello_welcome_then_versioned_state_snapshots() {
    let server = start("127.0.0.1:0");
    let mut ws = connect(server.local_addr());
    // Nothing before hello.
    send(&mut ws, json!({"type": "ping", "id": 1}));
    assert_eq!(reply(&mut ws)["code"], "hello_required");
    send(&mut ws, json!({"type": "hello", "version": 1}));
    let w = reply(&mut ws);
    assert_eq!(w["version"], 1);
    assert_eq!(w["can_control"], true);
    assert_eq!(w["token_required"], false);
    assert_eq!(w["limits"]["max_message_bytes"], 4096);
    // A snapshot published before the session's first control cycle has no robot state yet
    // (the driver's first tick may come before the first period has elapsed); the first with
    // one comes a cycle later.
    let s = (0..10)
        .map(|_| next(&mut ws, true))
        .find(|s| s["q"].as_array().is_some_and(|q| !q.is_empty()))
        .expect("a snapshot with the robot's state");
    assert_eq!(s["version"], 1);
    let model = tandem_model::RobotModel::builtin("lwr4").unwrap();
    assert_eq!(s["robot"].as_array().unwrap().len(), model.collision.len());
    assert_eq!(s["q"].as_array().unwrap().len(), 7);
    for key in ["target", "ee_position", "ee_repulsion", "planned", "sphere", "calibration"] {
        assert!(!s[key].is_null(), "state has {key}");
    }
    // The controller's record under the columns' names, every one of them.
    for c in &tandem_control::columns::COLUMNS {
        assert!(s.get(c.name).is_some(), "state has the column {}", c.name);
    }
    assert!(!s["operator"].as_array().unwrap().is_empty(), "the scripted operator is drawn");
    // Snapshots keep coming at about the state rate.
    let t0 = Instant::now();
    let first = s["seq"].as_u64().unwrap();
    let later = state_where(&mut ws, 5.0, |v| v["seq"].as_u64().unwrap() >= first + 15);
    let rate = (later["seq"].as_u64().unwrap() - first) as f64 / t0.elapsed().as_secs_f64();
    assert!(rate > 5.0 && rate < 45.0, "{rate} Hz");
}

/// Reads until the server closes the connection (within 5 s).
fn closed_by_server(ws: &mut Client) {
    let t0 = Instant::now();
    loop {
        match ws.read() {
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => break,
            Err(tungstenite::Error::Io(e))
                if e.kind() != std::io::ErrorKind::WouldBlock
                    && e.kind() != std::io::ErrorKind::TimedOut =>
            {
                break;
            }
            _ => assert!(t0.elapsed() < Duration::from_secs(5), "not closed"),
        }
    }
}

#[test]
fn a_wrong_version_is_refused_and_closed() {
    let server = start("127.0.0.1:0");
    let mut ws = connect(server.local_addr());
    send(&mut ws, json!({"type": "hello", "version": 99}));
    assert_eq!(reply(&mut ws)["code"], "unsupported_version");
    closed_by_server(&mut ws);
}

#[test]
fn a_connection_without_hello_is_closed_after_the_timeout() {
    let scenario = tandem_sim::Scenario::resolve("experiment-1").unwrap();
    let session = tandem_web::sim_session::dry_run(&scenario).unwrap();
    let limits = Limits { hello_timeout_s: 0.3, ..Limits::default() };
    let server = start_limited("127.0.0.1:0", Box::new(session), limits);
    let mut ws = connect(server.local_addr());
    assert_eq!(reply(&mut ws)["code"], "hello_required");
    closed_by_server(&mut ws);
}

#[test]
fn malformed_unknown_binary_and_oversized_messages_are_rejected_without_harm() {
    let server = start("127.0.0.1:0");
    let addr = server.local_addr();
    let mut ws = greeted(addr);
    let bad = [
        ("{not json", "malformed"),
        (r#"{"type":"launch_missiles"}"#, "unknown_type"),
        (r#"{"type":"command","id":1,"mode":"dance"}"#, "malformed"),
        (r#"{"type":"command","id":2}"#, "malformed"),
        (r#"{"type":"command","id":3,"theta_d_deg":200}"#, "invalid"),
        (r#"{"type":"head","t_ms":1,"position":[0,1],"orientation":[0,0,0,1]}"#, "malformed"),
    ];
    for (text, code) in bad {
        ws.send(Message::text(text)).unwrap();
        let r = reply(&mut ws);
        assert_eq!(r["type"], "error", "{text}");
        assert_eq!(r["code"], code, "{text}: {r}");
    }
    ws.send(Message::binary(vec![1u8, 2, 3])).unwrap();
    assert_eq!(reply(&mut ws)["code"], "malformed");
    // Still served after all that.
    send(&mut ws, json!({"type": "ping", "id": 7}));
    assert_eq!(reply(&mut ws), json!({"type": "pong", "id": 7}));
    // The controller is untouched: still following at 5°.
    let s = next(&mut ws, true);
    assert_eq!(
        (s["requested_mode"].as_str(), s["theta_d_deg"].as_f64()),
        (Some("follow"), Some(5.0))
    );
    // Oversized: the connection is closed with "message too big"; the server lives on.
    let big = format!(r#"{{"type":"ping","id":1,"pad":"{}"}}"#, "x".repeat(10_000));
    let _ = ws.send(Message::text(big));
    let t0 = Instant::now();
    let closed = loop {
        match ws.read() {
            Ok(Message::Close(f)) => break f.map(|f| u16::from(f.code)),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break None,
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "not closed");
    };
    assert_eq!(closed, Some(1009));
    assert!(server.hub().rejected.load(std::sync::atomic::Ordering::Relaxed) >= 8);
    let mut again = greeted(addr);
    send(&mut again, json!({"type": "ping", "id": 8}));
    assert_eq!(reply(&mut again)["type"], "pong");
}

#[test]
fn commands_are_acknowledged_with_the_applied_state_seen_by_every_page() {
    let server = start("127.0.0.1:0");
    let addr = server.local_addr();
    let (mut a, mut b) = (greeted(addr), greeted(addr));
    send(&mut a, json!({"type": "command", "id": 11, "mode": "circle"}));
    let ack = reply(&mut a);
    assert_eq!(
        ack,
        json!({"type": "ack", "id": 11, "applied": {"mode": "circle", "theta_d_deg": 5.0}})
    );
    state_where(&mut b, 3.0, |s| s["requested_mode"] == "circle" && s["mode"] == "circle");
    send(&mut b, json!({"type": "command", "id": 12, "theta_d_deg": 90}));
    assert_eq!(reply(&mut b)["applied"], json!({"mode": "circle", "theta_d_deg": 90.0}));
    state_where(&mut a, 3.0, |s| s["theta_d_deg"] == 90.0);
    // Stop freezes the target and the pointing axis (at 90° the relaxed pointing task is
    // satisfied): the joints come to rest. The approach of the frozen target takes seconds.
    send(&mut a, json!({"type": "command", "id": 13, "mode": "stop"}));
    assert_eq!(reply(&mut a)["applied"]["mode"], "stop");
    let rest = state_where(&mut b, 20.0, |s| {
        s["qd"].as_array().unwrap().iter().all(|v| v.as_f64().unwrap().abs() < 0.005)
    });
    assert_eq!(rest["mode"], "stop");
}

/// The server's answer to `request` in memory (`Server::serve_bytes`), read as a client reads
/// it: the status line and the WebSocket messages after a `101`.
fn in_memory(server: &Server, request: &[u8]) -> (String, Vec<Value>) {
    let answer = server.serve_bytes(request);
    let end = answer.windows(4).position(|w| w == b"\r\n\r\n").expect("an HTTP head");
    let head = String::from_utf8(answer[..end].to_vec()).unwrap();
    let status = head.lines().next().unwrap().to_string();
    let mut ws = WebSocket::from_raw_socket(
        std::io::Cursor::new(answer[end + 4..].to_vec()),
        tungstenite::protocol::Role::Client,
        None,
    );
    let mut messages = Vec::new();
    while let Ok(m) = ws.read() {
        if let Message::Text(t) = m {
            messages.push(serde_json::from_str(t.as_str()).unwrap());
        }
    }
    (status, messages)
}

#[test]
fn a_connection_in_memory_takes_the_tcp_path() {
    let server = start("127.0.0.1:0");
    let (status, _) = in_memory(&server, b"GET /nowhere HTTP/1.1\r\n\r\n");
    assert_eq!(status, "HTTP/1.1 404 Not Found");
    let (status, _) = in_memory(&server, b"POST / HTTP/1.1\r\n\r\n");
    assert_eq!(status, "HTTP/1.1 405 Method Not Allowed");
    // A browser's upgrade, then masked frames: hello, a command, a message before nothing
    // else is wrong, a ping.
    let mut client = WebSocket::from_raw_socket(
        std::io::Cursor::new(Vec::new()),
        tungstenite::protocol::Role::Client,
        None,
    );
    let upgrade = "GET /ws HTTP/1.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
    client.get_mut().write_all(upgrade.as_bytes()).unwrap();
    for v in [
        json!({"type": "hello", "version": 1}),
        json!({"type": "command", "id": 21, "theta_d_deg": 40}),
        json!({"type": "command", "id": 22, "theta_d_deg": 400}),
        json!({"type": "ping", "id": 23}),
    ] {
        client.send(Message::text(v.to_string())).unwrap();
    }
    let request = client.into_inner().into_inner();
    let (status, messages) = in_memory(&server, &request);
    assert_eq!(status, "HTTP/1.1 101 Switching Protocols");
    let answers: Vec<&Value> = messages.iter().filter(|m| m["type"] != "state").collect();
    assert_eq!(answers[0]["type"], "welcome", "{messages:?}");
    assert_eq!(
        answers[1],
        &json!({"type": "ack", "id": 21, "applied": {"mode": "follow", "theta_d_deg": 40.0}})
    );
    assert_eq!((&answers[2]["id"], &answers[2]["code"]), (&json!(22), &json!("invalid")));
    assert_eq!(answers[3], &json!({"type": "pong", "id": 23}));
    assert_eq!(answers.len(), 4, "{answers:?}");
}

#[test]
fn each_connection_is_rate_limited() {
    let server = start("127.0.0.1:0");
    let mut ws = greeted(server.local_addr());
    let t0 = Instant::now();
    for id in 0..40 {
        send(&mut ws, json!({"type": "command", "id": id, "mode": "follow"}));
    }
    let (mut acks, mut limited) = (0, 0);
    for _ in 0..40 {
        let r = reply(&mut ws);
        match (r["type"].as_str(), r["code"].as_str()) {
            (Some("ack"), _) => acks += 1,
            (Some("error"), Some("rate_limited")) => limited += 1,
            _ => panic!("{r}"),
        }
    }
    // The burst of 10, plus 10/s for the time the server took to answer them all.
    let elapsed = t0.elapsed().as_secs_f64();
    assert_eq!(acks + limited, 40);
    let most = 10 + (10.0 * elapsed).ceil() as usize;
    assert!(acks >= 10 && acks <= most, "{acks} acks in {elapsed:.2} s (at most {most})");
    assert!(limited > 0);
    // Pings have a bucket of their own: the command limit does not starve them.
    send(&mut ws, json!({"type": "ping", "id": 99}));
    assert_eq!(reply(&mut ws)["type"], "pong");
}

/// Quaternion `[x, y, z, w]` of a turn by `angle` about the reference space's y (up).
fn yaw(angle: f64) -> [f64; 4] {
    [0.0, (angle / 2.0).sin(), 0.0, (angle / 2.0).cos()]
}

fn stream_head(
    ws: &mut Client,
    t_ms: &mut f64,
    position: [f64; 3],
    orientation: [f64; 4],
    n: usize,
) {
    for _ in 0..n {
        *t_ms += 20.0;
        send(
            ws,
            json!({"type": "head", "t_ms": *t_ms, "position": position, "orientation": orientation}),
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_head_stream_becomes_the_head_input_and_the_target_follows_it() {
    let server = start("127.0.0.1:0");
    let addr = server.local_addr();
    let (mut xr, mut other) = (greeted(addr), greeted(addr));
    let mut t_ms = 1000.0;
    stream_head(&mut xr, &mut t_ms, [0.0, 1.6, 0.0], yaw(0.0), 10);
    // The default calibration: the operator's start point (1.35, 0) on the floor (z = −0.8),
    // facing the robot along −x.
    let s = state_where(&mut other, 3.0, |s| {
        s["head_source"] == "xr" && s["head_status"] == "tracking"
    });
    let head: Vec<f64> =
        s["head_raw"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let expected = [1.35, 0.0, 0.8];
    for k in 0..3 {
        assert!((head[k] - expected[k]).abs() < 1e-6, "{head:?}");
    }
    let los = &s["line_of_sight"];
    assert!((los[0].as_f64().unwrap() + 1.0).abs() < 1e-6, "looking along −x: {los}");
    // Step to the operator's left (−x of the reference space → −y of W) and turn: the target
    // follows: it lies d in front of the face along the new line of sight.
    let before: Vec<f64> =
        s["target"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    stream_head(&mut xr, &mut t_ms, [-0.3, 1.6, 0.0], yaw(0.3), 25);
    let s = state_where(&mut other, 3.0, |s| {
        (s["head_raw"][1].as_f64().unwrap() + 0.3).abs() < 1e-6 && s["head_status"] == "tracking"
    });
    let after: Vec<f64> =
        s["target"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(after[1] < before[1] - 0.1, "target moved toward −y: {before:?} → {after:?}");
    // Another page cannot take the head over meanwhile.
    send(
        &mut other,
        json!({"type": "head", "t_ms": 1.0, "position": [0, 1.6, 0], "orientation": [0, 0, 0, 1]}),
    );
    assert_eq!(reply(&mut other)["code"], "head_owned");
    // A bad quaternion is rejected by the controller's head rules like any head input: the
    // head is no longer tracking.
    stream_head(&mut xr, &mut t_ms, [-0.3, 1.6, 0.0], [0.0, 0.0, 0.0, 2.0], 10);
    state_where(&mut other, 3.0, |s| s["head_status"] != "tracking");
    // When the streaming page stops, its last pose goes stale: holding, then lost (stop).
    stream_head(&mut xr, &mut t_ms, [-0.3, 1.6, 0.0], yaw(0.3), 10);
    let s = state_where(&mut other, 5.0, |s| s["head_status"] == "lost");
    assert!(s["warnings"].as_array().unwrap().contains(&json!("stale_tracker")));
    assert_eq!(s["mode"], "stop");
    // Releasing gives the head back to the session (the scripted operator).
    send(&mut xr, json!({"type": "head_release"}));
    state_where(&mut other, 3.0, |s| {
        s["head_source"] == "session" && s["head_status"] == "tracking"
    });
}

#[test]
fn calibration_points_fit_the_headset_transform() {
    let server = start("127.0.0.1:0");
    let mut ws = greeted(server.local_addr());
    send(&mut ws, json!({"type": "calibration_point", "position": [0.0, 1.0, -0.5]}));
    assert_eq!(reply(&mut ws), json!({"type": "calibration_ack", "points": 1, "rms_m": null}));
    // Three touches 0.5 m apart of a tool tip that moved only centimetres do not fit a rigid
    // transform: refused, the calibration in use is kept.
    send(&mut ws, json!({"type": "calibration_point", "position": [0.5, 1.0, -0.5]}));
    assert_eq!(reply(&mut ws)["points"], 2);
    send(&mut ws, json!({"type": "calibration_point", "position": [0.0, 1.5, -0.5]}));
    let r = reply(&mut ws);
    assert_eq!(r["code"], "invalid", "{r}");
    let s = state_where(&mut ws, 3.0, |s| s["calibration"]["points"] == 2);
    assert_eq!(s["calibration"]["rms_m"], Value::Null, "no fit yet");
    send(&mut ws, json!({"type": "calibration_reset"}));
    state_where(&mut ws, 3.0, |s| s["calibration"]["points"] == 0);
}

/// A session whose robot is whatever the test says: its tool tip (`ee_position`) is set by the
/// test, its clock is the wall clock since it was made, and it keeps every head sample the
/// driver hands it (what a controller would get).
struct Scripted {
    model: tandem_model::RobotModel,
    started: Instant,
    ee: std::sync::Arc<std::sync::Mutex<nalgebra::Vector3<f64>>>,
    heads: std::sync::Arc<std::sync::Mutex<Vec<tandem_control::HeadSample>>>,
}

type Shared<T> = std::sync::Arc<std::sync::Mutex<T>>;

fn scripted() -> (Scripted, Shared<nalgebra::Vector3<f64>>, Shared<Vec<tandem_control::HeadSample>>)
{
    let s = Scripted {
        model: tandem_model::RobotModel::builtin("lwr4").unwrap(),
        started: Instant::now(),
        ee: Default::default(),
        heads: Default::default(),
    };
    let (ee, heads) = (s.ee.clone(), s.heads.clone());
    (s, ee, heads)
}

impl tandem_web::Session for Scripted {
    fn kind(&self) -> &'static str {
        "simulation"
    }
    fn model(&self) -> &tandem_model::RobotModel {
        &self.model
    }
    fn params(&self) -> tandem_control::ControllerParams {
        tandem_control::ControllerParams::default()
    }
    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
    fn advance(&mut self, _dt: f64) -> Result<(), tandem_web::SessionError> {
        Ok(())
    }
    fn apply(
        &mut self,
        mode: Option<tandem_control::Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<tandem_web::protocol::Applied, tandem_web::SessionError> {
        Ok(tandem_web::protocol::Applied {
            mode: mode.unwrap_or(tandem_control::Mode::Follow),
            theta_d_deg: theta_d_deg.unwrap_or(5.0),
        })
    }
    fn set_head(&mut self, head: Option<tandem_control::HeadSample>) {
        if let Some(h) = head {
            self.heads.lock().unwrap().push(h);
        }
    }
    fn diagnostics(&mut self) -> tandem_control::Diagnostics {
        tandem_control::Diagnostics {
            n: self.model.dof(),
            ee_position: *self.ee.lock().unwrap(),
            ..Default::default()
        }
    }
    fn view(&mut self, _out: &mut tandem_web::View) {}
    fn default_calibration(&self) -> tandem_web::Calibration {
        tandem_web::Calibration::standing_at(nalgebra::Vector3::new(1.35, 0.0, -0.8))
    }
}

/// The first head sample the session got after `skip` of them, within 3 s.
fn head_after(
    heads: &Shared<Vec<tandem_control::HeadSample>>,
    skip: usize,
) -> Vec<tandem_control::HeadSample> {
    let t0 = Instant::now();
    loop {
        let h = heads.lock().unwrap().clone();
        if h.len() > skip {
            return h;
        }
        assert!(t0.elapsed() < Duration::from_secs(3), "no head sample after {skip}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_fitted_calibration_maps_the_following_head_poses() {
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
    let (session, ee, heads) = scripted();
    let server = start_with("127.0.0.1:0", Box::new(session));
    let mut ws = greeted(server.local_addr());
    // The transform to find: 0.7 rad about (1, 2, 3), then t.
    let axis = nalgebra::Unit::new_normalize(Vector3::new(1.0, 2.0, 3.0));
    let r = *Rotation3::from_axis_angle(&axis, 0.7).matrix();
    let t = Vector3::new(0.4, -0.3, 1.1);
    // Four touches, not on one plane: the robot's tool tip is at R p + t for each.
    let touches = [[0.0, 1.0, 0.0], [0.5, 1.0, 0.0], [0.0, 1.5, 0.0], [0.0, 1.0, -0.5]];
    for (k, p) in touches.iter().enumerate() {
        *ee.lock().unwrap() = r * Vector3::from(*p) + t;
        send(&mut ws, json!({"type": "calibration_point", "position": p}));
        let a = reply(&mut ws);
        assert_eq!(
            (a["type"].as_str(), a["points"].as_u64()),
            (Some("calibration_ack"), Some(k as u64 + 1)),
            "{a}"
        );
        if k < 2 {
            assert!(a["rms_m"].is_null(), "{a}");
        } else {
            assert!(a["rms_m"].as_f64().unwrap() < 1e-9, "an exact fit: {a}");
        }
    }
    // The state shows the fitted transform.
    let s = state_where(&mut ws, 3.0, |s| s["calibration"]["points"] == 4);
    let cal = &s["calibration"];
    for k in 0..9 {
        let got = cal["rotation"][k].as_f64().unwrap();
        assert!((got - r[(k / 3, k % 3)]).abs() < 1e-9, "R[{k}]: {cal}");
    }
    for k in 0..3 {
        assert!((cal["translation"][k].as_f64().unwrap() - t[k]).abs() < 1e-9, "t: {cal}");
    }
    assert!(cal["rms_m"].as_f64().unwrap() < 1e-9, "{cal}");
    // A head pose now reaches the controller through the fitted transform: p_s = R p + t,
    // R_s = R R_view diag(1, −1, −1).
    let before = heads.lock().unwrap().len();
    let (p, q) = ([0.2, 1.6, -0.3], yaw(0.3));
    send(&mut ws, json!({"type": "head", "t_ms": 1000.0, "position": p, "orientation": q}));
    let h = *head_after(&heads, before).last().unwrap();
    let expected = r * Vector3::from(p) + t;
    assert!((h.position - expected).norm() < 1e-9, "{} vs {expected}", h.position);
    let r_view = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let r_s = r * r_view.to_rotation_matrix().matrix() * flip;
    assert!((h.rotation - r_s).norm() < 1e-9, "{} vs {r_s}", h.rotation);
    assert!(h.valid);
    // A reset brings the default back: the same pose maps through it.
    send(&mut ws, json!({"type": "calibration_reset"}));
    state_where(&mut ws, 3.0, |s| s["calibration"]["points"] == 0);
    let before = heads.lock().unwrap().len();
    send(&mut ws, json!({"type": "head", "t_ms": 1020.0, "position": p, "orientation": q}));
    let h = *head_after(&heads, before).last().unwrap();
    let default = tandem_web::Calibration::standing_at(Vector3::new(1.35, 0.0, -0.8));
    assert!((h.position - default.to_world(&Vector3::from(p))).norm() < 1e-9, "{}", h.position);
}

#[test]
fn head_stamps_keep_the_earliest_clock_offset_so_a_delayed_burst_keeps_its_own_times() {
    let (session, _, heads) = scripted();
    let server = start_with("127.0.0.1:0", Box::new(session));
    let mut ws = greeted(server.local_addr());
    // Each pose carries its own page time in its position (x = t_ms µm; the default
    // calibration puts the reference x on W's y), so that every sample the session gets
    // tells which pose it was: its stamp minus its page time is the clock offset used.
    let pose = |t_ms: f64| json!({"type": "head", "t_ms": t_ms, "position": [t_ms * 1e-6, 1.6, 0.0], "orientation": [0, 0, 0, 1]});
    let offset = |h: &tandem_control::HeadSample| h.t - h.position.y * 1e3;
    // A steady stream at 50 Hz fixes the page clock's offset (its earliest arrival).
    let mut t_ms = 5000.0;
    for _ in 0..10 {
        t_ms += 20.0;
        send(&mut ws, pose(t_ms));
        std::thread::sleep(Duration::from_millis(20));
    }
    // The network stalls 300 ms, then five poses measured 20 ms apart arrive at once: each is
    // stamped when it was measured (the earliest offset kept), not when it arrived (which
    // would add 0.2–0.3 s).
    std::thread::sleep(Duration::from_millis(300));
    let steady = head_after(&heads, 0);
    let kept = steady.iter().map(offset).fold(f64::INFINITY, f64::min);
    let before = heads.lock().unwrap().len();
    for _ in 0..5 {
        t_ms += 20.0;
        send(&mut ws, pose(t_ms));
    }
    // The driver takes the newest pose at each tick: at least the burst's last one arrives.
    let burst = head_after(&heads, before);
    let last = burst.last().unwrap();
    assert!((last.position.y * 1e6 - t_ms).abs() < 1e-6, "the burst's last pose: {last:?}");
    for h in &burst[before..] {
        let o = offset(h);
        assert!((o - kept).abs() < 0.02, "offset {o:.4} s, the stream's {kept:.4} s: {h:?}");
    }
}

/// The non-loopback rule: the test re-runs itself in a new user and network namespace
/// (nothing leaves it), binds 192.0.2.10 (a documentation address on the namespace's own
/// loopback device) and checks that without the token a page is view-only.
#[test]
fn without_the_token_a_non_loopback_bind_is_view_only() {
    const INNER: &str = "TANDEM_WEB_IN_NETNS";
    const NAME: &str = "without_the_token_a_non_loopback_bind_is_view_only";
    if std::env::var_os(INNER).is_none() {
        let exe = std::env::current_exe().unwrap();
        let out = std::process::Command::new("unshare")
            .args(["-rn", "--"])
            .arg(exe)
            .args(["--exact", NAME, "--nocapture", "--test-threads=1"])
            .env(INNER, "1")
            .output()
            .expect("unshare (util-linux) runs the test in a private network namespace");
        let text = String::from_utf8_lossy(&out.stdout).to_string()
            + &String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success() && text.contains("1 passed"), "inner run failed:\n{text}");
        return;
    }
    for args in [&["link", "set", "lo", "up"][..], &["addr", "add", "192.0.2.10/32", "dev", "lo"]] {
        let ok = std::process::Command::new("ip").args(args).status().unwrap().success();
        assert!(ok, "ip {args:?}");
    }
    let server = start("192.0.2.10:0");
    let addr = server.local_addr();
    let token = server.token().expect("a token on a non-loopback bind").to_string();
    assert!(server.url().ends_with(&format!("/?token={token}")));
    let mut ws = connect(addr);
    send(&mut ws, json!({"type": "hello", "version": 1}));
    let w = reply(&mut ws);
    assert_eq!(
        (w["can_control"].as_bool(), w["token_required"].as_bool()),
        (Some(false), Some(true))
    );
    // View-only: the state arrives, every control message is refused.
    next(&mut ws, true);
    send(&mut ws, json!({"type": "command", "id": 1, "mode": "circle"}));
    let r = reply(&mut ws);
    assert_eq!((r["code"].as_str(), r["id"].as_u64()), (Some("unauthorized"), Some(1)));
    send(
        &mut ws,
        json!({"type": "head", "t_ms": 1.0, "position": [0, 1.6, 0], "orientation": [0, 0, 0, 1]}),
    );
    assert_eq!(reply(&mut ws)["code"], "unauthorized");
    send(&mut ws, json!({"type": "calibration_point", "position": [0, 1, 0]}));
    assert_eq!(reply(&mut ws)["code"], "unauthorized");
    let s = next(&mut ws, true);
    assert_eq!(
        (s["requested_mode"].as_str(), s["head_source"].as_str()),
        (Some("follow"), Some("session"))
    );
    // A wrong token is no better.
    let mut wrong = connect(addr);
    send(&mut wrong, json!({"type": "hello", "version": 1, "token": "0".repeat(32)}));
    assert_eq!(reply(&mut wrong)["can_control"], false);
    // With the token: control.
    let mut ok = connect(addr);
    send(&mut ok, json!({"type": "hello", "version": 1, "token": token}));
    assert_eq!(reply(&mut ok)["can_control"], true);
    send(&mut ok, json!({"type": "command", "id": 2, "mode": "circle"}));
    assert_eq!(reply(&mut ok)["applied"]["mode"], "circle");
}

#[test]
fn the_simulated_session_streams_depth_points_obstacles_and_takes_commands() {
    let scenario = tandem_sim::Scenario::resolve("experiment-1").unwrap();
    let session = tandem_web::sim_session::SimSession::new(&scenario).unwrap();
    let server = start_with("127.0.0.1:0", Box::new(session));
    let mut ws = greeted(server.local_addr());
    let s = state_where(&mut ws, 10.0, |s| !s["depth_points"].as_array().unwrap().is_empty());
    assert_eq!(s["session"], "simulation");
    let pts = s["depth_points"].as_array().unwrap();
    assert_eq!(pts.len() % 4, 0, "x, y, z, risk per point");
    assert!(pts.len() / 4 <= tandem_web::sim_session::MAX_DEPTH_POINTS);
    assert!(pts.chunks(4).all(|p| (0.0..=1.0).contains(&p[3].as_f64().unwrap())));
    // A snapshot stays small enough for a headset on Wi-Fi at 30 Hz.
    let bytes = s.to_string().len();
    assert!(bytes < 150_000, "{bytes} bytes");
    eprintln!("state snapshot: {bytes} bytes with {} depth points", pts.len() / 4);
    assert!(!s["obstacles"].as_array().unwrap().is_empty());
    assert!(!s["control_points"][0]["r"].is_null());
    send(&mut ws, json!({"type": "command", "id": 1, "mode": "circle", "theta_d_deg": 90}));
    assert_eq!(reply(&mut ws)["applied"], json!({"mode": "circle", "theta_d_deg": 90.0}));
    state_where(&mut ws, 3.0, |s| {
        s["mode"] == "circle" && !s["circle"].as_array().unwrap().is_empty()
    });
    // Real time: the simulated clock never runs ahead of the wall clock, and keeps up with it
    // (loosely: other tests load the machine).
    // (Consecutive snapshots, published at the state rate: 45 of them span 1.5 s.)
    let (t0, w0) = (next(&mut ws, true)["t"].as_f64().unwrap(), Instant::now());
    let t1 = (0..45).map(|_| next(&mut ws, true)["t"].as_f64().unwrap()).last().unwrap();
    let rate = (t1 - t0) / w0.elapsed().as_secs_f64();
    assert!(rate > 0.25 && rate < 1.2, "simulated/wall time {rate}");
}

#[test]
fn an_unbuilt_page_is_a_clear_error_naming_the_build_command() {
    let scenario = tandem_sim::Scenario::resolve("experiment-1").unwrap();
    let session = tandem_web::sim_session::dry_run(&scenario).unwrap();
    let empty = std::env::temp_dir().join(format!("tandem-web-empty-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    let config = ServerConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        page: Page::Dir(empty),
        tls: None,
        limits: Limits::default(),
    };
    let err = Server::start(config, Box::new(session)).err().expect("refused");
    let text = err.to_string();
    assert!(text.contains("npm ci && npm run build"), "{text}");
    assert!(matches!(err, tandem_web::ServeError::NotBuilt(_)));
}

#[test]
fn a_page_that_stops_reading_does_not_hold_up_the_others() {
    let server = start("127.0.0.1:0");
    let addr = server.local_addr();
    // Greeted, then never read again: its snapshots pile up on its own socket only.
    let _stalled = greeted(addr);
    let mut ws = greeted(addr);
    let first = next(&mut ws, true)["seq"].as_u64().unwrap();
    let t0 = Instant::now();
    let last = state_where(&mut ws, 5.0, |s| {
        t0.elapsed() > Duration::from_secs(3) && s["seq"].as_u64().is_some()
    });
    let rate = (last["seq"].as_u64().unwrap() - first) as f64 / t0.elapsed().as_secs_f64();
    assert!(rate > 5.0, "{rate} Hz to the reading page");
}

#[test]
fn the_simulated_session_loops_its_scenario_keeping_the_operator_choices() {
    use tandem_web::Session;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../web/tests/scenario.toml");
    let mut scenario = tandem_sim::Scenario::load(&path).unwrap();
    scenario.duration_s = 0.5;
    let mut s = tandem_web::sim_session::SimSession::new(&scenario).unwrap();
    let applied = s.apply(Some(tandem_control::Mode::Circle), Some(90.0)).unwrap();
    assert_eq!((applied.mode, applied.theta_d_deg), (tandem_control::Mode::Circle, 90.0));
    let mut latest = 0.0;
    let mut wrapped = false;
    for _ in 0..150 {
        s.advance(0.005).unwrap();
        wrapped |= s.now() < latest;
        latest = s.now();
    }
    assert!(wrapped, "0.75 s of a 0.5 s scenario: it started again");
    assert!(latest > 0.0 && latest < 0.5);
    let d = s.diagnostics();
    assert_eq!(d.requested_mode, tandem_control::Mode::Circle);
    assert_eq!(s.params().theta_d_deg, 90.0);
    // A lag longer than the bound is dropped and counted, not caught up.
    let before = s.now();
    s.advance(5.0).unwrap();
    assert!(s.now() - before < 0.05 || s.now() < before);
    let mut view = tandem_web::View::default();
    s.view(&mut view);
    assert_eq!(view.deadline_misses, 1);
}

type TlsClient = rustls::StreamOwned<rustls::ClientConnection, TcpStream>;

/// A TLS connection to `addr` (as `localhost`) that trusts exactly the certificate in `pem`.
fn tls_connect(addr: SocketAddr, pem: &std::path::Path) -> std::io::Result<TlsClient> {
    use rustls::pki_types::pem::PemObject;
    let mut roots = rustls::RootCertStore::empty();
    roots.add(rustls::pki_types::CertificateDer::from_pem_file(pem).unwrap()).unwrap();
    let config = rustls::ClientConfig::builder_with_provider(tandem_web::tls::provider())
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let name = "localhost".try_into().unwrap();
    let conn = rustls::ClientConnection::new(std::sync::Arc::new(config), name).unwrap();
    let sock = TcpStream::connect(addr)?;
    sock.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut tls = rustls::StreamOwned::new(conn, sock);
    // The handshake now, so a refused certificate is an error here.
    while tls.conn.is_handshaking() {
        tls.conn.complete_io(&mut tls.sock)?;
    }
    Ok(tls)
}

#[test]
fn under_tls_the_page_health_and_the_websocket_are_served_with_the_kept_certificate() {
    let dir = std::env::temp_dir().join(format!("tandem-web-tls-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let source = tandem_web::TlsSource::SelfSigned { dir: dir.clone(), extra_ips: vec![] };
    let tls = tandem_web::Tls::load(&source).unwrap();
    let scenario = tandem_sim::Scenario::resolve("experiment-1").unwrap();
    let session = Box::new(tandem_web::sim_session::dry_run(&scenario).unwrap());
    let config = ServerConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        page: Page::Dir(web_root()),
        tls: Some(tls),
        limits: Limits::default(),
    };
    let server = start_config(config, session);
    let addr = server.local_addr();
    assert_eq!(server.url(), format!("https://{addr}/"));
    let cert = dir.join("cert.pem");

    // HTTPS: the page and the health check.
    for (path, want) in [("/healthz", "ok\n"), ("/", "<!doctype html><title>t</title>")] {
        let mut s = tls_connect(addr, &cert).unwrap();
        write!(s, "GET {path} HTTP/1.1\r\nHost: localhost\r\n\r\n").unwrap();
        let mut bytes = Vec::new();
        let _ = s.read_to_end(&mut bytes);
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.starts_with("HTTP/1.1 200 OK"), "{path}: {text}");
        assert!(text.ends_with(want), "{path}: {text}");
    }
    // Plain HTTP on the TLS port gets no HTTP answer.
    let (code, _) = get(addr, "/healthz");
    assert_eq!(code, 0);

    // WSS: hello, welcome, a command acknowledged, snapshots.
    let s = tls_connect(addr, &cert).unwrap();
    s.sock.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let (mut ws, _) = tungstenite::client::client("wss://localhost/ws", s).unwrap();
    send(&mut ws, json!({"type": "hello", "version": 1}));
    let w = reply(&mut ws);
    assert_eq!((w["type"].as_str(), w["can_control"].as_bool()), (Some("welcome"), Some(true)));
    send(&mut ws, json!({"type": "command", "id": 3, "mode": "circle"}));
    assert_eq!(reply(&mut ws)["applied"]["mode"], "circle");
    assert_eq!(next(&mut ws, true)["type"], "state");

    // A client that trusts another certificate refuses this one.
    let other = dir.join("other");
    tandem_web::Tls::load(&tandem_web::TlsSource::SelfSigned {
        dir: other.clone(),
        extra_ips: vec![],
    })
    .unwrap();
    let refused = tls_connect(addr, &other.join("cert.pem")).expect_err("refused");
    assert!(refused.to_string().contains("certificate"), "{refused}");
    drop(ws);
    server.stop();
    std::fs::remove_dir_all(&dir).unwrap();
}
