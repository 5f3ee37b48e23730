//! The UDP runner: recv → [`Link::handle`] → send, answering each measurement to its sender,
//! until the shutdown flag is set. Blocking `std::net` socket, one thread, no allocation in the
//! loop.

use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::link::{JointCommandSource, Link, LinkStats};
use crate::packet::DEFAULT_PORT;

/// Default listen address: loopback, FRI's port 49938. A real KRC needs the address of the
/// network card it is wired to.
pub const DEFAULT_LISTEN: SocketAddr =
    SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::LOCALHOST, DEFAULT_PORT));

/// Longest the runner blocks in `recv` before looking at the shutdown flag and the
/// measurement timeout.
const POLL: Duration = Duration::from_millis(10);

#[derive(Debug, Default)]
struct Shared {
    shutdown: AtomicBool,
    stats: Mutex<LinkStats>,
}

/// A cloneable handle to a running [`Runner`]: stop it, read its statistics live.
#[derive(Debug, Clone)]
pub struct RunnerHandle(Arc<Shared>);

impl RunnerHandle {
    /// Asks the runner to return from [`Runner::run`] (within ~10 ms).
    pub fn stop(&self) {
        self.0.shutdown.store(true, Ordering::Relaxed);
    }

    /// Whether a stop was requested.
    pub fn stopping(&self) -> bool {
        self.0.shutdown.load(Ordering::Relaxed)
    }

    /// The statistics as of the last cycle the runner published (it skips publishing, never
    /// waits, while a reader holds the lock).
    pub fn stats(&self) -> LinkStats {
        *self.0.stats.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A [`Link`] on a bound UDP socket.
#[derive(Debug)]
pub struct Runner {
    socket: UdpSocket,
    link: Link,
    shared: Arc<Shared>,
}

impl Runner {
    /// Binds `addr` (e.g. [`DEFAULT_LISTEN`], or port 0 for any free port).
    pub fn bind(addr: SocketAddr, link: Link) -> io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        tandem_rt::enable_arrival_stamps(&socket)?;
        Ok(Self { socket, link, shared: Arc::default() })
    }

    /// The bound address.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// A handle to stop the runner and read statistics from another thread.
    pub fn handle(&self) -> RunnerHandle {
        RunnerHandle(Arc::clone(&self.shared))
    }

    /// The link (statistics, latency histogram).
    pub fn link(&self) -> &Link {
        &self.link
    }

    /// Gives the link back.
    pub fn into_link(self) -> Link {
        self.link
    }

    /// Runs until [`RunnerHandle::stop`]: each datagram goes through the link and its answer is
    /// sent to the datagram's sender; the latency from the datagram's arrival at the socket
    /// (the kernel's stamp, so a late wake-up of this thread counts) to `send` returning is
    /// recorded. Transient socket errors in the loop (timeouts, interrupts, an ICMP "port
    /// unreachable" surfacing on `recv`) are ignored and failed sends counted; any other socket
    /// error ends the loop and is returned.
    pub fn run<S: JointCommandSource + ?Sized>(&mut self, source: &mut S) -> io::Result<()> {
        let mut buf = [0u8; 2048];
        while !self.shared.shutdown.load(Ordering::Relaxed) {
            let now = Instant::now();
            let wait = self
                .link
                .stale_deadline()
                .map_or(POLL, |d| d.saturating_duration_since(now).min(POLL))
                .max(Duration::from_micros(100));
            self.socket.set_read_timeout(Some(wait))?;
            match tandem_rt::recv_stamped(&self.socket, &mut buf) {
                Ok(r) => {
                    let t_in = r.arrived;
                    if let Ok(answer) = self.link.handle(&buf[..r.len], t_in, source) {
                        if self.socket.send_to(answer, r.from).is_ok() {
                            self.link.record_latency(t_in.elapsed());
                        } else {
                            self.link.record_send_error();
                        }
                        source.after_answer();
                    }
                }
                Err(e) if is_transient(&e) => {}
                Err(e) => return Err(e),
            }
            self.link.check_stale(Instant::now(), source);
            if let Ok(mut s) = self.shared.stats.try_lock() {
                *s = *self.link.stats();
            }
        }
        if let Ok(mut s) = self.shared.stats.lock() {
            *s = *self.link.stats();
        }
        Ok(())
    }
}

/// Errors a UDP receive loop sees in normal operation.
pub(crate) fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
            | io::ErrorKind::Interrupted
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionReset
    )
}
