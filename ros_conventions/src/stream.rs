//! Continuity of an input stream (the controller's joint states, the plant's commands): what
//! a reader can tell about samples it did not get.
//!
//! - **Lost samples.** Every DDS writer numbers its samples 1, 2, 3, … (RTPS 2.5, 8.3.5.4:
//!   one sequence number per change); rclcpp/rclpy report it as
//!   `publication_sequence_number`, ros2-client as `MessageInfo::sequence_number`. A sample
//!   from the same writer whose number jumps by k > 1 means k − 1 samples were written and
//!   never reached us (lost on the wire, overwritten in a depth-1 reader cache, or never
//!   sent because the write failed). Numbers are tracked per writer, so a restarted
//!   publisher (new GUID, numbering from 1) or two publishers on one topic are not losses.
//!   A number at or below the last one of its writer is a repeat or out of order.
//! - **Gaps in time.** The receive time between two consecutive samples (any writer) above
//!   a threshold (the nodes use 5 control periods) is a gap: counted, the longest kept, and
//!   the last one's end and length reported with its wall-clock time, so a stall of the
//!   input can be found in the logs and correlated with what happened then.
//! - **Whose gap.** Each sample carries its writer's source timestamp (DDS sets it at the
//!   write). Over a gap, the writer's own step between the two samples tells who paused:
//!   a step as long as the gap means the writer wrote late (its loop overran, its process
//!   was descheduled); a step much shorter than the gap means the samples were written on
//!   time and *delivery* stalled (transport, the reader's DDS event loop, our task). A gap
//!   whose delivery part (gap minus source step) exceeds the threshold is counted as a
//!   delivery gap.
//!
//! Pure: time is passed in (nanoseconds on any monotonic clock, plus the wall-clock time
//! for reporting), nothing allocates after construction.

/// How many writers are tracked at once; a further one replaces the least recently heard.
pub const MAX_WRITERS: usize = 4;

/// What one received sample was, relative to what came before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Continuity {
    /// The next number of a writer already heard.
    InOrder,
    /// The first sample heard from this writer (a start, a restarted or a second publisher).
    NewWriter,
    /// `missed` samples of this writer were skipped before this one.
    Missed { missed: u64 },
    /// A number at or below the last one received from this writer.
    Repeated,
}

/// One gap in time between two received samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gap {
    /// Length: receive time of the sample that ended it minus that of the one before \[ns\].
    pub length_ns: i64,
    /// The writer's source-timestamp step between the same two samples \[ns\], when both
    /// carried one and came from the same writer.
    pub source_step_ns: Option<i64>,
    /// Wall-clock time (Unix epoch) when the sample that ended it arrived \[ns\].
    pub ended_at_unix_ns: i64,
}

impl Gap {
    /// The part of the gap not explained by the writer writing late \[ns\]: the whole gap
    /// when the source step is unknown.
    pub fn delivery_ns(&self) -> i64 {
        self.length_ns - self.source_step_ns.unwrap_or(0).clamp(0, self.length_ns)
    }
}

/// Totals since start, for `/diagnostics`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamTotals {
    /// Samples received.
    pub received: u64,
    /// Samples skipped in some writer's numbering (never received).
    pub missed: u64,
    /// Samples at or below their writer's last number.
    pub repeated: u64,
    /// Writers heard for the first time (1 for a healthy single publisher).
    pub writers: u64,
    /// Gaps in time longer than the threshold.
    pub gaps: u64,
    /// Of those, gaps whose delivery part ([`Gap::delivery_ns`]) alone exceeds it.
    pub delivery_gaps: u64,
    /// The longest gap so far.
    pub longest_gap: Option<Gap>,
    /// The latest gap longer than the threshold.
    pub last_gap: Option<Gap>,
}

/// Tracks one input stream: per-writer sequence numbers and the time between samples.
#[derive(Clone, Debug)]
pub struct StreamMonitor<W> {
    /// (writer, last number, last receive time) of up to [`MAX_WRITERS`] writers.
    writers: [Option<(W, i64, i64)>; MAX_WRITERS],
    gap_threshold_ns: i64,
    /// (receive time, writer, source time) of the latest sample.
    last: Option<(i64, W, Option<i64>)>,
    totals: StreamTotals,
}

