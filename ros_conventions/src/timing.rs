//! Fixed-rate loop timing, as ros2_control's controller_manager does it: sleep to absolute
//! deadlines (`next = previous + period`), count overruns and skip whole periods when late,
//! and keep periodicity and execution-time statistics.
//!
//! The wait is sleep-then-spin: `std::thread::sleep` (nanosleep, typically 50–100 µs late on
//! a loaded Linux machine) until `spin_margin` before the deadline, then a busy wait with
//! `std::hint::spin_loop` for the rest. `spin_margin = 0` sleeps only.
//!
//! Besides the windowed mean/std/max of [`LoopStats`], the timer keeps cumulative
//! fixed-size [`Histogram`]s of the period error, the execution time and the wake-up latency
//! since start ([`LoopHistograms`]): percentiles (median, p99, p99.9) of a whole run without
//! storing samples and without allocating in the loop.
//!
//! With [`LoopTimer::attribute_stalls`], every wait also samples the thread's scheduling
//! counters ([`crate::sched`]), and each interval that caused an overrun is decomposed into
//! time on the CPU, in the run queue, blocked and taken outside the guest ([`StallTotals`]).

use std::time::{Duration, Instant};

use crate::sched::{SchedSample, Stall, StallTotals, ThreadSched};

/// Absolute-deadline loop clock.
#[derive(Debug)]
pub struct LoopTimer {
    period: Duration,
    next: Instant,
    spin_margin: Duration,
    last_wake: Option<Instant>,
    /// Periods skipped because an iteration ended after the next deadline.
    pub overruns: u64,
    pub stats: LoopStats,
    /// Cumulative distributions since start (not reset with `stats`).
    pub hist: LoopHistograms,
    /// Overrun intervals decomposed, since start (empty unless [`Self::attribute_stalls`]).
    pub stalls: StallTotals,
    sched: Option<ThreadSched>,
    /// The counters at the last `wait` entry, when it was, and the sleep planned after it.
    last_sample: Option<(SchedSample, Instant, Duration, u64)>,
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
            hist: LoopHistograms::new(period),
            stalls: StallTotals::default(),
            sched: None,
            last_sample: None,
        }
    }

    /// Decompose every overrun into where its time went (on the calling thread, which must
    /// be the loop's thread). Returns whether the kernel offers the counters; without them
    /// the timer runs as before and `stalls` stays empty.
    pub fn attribute_stalls(&mut self) -> std::io::Result<()> {
        self.sched = Some(ThreadSched::open()?);
        self.last_sample = None;
        Ok(())
    }

    /// Whether stalls are being attributed.
    pub fn attributes_stalls(&self) -> bool {
        self.sched.is_some()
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
        self.hist = LoopHistograms::new(period);
        self.stalls = StallTotals::default();
        self.last_sample = None;
    }

    /// Wait for the next deadline. If the previous iteration ran past one or more deadlines,
    /// those periods are skipped (counted in `overruns`) and the wait is for the first
    /// deadline still ahead. Returns `None` as soon as `stop()` is true.
    pub fn wait(&mut self, stop: impl Fn() -> bool) -> Option<Tick> {
        let now = Instant::now();
        let sample = self.sched.as_mut().and_then(ThreadSched::sample);
        let mut skipped = 0;
        if now > self.next {
            if let (Some(after), Some((before, at, planned, sleeps))) = (sample, self.last_sample) {
                self.stalls.add(&Stall::between(
                    &before,
                    &after,
                    now - at,
                    now - self.next,
                    planned,
                    sleeps,
                ));
            }
            // Late: the deadline passed while the last iteration ran. Skip to the first
            // deadline still ahead, on the same grid (controller_manager: ceil(late/period)).
            let late = (now - self.next).as_nanos();
            let p = self.period.as_nanos();
            skipped = late.div_ceil(p) as u64;
            self.next += self.period * skipped as u32;
            self.overruns += skipped;
        }
        let deadline = self.next;
        let planned_sleep = deadline
            .checked_sub(self.spin_margin)
            .map_or(Duration::ZERO, |t| t.saturating_duration_since(now));
        let mut sleeps = 0;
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
            sleeps += 1;
        }
        self.last_sample = sample.map(|s| (s, now, planned_sleep, sleeps));
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let woke = Instant::now();
        if let Some(prev) = self.last_wake {
            self.stats.add_period(woke - prev);
            self.hist.add_period(woke - prev);
        }
        let late = woke.saturating_duration_since(deadline);
        self.stats.add_wake_latency(late);
        self.hist.wake.add(late.as_nanos() as i64);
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
        let exec = tick.woke.elapsed();
        self.stats.add_exec(exec);
        self.hist.exec.add(exec.as_nanos() as i64);
    }
}

