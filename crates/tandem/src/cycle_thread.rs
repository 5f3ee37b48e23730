//! `--rt-priority` and `--cpu`: how a command schedules the thread that keeps the robot cycle
//! (the FRI link's, the simulated KRC's), docs/fri.md "Real-time scheduling".

use anyhow::Context;

/// Scheduling of the cycle thread.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CycleThread {
    /// Run the cycle thread under SCHED_FIFO at this priority (1–99), with the process's
    /// memory locked; needs CAP_SYS_NICE (and CAP_IPC_LOCK) or matching rtprio/memlock limits.
    /// Without it the thread is time-shared.
    #[arg(long, value_name = "1-99", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Pin the cycle thread to this CPU (see `taskset -p $$` for the CPUs this shell may use).
    #[arg(long, value_name = "CPU")]
    pub cpu: Option<usize>,
}

impl CycleThread {
    /// The CPU the cycle thread runs on: `--cpu`, or, when the process also does background
    /// work that must keep off it (the simulator's render threads) and two or more CPUs are
    /// allowed, the first of them.
    pub fn cpu(&self, background_work: bool) -> Option<usize> {
        self.cpu.or_else(|| {
            let cpus = tandem_rt::allowed_cpus();
            (background_work && cpus.len() >= 2).then(|| cpus[0])
        })
    }

    /// Whether either option was given.
    pub fn requested(&self) -> bool {
        self.rt_priority.is_some() || self.cpu.is_some()
    }

    /// The scheduling of the cycle thread, pinned to `cpu` (from [`Self::cpu`]).
    pub fn scheduling(&self, cpu: Option<usize>) -> tandem_rt::Scheduling {
        tandem_rt::Scheduling { rt_priority: self.rt_priority, cpu }
    }

    /// Applies the options to the calling thread, pinned to `cpu` (from [`Self::cpu`]).
    pub fn apply(&self, cpu: Option<usize>) -> anyhow::Result<()> {
        self.scheduling(cpu).apply_to_current_thread().context("--rt-priority / --cpu")
    }

    /// How the cycle thread runs, for a start-up line.
    pub fn describe(&self, cpu: Option<usize>) -> String {
        self.scheduling(cpu).describe()
    }
}
