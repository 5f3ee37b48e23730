//! The server: a std `TcpListener` with one thread per connection, optionally under TLS
//! ([`crate::tls`], rustls on the same blocking socket). A small HTTP/1.1 GET path serves the
//! built page ([`Page`]) and `/healthz`; `/ws` upgrades to the WebSocket protocol
//! ([`crate::protocol`]), driven with `tungstenite` on the same stream. Why this is not a
//! general HTTP stack: docs/architecture.md, "Hand-written parts".

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use tungstenite::protocol::{Role, WebSocketConfig};
use tungstenite::{Message, WebSocket};

use crate::access;
use crate::limits::{Limits, TokenBucket};
use crate::page::Page;
use crate::protocol::{self, ClientMessage, ErrorCode, PROTOCOL_VERSION, Rejection, ServerMessage};
use crate::session::{Driver, Hub, Session, XrPose};
use crate::tls::Tls;

/// How the server is set up.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Where to listen.
    pub bind: SocketAddr,
    /// The built page.
    pub page: Page,
    /// HTTPS and WSS instead of plain HTTP and WS.
    pub tls: Option<Tls>,
    /// The limits.
    pub limits: Limits,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The page is not built.
    #[error(
        "the web page is not built: {0} has no index.html (build it with `npm ci && npm run build` in web/, or pass --web-root)"
    )]
    NotBuilt(PathBuf),
    /// Binding or threads failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// A running server.
pub struct Server {
    addr: SocketAddr,
    token: Option<String>,
    https: bool,
    driver: Driver,
    shared: Arc<Shared>,
    accept: Option<JoinHandle<()>>,
}

struct Shared {
    hub: Arc<Hub>,
    page: Page,
    tls: Option<Tls>,
    token: Option<String>,
    limits: Limits,
    connections: AtomicUsize,
    next_id: AtomicU64,
}

impl Server {
    /// Binds, starts the session's driver and accepts connections on a thread of its own.
    /// A token is generated when the address is not loopback ([`access::token_required`]).
    pub fn start(config: ServerConfig, session: Box<dyn Session>) -> Result<Server, ServeError> {
        if let Page::Dir(dir) = &config.page
            && !dir.join("index.html").is_file()
        {
            return Err(ServeError::NotBuilt(dir.clone()));
        }
        let token =
            access::token_required(&config.bind).then(access::generate_token).transpose()?;
        let listener = TcpListener::bind(config.bind)?;
        let addr = listener.local_addr()?;
        let driver = Driver::start(session, config.limits.state_hz)?;
        let shared = Arc::new(Shared {
            hub: driver.hub.clone(),
            page: config.page,
            tls: config.tls.clone(),
            token: token.clone(),
            limits: config.limits,
            connections: AtomicUsize::new(0),
            next_id: AtomicU64::new(1),
        });
        listener.set_nonblocking(true)?;
        let accepting = shared.clone();
        let accept = std::thread::Builder::new()
            .name("tandem-web-accept".into())
            .spawn(move || accept_loop(listener, accepting))?;
        let https = config.tls.is_some();
        Ok(Server { addr, token, https, driver, shared, accept: Some(accept) })
    }

    /// Serves one connection whose client sent exactly `request` and then closed its side,
    /// in the calling thread and without a socket, and returns every byte the server wrote:
    /// the request head, the WebSocket upgrade and the protocol take the same path as on a
    /// TCP connection (TLS aside). For the fuzz target (docs/validation.md) and tests.
    pub fn serve_bytes(&self, request: &[u8]) -> Vec<u8> {
        let mut stream =
            Stream::Memory { input: std::io::Cursor::new(request.to_vec()), output: Vec::new() };
        let id = self.shared.next_id.fetch_add(1, Ordering::Relaxed);
        let peer = SocketAddr::from(([127, 0, 0, 1], 0));
        serve(&mut stream, peer, id, &self.shared);
        match stream {
            Stream::Memory { output, .. } => output,
            Stream::Plain(_) | Stream::Tls(_) => unreachable!("a memory stream stays one"),
        }
    }

    /// The address listened on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The token, on a non-loopback bind.
    pub fn token(&self) -> Option<&str> {
        self.token.as_deref()
    }

    /// The page's URL (`https://` under TLS; with the token when there is one).
    pub fn url(&self) -> String {
        let scheme = if self.https { "https" } else { "http" };
        match &self.token {
            Some(t) => format!("{scheme}://{}/?token={t}", self.addr),
            None => format!("{scheme}://{}/", self.addr),
        }
    }

