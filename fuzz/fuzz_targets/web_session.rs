//! The operator page's connection against the real server (one per fuzzing process, a
//! recording stub session behind it), in memory through `Server::serve_bytes`: the same path
//! as a TCP connection, without a socket. Each input is one connection: raw request bytes
//! (one input in eight), or a browser's upgrade request followed by frames in order — raw
//! text, binary, raw wire bytes, or JSON messages of the client types built from the input
//! bytes — then a `ping`. No panic; the answer is an HTTP/1.1 response (`101` to a browser's
//! upgrade); every server message is a JSON object of a known type, `state`/`ack`/
//! `calibration_ack` only after `welcome`; the final ping is answered unless the stream was
//! broken on purpose or the server closed; the session only ever sees finite head positions
//! and θ_d (the protocol's promise), and a rotation that is not finite only where the
//! controller's head rules reject it as malformed.
#![no_main]

use std::io::{Cursor, Write};
use std::sync::OnceLock;
use std::time::Duration;

use libfuzzer_sys::fuzz_target;
use serde_json::{Value, json};
use tandem_control::{ControllerParams, Diagnostics, HeadFilter, HeadRejection, HeadSample, Mode};
use tandem_model::RobotModel;
use tandem_web::protocol::Applied;
use tandem_web::{Calibration, Limits, Page, Server, ServerConfig, Session, SessionError, View};
use tungstenite::protocol::{Role, WebSocketConfig};
use tungstenite::{Message, WebSocket};

struct Stub {
    model: RobotModel,
    t: f64,
    theta: f64,
}

impl Session for Stub {
    fn kind(&self) -> &'static str {
        "simulation"
    }
    fn model(&self) -> &RobotModel {
        &self.model
    }
    fn params(&self) -> ControllerParams {
        ControllerParams::default()
    }
    fn now(&self) -> f64 {
        self.t
    }
    fn advance(&mut self, dt: f64) -> Result<(), SessionError> {
        self.t += dt;
        Ok(())
    }
    fn apply(
        &mut self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<Applied, SessionError> {
        if let Some(th) = theta_d_deg {
            assert!(th.is_finite(), "θ_d {th} reached the session");
            ControllerParams::check_theta_d(th)?;
            self.theta = th;
        }
        Ok(Applied { mode: mode.unwrap_or(Mode::Follow), theta_d_deg: self.theta })
    }
    fn set_head(&mut self, head: Option<HeadSample>) {
        if let Some(h) = head {
            assert!(h.t.is_finite(), "{h:?}");
            assert!(h.position.iter().all(|x| x.is_finite()), "{h:?}");
            // The quaternion is not normalised (docs/interface.md): a huge one overflows to a
            // matrix that is no rotation, which the controller's head rules must reject.
            if !h.rotation.iter().all(|x| x.is_finite()) {
                let mut filter = HeadFilter::default();
                let (_, why) = filter.update(h.t, Some(&h), &ControllerParams::default());
                assert_eq!(why, Some(HeadRejection::Malformed), "{h:?}");
                assert!(filter.accepted().is_none(), "{h:?}");
            }
        }
    }
    fn diagnostics(&mut self) -> Diagnostics {
        Diagnostics::default()
    }
    fn view(&mut self, _out: &mut View) {}
    fn default_calibration(&self) -> Calibration {
        Calibration::standing_at(nalgebra::Vector3::new(1.5, 0.0, 0.0))
    }
}

fn server() -> &'static Server {
    static SERVER: OnceLock<Server> = OnceLock::new();
    SERVER.get_or_init(|| {
        let stub = Stub { model: RobotModel::builtin("lwr4").unwrap(), t: 0.0, theta: 30.0 };
        let config = ServerConfig {
            bind: "127.0.0.1:0".parse().unwrap(),
            page: Page::Embedded(&[("index.html", b"<!doctype html><title>fuzz</title>")]),
            tls: None,
            limits: Limits::default(),
        };
        let server = Server::start(config, Box::new(stub)).unwrap();
        while !server.hub().ready() {
            std::thread::sleep(Duration::from_millis(5));
        }
        server
    })
}

