//! Scheduling of Tandem's threads (`docs/fri.md`, "Real-time scheduling"): the threads that
//! keep a robot cycle (the FRI link, the simulated KRC) and the ones that must yield to them
//! (the simulator's render threads).
//!
//! A time-shared (`SCHED_OTHER`) thread on a general-purpose kernel can be kept off its core
//! for milliseconds while it is runnable — preempted once, it may wait for the next scheduler
//! tick even behind a `SCHED_IDLE` thread — which at 1 kHz is a missed answer. The remedies
//! are the usual ones of real-time robotics stacks: the cycle thread under `SCHED_FIFO` with the
//! process's memory locked ([`make_current_thread_realtime`]), and the cycle thread and the
//! background work on different CPUs ([`pin_current_thread`]).
//!
//! Linux only for priority, pinning and timer slack; elsewhere those report
//! [`RtError::Unsupported`] or do nothing, as documented on each.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use thiserror::Error;

/// The `SCHED_FIFO` priorities a thread may be given.
pub const PRIORITIES: std::ops::RangeInclusive<u8> = 1..=99;

/// Why a thread could not be made real-time.
#[derive(Debug, Error)]
pub enum RtError {
    /// The priority is outside 1–99.
    #[error("real-time priority {0} is outside 1–99")]
    Priority(u8),
    /// The kernel refused `SCHED_FIFO`.
    #[error(
        "SCHED_FIFO at priority {priority} refused ({source}): the process needs CAP_SYS_NICE or an rtprio limit of at least {priority} (`ulimit -r`, /etc/security/limits.conf)"
    )]
    Scheduler {
        /// The requested priority.
        priority: u8,
        /// The system call's error.
        source: io::Error,
    },
    /// The kernel refused to lock the process's memory.
    #[error(
        "locking the process's memory refused ({0}): the process needs CAP_IPC_LOCK or a memlock limit large enough (`ulimit -l`, /etc/security/limits.conf)"
    )]
    LockMemory(io::Error),
    /// No CPU given to pin to.
    #[error("no CPU to pin the thread to")]
    NoCpu,
    /// The kernel refused the CPU set.
    #[error(
        "pinning the thread to CPU(s) {cpus:?} refused ({source}): is every CPU online and allowed to this process (`taskset -p $$`)?"
    )]
    Pin {
        /// The requested CPUs.
        cpus: Vec<usize>,
        /// The system call's error.
        source: io::Error,
    },
    /// Not available on this operating system.
    #[error("real-time scheduling is only implemented on Linux")]
    Unsupported,
}

/// Puts the calling thread under `SCHED_FIFO` at `priority` and locks the process's memory,
/// present and future (`mlockall`), so that the cycle neither waits for a time-shared thread
/// nor for a page fault. Threads the caller spawns afterwards inherit the policy.
pub fn make_current_thread_realtime(priority: u8) -> Result<(), RtError> {
    if !PRIORITIES.contains(&priority) {
        return Err(RtError::Priority(priority));
    }
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: i32::from(priority) };
        // SAFETY: plain system calls on the calling thread and process with valid arguments.
        let rc =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc != 0 {
            return Err(RtError::Scheduler { priority, source: io::Error::from_raw_os_error(rc) });
        }
        // SAFETY: as above.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            return Err(RtError::LockMemory(io::Error::last_os_error()));
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    Err(RtError::Unsupported)
}

/// How a cycle thread is scheduled: `SCHED_FIFO` at `rt_priority` (time-shared when `None`)
/// and pinned to `cpu` (any allowed CPU when `None`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Scheduling {
    /// The `SCHED_FIFO` priority, 1–99 ([`make_current_thread_realtime`]).
    pub rt_priority: Option<u8>,
    /// The CPU ([`pin_current_thread`]).
    pub cpu: Option<usize>,
}

impl Scheduling {
    /// Applies it to the calling thread: pinning first, then the priority.
    pub fn apply_to_current_thread(&self) -> Result<(), RtError> {
        if let Some(c) = self.cpu {
            pin_current_thread(&[c])?;
        }
        if let Some(p) = self.rt_priority {
            make_current_thread_realtime(p)?;
        }
        Ok(())
    }

    /// E.g. "SCHED_FIFO 50, CPU 0" or "time-shared", for a start-up line.
    pub fn describe(&self) -> String {
        let policy =
            self.rt_priority.map_or("time-shared".to_owned(), |p| format!("SCHED_FIFO {p}"));
        match self.cpu {
            Some(c) => format!("{policy}, CPU {c}"),
            None => policy,
        }
    }
}

