//! Fixed-rate loop timing, as ros2_control's controller_manager does it: sleep to absolute
//! deadlines (`next = previous + period`), count overruns and skip whole periods when late,
//! and keep periodicity and execution-time statistics.
//!
//! The wait is sleep-then-spin: `std::thread::sleep` (nanosleep, typically 50–100 µs late on
//! a loaded Linux machine) until `spin_margin` before the deadline, then a busy wait with
//! `std::hint::spin_loop` for the rest. `spin_margin = 0` sleeps only.

use std::time::{Duration, Instant};

/// Absolute-deadline loop clock.
#[derive(Debug, Clone)]
pub struct LoopTimer {
    period: Duration,
    next: Instant,
    spin_margin: Duration,
    last_wake: Option<Instant>,
    /// Periods skipped because an iteration ended after the next deadline.
    pub overruns: u64,
    pub stats: LoopStats,
}

/// What one wait returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// The deadline this iteration belongs to.
    pub deadline: Instant,
    /// When the thread actually woke up.
    pub woke: Instant,
    /// Whole periods skipped before this one (0 when on time).
    pub skipped: u64,
}

impl LoopTimer {
    /// A timer whose first deadline is one period from now.
    pub fn new(period: Duration, spin_margin: Duration) -> Self {
        assert!(!period.is_zero(), "period must be > 0");
        LoopTimer {
            period,
            next: Instant::now() + period,
            spin_margin: spin_margin.min(period),
            last_wake: None,
            overruns: 0,
            stats: LoopStats::new(period),
        }
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// Change the period at run time; the next deadline is one new period from now.
    pub fn set_period(&mut self, period: Duration) {
        assert!(!period.is_zero(), "period must be > 0");
        self.period = period;
        self.spin_margin = self.spin_margin.min(period);
        self.next = Instant::now() + period;
        self.last_wake = None;
        self.stats = LoopStats::new(period);
    }

    /// Wait for the next deadline. If the previous iteration ran past one or more deadlines,
    /// those periods are skipped (counted in `overruns`) and the wait is for the first
    /// deadline still ahead. Returns `None` as soon as `stop()` is true.
    pub fn wait(&mut self, stop: impl Fn() -> bool) -> Option<Tick> {
        let now = Instant::now();
        let mut skipped = 0;
        if now > self.next {
            // Late: the deadline passed while the last iteration ran. Skip to the first
            // deadline still ahead, on the same grid (controller_manager: ceil(late/period)).
            let late = (now - self.next).as_nanos();
            let p = self.period.as_nanos();
            skipped = late.div_ceil(p) as u64;
            self.next += self.period * skipped as u32;
            self.overruns += skipped;
        }
        let deadline = self.next;
        // Sleep in chunks so a stop request is honoured within ~10 ms.
        loop {
            if stop() {
                return None;
            }
            let now = Instant::now();
            if now + self.spin_margin >= deadline {
                break;
            }
            let remaining = deadline - now - self.spin_margin;
            std::thread::sleep(remaining.min(Duration::from_millis(10)));
        }
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let woke = Instant::now();
        if let Some(prev) = self.last_wake {
            self.stats.add_period(woke - prev);
        }
        self.stats
            .add_wake_latency(woke.saturating_duration_since(deadline));
        self.last_wake = Some(woke);
        self.next = deadline + self.period;
        Some(Tick {
            deadline,
            woke,
            skipped,
        })
    }

    /// Record the execution time of the iteration that started at `tick`.
    pub fn end_iteration(&mut self, tick: &Tick) {
        self.stats.add_exec(tick.woke.elapsed());
    }
}

/// Running statistics over a window (reset by the diagnostics publisher).
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStats {
    nominal: Duration,
    /// Iterations in the window.
    pub count: u64,
    /// Actual period minus nominal [s]: sum, sum of squares, min, max.
    pub period_err_sum: f64,
    pub period_err_sq: f64,
    pub period_err_min: f64,
    pub period_err_max: f64,
    /// Execution time [s]: sum, sum of squares, max.
    pub exec_sum: f64,
    pub exec_sq: f64,
    pub exec_max: f64,
    pub exec_count: u64,
    /// Wake-up latency after the deadline [s]: max.
    pub wake_max: f64,
}

impl LoopStats {
    pub fn new(nominal: Duration) -> Self {
        LoopStats {
            nominal,
            count: 0,
            period_err_sum: 0.0,
            period_err_sq: 0.0,
            period_err_min: f64::INFINITY,
            period_err_max: f64::NEG_INFINITY,
            exec_sum: 0.0,
            exec_sq: 0.0,
            exec_max: 0.0,
            exec_count: 0,
            wake_max: 0.0,
        }
    }