/// A histogram of values in ns with uniform bins over `[lo, hi)`, plus counts below and
/// above, the exact minimum and maximum, sum and sum of squares. The bins are allocated once
/// by [`Histogram::new`]; [`Histogram::add`] never allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    lo_ns: i64,
    bin_ns: i64,
    counts: Box<[u32]>,
    below: u64,
    above: u64,
    count: u64,
    min_ns: i64,
    max_ns: i64,
    sum: f64,
    sum_sq: f64,
}

impl Histogram {
    /// Bins of `bin_ns` from `lo_ns` to at least `hi_ns`.
    pub fn new(lo_ns: i64, hi_ns: i64, bin_ns: i64) -> Self {
        assert!(bin_ns > 0 && hi_ns > lo_ns, "bad histogram range");
        let bins = (hi_ns - lo_ns).div_euclid(bin_ns) as usize + 1;
        Histogram {
            lo_ns,
            bin_ns,
            counts: vec![0; bins].into_boxed_slice(),
            below: 0,
            above: 0,
            count: 0,
            min_ns: i64::MAX,
            max_ns: i64::MIN,
            sum: 0.0,
            sum_sq: 0.0,
        }
    }

    pub fn add(&mut self, x_ns: i64) {
        self.count += 1;
        self.min_ns = self.min_ns.min(x_ns);
        self.max_ns = self.max_ns.max(x_ns);
        let x = x_ns as f64;
        self.sum += x;
        self.sum_sq += x * x;
        if x_ns < self.lo_ns {
            self.below += 1;
            return;
        }
        let i = ((x_ns - self.lo_ns) / self.bin_ns) as usize;
        match self.counts.get_mut(i) {
            Some(c) => *c = c.saturating_add(1),
            None => self.above += 1,
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// Exact minimum and maximum \[ns\] (None when empty).
    pub fn min_max(&self) -> Option<(i64, i64)> {
        (self.count > 0).then_some((self.min_ns, self.max_ns))
    }

    /// Mean and standard deviation \[ns\] (NaN when empty).
    pub fn mean_std(&self) -> (f64, f64) {
        mean_std(self.sum, self.sum_sq, self.count)
    }

    /// The `p`-quantile (0..=1) \[ns\], to one bin: the upper edge of the bin holding the
    /// sample of rank ceil(p n), clamped to the exact min and max; values outside the bins
    /// give the exact min or max. None when empty.
    pub fn quantile(&self, p: f64) -> Option<i64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((p.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        if rank <= self.below {
            return Some(self.min_ns);
        }
        let mut seen = self.below;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                let upper = self.lo_ns + (i as i64 + 1) * self.bin_ns;
                return Some(upper.clamp(self.min_ns, self.max_ns));
            }
        }
        Some(self.max_ns)
    }

    /// Count, mean, std, min, median, p99, p99.9 and max in one pass over the bins (the
    /// quantiles as [`Histogram::quantile`] gives them). All zeros when empty.
    pub fn summary(&self) -> Summary {
        let Some((min, max)) = self.min_max() else {
            return Summary::default();
        };
        let (mean, std) = self.mean_std();
        let ps = [0.5, 0.99, 0.999];
        let mut q = [max; 3];
        let mut k = 0;
        let rank = |p: f64| ((p * self.count as f64).ceil() as u64).max(1);
        while k < 3 && rank(ps[k]) <= self.below {
            q[k] = min;
            k += 1;
        }
        let mut seen = self.below;
        for (i, &c) in self.counts.iter().enumerate() {
            if k == 3 {
                break;
            }
            seen += u64::from(c);
            while k < 3 && seen >= rank(ps[k]) {
                q[k] = (self.lo_ns + (i as i64 + 1) * self.bin_ns).clamp(min, max);
                k += 1;
            }
        }
        Summary {
            count: self.count,
            mean_ns: mean,
            std_ns: std,
            min_ns: min,
            p50_ns: q[0],
            p99_ns: q[1],
            p999_ns: q[2],
            max_ns: max,
        }
    }

    /// How many values were outside `[lo_ns, hi_ns)`, to one bin (a bin counts as inside
    /// when its lower edge is).
    pub fn count_outside(&self, lo_ns: i64, hi_ns: i64) -> u64 {
        let mut outside = self.below + self.above;
        for (i, &c) in self.counts.iter().enumerate() {
            let edge = self.lo_ns + i as i64 * self.bin_ns;
            if edge < lo_ns || edge >= hi_ns {
                outside += u64::from(c);
            }
        }
        outside
    }

    /// How many values were above `x_ns`, to one bin (bins whose lower edge is >= x).
    pub fn count_above(&self, x_ns: i64) -> u64 {
        self.count_outside(i64::MIN, x_ns) - self.below
    }
}

/// What [`Histogram::summary`] returns \[ns\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Summary {
    pub count: u64,
    pub mean_ns: f64,
    pub std_ns: f64,
    pub min_ns: i64,
    pub p50_ns: i64,
    pub p99_ns: i64,
    pub p999_ns: i64,
    pub max_ns: i64,
}