/// The calling thread's scheduling policy and priority, e.g. `(libc::SCHED_FIFO, 50)`.
#[cfg(target_os = "linux")]
pub fn current_thread_policy() -> (i32, i32) {
    let mut policy = 0;
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: reads the calling thread's parameters into valid locals.
    unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    (policy, param.sched_priority)
}

/// The CPUs the calling thread may run on, in increasing order (empty where unknown).
pub fn allowed_cpus() -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; the call fills it.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        // SAFETY: a valid set of the size passed, for the calling thread.
        if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
            != 0
        {
            return Vec::new();
        }
        // SAFETY: CPU_ISSET reads the set in bounds (index below CPU_SETSIZE).
        (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
    }
    #[cfg(not(target_os = "linux"))]
    Vec::new()
}

/// Restricts the calling thread to `cpus` (threads it spawns afterwards inherit the set).
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), RtError> {
    if cpus.is_empty() {
        return Err(RtError::NoCpu);
    }
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed cpu_set_t is a valid empty set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in cpus {
            if c >= libc::CPU_SETSIZE as usize {
                return Err(RtError::Pin {
                    cpus: cpus.to_vec(),
                    source: io::ErrorKind::InvalidInput.into(),
                });
            }
            // SAFETY: index checked against CPU_SETSIZE just above.
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        // SAFETY: a valid set of the size passed, for the calling thread.
        if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0
        {
            return Err(RtError::Pin { cpus: cpus.to_vec(), source: io::Error::last_os_error() });
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    Err(RtError::Unsupported)
}

/// Lowers the calling thread's priority to the least there is: `SCHED_IDLE` on Linux (an
/// unprivileged process may do this to its own threads), falling back to nice +19; elsewhere
/// nothing. For background work beside a cycle thread.
pub fn lower_current_thread_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: plain system calls on the calling thread itself; a failure changes nothing.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        if libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) != 0 {
            libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 19);
        }
    }
}

/// Timers of the calling thread expire when asked, not up to 50 µs later (the kernel's
/// default slack for time-shared threads; real-time threads have none). Linux only.
pub fn precise_timers() {
    #[cfg(target_os = "linux")]
    // SAFETY: a plain system call on the calling thread; a failure keeps the default slack.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong);
    }
}

/// Blocks until `socket` has a datagram to read or `timeout` has passed (`true`: readable).
/// The wait is a high-resolution one (`ppoll`): a socket read timeout would be rounded up to
/// the kernel's tick (up to 4 ms), far coarser than a 1 ms cycle.
pub fn wait_readable(socket: &UdpSocket, timeout: Duration) -> io::Result<bool> {
    use std::os::fd::AsRawFd;
    let mut fd = libc::pollfd { fd: socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    #[cfg(target_os = "linux")]
    let rc = {
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().try_into().unwrap_or(libc::time_t::MAX),
            tv_nsec: timeout.subsec_nanos().into(),
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) }
    };
    // Elsewhere POSIX poll, to the millisecond rounded up.
    #[cfg(not(target_os = "linux"))]
    // SAFETY: one valid pollfd.
    let rc = unsafe {
        libc::poll(&mut fd, 1, timeout.as_nanos().div_ceil(1_000_000).min(i32::MAX as u128) as i32)
    };
    match rc {
        n if n > 0 => Ok(true),
        0 => Ok(false),
        _ => {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted { Ok(false) } else { Err(e) }
        }
    }
}

/// A datagram received with [`recv_stamped`].
#[derive(Debug, Clone, Copy)]
pub struct Received {
    /// Bytes copied into the buffer.
    pub len: usize,
    /// The sender.
    pub from: SocketAddr,
    /// When the datagram arrived at the socket (the kernel's stamp; the time of the call where
    /// the kernel gave none).
    pub arrived: Instant,
}

