//! The controller's `/diagnostics` status as one typed value: [`ControlDiagnostics`].
//!
//! `diagnostic_msgs/msg/DiagnosticStatus` carries its measurements as string key-values,
//! which makes them a contract between the node that writes them and every tool that reads
//! them (`loop_bench`, `farc_bag analyze`, the rclpy tests, an operator's monitor). This
//! module is that contract, written once: each key is a field with its type, its format on
//! the wire and its description, declared in one table (`diagnostics_table!`) that
//! generates
//!
//! - the struct ([`ControlDiagnostics`]), which the node fills from its loop and publishes
//!   with [`ControlDiagnostics::to_key_values`];
//! - the strict reader [`ControlDiagnostics::from_key_values`] (every key present and well
//!   formed, or a typed [`DiagnosticsError`] naming the key), for readers of a live
//!   controller;
//! - the lenient reader [`PartialControlDiagnostics::from_key_values`] (each field `None`
//!   when absent or malformed), for readers of bags written by other versions or by the
//!   offline recorder, which writes two of the keys;
//! - the key list with descriptions ([`ControlDiagnostics::KEYS`]) and its Markdown table
//!   (`farc_controller --diagnostics-markdown`, `docs/diagnostics.md`).
//!
//! The node's shell appends three groups of its own after these keys, each typed where it
//! is produced: failed writes by topic (`ros_conventions::writes::key_values`), the input
//! stream's losses and gaps (`ros_conventions::stream::totals_key_values`, prefix
//! `state_`) and the process's memory (`ros_conventions::memory::MemoryUse::keys`).
//!
//! Values that do not exist read `n/a` (a number would mean something false): the stall
//! decomposition without a wall-clock timer, the prediction error with the PD or while the
//! arm does not move, the state age before the first state.

use std::fmt::Write as _;

use thiserror::Error;

use crate::node_params::{ControllerKind, GravityMode};
use crate::period::StatusKind;

/// How a value is written on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Integers and names as they are.
    Plain,
    /// A float with this many decimals (`{:.N}`).
    Fixed(usize),
    /// A float in scientific notation with this many decimals (`{:.Ne}`).
    Sci(usize),
}

/// Written for a value that does not exist (an `Option` that is `None`).
pub const NOT_AVAILABLE: &str = "n/a";

/// A value of one key: how it is written and read back.
pub trait DiagValue: Sized {
    fn write(&self, format: Format) -> String;
    /// The value `text` holds; `None` if it holds none of this type.
    fn read(text: &str) -> Option<Self>;
}

impl DiagValue for u64 {
    fn write(&self, _: Format) -> String {
        self.to_string()
    }
    fn read(text: &str) -> Option<Self> {
        text.parse().ok()
    }
}

impl DiagValue for u32 {
    fn write(&self, _: Format) -> String {
        self.to_string()
    }
    fn read(text: &str) -> Option<Self> {
        text.parse().ok()
    }
}

impl DiagValue for f64 {
    fn write(&self, format: Format) -> String {
        match format {
            Format::Plain => self.to_string(),
            Format::Fixed(d) => format!("{self:.d$}"),
            Format::Sci(d) => format!("{self:.d$e}"),
        }
    }
    fn read(text: &str) -> Option<Self> {
        text.parse().ok()
    }
}

impl<T: DiagValue> DiagValue for Option<T> {
    fn write(&self, format: Format) -> String {
        self.as_ref()
            .map_or_else(|| NOT_AVAILABLE.to_string(), |v| v.write(format))
    }
    fn read(text: &str) -> Option<Self> {
        if text == NOT_AVAILABLE {
            Some(None)
        } else {
            T::read(text).map(Some)
        }
    }
}

impl DiagValue for ControllerKind {
    fn write(&self, _: Format) -> String {
        self.as_str().to_string()
    }
    fn read(text: &str) -> Option<Self> {
        ControllerKind::parse(text)
    }
}

impl DiagValue for GravityMode {
    fn write(&self, _: Format) -> String {
        self.as_str().to_string()
    }
    fn read(text: &str) -> Option<Self> {
        GravityMode::parse(text)
    }
}

/// The input state as the `state` key says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputState {
    /// No joint state accepted since start: the torque is zero.
    NoStateYet,
    /// The latest state is older than `state_timeout`: the torque is zero.
    Stale,
    /// The last period stepped the law on a fresh state.
    Ok,
}

impl InputState {
    pub const ALL: [InputState; 3] = [InputState::NoStateYet, InputState::Stale, InputState::Ok];

