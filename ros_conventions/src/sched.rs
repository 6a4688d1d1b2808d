//! Where a late loop iteration's time went, from the kernel's own accounting of the loop
//! thread (Linux): `clock_gettime(CLOCK_THREAD_CPUTIME_ID)` (time on a CPU, brought up to
//! date at the call), `/proc/thread-self/schedstat` (its second field: time runnable but
//! waiting for a CPU; the first field, CPU time, lags by up to a scheduler tick for a
//! running thread, so it is not used) and `getrusage(RUSAGE_THREAD)` (voluntary and
//! involuntary context switches).
//!
//! A stall is the interval between two consecutive calls of
//! [`crate::timing::LoopTimer::wait`] (one wait plus one iteration) that ended past the next
//! deadline, i.e. one that caused an overrun. Its wall time `W` splits into
//!
//! - `on_cpu`: the thread ran (our code, RustDDS's write path called from it, the spin wait);
//! - `runqueue`: it was runnable and waited for a CPU, i.e. another thread of this machine
//!   ran instead (another process, or the node's own DDS threads): preemption;
//! - `off_cpu = W - on_cpu - runqueue`, minus the sleep the timer itself planned: time the
//!   thread was neither running nor waiting for a CPU. With extra voluntary context switches
//!   (beyond one per `nanosleep` of the wait) it **blocked** (a lock, a full queue: e.g. a
//!   mutex held by a lower-priority thread, priority inversion); without any, nothing in the
//!   guest kept it off the CPU, so the time was taken **outside** it: the hypervisor did not
//!   run the virtual CPU (steal time; with `CONFIG_PARAVIRT_TIME_ACCOUNTING` the kernel
//!   removes stolen time from the thread's CPU time) or the timer fired late.
//!
//! A stall's cause is its largest part. Sampling costs one `clock_gettime`, one `pread` and
//! one `getrusage` per iteration (docs/benchmarks/2026-12-13-overrun-attribution.md); nothing allocates after [`ThreadSched::open`].

use std::time::Duration;

/// The kernel's counters of one thread at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SchedSample {
    /// Time spent on a CPU \[ns\] (`CLOCK_THREAD_CPUTIME_ID`; excludes stolen time).
    pub on_cpu_ns: u64,
    /// Time spent runnable, waiting for a CPU \[ns\] (schedstat field 2).
    pub run_delay_ns: u64,
    /// Voluntary context switches (the thread blocked or slept).
    pub voluntary: u64,
    /// Involuntary context switches (the thread was preempted).
    pub involuntary: u64,
}

/// Reader of the calling thread's counters. Open it on the thread it is to watch: the file
/// is that thread's own (`/proc/thread-self`).
#[derive(Debug)]
pub struct ThreadSched {
    #[cfg(target_os = "linux")]
    file: std::fs::File,
}

impl ThreadSched {
    /// The calling thread's reader, or an error where the kernel offers no per-thread
    /// scheduling statistics (not Linux, no `/proc`, `CONFIG_SCHED_INFO` off).
    pub fn open() -> std::io::Result<Self> {
        #[cfg(target_os = "linux")]
        {
            let mut s = ThreadSched {
                file: std::fs::File::open("/proc/thread-self/schedstat")?,
            };
            s.sample().map(|_| s).ok_or_else(|| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    "/proc/thread-self/schedstat is not `on_cpu run_delay slices`",
                )
            })
        }
        #[cfg(not(target_os = "linux"))]
        {
            Err(std::io::Error::new(
                std::io::ErrorKind::Unsupported,
                "per-thread scheduling statistics need Linux",
            ))
        }
    }

    /// The counters now; `None` if a read failed.
    pub fn sample(&mut self) -> Option<SchedSample> {
        #[cfg(target_os = "linux")]
        {
            use std::os::unix::fs::FileExt;
            let mut buf = [0u8; 96];
            let n = self.file.read_at(&mut buf, 0).ok()?;
            let (_, run_delay_ns) = parse_schedstat(&buf[..n])?;
            let mut ts = libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            };
            // SAFETY: ts is a valid out-parameter.
            if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } != 0 {
                return None;
            }
            let on_cpu_ns = ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64;
            // SAFETY: a zeroed rusage is a valid out-parameter; RUSAGE_THREAD is valid on Linux.
            let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
            if unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut ru) } != 0 {
                return None;
            }
            Some(SchedSample {
                on_cpu_ns,
                run_delay_ns,
                voluntary: ru.ru_nvcsw as u64,
                involuntary: ru.ru_nivcsw as u64,
            })
        }
        #[cfg(not(target_os = "linux"))]
        {
            None
        }
    }
}

