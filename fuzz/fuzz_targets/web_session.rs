//! The operator page's WebSocket protocol against the real server (loopback, one server per
//! fuzzing process, a recording stub session behind it): each input is one connection fed a
//! sequence of frames in order — raw text, binary, or JSON messages of the client types built
//! from the input bytes — then a `ping` whose answer closes the exchange. No panic, no stall
//! (every exchange ends with the ping's answer or a close); every server message is a JSON
//! object of a known type, `state`/`ack`/`calibration_ack` only after `welcome`; the session
//! only ever sees finite head positions and θ_d (the protocol's promise), and a rotation that
//! is not finite only where the controller's head rules reject it as malformed.
#![no_main]

use std::net::SocketAddr;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use libfuzzer_sys::fuzz_target;
use serde_json::{Value, json};
use tandem_control::{ControllerParams, Diagnostics, HeadFilter, HeadRejection, HeadSample, Mode};
use tandem_model::RobotModel;
use tandem_web::protocol::Applied;
use tandem_web::{Calibration, Limits, Page, Server, ServerConfig, Session, SessionError, View};
use tungstenite::Message;
use tungstenite::stream::MaybeTlsStream;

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

fn server() -> SocketAddr {
    static SERVER: OnceLock<SocketAddr> = OnceLock::new();
    *SERVER.get_or_init(|| {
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
        let addr = server.local_addr();
        // The server lives as long as the fuzzing process.
        std::mem::forget(server);
        addr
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

fuzz_target!(|data: &[u8]| {
    let addr = server();
    let Ok((mut ws, _)) = tungstenite::connect(format!("ws://{addr}/ws")) else {
        // All connection slots briefly taken by closing connections: not this input's fault.
        return;
    };
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    let mut rest = data;
    while let Some((&kind, r)) = rest.split_first() {
        let len = usize::from(*r.first().unwrap_or(&0)).min(r.len().saturating_sub(1));
        let body = r.get(1..1 + len).unwrap_or(&[]);
        rest = r.get(1 + len..).unwrap_or(&[]);
        let frame = match kind % 4 {
            0 => Message::text(String::from_utf8_lossy(body).into_owned()),
            1 => Message::binary(body.to_vec()),
            _ => Message::text(message(kind / 4, body)),
        };
        if ws.send(frame).is_err() {
            return; // the server closed (e.g. an unsupported version)
        }
    }
    let ping = json!({"type": "ping", "id": SENTINEL}).to_string();
    if ws.send(Message::text(ping)).is_err() {
        return;
    }
    let t0 = Instant::now();
    let mut welcomed = false;
    loop {
        let msg = match ws.read() {
            Ok(Message::Text(t)) => t,
            Ok(Message::Close(_)) => break,
            Ok(_) => continue,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                panic!("no answer to the final ping within 5 s");
            }
            Err(_) => break,
        };
        let v: Value = serde_json::from_str(msg.as_str()).expect("server messages are JSON");
        let ty = v["type"].as_str().expect("a type");
        assert!(KNOWN.contains(&ty), "{v}");
        match ty {
            "welcome" => welcomed = true,
            "state" | "ack" | "calibration_ack" => assert!(welcomed, "{ty} before welcome: {v}"),
            "error" => assert!(v["code"].is_string(), "{v}"),
            _ => {}
        }
        if v["id"].as_u64() == Some(SENTINEL) {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "no answer to the final ping");
    }
    let _ = ws.close(None);
    while ws.read().is_ok() {}
});