/// Cumulative distributions of one loop since start: period error (actual - nominal),
/// execution time and wake-up latency after the deadline, all in ns.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopHistograms {
    pub nominal: Duration,
    /// Actual period minus nominal: bins of 1 µs (or nominal / 1000 if longer) from
    /// -nominal to 4 nominal periods (at least 2 ms); beyond, exact max and count only.
    pub period_err: Histogram,
    /// Execution time: 100 ns bins up to 2 ms.
    pub exec: Histogram,
    /// Wake-up latency: 100 ns bins up to 2 ms.
    pub wake: Histogram,
}

impl LoopHistograms {
    pub fn new(nominal: Duration) -> Self {
        let p = nominal.as_nanos() as i64;
        LoopHistograms {
            nominal,
            period_err: Histogram::new(-p, (4 * p).max(2_000_000), (p / 1000).max(1_000)),
            exec: Histogram::new(0, 2_000_000, 100),
            wake: Histogram::new(0, 2_000_000, 100),
        }
    }

    pub fn add_period(&mut self, actual: Duration) {
        self.period_err
            .add(actual.as_nanos() as i64 - self.nominal.as_nanos() as i64);
    }

    /// Periods outside ros2_control's accepted band [0.65, 1.6) x nominal.
    pub fn periods_outside_band(&self) -> u64 {
        let p = self.nominal.as_nanos() as i64;
        self.period_err
            .count_outside(-(p * 35) / 100, (p * 60) / 100)
    }
}