/// A client message of type `sel` with fields from `b` (sometimes out of range or wrong).
fn message(sel: u8, b: &[u8]) -> String {
    let f = |i: usize| -> f64 {
        let v = *b.get(i).unwrap_or(&0) as f64;
        match b.get(i + 1).copied().unwrap_or(0) % 8 {
            0 => v,
            1 => -v / 10.0,
            2 => v / 255.0,
            3 => 1e300 * v,
            4 => v * 1000.0,
            _ => v / 100.0 - 1.0,
        }
    };
    let v = match sel % 9 {
        0 => json!({"type": "hello", "version": b.first().map_or(1, |&x| u32::from(x % 3))}),
        1 => {
            let mode = ["follow", "circle", "stop", "x"][b.first().map_or(0, |&x| x as usize % 4)];
            json!({"type": "command", "id": f(0) as u64, "mode": mode})
        }
        2 => json!({"type": "command", "id": 7, "theta_d_deg": f(0)}),
        3 => {
            json!({"type": "head", "t_ms": f(0), "position": [f(1), f(2), f(3)], "orientation": [f(4), f(5), f(6), f(7)]})
        }
        4 => json!({"type": "head_release"}),
        5 => json!({"type": "calibration_point", "position": [f(0), f(1), f(2)]}),
        6 => json!({"type": "calibration_reset"}),
        7 => json!({"type": "ping", "id": f(0) as u64}),
        _ => json!({"type": "hello", "version": 1, "extra": f(0)}),
    };
    v.to_string()
}

const SENTINEL: u64 = 4_242_424_242;
const KNOWN: [&str; 6] = ["welcome", "ack", "error", "pong", "calibration_ack", "state"];

/// A browser's upgrade request for `/ws`.
const UPGRADE: &[u8] = b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";

/// The fuzzer's own client sockets read little: a small read buffer (the default allocates and
/// clears 128 KiB per socket, a seventh of the time per input).
fn small() -> Option<WebSocketConfig> {
    Some(WebSocketConfig::default().read_buffer_size(4096))
}

/// The client's side of the wire: the upgrade request, then each frame as a browser masks it
/// (or raw bytes), then the final `ping`. Whether raw bytes were put on the wire.
fn client_bytes(data: &[u8]) -> (Vec<u8>, bool) {
    let mut ws = WebSocket::from_raw_socket(Cursor::new(UPGRADE.to_vec()), Role::Client, small());
    ws.get_mut().set_position(UPGRADE.len() as u64);
    let mut raw = false;
    let mut rest = data;
    while let Some((&kind, r)) = rest.split_first() {
        let len = usize::from(*r.first().unwrap_or(&0)).min(r.len().saturating_sub(1));
        let body = r.get(1..1 + len).unwrap_or(&[]);
        rest = r.get(1 + len..).unwrap_or(&[]);
        let frame = match kind % 8 {
            0 => Message::text(String::from_utf8_lossy(body).into_owned()),
            1 => Message::binary(body.to_vec()),
            2 => {
                raw = true;
                ws.get_mut().write_all(body).unwrap();
                continue;
            }
            _ => Message::text(message(kind / 8, body)),
        };
        ws.send(frame).unwrap();
    }
    let ping = json!({"type": "ping", "id": SENTINEL}).to_string();
    ws.send(Message::text(ping)).unwrap();
    (ws.into_inner().into_inner(), raw)
}

fuzz_target!(|data: &[u8]| {
    let server = server();
    let Some((&how, data)) = data.split_first() else { return };
    // One input in eight is the whole request as raw bytes (the HTTP head parser, the static
    // files, the upgrade); the others a well-formed upgrade and a stream of frames.
    let (request, raw) = if how % 8 == 0 { (data.to_vec(), true) } else { client_bytes(data) };
    let answer = server.serve_bytes(&request);
    let head_end = answer.windows(4).position(|w| w == b"\r\n\r\n").expect("an HTTP head");
    let head = std::str::from_utf8(&answer[..head_end]).expect("an ASCII head");
    let status = head.strip_prefix("HTTP/1.1 ").expect("an HTTP/1.1 status line");
    if !status.starts_with("101 ") {
        assert!(raw, "a browser's upgrade refused: {head}");
        return;
    }
    let mut ws = WebSocket::from_raw_socket(
        Cursor::new(answer[head_end + 4..].to_vec()),
        Role::Client,
        small(),
    );
    let (mut welcomed, mut answered, mut closed) = (false, false, false);
    loop {
        let msg = match ws.read() {
            Ok(Message::Text(t)) => t,
            Ok(Message::Close(_)) => {
                closed = true;
                break;
            }
            Ok(_) => continue,
            Err(_) => break,
        };
        let v: Value = serde_json::from_str(msg.as_str()).expect("server messages are JSON");
        let ty = v["type"].as_str().expect("a type");
        assert!(KNOWN.contains(&ty), "{v}");
        match ty {
            "welcome" => welcomed = true,
            "state" | "ack" | "calibration_ack" => assert!(welcomed, "{ty} before welcome: {v}"),
            "error" => {
                let code = v["code"].as_str().expect("an error code");
                closed |= code == "unsupported_version";
            }
            _ => {}
        }
        answered |= v["id"].as_u64() == Some(SENTINEL);
    }
    // Every message is handled in order: unless the stream was broken on purpose or the server
    // closed, the final ping has its answer (a pong, or an error naming it).
    assert!(answered || raw || closed, "the final ping was not answered");
});