/// The first two numbers of a schedstat line (`"263372 0 2\n"`), without allocating.
pub fn parse_schedstat(line: &[u8]) -> Option<(u64, u64)> {
    let mut fields = line
        .split(|b| b.is_ascii_whitespace())
        .filter(|f| !f.is_empty());
    let mut num = || -> Option<u64> {
        let f = fields.next()?;
        f.iter().try_fold(0u64, |acc, &b| {
            b.is_ascii_digit()
                .then(|| acc.checked_mul(10)?.checked_add(u64::from(b - b'0')))?
        })
    };
    Some((num()?, num()?))
}

/// Which part of a stall was largest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum StallCause {
    /// The loop thread was running.
    OnCpu,
    /// Runnable, waiting for a CPU (preempted by another thread of this machine).
    Runqueue,
    /// Off the CPU after extra voluntary context switches (blocked on a lock or queue).
    Blocked,
    /// Off the CPU with no extra voluntary switch: taken outside the guest (steal time)
    /// or a late timer.
    Unscheduled,
}

impl StallCause {
    pub const ALL: [StallCause; 4] = [
        StallCause::OnCpu,
        StallCause::Runqueue,
        StallCause::Blocked,
        StallCause::Unscheduled,
    ];

    /// Position in [`StallCause::ALL`] and in [`StallTotals`]' arrays.
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn as_str(self) -> &'static str {
        match self {
            StallCause::OnCpu => "on_cpu",
            StallCause::Runqueue => "runqueue",
            StallCause::Blocked => "blocked",
            StallCause::Unscheduled => "unscheduled",
        }
    }
}

/// One stall, decomposed (all in ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stall {
    /// Wall time of the interval (one wait and one iteration).
    pub wall_ns: u64,
    /// How far past the missed deadline the interval ended.
    pub late_ns: u64,
    pub on_cpu_ns: u64,
    pub runqueue_ns: u64,
    /// Off-CPU time beyond the planned sleep.
    pub off_cpu_ns: u64,
    /// Voluntary switches beyond one per planned sleep.
    pub extra_voluntary: u64,
    pub involuntary: u64,
}

impl Stall {
    /// The stall between two samples `wall` apart, of which the timer planned to sleep
    /// `planned_sleep` in `sleeps` calls.
    pub fn between(
        before: &SchedSample,
        after: &SchedSample,
        wall: Duration,
        late: Duration,
        planned_sleep: Duration,
        sleeps: u64,
    ) -> Stall {
        let wall_ns = wall.as_nanos() as u64;
        let on_cpu_ns = after.on_cpu_ns.saturating_sub(before.on_cpu_ns);
        let runqueue_ns = after.run_delay_ns.saturating_sub(before.run_delay_ns);
        let off = wall_ns.saturating_sub(on_cpu_ns + runqueue_ns);
        Stall {
            wall_ns,
            late_ns: late.as_nanos() as u64,
            on_cpu_ns,
            runqueue_ns,
            off_cpu_ns: off.saturating_sub(planned_sleep.as_nanos() as u64),
            extra_voluntary: after
                .voluntary
                .saturating_sub(before.voluntary)
                .saturating_sub(sleeps),
            involuntary: after.involuntary.saturating_sub(before.involuntary),
        }
    }