    /// The hub (for tests and the binary).
    pub fn hub(&self) -> &Arc<Hub> {
        &self.driver.hub
    }

    /// Stops accepting, closes the connections and stops the session.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.driver.stop();
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    while !shared.hub.stopping() {
        match listener.accept() {
            Ok((stream, peer)) => {
                let _ = stream.set_nonblocking(false);
                let id = shared.next_id.fetch_add(1, Ordering::Relaxed);
                let s = shared.clone();
                let spawned = std::thread::Builder::new()
                    .name(format!("tandem-web-{id}"))
                    .spawn(move || connection(stream, peer, id, &s));
                if let Err(e) = spawned {
                    tracing::warn!("tandem serve: no thread for {peer}: {e}");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!("tandem serve: accept: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

/// The most bytes queued for a page that does not read (about 50 snapshots).
const MAX_QUEUED_BYTES: usize = 4 << 20;

/// The longest HTTP request head read.
const MAX_HEAD: usize = 8192;

/// A connection: plain TCP, TLS over it, or bytes in memory ([`Server::serve_bytes`]).
enum Stream {
    Plain(TcpStream),
    Tls(Box<rustls::StreamOwned<rustls::ServerConnection, TcpStream>>),
    /// What the client sent (read to its end, then end of stream), and what the server wrote.
    Memory {
        input: std::io::Cursor<Vec<u8>>,
        output: Vec<u8>,
    },
}

impl Stream {
    /// Sets the socket's read and write timeouts (`None`: keep); nothing blocks in memory.
    fn set_timeouts(&self, read: Option<Duration>, write: Option<Duration>) -> std::io::Result<()> {
        let tcp = match self {
            Stream::Plain(s) => s,
            Stream::Tls(s) => &s.sock,
            Stream::Memory { .. } => return Ok(()),
        };
        if read.is_some() {
            tcp.set_read_timeout(read)?;
        }
        if write.is_some() {
            tcp.set_write_timeout(write)?;
        }
        Ok(())
    }

    /// Ends the connection: under TLS, the `close_notify` alert first.
    fn close(&mut self) {
        if let Stream::Tls(s) = self {
            s.conn.send_close_notify();
            let _ = s.conn.complete_io(&mut s.sock);
        }
    }
}

impl Read for Stream {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Stream::Plain(s) => s.read(buf),
            Stream::Tls(s) => s.read(buf),
            Stream::Memory { input, .. } => input.read(buf),
        }
    }
}

impl Write for Stream {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Stream::Plain(s) => s.write(buf),
            Stream::Tls(s) => s.write(buf),
            Stream::Memory { output, .. } => output.write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Stream::Plain(s) => s.flush(),
            Stream::Tls(s) => s.flush(),
            Stream::Memory { .. } => Ok(()),
        }
    }
}

struct Request {
    method: String,
    path: String,
    headers: Vec<(String, String)>,
}

impl Request {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }
}

/// Reads the request head; returns it with any bytes read past it.
fn read_head(stream: &mut Stream) -> Result<(Request, Vec<u8>), String> {
    stream.set_timeouts(Some(Duration::from_secs(5)), None).map_err(|e| e.to_string())?;
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    let end = loop {
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p;
        }
        if buf.len() > MAX_HEAD {
            return Err("request head too large".into());
        }
        let k = stream.read(&mut chunk).map_err(|e| e.to_string())?;
        if k == 0 {
            return Err("closed before the request head ended".into());
        }
        buf.extend_from_slice(&chunk[..k]);
    };
    let head = std::str::from_utf8(&buf[..end]).map_err(|_| "request head not UTF-8")?;
    let mut lines = head.split("\r\n");
    let mut first = lines.next().unwrap_or("").split(' ');
    let (method, path) = match (first.next(), first.next()) {
        (Some(m), Some(p)) if !m.is_empty() => (m.to_string(), p.to_string()),
        _ => return Err("bad request line".into()),
    };
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Ok((Request { method, path, headers }, buf[end + 4..].to_vec()))
}

fn respond(stream: &mut Stream, status: &str, content_type: &str, body: &[u8], head_only: bool) {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nCache-Control: no-cache\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(head.as_bytes());
    if !head_only {
        let _ = stream.write_all(body);
    }
    let _ = stream.flush();
}

struct Slot<'a>(&'a AtomicUsize);
impl Drop for Slot<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