    pub fn add_period(&mut self, actual: Duration) {
        let err = actual.as_secs_f64() - self.nominal.as_secs_f64();
        self.count += 1;
        self.period_err_sum += err;
        self.period_err_sq += err * err;
        self.period_err_min = self.period_err_min.min(err);
        self.period_err_max = self.period_err_max.max(err);
    }

    pub fn add_exec(&mut self, exec: Duration) {
        let e = exec.as_secs_f64();
        self.exec_count += 1;
        self.exec_sum += e;
        self.exec_sq += e * e;
        self.exec_max = self.exec_max.max(e);
    }

    pub fn add_wake_latency(&mut self, late: Duration) {
        self.wake_max = self.wake_max.max(late.as_secs_f64());
    }

    /// Mean and standard deviation of (actual period - nominal) [s].
    pub fn period_error_mean_std(&self) -> (f64, f64) {
        mean_std(self.period_err_sum, self.period_err_sq, self.count)
    }

    /// Mean and standard deviation of the execution time [s].
    pub fn exec_mean_std(&self) -> (f64, f64) {
        mean_std(self.exec_sum, self.exec_sq, self.exec_count)
    }

    /// Start a new window.
    pub fn reset(&mut self) {
        *self = LoopStats::new(self.nominal);
    }
}

fn mean_std(sum: f64, sq: f64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let k = n as f64;
    let mean = sum / k;
    (mean, (sq / k - mean * mean).max(0.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_to_absolute_deadlines_and_keeps_the_grid() {
        let period = Duration::from_millis(2);
        let mut t = LoopTimer::new(period, Duration::from_micros(200));
        let first = t.wait(|| false).unwrap();
        let mut last = first.deadline;
        let mut skipped = 0;
        for _ in 0..20 {
            let tick = t.wait(|| false).unwrap();
            // On a loaded machine a wake-up can miss a deadline; the next one is then a
            // whole number of periods later, never off the grid.
            assert_eq!(
                tick.deadline - last,
                period * (1 + tick.skipped as u32),
                "deadlines on the grid"
            );
            assert!(tick.woke >= tick.deadline, "never early");
            skipped += tick.skipped;
            last = tick.deadline;
        }
        assert_eq!(t.overruns, skipped);
        assert_eq!(t.stats.count, 20);
    }

    #[test]
    fn a_late_iteration_skips_whole_periods_and_counts_them() {
        let period = Duration::from_millis(2);
        let mut t = LoopTimer::new(period, Duration::ZERO);
        let a = t.wait(|| false).unwrap();
        std::thread::sleep(Duration::from_millis(7)); // past the next 3+ deadlines
        let before = Instant::now();
        let b = t.wait(|| false).unwrap();
        assert!(b.skipped >= 3, "{b:?}");
        assert!(b.deadline >= before, "waits for a deadline still ahead");
        assert_eq!(t.overruns, b.skipped);
        let periods = (b.deadline - a.deadline).as_nanos() / period.as_nanos();
        assert_eq!(
            (b.deadline - a.deadline).as_nanos() % period.as_nanos(),
            0,
            "still on the grid"
        );
        assert_eq!(periods as u64, b.skipped + 1);
    }

    #[test]
    fn stop_interrupts_the_wait() {
        let mut t = LoopTimer::new(Duration::from_secs(3600), Duration::ZERO);
        assert!(t.wait(|| true).is_none());
    }

    #[test]
    fn stats_mean_and_std() {
        let mut s = LoopStats::new(Duration::from_millis(1));
        s.add_period(Duration::from_micros(900));
        s.add_period(Duration::from_micros(1100));
        let (m, sd) = s.period_error_mean_std();
        assert!(m.abs() < 1e-12 && (sd - 100e-6).abs() < 1e-9);
        assert!((s.period_err_min + 100e-6).abs() < 1e-12);
    }
}