    /// Its value of the `state` key.
    pub fn as_str(self) -> &'static str {
        match self {
            InputState::NoStateYet => "no state yet",
            InputState::Stale => "stale state",
            InputState::Ok => "ok",
        }
    }

    /// The state named `s`, if any.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.as_str() == s)
    }
}

impl From<StatusKind> for InputState {
    fn from(kind: StatusKind) -> Self {
        match kind {
            StatusKind::NoStateYet => InputState::NoStateYet,
            StatusKind::Stale => InputState::Stale,
            StatusKind::Ok | StatusKind::Saturated | StatusKind::StepFailed => InputState::Ok,
        }
    }
}

impl DiagValue for InputState {
    fn write(&self, _: Format) -> String {
        self.as_str().to_string()
    }
    fn read(text: &str) -> Option<Self> {
        InputState::parse(text)
    }
}

/// Why a status could not be read as [`ControlDiagnostics`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DiagnosticsError {
    #[error("the controller's diagnostics have no key `{key}`")]
    Missing { key: &'static str },
    #[error("the controller's diagnostic `{key}` = {value:?} is not a valid value")]
    Malformed { key: &'static str, value: String },
}

/// Declares the diagnostics struct, its partial twin, the key list and both readers from
/// one table: `/// description` lines, then `key: Type = Format`.
macro_rules! diagnostics_table {
    (
        $(#[$meta:meta])*
        pub struct $name:ident / $partial:ident {
            $( $(#[doc = $doc:literal])+ $key:ident : $ty:ty = $format:expr, )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name {
            $( $(#[doc = $doc])+ pub $key: $ty, )+
        }

        /// Each field of
        #[doc = concat!("[`", stringify!($name), "`]")]
        /// as far as a status holds it: `None` where its key is absent or its value
        /// malformed.
        #[derive(Debug, Clone, PartialEq, Default)]
        pub struct $partial {
            $( $(#[doc = $doc])+ pub $key: Option<$ty>, )+
        }

        impl $name {
            /// Every key, in the order it is published, with its description.
            pub const KEYS: &'static [(&'static str, &'static str)] = &[
                $( (stringify!($key), concat!($($doc),+)), )+
            ];

            /// The key-values in the order of [`Self::KEYS`].
            pub fn to_key_values(&self) -> Vec<(&'static str, String)> {
                vec![ $( (stringify!($key), DiagValue::write(&self.$key, $format)), )+ ]
            }

            /// Every key of [`Self::KEYS`] read from `values`, which may hold other keys
            /// too (the shell's groups); the first missing or malformed key is the error.
            pub fn from_key_values<'a>(
                values: impl IntoIterator<Item = (&'a str, &'a str)>,
            ) -> Result<Self, DiagnosticsError> {
                let (p, malformed) = $partial::read(values);
                if let Some(e) = malformed {
                    return Err(e);
                }
                Ok($name {
                    $( $key: p.$key.ok_or(DiagnosticsError::Missing { key: stringify!($key) })?, )+
                })
            }
        }

        impl $partial {
            /// The fields that are `Some`, written as the full struct's `to_key_values`
            /// writes them, in its order (what a recorder that knows only some of them
            /// publishes).
            pub fn to_key_values(&self) -> Vec<(&'static str, String)> {
                let mut out = Vec::new();
                $( if let Some(v) = &self.$key {
                    out.push((stringify!($key), DiagValue::write(v, $format)));
                } )+
                out
            }

            /// Whatever of the table `values` holds, ignoring other keys.
            pub fn from_key_values<'a>(values: impl IntoIterator<Item = (&'a str, &'a str)>) -> Self {
                Self::read(values).0
            }

            /// The fields `values` holds, and the first key whose value was malformed.
            fn read<'a>(
                values: impl IntoIterator<Item = (&'a str, &'a str)>,
            ) -> (Self, Option<DiagnosticsError>) {
                let mut p = $partial::default();
                let mut malformed = None;
                for (k, v) in values {
                    match k {
                        $( stringify!($key) => {
                            p.$key = <$ty as DiagValue>::read(v);
                            if p.$key.is_none() && malformed.is_none() {
                                malformed = Some(DiagnosticsError::Malformed {
                                    key: stringify!($key),
                                    value: v.to_string(),
                                });
                            }
                        } )+
                        _ => {}
                    }
                }
                (p, malformed)
            }
        }
    };
}

diagnostics_table! {
    /// The controller node's own `/diagnostics` keys (the module doc says what follows
    /// them). Window values are over the last `diagnostics_period`; `run_*` values are
    /// cumulative since start (quantiles to 1 µs for the period error, 0.1 µs for the
    /// execution time and wake-up latency).
    pub struct ControlDiagnostics / PartialControlDiagnostics {
        /// The law running: `farc-learning`, `farc`, `farc-printed` or `pd`.
        controller: ControllerKind = Format::Plain,
        /// The controller's `gravity_mode` (`ground` or `space`).
        gravity_mode: GravityMode = Format::Plain,
        /// The input state at the last period: `ok`, `stale state` (zero torque) or `no
        /// state yet` (zero torque).
        state: InputState = Format::Plain,
        /// Age of the latest accepted state at the last period \[ms\]; `n/a` before the
        /// first.
        state_age_ms: Option<f64> = Format::Fixed(3),
        /// The control rate \[Hz\].
        rate_hz: u32 = Format::Plain,
        /// Control periods since start.
        periods: u64 = Format::Plain,
        /// Window: mean of actual minus nominal period \[µs\].
        period_error_mean_us: f64 = Format::Fixed(1),
        /// Window: standard deviation of the period error \[µs\].
        period_error_std_us: f64 = Format::Fixed(1),
        /// Window: smallest period error \[µs\].
        period_error_min_us: f64 = Format::Fixed(1),
        /// Window: largest period error \[µs\].
        period_error_max_us: f64 = Format::Fixed(1),
        /// Window: mean execution time of a period \[µs\].
        exec_time_mean_us: f64 = Format::Fixed(1),
        /// Window: standard deviation of the execution time \[µs\].
        exec_time_std_us: f64 = Format::Fixed(1),
        /// Window: longest execution time \[µs\].
        exec_time_max_us: f64 = Format::Fixed(1),
        /// Window: longest wake-up latency after a deadline \[µs\].
        wake_latency_max_us: f64 = Format::Fixed(1),
        /// Periods skipped because the loop was late (since start).
        overruns: u64 = Format::Plain,
        /// Periods in the cumulative period-error distribution.
        run_period_samples: u64 = Format::Plain,
        /// Since start: mean period error \[µs\].
        run_period_error_mean_us: f64 = Format::Fixed(1),
        /// Since start: standard deviation of the period error \[µs\].
        run_period_error_std_us: f64 = Format::Fixed(1),
        /// Since start: smallest period error \[µs\].
        run_period_error_min_us: f64 = Format::Fixed(1),
        /// Since start: median period error \[µs\].
        run_period_error_p50_us: f64 = Format::Fixed(1),
        /// Since start: 99th percentile of the period error \[µs\].
        run_period_error_p99_us: f64 = Format::Fixed(1),
        /// Since start: 99.9th percentile of the period error \[µs\].
        run_period_error_p999_us: f64 = Format::Fixed(1),
        /// Since start: largest period error \[µs\].
        run_period_error_max_us: f64 = Format::Fixed(1),
        /// Since start: periods outside ros2_control's band [0.65, 1.6) × nominal.
        run_periods_outside_band: u64 = Format::Plain,
        /// Periods in the cumulative execution-time distribution.
        run_exec_time_samples: u64 = Format::Plain,
        /// Since start: mean execution time \[µs\].
        run_exec_time_mean_us: f64 = Format::Fixed(1),
        /// Since start: standard deviation of the execution time \[µs\].
        run_exec_time_std_us: f64 = Format::Fixed(1),
        /// Since start: median execution time \[µs\].
        run_exec_time_p50_us: f64 = Format::Fixed(1),
        /// Since start: 99th percentile of the execution time \[µs\].
        run_exec_time_p99_us: f64 = Format::Fixed(1),
        /// Since start: 99.9th percentile of the execution time \[µs\].
        run_exec_time_p999_us: f64 = Format::Fixed(1),
        /// Since start: longest execution time \[µs\].
        run_exec_time_max_us: f64 = Format::Fixed(1),
        /// Since start: median wake-up latency \[µs\].
        run_wake_latency_p50_us: f64 = Format::Fixed(1),
        /// Since start: 99th percentile of the wake-up latency \[µs\].
        run_wake_latency_p99_us: f64 = Format::Fixed(1),
        /// Since start: 99.9th percentile of the wake-up latency \[µs\].
        run_wake_latency_p999_us: f64 = Format::Fixed(1),
        /// Since start: longest wake-up latency \[µs\].
        run_wake_latency_max_us: f64 = Format::Fixed(1),
        /// Periods with a stale state or none (zero torque), since start.
        stale_periods: u64 = Format::Plain,
        /// Timer ticks without a new state: the torque of the last step was repeated.
        held_periods: u64 = Format::Plain,
        /// Accepted states no period stepped, because a newer one replaced each first.
        states_superseded: u64 = Format::Plain,
        /// Steps on a state that arrived more than one period late by its stamp.
        late_states: u64 = Format::Plain,
        /// Window: the largest lateness of a state by its stamp \[ms\].
        state_late_max_ms: f64 = Format::Fixed(3),
        /// Overruns attributed to a stall (wall-clock timer only; `n/a` otherwise).
        run_stalls: Option<u64> = Format::Plain,
        /// The latest end of a stall past its missed deadline \[µs\].
        run_stall_max_late_us: Option<f64> = Format::Fixed(1),
        /// Stalls mostly on the CPU.
        run_stalls_on_cpu: Option<u64> = Format::Plain,
        /// Time on the CPU, summed over all stalls \[ms\].
        run_stall_on_cpu_ms: Option<f64> = Format::Fixed(3),
        /// Stalls mostly runnable, waiting for a CPU.
        run_stalls_runqueue: Option<u64> = Format::Plain,
        /// Time in the run queue, summed over all stalls \[ms\].
        run_stall_runqueue_ms: Option<f64> = Format::Fixed(3),
        /// Stalls mostly off the CPU after voluntary switches (blocked on a lock or queue).
        run_stalls_blocked: Option<u64> = Format::Plain,
        /// Time blocked, summed over all stalls \[ms\].
        run_stall_blocked_ms: Option<f64> = Format::Fixed(3),
        /// Stalls mostly off the CPU with no voluntary switch (steal time, a late timer).
        run_stalls_unscheduled: Option<u64> = Format::Plain,
        /// Time unscheduled, summed over all stalls \[ms\].
        run_stall_unscheduled_ms: Option<f64> = Format::Fixed(3),
        /// Joint states accepted since start.
        states_accepted: u64 = Format::Plain,
        /// Joint states dropped, all reasons.
        dropped_inputs: u64 = Format::Plain,
        /// Dropped: a configured joint was not in the message.
        dropped_missing_joint: u64 = Format::Plain,
        /// Dropped: `position`/`velocity` lengths differ from `name`'s.
        dropped_bad_length: u64 = Format::Plain,
        /// Dropped: a NaN or infinite value in a configured joint.
        dropped_non_finite: u64 = Format::Plain,
        /// Dropped: no velocity and none to estimate from.
        dropped_no_velocity: u64 = Format::Plain,
        /// Periods whose law step failed (zero torque).
        step_failures: u64 = Format::Plain,
        /// Diagnostics windows the publisher had no room for.
        diagnostics_snapshots_dropped: u64 = Format::Plain,
        /// Periods with the torque at its limit, since start.
        saturated_periods: u64 = Format::Plain,
        /// The adaptive state's size δ (`AdaptiveNorms`, paper Eq. 34).
        farc_delta: f64 = Format::Fixed(6),
        /// The largest adaptive parameter in absolute value.
        farc_adaptive_max: f64 = Format::Fixed(6),
        /// Window: fraction of periods with the torque at its limit.
        saturated_fraction: f64 = Format::Fixed(4),
        /// Largest absolute component of θ_u (the fuzzy model of U).
        farc_theta_u_max: f64 = Format::Sci(6),
        /// Largest absolute component of θ_w (the fuzzy model of W).
        farc_theta_w_max: f64 = Format::Sci(6),
        /// Frobenius norm of θ_u.
        farc_theta_u_norm: f64 = Format::Sci(6),
        /// Frobenius norm of θ_w.
        farc_theta_w_norm: f64 = Format::Sci(6),
        /// Largest robust-gain estimate ε̂.
        farc_eps_hat_max: f64 = Format::Sci(6),
        /// RMS relative prediction error of Û + Ŵτ against the measured acceleration, both
        /// filtered (`prediction`), over `prediction_window_s`; `n/a` with the PD or while
        /// the arm does not move.
        prediction_error_rel_rms: Option<f64> = Format::Sci(6),
        /// RMS of the filtered measured acceleration over the window \[rad/s²\].
        prediction_accel_rms_rad_s2: Option<f64> = Format::Sci(6),
        /// The prediction error's window \[s\].
        prediction_window_s: f64 = Format::Fixed(3),
        /// Failed writes since start, all of the controller's topics (by topic and reason:
        /// the `write_failures_*` keys after these).
        publish_failures: u64 = Format::Plain,
    }
}

impl ControlDiagnostics {
    /// The keys as a Markdown table (`farc_controller --diagnostics-markdown`,
    /// `docs/diagnostics.md`).
    pub fn markdown_table() -> String {
        let mut out = String::from("| key | meaning |\n|---|---|\n");
        for (key, doc) in Self::KEYS {
            let doc = doc.split_whitespace().collect::<Vec<_>>().join(" ");
            let _ = writeln!(out, "| `{key}` | {doc} |");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field with a value its format writes exactly (so the round trip is exact).
    fn sample() -> ControlDiagnostics {
        ControlDiagnostics {
            controller: ControllerKind::FarcPrinted,
            gravity_mode: GravityMode::Space,
            state: InputState::Stale,
            state_age_ms: Some(12.5),
            rate_hz: 1000,
            periods: 123_456,
            period_error_mean_us: -0.5,
            period_error_std_us: 3.5,
            period_error_min_us: -40.0,
            period_error_max_us: 900.5,
            exec_time_mean_us: 6.5,
            exec_time_std_us: 1.5,
            exec_time_max_us: 80.0,
            wake_latency_max_us: 77.5,
            overruns: 7,
            run_period_samples: 123_000,
            run_period_error_mean_us: 0.5,
            run_period_error_std_us: 9.5,
            run_period_error_min_us: -60.0,
            run_period_error_p50_us: 1.0,
            run_period_error_p99_us: 30.0,
            run_period_error_p999_us: 200.0,
            run_period_error_max_us: 12_000.0,
            run_periods_outside_band: 3,
            run_exec_time_samples: 123_001,
            run_exec_time_mean_us: 5.5,
            run_exec_time_std_us: 2.0,
            run_exec_time_p50_us: 5.0,
            run_exec_time_p99_us: 14.5,
            run_exec_time_p999_us: 30.5,
            run_exec_time_max_us: 95.0,
            run_wake_latency_p50_us: 55.0,
            run_wake_latency_p99_us: 120.5,
            run_wake_latency_p999_us: 300.0,
            run_wake_latency_max_us: 5_000.5,
            stale_periods: 11,
            held_periods: 12,
            states_superseded: 13,
            late_states: 14,
            state_late_max_ms: 2.125,
            run_stalls: Some(5),
            run_stall_max_late_us: Some(4_000.5),
            run_stalls_on_cpu: Some(1),
            run_stall_on_cpu_ms: Some(0.25),
            run_stalls_runqueue: Some(2),
            run_stall_runqueue_ms: Some(10.5),
            run_stalls_blocked: Some(0),
            run_stall_blocked_ms: Some(0.0),
            run_stalls_unscheduled: None,
            run_stall_unscheduled_ms: None,
            states_accepted: 120_000,
            dropped_inputs: 15,
            dropped_missing_joint: 1,
            dropped_bad_length: 2,
            dropped_non_finite: 3,
            dropped_no_velocity: 9,
            step_failures: 0,
            diagnostics_snapshots_dropped: 1,
            saturated_periods: 44,
            farc_delta: 0.015625,
            farc_adaptive_max: 3.5,
            saturated_fraction: 0.0625,
            farc_theta_u_max: 19.375,
            farc_theta_w_max: 0.5,
            farc_theta_u_norm: 150.25,
            farc_theta_w_norm: 3.75,
            farc_eps_hat_max: 0.125,
            prediction_error_rel_rms: Some(0.171875),
            prediction_accel_rms_rad_s2: None,
            prediction_window_s: 2.0,
            publish_failures: 2,
        }
    }

    fn borrowed<'a>(kv: &'a [(&'static str, String)]) -> Vec<(&'static str, &'a str)> {
        kv.iter().map(|(k, v)| (*k, v.as_str())).collect()
    }

    #[test]
    fn written_key_values_read_back_to_the_same_value_in_the_order_of_keys() {
        let d = sample();
        let kv = d.to_key_values();
        let keys: Vec<&str> = kv.iter().map(|(k, _)| *k).collect();
        let listed: Vec<&str> = ControlDiagnostics::KEYS.iter().map(|(k, _)| *k).collect();
        assert_eq!(keys, listed);
        assert_eq!(ControlDiagnostics::from_key_values(borrowed(&kv)), Ok(d));
    }

    #[test]
    fn keys_are_unique_and_each_has_a_description() {
        let mut keys: Vec<&str> = ControlDiagnostics::KEYS.iter().map(|(k, _)| *k).collect();
        keys.sort_unstable();
        let n = keys.len();
        keys.dedup();
        assert_eq!(keys.len(), n, "a key is declared twice");
        for (key, doc) in ControlDiagnostics::KEYS {
            assert!(doc.trim().len() > 10, "{key} has no description");
        }
    }

    #[test]
    fn the_wire_formats_are_the_documented_ones() {
        let kv = sample().to_key_values();
        let get = |key: &str| kv.iter().find(|(k, _)| *k == key).unwrap().1.as_str();
        assert_eq!(get("controller"), "farc-printed");
        assert_eq!(get("state"), "stale state");
        assert_eq!(get("state_age_ms"), "12.500");
        assert_eq!(get("period_error_max_us"), "900.5");
        assert_eq!(get("farc_delta"), "0.015625");
        assert_eq!(get("saturated_fraction"), "0.0625");
        assert_eq!(get("farc_theta_u_max"), "1.937500e1");
        assert_eq!(get("run_stalls_unscheduled"), NOT_AVAILABLE);
        assert_eq!(get("prediction_accel_rms_rad_s2"), NOT_AVAILABLE);
    }

    #[test]
    fn a_missing_or_malformed_key_is_a_typed_error_naming_it_and_other_keys_are_ignored() {
        let mut kv = sample().to_key_values();
        kv.push(("rss_kib", "1234".into()));
        kv.retain(|(k, _)| *k != "held_periods");
        assert_eq!(
            ControlDiagnostics::from_key_values(borrowed(&kv)),
            Err(DiagnosticsError::Missing {
                key: "held_periods"
            })
        );
        let mut kv = sample().to_key_values();
        kv.iter_mut().find(|(k, _)| *k == "periods").unwrap().1 = "-3".into();
        let err = ControlDiagnostics::from_key_values(borrowed(&kv)).unwrap_err();
        assert_eq!(
            err,
            DiagnosticsError::Malformed {
                key: "periods",
                value: "-3".into()
            }
        );
        assert!(err.to_string().contains("`periods`"), "{err}");
    }

    #[test]
    fn the_partial_reader_takes_what_a_status_holds_and_leaves_the_rest_none() {
        // As the offline recorder writes its controller status, with one value malformed.
        let p = PartialControlDiagnostics::from_key_values([
            ("farc_delta", "0.250000"),
            ("farc_adaptive_max", "oops"),
            ("prediction_error_rel_rms", "n/a"),
        ]);
        assert_eq!(p.farc_delta, Some(0.25));
        assert_eq!(p.farc_adaptive_max, None);
        assert_eq!(p.prediction_error_rel_rms, Some(None));
        assert_eq!(p.periods, None);
    }

    #[test]
    fn the_partial_writer_writes_only_its_values_and_as_the_full_writer_does() {
        let p = PartialControlDiagnostics {
            farc_delta: Some(0.25),
            state_age_ms: Some(None),
            ..Default::default()
        };
        let kv = p.to_key_values();
        assert_eq!(
            kv,
            vec![
                ("state_age_ms", NOT_AVAILABLE.to_string()),
                ("farc_delta", "0.250000".to_string())
            ]
        );
        assert_eq!(PartialControlDiagnostics::from_key_values(borrowed(&kv)), p);
    }

    #[test]
    fn the_state_key_is_ok_whenever_the_law_ran_on_a_fresh_state() {
        for kind in StatusKind::ALL {
            let state = InputState::from(kind);
            assert_eq!(state == InputState::Ok, kind.had_fresh_state(), "{kind:?}");
        }
    }

    #[test]
    fn docs_diagnostics_md_shows_the_current_table() {
        let doc = include_str!("../../docs/diagnostics.md");
        assert!(
            doc.contains(&ControlDiagnostics::markdown_table()),
            "docs/diagnostics.md is stale: paste the output of farc_controller --diagnostics-markdown"
        );
    }

    #[test]
    fn the_markdown_table_has_a_row_per_key() {
        let table = ControlDiagnostics::markdown_table();
        assert_eq!(table.lines().count(), 2 + ControlDiagnostics::KEYS.len());
        assert!(table.contains("| `farc_theta_u_max` | Largest absolute component of θ_u"));
    }
}