fn connection(tcp: TcpStream, peer: SocketAddr, id: u64, shared: &Shared) {
    let mut stream = match &shared.tls {
        None => Stream::Plain(tcp),
        Some(tls) => match tls.accept() {
            Ok(conn) => Stream::Tls(Box::new(rustls::StreamOwned::new(conn, tcp))),
            Err(e) => {
                tracing::warn!("tandem serve: [{id} {peer}] TLS: {e}");
                return;
            }
        },
    };
    serve(&mut stream, peer, id, shared);
    stream.close();
}

fn serve(stream: &mut Stream, peer: SocketAddr, id: u64, shared: &Shared) {
    let busy = shared.connections.fetch_add(1, Ordering::AcqRel) >= shared.limits.max_connections;
    let _slot = Slot(&shared.connections);
    let (req, rest) = match read_head(stream) {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!("tandem serve: [{id} {peer}] bad request: {e}");
            respond(stream, "400 Bad Request", "text/plain", b"bad request\n", false);
            return;
        }
    };
    if busy {
        respond(stream, "503 Service Unavailable", "text/plain", b"too many connections\n", false);
        return;
    }
    let head_only = req.method == "HEAD";
    if req.method != "GET" && !head_only {
        respond(stream, "405 Method Not Allowed", "text/plain", b"GET only\n", false);
        return;
    }
    let path = req.path.split('?').next().unwrap_or("/");
    match path {
        "/healthz" => {
            if shared.hub.ready() {
                respond(stream, "200 OK", "text/plain", b"ok\n", head_only);
            } else {
                respond(stream, "503 Service Unavailable", "text/plain", b"starting\n", head_only);
            }
        }
        "/ws" => websocket(stream, &req, rest, peer, id, shared),
        _ => static_file(stream, &shared.page, path, head_only),
    }
}

fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("json") => "application/json",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("map") => "application/json",
        _ => "application/octet-stream",
    }
}

/// The file under `root` a URL path names (`/` → `index.html`); `None` for anything that
/// would leave the root (`..`, absolute parts, backslashes, percent-escapes).
pub fn resolve_static(root: &Path, url_path: &str) -> Option<PathBuf> {
    let rel = url_path.trim_start_matches('/');
    let rel = if rel.is_empty() { "index.html" } else { rel };
    if rel.contains('\\') || rel.contains('%') || rel.contains('\0') {
        return None;
    }
    let rel = Path::new(rel);
    if !rel.components().all(|c| matches!(c, Component::Normal(_))) {
        return None;
    }
    Some(root.join(rel))
}

fn static_file(stream: &mut Stream, page: &Page, url_path: &str, head_only: bool) {
    match page.file(url_path) {
        Some((p, body)) => respond(stream, "200 OK", content_type(&p), &body, head_only),
        None => respond(stream, "404 Not Found", "text/plain", b"not found\n", head_only),
    }
}

fn websocket(
    stream: &mut Stream,
    req: &Request,
    rest: Vec<u8>,
    peer: SocketAddr,
    id: u64,
    shared: &Shared,
) {
    let upgrade = req.header("upgrade").is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
    let key = req.header("sec-websocket-key");
    let (true, Some(key), Some("13")) = (upgrade, key, req.header("sec-websocket-version")) else {
        respond(stream, "400 Bad Request", "text/plain", b"WebSocket upgrade expected\n", false);
        return;
    };
    let accept = tungstenite::handshake::derive_accept_key(key.as_bytes());
    let head = format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: {accept}\r\n\r\n"
    );
    if stream.write_all(head.as_bytes()).is_err() {
        return;
    }
    let config = WebSocketConfig::default()
        .max_message_size(Some(shared.limits.max_message_bytes))
        .max_frame_size(Some(shared.limits.max_message_bytes))
        // A page that stops reading is dropped once a few snapshots are queued for it.
        .max_write_buffer_size(MAX_QUEUED_BYTES);
    let poll = Duration::from_millis(10);
    if stream.set_timeouts(Some(poll), Some(Duration::from_secs(2))).is_err() {
        return;
    }
    let ws = WebSocket::from_partially_read(stream, rest, Role::Server, Some(config));
    tracing::info!("tandem serve: [{id} {peer}] page connected");
    let mut conn = Connection::new(id, peer, shared, ws);
    conn.run();
    shared.hub.release_head(id);
    tracing::info!("tandem serve: [{id} {peer}] closed");
}

