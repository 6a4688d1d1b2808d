//! `builtin_interfaces` messages.

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`: a point in time, `sec + nanosec·10⁻⁹` seconds
/// since the clock's epoch (the Unix epoch for system time; the start of the
/// simulation for sim time published on `/clock`).
///
/// Normalised form: `nanosec < 1_000_000_000`, also for negative times
/// (−1.5 s is `sec = -2, nanosec = 500_000_000`), as rclpy's `Time.to_msg()`
/// produces.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub struct Time {
    /// Whole seconds, s. Negative before the epoch.
    pub sec: i32,
    /// Fraction of the second, ns, `0..1_000_000_000` when normalised.
    pub nanosec: u32,
}
crate::ros_message!(Time, "builtin_interfaces", "Time");

/// A nanosecond count whose whole seconds do not fit into `Time::sec` (`i32`),
/// i.e. more than ~68 years from the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{nanos} ns is outside the range of builtin_interfaces/Time (sec must fit in i32)")]
pub struct TimeOutOfRange {
    /// The offending nanosecond count.
    pub nanos: i64,
}

const NANOS_PER_SEC: i64 = 1_000_000_000;

impl Time {
    /// The epoch, `0 s`.
    pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

    /// Time from nanoseconds since the epoch (negative allowed), normalised so
    /// that `nanosec < 10⁹` (floor division, as rclpy does).
    ///
    /// Errors when the whole seconds do not fit into `i32`.
    pub fn try_from_nanos(nanos: i64) -> Result<Time, TimeOutOfRange> {
        let sec =
            i32::try_from(nanos.div_euclid(NANOS_PER_SEC)).map_err(|_| TimeOutOfRange { nanos })?;
        // rem_euclid of a positive modulus is in 0..10⁹, which fits u32.
        let nanosec = nanos.rem_euclid(NANOS_PER_SEC) as u32;
        Ok(Time { sec, nanosec })
    }

    /// Like [`Time::try_from_nanos`].
    ///
    /// # Panics
    /// When the whole seconds do not fit into `i32` (beyond ±68 years from the
    /// epoch): such a stamp is a bug in the caller, not a runtime condition.
    pub fn from_nanos(nanos: i64) -> Time {
        match Self::try_from_nanos(nanos) {
            Ok(t) => t,
            Err(e) => panic!("{e}"),
        }
    }

    /// Nanoseconds since the epoch, `sec·10⁹ + nanosec`. Never overflows (also
    /// for a non-normalised `nanosec` up to `u32::MAX`).
    pub fn to_nanos(&self) -> i64 {
        i64::from(self.sec) * NANOS_PER_SEC + i64::from(self.nanosec)
    }

    /// Seconds since the epoch as `f64` (exact to the nanosecond only within
    /// ~104 days of the epoch; use [`Time::to_nanos`] for arithmetic).
    pub fn to_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_nanos_normalises_negative_times_like_rclpy() {
        assert_eq!(
            Time::from_nanos(-1_500_000_000),
            Time {
                sec: -2,
                nanosec: 500_000_000
            }
        );
        assert_eq!(
            Time::from_nanos(-1),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        assert_eq!(Time::from_nanos(1_000_000_000), Time { sec: 1, nanosec: 0 });
        assert_eq!(Time::from_nanos(0), Time::ZERO);
    }

    #[test]
    fn nanos_round_trip_over_the_whole_range() {
        let lo = i64::from(i32::MIN) * NANOS_PER_SEC;
        let hi = i64::from(i32::MAX) * NANOS_PER_SEC + NANOS_PER_SEC - 1;
        for n in [
            lo,
            lo + 1,
            -1_000_000_001,
            -1,
            0,
            1,
            999_999_999,
            1_700_000_000_123_456_789,
            hi,
        ] {
            assert_eq!(Time::from_nanos(n).to_nanos(), n, "{n}");
        }
        assert_eq!(
            Time::try_from_nanos(hi + 1),
            Err(TimeOutOfRange { nanos: hi + 1 })
        );
        assert_eq!(
            Time::try_from_nanos(lo - 1),
            Err(TimeOutOfRange { nanos: lo - 1 })
        );
    }

    #[test]
    fn to_nanos_of_non_normalised_time_does_not_overflow() {
        let t = Time {
            sec: i32::MAX,
            nanosec: u32::MAX,
        };
        assert_eq!(
            t.to_nanos(),
            i64::from(i32::MAX) * NANOS_PER_SEC + i64::from(u32::MAX)
        );
    }

    #[test]
    fn to_secs_f64() {
        assert_eq!(
            Time {
                sec: -2,
                nanosec: 500_000_000
            }
            .to_secs_f64(),
            -1.5
        );
    }
}
