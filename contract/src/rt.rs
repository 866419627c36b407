//! Real-time plumbing for the loop processes: CLOCK_MONOTONIC time, absolute sleeps with
//! `clock_nanosleep(TIMER_ABSTIME)`, and the real-time profile (SCHED_FIFO, mlockall, CPU
//! affinity, timer slack, /dev/cpu_dma_latency). Each setting the OS refuses falls back with one
//! warning line; [`RtApplied`] records what is in effect.

/// CLOCK_MONOTONIC now [ns].
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `t_ns` (absolute; restarts after signals).
#[inline]
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if r != libc::EINTR {
            return;
        }
    }
}

/// The real-time profile of the rig's processes. Plain data: a scenario's `[rig.rt]` table is
/// mapped onto it by each process (the contract does not know the scenario format).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtProfile {
    /// Use the real-time profile at all.
    pub enabled: bool,
    /// SCHED_FIFO priorities (1–99): plant loop > controller loop > supervisor monitor.
    pub plant_priority: u8,
    pub controller_priority: u8,
    pub supervisor_priority: u8,
    /// CPU for plant and controller (same CPU measured best on this machine kind); `None` = any.
    pub plant_cpu: Option<usize>,
    pub controller_cpu: Option<usize>,
    /// Hold /dev/cpu_dma_latency at 0 for the run.
    pub dma_latency_zero: bool,
    /// PR_SET_TIMERSLACK in ns.
    pub timer_slack_ns: u64,
}

impl Default for RtProfile {
    fn default() -> Self {
        RtProfile {
            enabled: false,
            plant_priority: 80,
            controller_priority: 70,
            supervisor_priority: 50,
            plant_cpu: Some(1),
            controller_cpu: Some(1),
            dma_latency_zero: true,
            timer_slack_ns: 1,
        }
    }
}

/// What the OS accepted.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct RtApplied {
    pub sched_fifo_priority: Option<u8>,
    pub mlockall: bool,
    pub cpu: Option<usize>,
    pub timer_slack_ns: Option<u64>,
    pub dma_latency_zero: bool,
    /// One line per refused setting.
    pub warnings: Vec<String>,
    /// Keeps /dev/cpu_dma_latency open: the kernel honours the request while the fd is open.
    dma_fd: Option<i32>,
}

impl RtApplied {
    pub fn flags(&self) -> u32 {
        use crate::payload::rt_flags::*;
        let mut f = 0;
        if self.sched_fifo_priority.is_some() {
            f |= SCHED_FIFO;
        }
        if self.mlockall {
            f |= MLOCKALL;
        }
        if self.cpu.is_some() {
            f |= AFFINITY;
        }
        if self.timer_slack_ns.is_some() {
            f |= TIMER_SLACK;
        }
        if self.dma_latency_zero {
            f |= DMA_LATENCY;
        }
        f
    }
}

impl Drop for RtApplied {
    fn drop(&mut self) {
        if let Some(fd) = self.dma_fd.take() {
            // SAFETY: fd was opened by us and is closed once.
            unsafe { libc::close(fd) };
        }
    }
}

fn errno_text() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies the profile to the calling thread (priority, affinity, slack) and process (mlockall,
/// DMA latency). `priority` and `cpu` are this process's. Never fails: refusals become warnings.
pub fn apply(cfg: &RtProfile, priority: u8, cpu: Option<usize>) -> RtApplied {
    let mut a = RtApplied::default();
    if !cfg.enabled {
        return a;
    }
    // SAFETY: plain syscalls with valid arguments.
    unsafe {
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 {
            a.mlockall = true;
        } else {
            a.warnings.push(format!("mlockall refused ({}): page faults may add latency", errno_text()));
        }
        if libc::prctl(libc::PR_SET_TIMERSLACK, cfg.timer_slack_ns as libc::c_ulong, 0, 0, 0) == 0 {
            a.timer_slack_ns = Some(cfg.timer_slack_ns);
        } else {
            a.warnings.push(format!("PR_SET_TIMERSLACK refused ({})", errno_text()));
        }
        if let Some(c) = cpu {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(c, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                a.cpu = Some(c);
            } else {
                a.warnings.push(format!("CPU affinity to CPU {c} refused ({})", errno_text()));
            }
        }
        if cfg.dma_latency_zero {
            let fd = libc::open(c"/dev/cpu_dma_latency".as_ptr(), libc::O_WRONLY);
            if fd >= 0 {
                let zero: i32 = 0;
                if libc::write(fd, (&zero as *const i32).cast(), 4) == 4 {
                    a.dma_latency_zero = true;
                    a.dma_fd = Some(fd);
                } else {
                    a.warnings.push(format!("/dev/cpu_dma_latency write refused ({})", errno_text()));
                    libc::close(fd);
                }
            } else {
                a.warnings.push(format!("/dev/cpu_dma_latency not available ({})", errno_text()));
            }
        }
    }
    match set_fifo(priority) {
        Ok(()) => a.sched_fifo_priority = Some(priority),
        Err(e) => a.warnings.push(format!("SCHED_FIFO priority {priority} refused ({e}): running at normal priority")),
    }
    a
}

/// SCHED_FIFO at `priority` for the calling thread.
pub fn set_fifo(priority: u8) -> Result<(), String> {
    // SAFETY: pthread_self has no preconditions.
    set_fifo_of(unsafe { libc::pthread_self() }, priority)
}

/// SCHED_FIFO at `priority` for another thread of this process (an I/O thread that serves the
/// tick, e.g. a bus's send and receive threads). `thread` must be a live, joinable thread (from
/// `std::os::unix::thread::JoinHandleExt::as_pthread_t` of a handle not yet joined).
pub fn set_fifo_of(thread: libc::pthread_t, priority: u8) -> Result<(), String> {
    let p = libc::sched_param { sched_priority: i32::from(priority) };
    // SAFETY: valid sched_param; the caller guarantees `thread` is a live thread of this process.
    let r = unsafe { libc::pthread_setschedparam(thread, libc::SCHED_FIFO, &p) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(r).to_string())
    }
}

