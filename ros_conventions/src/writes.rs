//! Failed writes, by topic and reason, for `/diagnostics`: nothing a node publishes may be
//! lost without being counted.
//!
//! RustDDS's `DataWriter::write` fails for one of the reasons of its `WriteError`
//! (`WouldBlock`: the reliable send window was full — since our patch 10 a KEEP_LAST
//! writer never returns it, see `vendor/README.md`; `Serialization`; `Poisoned`: its event
//! loop is gone; `Io`; `Internal`; and ros2-client's own `Middleware`).
//! `ros_node::topic::failure_reason` (the DDS shell) maps the error to a
//! [`WriteFailure`]; a [`WriteFailures`] per publisher counts them. Pure, no allocation.

/// Why a write failed (RustDDS `WriteError`'s variants).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WriteFailure {
    /// The send window stayed full for the writer's blocking time.
    WouldBlock,
    /// The message could not be serialized.
    Serialization,
    /// The DDS event loop is unreachable (a thread ended).
    Poisoned,
    /// An operating-system I/O error.
    Io,
    /// An error RustDDS calls internal.
    Internal,
    /// Any other middleware failure (ros2-client's `Middleware`).
    Middleware,
}

impl WriteFailure {
    /// Every reason, in the order of [`WriteFailures`]' counts.
    pub const ALL: [WriteFailure; 6] = [
        WriteFailure::WouldBlock,
        WriteFailure::Serialization,
        WriteFailure::Poisoned,
        WriteFailure::Io,
        WriteFailure::Internal,
        WriteFailure::Middleware,
    ];

    /// The reason as written in diagnostics.
    pub fn as_str(self) -> &'static str {
        match self {
            WriteFailure::WouldBlock => "would_block",
            WriteFailure::Serialization => "serialization",
            WriteFailure::Poisoned => "poisoned",
            WriteFailure::Io => "io",
            WriteFailure::Internal => "internal",
            WriteFailure::Middleware => "middleware",
        }
    }

    fn index(self) -> usize {
        match self {
            WriteFailure::WouldBlock => 0,
            WriteFailure::Serialization => 1,
            WriteFailure::Poisoned => 2,
            WriteFailure::Io => 3,
            WriteFailure::Internal => 4,
            WriteFailure::Middleware => 5,
        }
    }
}

/// Failed writes of one publisher, per reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteFailures {
    counts: [u64; 6],
}

impl WriteFailures {
    /// Count one failure.
    pub fn add(&mut self, reason: WriteFailure) {
        self.counts[reason.index()] += 1;
    }

    /// Failures for `reason`.
    pub fn get(&self, reason: WriteFailure) -> u64 {
        self.counts[reason.index()]
    }

    /// All failures.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// `"would_block 3, io 1"`, or `"none"`.
    pub fn describe(&self) -> String {
        let parts: Vec<String> = WriteFailure::ALL
            .iter()
            .filter(|r| self.get(**r) > 0)
            .map(|r| format!("{} {}", r.as_str(), self.get(*r)))
            .collect();
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// The `/diagnostics` keys of a node's publishers: `write_failures/<topic>` = the total for
/// each (always present, `0` when healthy), and `write_failure_reasons` =
/// `"<topic>: would_block 3, io 1; …"` over the topics with any, or `none`.
pub fn key_values<'a>(
    publishers: impl IntoIterator<Item = (&'a str, &'a WriteFailures)>,
) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut reasons = Vec::new();
    for (topic, f) in publishers {
        out.push((format!("write_failures{topic}"), f.total().to_string()));
        if f.total() > 0 {
            reasons.push(format!("{topic}: {}", f.describe()));
        }
    }
    out.push((
        "write_failure_reasons".into(),
        if reasons.is_empty() {
            "none".into()
        } else {
            reasons.join("; ")
        },
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_each_reason_apart_and_in_the_total() {
        let mut f = WriteFailures::default();
        assert_eq!((f.total(), f.describe().as_str()), (0, "none"));
        f.add(WriteFailure::WouldBlock);
        f.add(WriteFailure::WouldBlock);
        f.add(WriteFailure::Io);
        assert_eq!(f.get(WriteFailure::WouldBlock), 2);
        assert_eq!(f.get(WriteFailure::Io), 1);
        assert_eq!(f.get(WriteFailure::Internal), 0);
        assert_eq!(f.total(), 3);
        assert_eq!(f.describe(), "would_block 2, io 1");
    }

    #[test]
    fn every_reason_has_its_own_slot_and_name() {
        let mut f = WriteFailures::default();
        for (i, r) in WriteFailure::ALL.iter().enumerate() {
            for _ in 0..=i {
                f.add(*r);
            }
        }
        for (i, r) in WriteFailure::ALL.iter().enumerate() {
            assert_eq!(f.get(*r), i as u64 + 1, "{r:?}");
        }
        let names: std::collections::HashSet<_> =
            WriteFailure::ALL.iter().map(|r| r.as_str()).collect();
        assert_eq!(names.len(), WriteFailure::ALL.len());
    }

    #[test]
    fn key_values_list_every_topic_and_the_reasons_of_failing_ones() {
        let ok = WriteFailures::default();
        let mut bad = WriteFailures::default();
        bad.add(WriteFailure::Serialization);
        let kv = key_values([("/joint_states", &ok), ("/clock", &bad)]);
        assert_eq!(
            kv,
            vec![
                ("write_failures/joint_states".to_string(), "0".to_string()),
                ("write_failures/clock".to_string(), "1".to_string()),
                (
                    "write_failure_reasons".to_string(),
                    "/clock: serialization 1".to_string()
                ),
            ]
        );
        let healthy = key_values([("/joint_states", &ok)]);
        assert_eq!(healthy[1].1, "none");
    }
}
