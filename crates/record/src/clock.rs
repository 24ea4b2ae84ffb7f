//! The recording's clock: MCAP log and publish times are wall-clock (CLOCK_REALTIME)
//! nanoseconds since the Unix epoch, so that tools show the run's date. The headers inside
//! the messages keep their CLOCK_MONOTONIC stamps (the bytes are recorded as published); a
//! stamp is converted with the offset realtime − monotonic measured when the recording starts.

use std::time::{SystemTime, UNIX_EPOCH};

/// CLOCK_REALTIME now, nanoseconds since the Unix epoch (0 for a clock set before 1970).
pub fn realtime_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Converts CLOCK_MONOTONIC stamps to wall-clock time with one offset (realtime − monotonic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WallClock {
    offset_ns: i128,
}

impl WallClock {
    /// Measures the offset now. `monotonic` reads CLOCK_MONOTONIC in ns, the clock of the
    /// header stamps (`mpl_runtime::monotonic_ns`); the wall clock is read between two of its
    /// readings and set against their middle.
    pub fn measure(monotonic: impl Fn() -> u64) -> Self {
        let before = monotonic();
        let real = realtime_ns();
        let after = monotonic();
        let middle = (i128::from(before) + i128::from(after)) / 2;
        Self {
            offset_ns: i128::from(real) - middle,
        }
    }

    /// A clock with a known offset (realtime − monotonic, ns).
    pub fn with_offset(offset_ns: i64) -> Self {
        Self {
            offset_ns: i128::from(offset_ns),
        }
    }

    /// The offset realtime − monotonic, ns.
    pub fn offset_ns(&self) -> i64 {
        self.offset_ns.clamp(i64::MIN.into(), i64::MAX.into()) as i64
    }

    /// The wall-clock time of a CLOCK_MONOTONIC stamp, ns since the Unix epoch (clamped to
    /// the u64 range).
    pub fn wall_ns(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.offset_ns).clamp(0, u64::MAX.into()) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_monotonic_stamp_maps_to_the_wall_clock_of_its_moment() {
        let start = std::time::Instant::now();
        // A monotonic clock 1000 s past its zero, as after a boot.
        let mono = move || start.elapsed().as_nanos() as u64 + 1_000_000_000_000;
        let clock = WallClock::measure(mono);
        let now = realtime_ns();
        let wall = clock.wall_ns(mono());
        // Within a second of the wall clock (a loaded machine may pause the test between the
        // two readings), and in this century.
        assert!(wall.abs_diff(now) < 1_000_000_000, "{wall} vs {now}");
        assert!(wall > 1_600_000_000_000_000_000);
        assert_eq!(
            WallClock::with_offset(-5).wall_ns(3),
            0,
            "clamped at the epoch"
        );
        assert_eq!(WallClock::with_offset(7).wall_ns(3), 10);
        assert_eq!(WallClock::with_offset(7).offset_ns(), 7);
    }
}