/// Running statistics over a window (reset by the diagnostics publisher).
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStats {
    nominal: Duration,
    /// Iterations in the window.
    pub count: u64,
    /// Actual period minus nominal \[s\]: sum, sum of squares, min, max.
    pub period_err_sum: f64,
    pub period_err_sq: f64,
    pub period_err_min: f64,
    pub period_err_max: f64,
    /// Execution time \[s\]: sum, sum of squares, max.
    pub exec_sum: f64,
    pub exec_sq: f64,
    pub exec_max: f64,
    pub exec_count: u64,
    /// Wake-up latency after the deadline \[s\]: max.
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

    /// Mean and standard deviation of (actual period - nominal) \[s\].
    pub fn period_error_mean_std(&self) -> (f64, f64) {
        mean_std(self.period_err_sum, self.period_err_sq, self.count)
    }

    /// Mean and standard deviation of the execution time \[s\].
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

    #[cfg(target_os = "linux")]
    #[test]
    fn overruns_are_attributed_to_running_or_to_blocking() {
        use crate::sched::StallCause::*;
        let ms = Duration::from_millis;
        let period = ms(2);
        let mut t = LoopTimer::new(period, Duration::ZERO);
        assert!(!t.attributes_stalls());
        t.attribute_stalls().expect("Linux with /proc");
        t.wait(|| false).unwrap();
        // An iteration that computes for 10 ms: the stall is time on a CPU, or waiting for
        // one, or (in a virtual machine) taken by the host while it ran, never blocked.
        let spin = Instant::now();
        while spin.elapsed() < ms(10) {
            std::hint::spin_loop();
        }
        t.wait(|| false).unwrap();
        assert_eq!(t.stalls.count, 1, "{:?}", t.stalls);
        assert_eq!(t.stalls.stalls(Blocked), 0, "{:?}", t.stalls);
        assert_eq!(t.stalls.time(Blocked), Duration::ZERO, "{:?}", t.stalls);
        assert!(
            t.stalls.time(OnCpu) + t.stalls.time(Runqueue) + t.stalls.time(Unscheduled) >= ms(9),
            "{:?}",
            t.stalls
        );
        assert!(
            t.stalls.time(OnCpu) >= Duration::from_micros(100),
            "{:?}",
            t.stalls
        );
        assert!(t.stalls.max_late_ns >= 7_000_000, "{:?}", t.stalls);
        // An iteration that blocks for 10 ms (a sleep the timer did not plan): blocked.
        std::thread::sleep(ms(10));
        t.wait(|| false).unwrap();
        assert_eq!(t.stalls.count, 2, "{:?}", t.stalls);
        assert_eq!(t.stalls.stalls(Blocked), 1, "{:?}", t.stalls);
        assert!(t.stalls.time(Blocked) >= ms(5), "{:?}", t.stalls);
        // Only overruns count: on-time iterations add nothing (a loaded machine may still
        // make one of these late; then it is a stall too).
        let (overruns, stalls) = (t.overruns, t.stalls.count);
        for _ in 0..3 {
            t.wait(|| false).unwrap();
        }
        let new_stalls = t.stalls.count - stalls;
        assert!(new_stalls <= t.overruns - overruns);
        assert_eq!(new_stalls == 0, t.overruns == overruns);
    }

    #[test]
    fn stop_interrupts_the_wait() {
        let mut t = LoopTimer::new(Duration::from_secs(3600), Duration::ZERO);
        assert!(t.wait(|| true).is_none());
    }

    #[test]
    fn histogram_quantiles_to_one_bin() {
        let mut h = Histogram::new(-1_000, 10_000, 100);
        for x in 0..1000 {
            h.add(x * 10); // 0, 10, ..., 9990 ns
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.min_max(), Some((0, 9990)));
        // Median: rank 500 is 4990 ns, in the bin [4900, 5000).
        assert_eq!(h.quantile(0.5), Some(5000));
        assert_eq!(h.quantile(0.99), Some(9900));
        assert_eq!(h.quantile(1.0), Some(9990));
        h.add(-5_000);
        h.add(50_000);
        assert_eq!(h.quantile(0.0), Some(-5_000));
        assert_eq!(h.quantile(1.0), Some(50_000));
        assert_eq!(h.count_outside(0, 10_000), 2);
        assert_eq!(h.count_above(9_000), 100 + 1);
        let sm = h.summary();
        assert_eq!((sm.count, sm.min_ns, sm.max_ns), (1002, -5_000, 50_000));
        for (p, v) in [(0.5, sm.p50_ns), (0.99, sm.p99_ns), (0.999, sm.p999_ns)] {
            assert_eq!(h.quantile(p), Some(v), "p = {p}");
        }
        let (m, _) = h.mean_std();
        assert!((m - (4995.0 * 1000.0 + 45_000.0) / 1002.0).abs() < 1e-6);
    }

    #[test]
    fn band_of_accepted_periods() {
        let mut h = LoopHistograms::new(Duration::from_millis(1));
        h.add_period(Duration::from_micros(1000));
        h.add_period(Duration::from_micros(660)); // inside
        h.add_period(Duration::from_micros(640)); // below 0.65
        h.add_period(Duration::from_micros(1599)); // inside
        h.add_period(Duration::from_micros(1600)); // 1.6 is outside
        assert_eq!(h.periods_outside_band(), 2);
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
