//! Tandem's operator interface (docs/interface.md): a server that runs a controller session
//! (the simulator, or the live runtime) and serves the web page — a live 3-D view and control
//! panel on a desktop, the mixed-reality mode menu in a WebXR headset, whose viewer pose then
//! becomes the controller's head input.
//!
//! - [`protocol`]: the versioned WebSocket messages and their strict parsing;
//! - [`access`]: the token rule of non-loopback binds;
//! - [`limits`]: per-connection rate limits and server caps;
//! - [`calibration`]: headset reference space → robot world, and viewer pose → head sample;
//! - [`session`]: the [`Session`] trait, its driver thread and the hub connections share;
//! - [`state`]: the `state` snapshot every page receives;
//! - [`sim_session`]: the simulated session (a scenario in real time, looped);
//! - [`runtime_session`]: the live-inputs session over the real-time runtime;
//! - [`server`]: HTTP (page, `/healthz`) and WebSocket on std sockets;
//! - [`tls`]: HTTPS/WSS (`--tls`): the certificate, generated once and kept, or the user's;
//! - [`page`]: the built page, from disk or built into the binary.

pub mod access;
pub mod calibration;
pub mod limits;
pub mod page;
pub mod protocol;
pub mod runtime_session;
pub mod server;
pub mod session;
pub mod sim_session;
pub mod state;
pub mod tls;

pub use calibration::Calibration;
pub use limits::Limits;
pub use page::Page;
pub use server::{ServeError, Server, ServerConfig};
pub use session::{Session, SessionError, View};
pub use tls::{Tls, TlsSource};

/// The built page's folder, as laid out in the source tree (`web/dist`).
pub fn default_web_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../web/dist")
}