    /// What the off-CPU time was: blocked (extra voluntary switches) or unscheduled.
    pub fn off_cpu_cause(&self) -> StallCause {
        if self.extra_voluntary > 0 {
            StallCause::Blocked
        } else {
            StallCause::Unscheduled
        }
    }

    /// The largest part (ties: on CPU, then run queue, then off CPU).
    pub fn cause(&self) -> StallCause {
        let off = self.off_cpu_cause();
        if self.on_cpu_ns >= self.runqueue_ns && self.on_cpu_ns >= self.off_cpu_ns {
            StallCause::OnCpu
        } else if self.runqueue_ns >= self.off_cpu_ns {
            StallCause::Runqueue
        } else {
            off
        }
    }
}

/// Stalls since start: how many of each cause, and the time of each part summed over all
/// stalls (off-CPU time goes to `Blocked` or `Unscheduled` by the stall's voluntary
/// switches). Plain numbers, `Copy`: it travels in the diagnostics snapshot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StallTotals {
    pub count: u64,
    /// Stalls by cause, indexed as [`StallCause::ALL`].
    pub by_cause: [u64; 4],
    /// Time by part \[ns\], indexed as [`StallCause::ALL`].
    pub ns_by_part: [u64; 4],
    /// The latest end past a missed deadline \[ns\].
    pub max_late_ns: u64,
}

impl StallTotals {
    pub fn add(&mut self, s: &Stall) {
        self.count += 1;
        self.by_cause[s.cause().index()] += 1;
        self.ns_by_part[StallCause::OnCpu.index()] += s.on_cpu_ns;
        self.ns_by_part[StallCause::Runqueue.index()] += s.runqueue_ns;
        self.ns_by_part[s.off_cpu_cause().index()] += s.off_cpu_ns;
        self.max_late_ns = self.max_late_ns.max(s.late_ns);
    }

    pub fn stalls(&self, c: StallCause) -> u64 {
        self.by_cause[c.index()]
    }