/// Back to SCHED_OTHER for the calling thread (report writing and plotting run there).
pub fn set_normal() {
    let p = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid sched_param for the calling thread.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &p) };
}

/// Names of the settings in a [`crate::payload::rt_flags`] bit set.
pub fn flag_names(flags: u32) -> Vec<&'static str> {
    use crate::payload::rt_flags::*;
    [
        (SCHED_FIFO, "sched_fifo"),
        (MLOCKALL, "mlockall"),
        (AFFINITY, "cpu_affinity"),
        (TIMER_SLACK, "timer_slack"),
        (DMA_LATENCY, "cpu_dma_latency_0"),
    ]
    .into_iter()
    .filter(|(b, _)| flags & b != 0)
    .map(|(_, n)| n)
    .collect()
}

/// The environment variable a parent sets to its own pid for a child that is to die with it
/// ([`die_with_parent`]).
pub const PARENT_PID_ENV: &str = "WMR_PARENT_PID";

/// For a process started by the supervisor: ask the kernel for SIGTERM when the parent dies,
/// so no child outlives it. Returns false if the parent is already gone: the parent pid is no
/// longer the one the parent gave ([`PARENT_PID_ENV`]). A dead parent's child is adopted by
/// the nearest subreaper (systemd, tini, a CI runner), not always by pid 1, so comparing with
/// 1 misses it; without the variable that is all there is to compare with.
pub fn die_with_parent() -> bool {
    // SAFETY: plain prctl/getppid calls.
    let ppid = unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        libc::getppid()
    };
    let given = std::env::var(PARENT_PID_ENV).ok().and_then(|v| v.parse::<i32>().ok());
    parent_alive(ppid, given)
}

/// Whether the parent of pid `ppid` now is the one that started us (`given`, else: not init).
fn parent_alive(ppid: i32, given: Option<i32>) -> bool {
    match given {
        Some(p) => ppid == p,
        None => ppid != 1,
    }
}

/// Touches `bytes` of stack so the loop never takes a page fault growing it (with mlockall).
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    let mut buf = [0u8; 256 * 1024];
    let n = bytes.min(buf.len());
    for i in (0..n).step_by(4096) {
        // SAFETY: in bounds; volatile so the writes are not optimised away.
        unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&buf);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adopted by a subreaper (not pid 1) after the parent died: gone all the same.
    #[test]
    fn a_parent_is_the_one_that_gave_its_pid() {
        assert!(parent_alive(4242, Some(4242)));
        assert!(!parent_alive(777, Some(4242)), "a subreaper adopted us");
        assert!(!parent_alive(1, Some(4242)));
        assert!(parent_alive(777, None) && !parent_alive(1, None));
    }

    #[test]
    fn sleep_until_is_absolute() {
        let t0 = now_ns();
        sleep_until_ns(t0 + 2_000_000);
        assert!(now_ns() >= t0 + 2_000_000);
        // a past deadline returns at once (no relative interpretation)
        sleep_until_ns(t0);
    }

    #[test]
    fn disabled_profile_changes_nothing() {
        let a = apply(&RtProfile::default(), 10, Some(0));
        assert_eq!(a.flags(), 0);
        assert!(a.warnings.is_empty());
    }
}