/// Asks the kernel to stamp each datagram's arrival on `socket` (`SO_TIMESTAMPNS`), for
/// [`recv_stamped`]. Linux only; elsewhere nothing (the stamps are then the receive time).
pub fn enable_arrival_stamps(socket: &UdpSocket) -> io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let on: libc::c_int = 1;
        // SAFETY: a valid int option of the right size on an open socket.
        let rc = unsafe {
            libc::setsockopt(
                socket.as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_TIMESTAMPNS,
                (&on as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if rc != 0 {
            return Err(io::Error::last_os_error());
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = socket;
    Ok(())
}

/// Receives one datagram like [`UdpSocket::recv_from`] (same blocking, timeout and error
/// behaviour) with the time it arrived at the socket: how long a datagram waited for its
/// reader (a late-scheduled thread) is then part of the latency it measures.
pub fn recv_stamped(socket: &UdpSocket, buf: &mut [u8]) -> io::Result<Received> {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: zeroed sockaddr_storage and msghdr are valid empty values.
        let mut addr: libc::sockaddr_storage = unsafe { std::mem::zeroed() };
        let mut iov = libc::iovec { iov_base: buf.as_mut_ptr().cast(), iov_len: buf.len() };
        // Room for one timespec control message, aligned for cmsghdr.
        let mut control = [0u64; 8];
        // SAFETY: as above.
        let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
        msg.msg_name = (&mut addr as *mut libc::sockaddr_storage).cast();
        msg.msg_namelen = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = control.as_mut_ptr().cast();
        msg.msg_controllen = std::mem::size_of_val(&control) as _;
        // SAFETY: every pointer in msg points to a live local of the stated size.
        let n = unsafe { libc::recvmsg(socket.as_raw_fd(), &mut msg, 0) };
        let now = Instant::now();
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        let mut stamp = None;
        // SAFETY: the CMSG macros walk the control buffer the kernel filled, within
        // msg_controllen; the payload is read unaligned.
        unsafe {
            let mut c = libc::CMSG_FIRSTHDR(&msg);
            while !c.is_null() {
                if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                    stamp =
                        Some(std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<libc::timespec>()));
                }
                c = libc::CMSG_NXTHDR(&msg, c);
            }
        }
        let from = socket_address(&addr).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                "datagram from an address of an unknown family",
            )
        })?;
        let arrived = stamp.and_then(|ts| now.checked_sub(age(ts)?)).unwrap_or(now);
        Ok(Received { len: n as usize, from, arrived })
    }
    #[cfg(not(target_os = "linux"))]
    {
        let (len, from) = socket.recv_from(buf)?;
        Ok(Received { len, from, arrived: Instant::now() })
    }
}

/// How long ago the wall-clock time `ts` was (`None`: in the future, or more than a second
/// ago, i.e. the wall clock was stepped in between).
#[cfg(target_os = "linux")]
fn age(ts: libc::timespec) -> Option<Duration> {
    let mut now = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut now) };
    let ns = |t: libc::timespec| i128::from(t.tv_sec) * 1_000_000_000 + i128::from(t.tv_nsec);
    let d = ns(now) - ns(ts);
    (0..=1_000_000_000).contains(&d).then(|| Duration::from_nanos(d as u64))
}