struct Connection<'a> {
    id: u64,
    peer: SocketAddr,
    shared: &'a Shared,
    ws: WebSocket<&'a mut Stream>,
    greeted: bool,
    can_control: bool,
    commands: TokenBucket,
    head: TokenBucket,
    other: TokenBucket,
    log: TokenBucket,
    suppressed: u64,
    /// `min(received − client time)` (s): the client clock's offset at the least delay.
    head_offset: Option<f64>,
    last_head_t: f64,
}

impl<'a> Connection<'a> {
    fn new(id: u64, peer: SocketAddr, shared: &'a Shared, ws: WebSocket<&'a mut Stream>) -> Self {
        let now = Instant::now();
        let l = &shared.limits;
        Connection {
            id,
            peer,
            shared,
            ws,
            greeted: false,
            can_control: false,
            commands: TokenBucket::new(l.commands_per_s, l.commands_per_s, now),
            head: TokenBucket::new(l.head_per_s, l.head_per_s, now),
            other: TokenBucket::new(l.other_per_s, l.other_per_s, now),
            log: TokenBucket::new(1.0, 5.0, now),
            suppressed: 0,
            head_offset: None,
            last_head_t: f64::NEG_INFINITY,
        }
    }

    fn log(&mut self, what: &str) {
        if self.log.allow(Instant::now()) {
            let more = std::mem::take(&mut self.suppressed);
            let more =
                if more > 0 { format!(" ({more} similar not shown)") } else { String::new() };
            tracing::warn!("tandem serve: [{} {}] {what}{more}", self.id, self.peer);
        } else {
            self.suppressed += 1;
        }
    }

    fn send(&mut self, msg: &ServerMessage) -> bool {
        self.send_text(msg.to_json())
    }

    fn send_text(&mut self, text: String) -> bool {
        match self.ws.send(Message::text(text)) {
            Ok(()) => true,
            Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => true,
            Err(_) => false,
        }
    }

    fn reject(&mut self, id: Option<u64>, r: Rejection) -> bool {
        self.shared.hub.rejected.fetch_add(1, Ordering::Relaxed);
        self.log(&format!("rejected: {:?}: {}", r.code, r.message));
        self.send(&ServerMessage::Error { id, code: r.code, message: r.message })
    }

    fn run(&mut self) {
        let every = Duration::from_secs_f64(1.0 / self.shared.limits.state_hz);
        let mut sent_seq = 0;
        let mut last_sent: Option<Instant> = None;
        let opened = Instant::now();
        let hello_timeout = Duration::from_secs_f64(self.shared.limits.hello_timeout_s);
        loop {
            if !self.greeted && opened.elapsed() > hello_timeout {
                let r = Rejection::new(ErrorCode::HelloRequired, "no hello in time; closing");
                self.reject(None, r);
                let _ = self.ws.close(None);
                let _ = self.ws.flush();
                return;
            }
            if self.shared.hub.stopping() {
                let _ = self.ws.close(None);
                let _ = self.ws.flush();
                return;
            }
            match self.ws.read() {
                Ok(Message::Text(t)) => {
                    if !self.on_text(t.as_str()) {
                        return;
                    }
                }
                Ok(Message::Binary(_)) => {
                    let r = Rejection::new(ErrorCode::Malformed, "binary frames are not used");
                    if !self.reject(None, r) {
                        return;
                    }
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(tungstenite::Error::Capacity(e)) => {
                    self.shared.hub.rejected.fetch_add(1, Ordering::Relaxed);
                    self.log(&format!("rejected: TooLarge: {e}; closing"));
                    let _ = self.ws.close(Some(tungstenite::protocol::CloseFrame {
                        code: tungstenite::protocol::frame::coding::CloseCode::Size,
                        reason: "message too large".into(),
                    }));
                    let _ = self.ws.flush();
                    return;
                }
                Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                    return;
                }
                Err(e) => {
                    self.log(&format!("closing: {e}"));
                    return;
                }
            }
            if self.greeted {
                let st = self.shared.hub.state();
                let due = last_sent.is_none_or(|t| t.elapsed() >= every);
                if st.seq != sent_seq && due {
                    sent_seq = st.seq;
                    last_sent = Some(Instant::now());
                    if !self.send_text(st.json.to_string()) {
                        return;
                    }
                }
            }
            match self.ws.flush() {
                Ok(()) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(_) => return,
            }
        }
    }

