//! `tandem serve --fri-listen` with `tandem krc-sim`, three real parties on loopback: the page's
//! WebSocket receives the FRI link's live status (phase, KRC state and quality, latency,
//! jitter, misses) in every snapshot, and a mode chosen on the page reaches the controller
//! that drives the KRC.

use std::io::BufRead;
use std::net::{TcpStream, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

fn next_state(ws: &mut Client, deadline: Instant) -> Option<Value> {
    while Instant::now() < deadline {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["type"] == "state" {
                    return Some(v);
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
    None
}

fn link_value(s: &Value, key: &str) -> String {
    s["robot_link"]["values"]
        .as_array()
        .and_then(|kv| kv.iter().find(|p| p[0] == key))
        .map(|p| p[1].as_str().unwrap().to_owned())
        .unwrap_or_else(|| panic!("no {key} in {}", s["robot_link"]))
}

#[test]
fn the_page_shows_the_fri_link_live_and_its_commands_reach_the_krc() {
    let lock =
        std::fs::File::create(std::env::temp_dir().join("tandem-fri-loopback.lock")).unwrap();
    lock.lock().unwrap();
    let port = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let listen = format!("127.0.0.1:{port}");
    let root = std::env::temp_dir().join(format!("tandem-serve-fri-{port}"));
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(root.join("index.html"), "<!doctype html><title>t</title>").unwrap();
    let mut serve = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["serve", "experiment-1", "--bind", "127.0.0.1:0", "--fri-listen", &listen])
        .arg("--web-root")
        .arg(&root)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(serve.stdout.take().unwrap());
    let mut line = String::new();
    while !line.contains("http://") {
        line.clear();
        assert!(out.read_line(&mut line).unwrap() > 0, "tandem serve ended");
    }
    let url = line.split_whitespace().find(|w| w.starts_with("http://")).unwrap();
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let (mut ws, _) = tungstenite::connect(format!("ws://{addr}/ws")).unwrap();
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    }
    ws.send(Message::text(json!({"type": "hello", "version": 1}).to_string())).unwrap();
    // Before the KRC: the link waits, flagged on the page.
    let s = next_state(&mut ws, Instant::now() + Duration::from_secs(20)).expect("a state");
    assert_eq!(link_value(&s, "phase"), "Waiting");
    assert!(
        s["warnings"].as_array().unwrap().iter().any(|w| w == "robot_link"),
        "{}",
        s["warnings"]
    );
    let mut krc = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["krc-sim", "--remote", &listen, "--quiet", "--cycle-ms=5", "--cycles=1400"])
        .arg("--q0-deg=0,-20,0,90,0,-40,0")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // Command mode with the KRC's figures, then circle chosen on the page.
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut commanding = None;
    while let Some(s) = next_state(&mut ws, deadline) {
        if link_value(&s, "phase") == "Command"
            && link_value(&s, "accepted").parse::<u64>().unwrap() > 200
        {
            commanding = Some(s);
            break;
        }
    }
    let s = commanding.expect("the link reached command mode on the page");
    assert_eq!(link_value(&s, "krc_state"), "Command");
    assert_eq!(link_value(&s, "lost"), "0");
    assert!((link_value(&s, "cycle_ms").parse::<f64>().unwrap() - 5.0).abs() < 1e-3);
    assert!(link_value(&s, "latency_mean_us").parse::<f64>().unwrap() > 0.0);
    assert!(s["robot_link"]["summary"].as_str().unwrap().starts_with("link Command"));
    ws.send(Message::text(json!({"type": "command", "id": 7, "mode": "circle"}).to_string()))
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut circling = false;
    while let Some(s) = next_state(&mut ws, deadline) {
        if s["requested_mode"] == "circle" {
            circling = true;
            break;
        }
    }
    assert!(circling, "the mode reached the controller on the link");
    let krc_done = krc.wait().unwrap();
    assert!(krc_done.success());
    let mut report = String::new();
    std::io::Read::read_to_string(&mut krc.stdout.take().unwrap(), &mut report).unwrap();
    assert!(report.contains("limit_violations: 0"), "{report}");
    assert!(report.contains("command_bound_violations: 0"), "{report}");
    assert!(report.contains("max_monitor_motion_rad: 0e0"), "{report}");
    // The commands moved the KRC's arm away from its start.
    let q_end: Vec<f64> = report
        .lines()
        .find_map(|l| l.strip_prefix("final_q_rad: "))
        .expect("final_q_rad in the report")
        .trim_matches(|c| c == '[' || c == ']')
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect();
    let q0 = [0.0f64, -20.0, 0.0, 90.0, 0.0, -40.0, 0.0].map(f64::to_radians);
    let moved = q_end.iter().zip(q0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved > 0.05, "the KRC's arm did not move: {q_end:?}");
    let _ = serve.kill();
    let _ = serve.wait();
    let _ = std::fs::remove_dir_all(&root);
}