impl<W: Copy + Eq> StreamMonitor<W> {
    /// A monitor that reports gaps longer than `gap_threshold_ns` (at least 1 ns).
    pub fn new(gap_threshold_ns: i64) -> Self {
        StreamMonitor {
            writers: [None; MAX_WRITERS],
            gap_threshold_ns: gap_threshold_ns.max(1),
            last: None,
            totals: StreamTotals::default(),
        }
    }

    /// The gap threshold \[ns\].
    pub fn gap_threshold_ns(&self) -> i64 {
        self.gap_threshold_ns
    }

    /// A sample numbered `seq` by `writer`, written at `source_ns` by the writer's clock
    /// (its DDS source timestamp, if any), arrived at `receive_ns` (monotonic) /
    /// `receive_unix_ns` (wall clock). Returns what it was; a gap longer than the threshold
    /// since the previous sample is returned too.
    pub fn observe(
        &mut self,
        writer: W,
        seq: i64,
        source_ns: Option<i64>,
        receive_ns: i64,
        receive_unix_ns: i64,
    ) -> (Continuity, Option<Gap>) {
        self.totals.received += 1;
        let gap = self.last.and_then(|(last_ns, last_writer, last_source)| {
            let length_ns = receive_ns - last_ns;
            let source_step_ns = match (last_source, source_ns) {
                (Some(a), Some(b)) if last_writer == writer => Some(b - a),
                _ => None,
            };
            (length_ns > self.gap_threshold_ns).then_some(Gap {
                length_ns,
                source_step_ns,
                ended_at_unix_ns: receive_unix_ns,
            })
        });
        if self.last.is_none_or(|(t, _, _)| receive_ns >= t) {
            self.last = Some((receive_ns, writer, source_ns));
        }
        if let Some(g) = gap {
            self.totals.gaps += 1;
            if g.delivery_ns() > self.gap_threshold_ns {
                self.totals.delivery_gaps += 1;
            }
            if self
                .totals
                .longest_gap
                .is_none_or(|l| g.length_ns > l.length_ns)
            {
                self.totals.longest_gap = Some(g);
            }
            self.totals.last_gap = Some(g);
        }
        let continuity = match self
            .writers
            .iter_mut()
            .flatten()
            .find(|(w, _, _)| *w == writer)
        {
            Some(entry) => {
                let last = entry.1;
                entry.2 = receive_ns;
                if seq <= last {
                    self.totals.repeated += 1;
                    Continuity::Repeated
                } else {
                    entry.1 = seq;
                    let missed = (seq - last - 1) as u64;
                    self.totals.missed += missed;
                    if missed == 0 {
                        Continuity::InOrder
                    } else {
                        Continuity::Missed { missed }
                    }
                }
            }
            None => {
                // A free slot, else the least recently heard writer's.
                let slot = self
                    .writers
                    .iter()
                    .position(Option::is_none)
                    .unwrap_or_else(|| {
                        (0..MAX_WRITERS)
                            .min_by_key(|&i| self.writers[i].map_or(i64::MIN, |(_, _, t)| t))
                            .unwrap_or(0)
                    });
                self.writers[slot] = Some((writer, seq, receive_ns));
                self.totals.writers += 1;
                Continuity::NewWriter
            }
        };
        (continuity, gap)
    }

    /// Totals since start.
    pub fn totals(&self) -> StreamTotals {
        self.totals
    }
}

