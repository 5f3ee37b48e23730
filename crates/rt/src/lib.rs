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
use std::net::UdpSocket;
use std::time::Duration;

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
    #[error("pinning the thread to CPU(s) {cpus:?} refused ({source}): is every CPU online and allowed to this process (`taskset -p $$`)?")]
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
        let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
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
                return Err(RtError::Pin { cpus: cpus.to_vec(), source: io::ErrorKind::InvalidInput.into() });
            }
            // SAFETY: index checked against CPU_SETSIZE just above.
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        // SAFETY: a valid set of the size passed, for the calling thread.
        if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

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
}