    /// Handles one text message; `false` to close.
    fn on_text(&mut self, text: &str) -> bool {
        let msg = match protocol::parse(text) {
            Ok(m) => m,
            Err(r) => return self.reject(None, r),
        };
        let now = Instant::now();
        let id = match &msg {
            ClientMessage::Command { id, .. } | ClientMessage::Ping { id } => Some(*id),
            _ => None,
        };
        let within = match &msg {
            ClientMessage::Head { .. } | ClientMessage::HeadRelease => self.head.allow(now),
            ClientMessage::Command { .. }
            | ClientMessage::CalibrationPoint { .. }
            | ClientMessage::CalibrationReset => self.commands.allow(now),
            ClientMessage::Hello { .. } | ClientMessage::Ping { .. } => self.other.allow(now),
        };
        if !within {
            return self.reject(id, Rejection::new(ErrorCode::RateLimited, "over the rate limit"));
        }
        if let ClientMessage::Hello { version, token } = &msg {
            if *version != PROTOCOL_VERSION {
                let r = Rejection::new(
                    ErrorCode::UnsupportedVersion,
                    format!("version {version}; this server speaks {PROTOCOL_VERSION}"),
                );
                self.reject(None, r);
                return false;
            }
            self.greeted = true;
            self.can_control = access::may_control(self.shared.token.as_deref(), token.as_deref());
            return self.send(&ServerMessage::Welcome {
                version: PROTOCOL_VERSION,
                session: self.shared.hub.kind,
                can_control: self.can_control,
                token_required: self.shared.token.is_some(),
                limits: self.shared.limits,
            });
        }
        if !self.greeted {
            return self.reject(id, Rejection::new(ErrorCode::HelloRequired, "send hello first"));
        }
        if msg.is_control() && !self.can_control {
            let r =
                Rejection::new(ErrorCode::Unauthorized, "view-only: this server needs its token");
            return self.reject(id, r);
        }
        let hub = &self.shared.hub;
        match msg {
            ClientMessage::Hello { .. } => true,
            ClientMessage::Ping { id } => self.send(&ServerMessage::Pong { id }),
            ClientMessage::Command { id, mode, theta_d_deg } => {
                if mode.is_none() && theta_d_deg.is_none() {
                    let r =
                        Rejection::new(ErrorCode::Malformed, "a command needs mode or theta_d_deg");
                    return self.reject(Some(id), r);
                }
                match hub.command(mode, theta_d_deg) {
                    Ok(applied) => {
                        tracing::info!(
                            "tandem serve: [{} {}] command {id}: mode {} θ_d {}°",
                            self.id,
                            self.peer,
                            applied.mode.as_str(),
                            applied.theta_d_deg
                        );
                        self.send(&ServerMessage::Ack { id, applied })
                    }
                    Err(r) => self.reject(Some(id), r),
                }
            }
            ClientMessage::Head { t_ms, position, orientation } => {
                let t = t_ms / 1000.0;
                if t <= self.last_head_t {
                    let r = Rejection::new(ErrorCode::Malformed, "head t_ms must increase");
                    return self.reject(None, r);
                }
                self.last_head_t = t;
                let offset = hub.elapsed() - t;
                let offset = self.head_offset.map_or(offset, |o| o.min(offset));
                self.head_offset = Some(offset);
                let pose = XrPose { position, orientation, measured: t + offset };
                match hub.head(self.id, pose) {
                    Ok(()) => true,
                    Err(r) => self.reject(None, r),
                }
            }
            ClientMessage::HeadRelease => {
                hub.release_head(self.id);
                true
            }
            ClientMessage::CalibrationPoint { position } => {
                match hub.calibration_point(Vector3::from(position)) {
                    Ok((points, rms_m)) => {
                        self.send(&ServerMessage::CalibrationAck { points, rms_m })
                    }
                    Err(r) => self.reject(None, r),
                }
            }
            ClientMessage::CalibrationReset => {
                hub.calibration_reset();
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_paths_stay_under_the_root() {
        let root = Path::new("/srv/web");
        assert_eq!(resolve_static(root, "/"), Some(root.join("index.html")));
        assert_eq!(resolve_static(root, "/assets/app.js"), Some(root.join("assets/app.js")));
        // A doubled slash stays under the root.
        assert_eq!(resolve_static(root, "//etc/passwd"), Some(root.join("etc/passwd")));
        for bad in ["/../etc/passwd", "/a/../../b", "/%2e%2e/x", "/a\\b", "/./x"] {
            assert_eq!(resolve_static(root, bad), None, "{bad}");
        }
    }
}