#[cfg(target_os = "linux")]
fn socket_address(a: &libc::sockaddr_storage) -> Option<SocketAddr> {
    use std::net::{Ipv4Addr, Ipv6Addr, SocketAddrV4, SocketAddrV6};
    match i32::from(a.ss_family) {
        libc::AF_INET => {
            // SAFETY: the family says the storage holds a sockaddr_in.
            let v4 = unsafe { &*(a as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>() };
            let ip = Ipv4Addr::from(u32::from_be(v4.sin_addr.s_addr));
            Some(SocketAddr::V4(SocketAddrV4::new(ip, u16::from_be(v4.sin_port))))
        }
        libc::AF_INET6 => {
            // SAFETY: the family says the storage holds a sockaddr_in6.
            let v6 = unsafe { &*(a as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>() };
            let ip = Ipv6Addr::from(v6.sin6_addr.s6_addr);
            let port = u16::from_be(v6.sin6_port);
            Some(SocketAddr::V6(SocketAddrV6::new(ip, port, v6.sin6_flowinfo, v6.sin6_scope_id)))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priorities_outside_1_to_99_are_refused() {
        for p in [0, 100, 255] {
            assert!(matches!(make_current_thread_realtime(p), Err(RtError::Priority(q)) if q == p));
        }
    }

    /// Where the process may (root, CAP_SYS_NICE, an rtprio limit), the thread is then under
    /// `SCHED_FIFO` at the priority asked for; where it may not, the error says what is missing.
    /// The other threads keep their policy.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_thread_becomes_fifo_or_says_why_not() {
        let before = current_thread_policy();
        let (result, policy) = std::thread::spawn(|| {
            let r = make_current_thread_realtime(7);
            (r, current_thread_policy())
        })
        .join()
        .unwrap();
        match result {
            Ok(()) => assert_eq!(policy, (libc::SCHED_FIFO, 7)),
            Err(e) => {
                let text = e.to_string();
                assert!(text.contains("CAP_SYS_NICE") || text.contains("CAP_IPC_LOCK"), "{text}");
            }
        }
        assert_eq!(current_thread_policy(), before);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_thread_pinned_to_one_allowed_cpu_runs_only_there() {
        let cpus = allowed_cpus();
        assert!(!cpus.is_empty());
        let last = *cpus.last().unwrap();
        let (seen, on) = std::thread::spawn(move || {
            pin_current_thread(&[last]).unwrap();
            // SAFETY: sched_getcpu has no preconditions.
            (allowed_cpus(), unsafe { libc::sched_getcpu() })
        })
        .join()
        .unwrap();
        assert_eq!((seen, on), (vec![last], last as i32));
        assert_eq!(allowed_cpus(), cpus, "the calling thread keeps its set");
        assert!(matches!(pin_current_thread(&[]), Err(RtError::NoCpu)));
        let e = std::thread::spawn(|| pin_current_thread(&[100_000])).join().unwrap();
        assert!(matches!(e, Err(RtError::Pin { .. })), "{e:?}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_background_thread_yields_to_everything() {
        let policy = std::thread::spawn(|| {
            lower_current_thread_priority();
            current_thread_policy().0
        })
        .join()
        .unwrap();
        let nice = std::thread::spawn(|| {
            lower_current_thread_priority();
            // SAFETY: reads the calling thread's nice value.
            unsafe { libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t) }
        })
        .join()
        .unwrap();
        assert!(policy == libc::SCHED_IDLE || nice == 19, "policy {policy}, nice {nice}");
    }

    #[test]
    fn a_wait_ends_with_a_datagram_or_at_its_timeout() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let t0 = Instant::now();
        assert!(!wait_readable(&rx, Duration::from_millis(3)).unwrap());
        assert!(t0.elapsed() >= Duration::from_millis(3));
        tx.send_to(b"x", rx.local_addr().unwrap()).unwrap();
        assert!(wait_readable(&rx, Duration::from_secs(5)).unwrap());
        let mut b = [0u8; 4];
        assert_eq!(rx.recv(&mut b).unwrap(), 1);
    }

    /// The arrival stamp is when the datagram reached the socket, not when it was read: a
    /// datagram read 20 ms after it was sent is stamped about 20 ms before the read; the data
    /// and the sender are those of `recv_from`, v4 and v6; a timeout is `recv_from`'s error.
    /// The kernel turns arrival stamping on a moment after the first socket asks for it (a
    /// deferred switch); until then a datagram is stamped when it is read, which the test
    /// waits out.
    #[test]
    fn a_stamped_receive_reports_arrival_data_and_sender() {
        for (rx_addr, tx_addr) in [("127.0.0.1:0", "127.0.0.1:0"), ("[::1]:0", "[::1]:0")] {
            let Ok(rx) = UdpSocket::bind(rx_addr) else { continue }; // no IPv6 loopback
            let tx = UdpSocket::bind(tx_addr).unwrap();
            enable_arrival_stamps(&rx).unwrap();
            let mut buf = [0u8; 64];
            let mut stamped_at_arrival = false;
            for _ in 0..50 {
                let sent = Instant::now();
                tx.send_to(b"hello", rx.local_addr().unwrap()).unwrap();
                std::thread::sleep(Duration::from_millis(20));
                let before_read = Instant::now();
                let r = recv_stamped(&rx, &mut buf).unwrap();
                assert_eq!((&buf[..r.len], r.from), (&b"hello"[..], tx.local_addr().unwrap()));
                assert!(r.arrived >= sent && r.arrived <= Instant::now(), "{r:?}");
                if before_read.saturating_duration_since(r.arrived) >= Duration::from_millis(15) {
                    stamped_at_arrival = true;
                    break;
                }
            }
            #[cfg(target_os = "linux")]
            assert!(stamped_at_arrival, "never stamped at arrival");
            rx.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
            let e = recv_stamped(&rx, &mut buf).unwrap_err();
            assert!(matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut), "{e}");
        }
    }
}
