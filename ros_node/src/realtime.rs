//! Real-time settings of a loop thread (the controller's control thread; `loop_bench`'s
//! bare loop, so that the two compare under the same settings), opt-in through the environment (as
//! ros2_control's controller_manager does with its thread priority, CPU affinity and
//! `lock_memory`), each falling back with a logged warning when the system does not permit
//! it (no `CAP_SYS_NICE` / `RLIMIT_RTPRIO`, no `CAP_IPC_LOCK` / `RLIMIT_MEMLOCK`):
//!
//! - `FARC_RT_PRIORITY=N` (1..=99): `SCHED_FIFO` at priority N for the control thread. The
//!   loop sleeps to its deadlines and busy-waits only `spin_margin_us` before each, so it
//!   leaves the core to others between periods.
//! - `FARC_CPU=K`: pin the control thread to CPU K.
//! - `FARC_LOCK_MEMORY=1`: `mlockall(MCL_CURRENT | MCL_FUTURE)`, no page faults in the loop.
//!
//! Environment variables rather than ROS parameters for now (docs/benchmarks/2026-12-13-dds-loop.md, "Improvements", says why).

fn env_u32(name: &str) -> Option<u32> {
    let v = std::env::var(name).ok()?;
    match v.trim().parse() {
        Ok(n) => Some(n),
        Err(_) => {
            log::warn!("{name}={v:?} is not a number; ignored");
            None
        }
    }
}

fn errno() -> std::io::Error {
    std::io::Error::last_os_error()
}

/// Apply the settings to the calling thread (call it first thing on the control thread).
pub fn configure_control_thread() {
    if env_u32("FARC_LOCK_MEMORY").is_some_and(|v| v != 0) {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            log::info!("memory locked (mlockall)");
        } else {
            log::warn!("mlockall failed ({}); continuing unlocked", errno());
        }
    }
    if let Some(cpu) = env_u32("FARC_CPU") {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET indexes inside it.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu as usize, &mut set);
            libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) == 0
        };
        if ok {
            log::info!("control thread pinned to CPU {cpu}");
        } else {
            log::warn!(
                "cannot pin the control thread to CPU {cpu} ({}); not pinned",
                errno()
            );
        }
    }
    if let Some(prio) = env_u32("FARC_RT_PRIORITY").filter(|&p| p > 0) {
        let param = libc::sched_param {
            sched_priority: prio.min(99) as i32,
        };
        // SAFETY: pthread_self is always valid; param is a valid sched_param.
        let rc =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            log::info!(
                "control thread: SCHED_FIFO priority {}",
                param.sched_priority
            );
        } else {
            log::warn!(
                "cannot set SCHED_FIFO priority {} ({}); running with normal scheduling",
                param.sched_priority,
                std::io::Error::from_raw_os_error(rc)
            );
        }
    }
}