    pub fn time(&self, c: StallCause) -> Duration {
        Duration::from_nanos(self.ns_by_part[c.index()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(on: u64, rq: u64, vol: u64, inv: u64) -> SchedSample {
        SchedSample {
            on_cpu_ns: on,
            run_delay_ns: rq,
            voluntary: vol,
            involuntary: inv,
        }
    }

    #[test]
    fn parses_the_kernel_line_and_rejects_others() {
        assert_eq!(parse_schedstat(b"263372 0 2\n"), Some((263372, 0)));
        assert_eq!(
            parse_schedstat(b"18446744073709551615 7 1"),
            Some((u64::MAX, 7))
        );
        assert_eq!(parse_schedstat(b"12"), None);
        assert_eq!(parse_schedstat(b""), None);
        assert_eq!(parse_schedstat(b"12 x3 4"), None);
        assert_eq!(
            parse_schedstat(b"18446744073709551616 0 0"),
            None,
            "overflow"
        );
    }

    #[test]
    fn decomposes_a_stall_and_names_its_largest_part() {
        let ms = Duration::from_millis;
        let before = sample(1_000, 500, 10, 3);
        // 5 ms interval, 0.9 ms of it the planned sleep (1 nanosleep): 3 ms on CPU.
        let s = Stall::between(
            &before,
            &sample(3_001_000, 500_500, 11, 3),
            ms(5),
            ms(3),
            Duration::from_micros(900),
            1,
        );
        assert_eq!(s.on_cpu_ns, 3_000_000);
        assert_eq!(s.runqueue_ns, 500_000);
        assert_eq!(s.off_cpu_ns, 5_000_000 - 3_500_000 - 900_000);
        assert_eq!((s.extra_voluntary, s.involuntary), (0, 0));
        assert_eq!(s.cause(), StallCause::OnCpu);
        // Mostly waiting for a CPU, after a preemption.
        let s = Stall::between(
            &before,
            &sample(51_000, 4_000_500, 11, 4),
            ms(5),
            ms(3),
            ms(0),
            1,
        );
        assert_eq!(s.cause(), StallCause::Runqueue);
        assert_eq!(s.involuntary, 1);
        // Off CPU with two voluntary switches where the timer slept once: blocked.
        let s = Stall::between(&before, &sample(51_000, 500, 12, 3), ms(5), ms(3), ms(1), 1);
        assert_eq!(s.extra_voluntary, 1);
        assert_eq!(s.off_cpu_ns, 5_000_000 - 50_000 - 1_000_000);
        assert_eq!(s.cause(), StallCause::Blocked);
        // The same time off CPU with only the planned sleep's switch: unscheduled.
        let s = Stall::between(&before, &sample(51_000, 500, 11, 3), ms(5), ms(3), ms(1), 1);
        assert_eq!(s.cause(), StallCause::Unscheduled);
        // Counters that went backwards (a reset thread) saturate at 0, not wrap.
        let s = Stall::between(&before, &sample(0, 0, 0, 0), ms(5), ms(3), ms(9), 1);
        assert_eq!((s.on_cpu_ns, s.runqueue_ns, s.off_cpu_ns), (0, 0, 0));
    }

    #[test]
    fn totals_count_causes_and_sum_parts() {
        let ms = Duration::from_millis;
        let before = sample(0, 0, 0, 0);
        let mut t = StallTotals::default();
        // (after, wall, late, planned sleep), one planned nanosleep each.
        for (after, wall, late, planned) in [
            (sample(4_000_000, 0, 1, 0), 5, 2, 0),
            (sample(0, 0, 3, 0), 7, 6, 1),
            (sample(0, 0, 1, 0), 3, 1, 1),
        ] {
            t.add(&Stall::between(
                &before,
                &after,
                ms(wall),
                ms(late),
                ms(planned),
                1,
            ));
        }
        assert_eq!(t.count, 3);
        assert_eq!(t.stalls(StallCause::OnCpu), 1);
        assert_eq!(t.stalls(StallCause::Blocked), 1);
        assert_eq!(t.stalls(StallCause::Unscheduled), 1);
        assert_eq!(t.stalls(StallCause::Runqueue), 0);
        assert_eq!(t.time(StallCause::OnCpu), ms(4));
        // First stall: 1 ms off CPU, no extra switch; third: 2 ms: unscheduled 3 ms.
        assert_eq!(t.time(StallCause::Unscheduled), ms(3));
        assert_eq!(t.time(StallCause::Blocked), ms(6));
        assert_eq!(t.max_late_ns, 6_000_000);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_calling_threads_counters_move_as_it_runs_and_sleeps() {
        let mut s = ThreadSched::open().expect("Linux with /proc");
        let a = s.sample().unwrap();
        let t = std::time::Instant::now();
        while t.elapsed() < Duration::from_millis(20) {
            std::hint::spin_loop();
        }
        std::thread::sleep(Duration::from_millis(5));
        let b = s.sample().unwrap();
        // Part of the 20 ms spin ran on a CPU or waited for one. Not all of it is counted:
        // time the hypervisor takes from the VM is neither (seen with both cores of a
        // 2-core VM busy with a parallel build: 3.0 ms on CPU + 4.5 ms waiting of 20 ms),
        // so the bound is 1 ms, which a counter that does not move cannot reach.
        assert!(
            b.on_cpu_ns - a.on_cpu_ns + (b.run_delay_ns - a.run_delay_ns) >= 1_000_000,
            "{a:?} -> {b:?}"
        );
        assert!(
            b.on_cpu_ns > a.on_cpu_ns,
            "the spin ran on a CPU: {a:?} -> {b:?}"
        );
        assert!(b.voluntary > a.voluntary, "the sleep is a voluntary switch");
        // Another thread's reader sees that thread, not this one.
        let other = std::thread::spawn(|| ThreadSched::open().unwrap().sample().unwrap())
            .join()
            .unwrap();
        assert!(other.on_cpu_ns < b.on_cpu_ns, "{other:?} vs {b:?}");
    }
}