/// The `/diagnostics` keys of a stream's totals, each prefixed with `prefix` (e.g.
/// `state`): `<prefix>_samples_missed`, `<prefix>_samples_repeated`, `<prefix>_writers`,
/// `<prefix>_gaps` (longer than `<prefix>_gap_threshold_ms`), `<prefix>_delivery_gaps` (of
/// those, the ones not explained by the writer writing late), and of the longest (`max`) and
/// the latest (`last`) gap: `<prefix>_gap_<which>_ms`, `<prefix>_gap_<which>_source_ms` (the
/// writer's own step over it) and `<prefix>_gap_<which>_at` (Unix time of its end, s);
/// `none` before any.
pub fn totals_key_values(
    prefix: &str,
    t: &StreamTotals,
    gap_threshold_ns: i64,
) -> Vec<(String, String)> {
    let ms = |ns: i64| format!("{:.3}", ns as f64 * 1e-6);
    let at = |g: &Gap| {
        let ms = g.ended_at_unix_ns.div_euclid(1_000_000);
        format!("{}.{:03}", ms.div_euclid(1000), ms.rem_euclid(1000))
    };
    let mut kv = vec![
        (format!("{prefix}_samples_missed"), t.missed.to_string()),
        (format!("{prefix}_samples_repeated"), t.repeated.to_string()),
        (format!("{prefix}_writers"), t.writers.to_string()),
        (format!("{prefix}_gap_threshold_ms"), ms(gap_threshold_ns)),
        (format!("{prefix}_gaps"), t.gaps.to_string()),
        (
            format!("{prefix}_delivery_gaps"),
            t.delivery_gaps.to_string(),
        ),
    ];
    for (which, gap) in [("max", t.longest_gap), ("last", t.last_gap)] {
        kv.push((
            format!("{prefix}_gap_{which}_ms"),
            gap.map_or("none".into(), |g| ms(g.length_ns)),
        ));
        kv.push((
            format!("{prefix}_gap_{which}_source_ms"),
            gap.and_then(|g| g.source_step_ns).map_or("none".into(), ms),
        ));
        kv.push((
            format!("{prefix}_gap_{which}_at"),
            gap.map_or("none".into(), |g| at(&g)),
        ));
    }
    kv
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    fn feed(m: &mut StreamMonitor<u8>, w: u8, seqs: &[i64], t0_ms: i64) -> Vec<Continuity> {
        seqs.iter()
            .enumerate()
            .map(|(i, &s)| {
                let t = (t0_ms + i as i64) * MS;
                m.observe(w, s, Some(t), t, t + 1_000_000_000_000).0
            })
            .collect()
    }

    #[test]
    fn consecutive_numbers_from_one_writer_lose_nothing() {
        let mut m = StreamMonitor::new(5 * MS);
        let c = feed(&mut m, 1, &[7, 8, 9, 10], 0);
        assert_eq!(c[0], Continuity::NewWriter);
        assert!(c[1..].iter().all(|c| *c == Continuity::InOrder));
        let t = m.totals();
        assert_eq!((t.received, t.missed, t.repeated, t.writers), (4, 0, 0, 1));
        assert_eq!((t.gaps, t.last_gap), (0, None));
    }

    #[test]
    fn a_jump_in_numbers_counts_the_skipped_samples() {
        let mut m = StreamMonitor::new(5 * MS);
        let c = feed(&mut m, 1, &[1, 2, 5, 6, 10], 0);
        assert_eq!(c[2], Continuity::Missed { missed: 2 });
        assert_eq!(c[4], Continuity::Missed { missed: 3 });
        assert_eq!(m.totals().missed, 5);
    }

    #[test]
    fn a_repeated_or_older_number_is_counted_not_taken_as_progress() {
        let mut m = StreamMonitor::new(5 * MS);
        let c = feed(&mut m, 1, &[1, 2, 2, 1, 3], 0);
        assert_eq!(c[2], Continuity::Repeated);
        assert_eq!(c[3], Continuity::Repeated);
        assert_eq!(c[4], Continuity::InOrder);
        let t = m.totals();
        assert_eq!((t.repeated, t.missed), (2, 0));
    }

    #[test]
    fn a_restarted_or_second_writer_is_not_a_loss() {
        let mut m = StreamMonitor::new(5 * MS);
        feed(&mut m, 1, &[100, 101], 0);
        // A restarted publisher numbers from 1 again; a second one interleaves.
        for (t, (w, s)) in (10..).zip([(2, 1), (3, 50), (2, 2), (3, 51), (1, 102)]) {
            let (c, _) = m.observe(w, s, None, t * MS, 0);
            assert_ne!(c, Continuity::Repeated, "writer {w} seq {s}");
            assert!(
                !matches!(c, Continuity::Missed { .. }),
                "writer {w} seq {s}"
            );
        }
        let tot = m.totals();
        assert_eq!((tot.writers, tot.missed, tot.repeated), (3, 0, 0));
    }

    #[test]
    fn more_writers_than_slots_replace_the_least_recently_heard() {
        let mut m = StreamMonitor::new(5 * MS);
        for w in 0..MAX_WRITERS as u8 {
            m.observe(w, 1, None, i64::from(w) * MS, 0);
        }
        // Writer 0 is the oldest; a new one takes its slot, so 0 is new again after.
        m.observe(9, 1, None, 10 * MS, 0);
        assert_eq!(m.observe(1, 2, None, 11 * MS, 0).0, Continuity::InOrder);
        assert_eq!(m.observe(0, 2, None, 12 * MS, 0).0, Continuity::NewWriter);
    }

    #[test]
    fn a_pause_longer_than_the_threshold_is_a_gap_with_its_time_and_length() {
        let mut m = StreamMonitor::new(5 * MS);
        m.observe(1u8, 1, None, 0, 1_000 * MS);
        assert_eq!(m.observe(1, 2, None, 5 * MS, 1_005 * MS).1, None); // exactly 5 ms: none
        let (_, gap) = m.observe(1, 3, None, 60 * MS, 1_060 * MS);
        assert_eq!(
            gap,
            Some(Gap {
                length_ns: 55 * MS,
                source_step_ns: None,
                ended_at_unix_ns: 1_060 * MS
            })
        );
        m.observe(1, 4, None, 61 * MS, 1_061 * MS);
        m.observe(1, 5, None, 70 * MS, 1_070 * MS);
        let t = m.totals();
        assert_eq!((t.gaps, t.longest_gap.unwrap().length_ns), (2, 55 * MS));
        assert_eq!(t.last_gap.unwrap().length_ns, 9 * MS);
    }

    #[test]
    fn a_gap_the_writer_caused_is_told_from_a_delivery_stall() {
        let mut m = StreamMonitor::new(5 * MS);
        // Written 1 ms apart but received 40 ms apart: delivery stalled.
        m.observe(1u8, 1, Some(100 * MS), 0, 0);
        let (_, g) = m.observe(1, 2, Some(101 * MS), 40 * MS, 0);
        let g = g.unwrap();
        assert_eq!((g.source_step_ns, g.delivery_ns()), (Some(MS), 39 * MS));
        // Written 30 ms apart (the writer overran) and received 30.5 ms apart: the writer's.
        let (_, g) = m.observe(1, 3, Some(131 * MS), 70 * MS + MS / 2, 0);
        let g = g.unwrap();
        assert_eq!(g.delivery_ns(), MS / 2);
        let t = m.totals();
        assert_eq!((t.gaps, t.delivery_gaps), (2, 1));
        // Across writers the source step is unknown: the whole gap counts as delivery.
        let (_, g) = m.observe(2, 1, Some(0), 90 * MS, 0);
        assert_eq!(g.unwrap().source_step_ns, None);
        assert_eq!(m.totals().delivery_gaps, 2);
    }

    #[test]
    fn key_values_name_every_total_and_say_none_before_a_gap() {
        let mut m = StreamMonitor::new(5 * MS);
        let kv = totals_key_values("state", &m.totals(), m.gap_threshold_ns());
        let get = |kv: &[(String, String)], k: &str| {
            kv.iter().find(|(key, _)| key == k).unwrap().1.clone()
        };
        assert_eq!(get(&kv, "state_gap_last_at"), "none");
        assert_eq!(get(&kv, "state_gap_max_ms"), "none");
        assert_eq!(get(&kv, "state_gap_threshold_ms"), "5.000");
        m.observe(1u8, 1, Some(0), 0, 0);
        m.observe(1, 3, Some(2 * MS), 20 * MS, 1_700_000_000_123 * MS);
        let kv = totals_key_values("state", &m.totals(), m.gap_threshold_ns());
        assert_eq!(get(&kv, "state_samples_missed"), "1");
        assert_eq!(get(&kv, "state_gaps"), "1");
        assert_eq!(get(&kv, "state_gap_max_ms"), "20.000");
        assert_eq!(get(&kv, "state_gap_last_ms"), "20.000");
        assert_eq!(get(&kv, "state_gap_last_at"), "1700000000.123");
        assert_eq!(get(&kv, "state_gap_last_source_ms"), "2.000");
        assert_eq!(get(&kv, "state_delivery_gaps"), "1");
        assert_eq!(get(&kv, "state_gap_max_at"), "1700000000.123");
        assert_eq!(get(&kv, "state_gap_max_source_ms"), "2.000");
        assert_eq!(kv.len(), 12);
        // A shorter, later gap becomes the last; the longest stays.
        m.observe(1, 4, Some(3 * MS), 30 * MS, 1_700_000_001_000 * MS);
        let kv = totals_key_values("state", &m.totals(), m.gap_threshold_ns());
        assert_eq!(get(&kv, "state_gap_last_ms"), "10.000");
        assert_eq!(get(&kv, "state_gap_last_at"), "1700000001.000");
        assert_eq!(get(&kv, "state_gap_max_ms"), "20.000");
        assert_eq!(get(&kv, "state_gap_max_at"), "1700000000.123");
    }
}
