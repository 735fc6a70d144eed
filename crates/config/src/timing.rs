//! The time of a sample from its own timestamp, for the controller and the twin alike.
//!
//! A state or a mocap frame carries the time its source stamped it (`utime`, on the
//! source's clock). Its age must come from that stamp, not from when it was read: a
//! controller that was not scheduled for a second (SIGSTOP, a stall) reads a queue of
//! old states at once, and each looked fresh when stamped on arrival. The source may be
//! another machine whose clock is off by an unknown offset, so [`SourceClock`]
//! estimates it as the smallest `arrival − stamp` seen (the offset plus the fastest
//! delivery), rising by at most [`DRIFT_PPM`] to follow a drifting clock. A sample's
//! local time is then `stamp + offset`: its age is the delay beyond the fastest one plus
//! the time since it arrived, and a burst of late samples cannot move the estimate. An
//! offset beyond [`MAX_OFFSET_US`] is refused: the source's clock is not synchronised
//! with this one, and no age computed from it could be trusted.

/// How fast the offset estimate may rise, µs per second of arrivals (a clock that
/// drifts faster than 200 ppm is broken).
pub const DRIFT_PPM: i64 = 200;

/// The largest clock offset accepted between a source and this host, µs. Hosts of one
/// cell run NTP or PTP (milliseconds or better); half a second off is a clock that is
/// not synchronised.
pub const MAX_OFFSET_US: i64 = 500_000;

/// A source's clock is further off than [`MAX_OFFSET_US`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockOffsetError {
    /// The estimated offset (local minus source), µs.
    pub offset_us: i64,
}

impl std::fmt::Display for ClockOffsetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "its clock is {:.3} s off this host's (more than {:.1} s): synchronise the clocks (NTP or PTP)",
            self.offset_us as f64 * 1e-6,
            MAX_OFFSET_US as f64 * 1e-6
        )
    }
}

impl std::error::Error for ClockOffsetError {}

/// The clock of one stream's source against the local clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SourceClock {
    /// (offset estimate, arrival it was last updated at), µs.
    estimate: Option<(i64, i64)>,
}

impl SourceClock {
    /// No sample seen yet.
    pub fn new() -> Self {
        SourceClock::default()
    }

    /// Forgets the estimate (the source changed).
    pub fn reset(&mut self) {
        self.estimate = None;
    }

    /// The estimated offset, µs (local minus source), once a sample was seen.
    pub fn offset_us(&self) -> Option<i64> {
        self.estimate.map(|(o, _)| o)
    }

    /// Takes a sample stamped `stamp_utime` by its source that arrived at
    /// `arrival_utime` on the local clock; returns its time on the local clock.
    pub fn local(&mut self, stamp_utime: i64, arrival_utime: i64) -> Result<i64, ClockOffsetError> {
        let seen = arrival_utime.saturating_sub(stamp_utime);
        let offset = match self.estimate {
            None => seen,
            Some((o, at)) => {
                let elapsed = arrival_utime.saturating_sub(at).max(0);
                o.saturating_add(elapsed.saturating_mul(DRIFT_PPM) / 1_000_000).min(seen)
            }
        };
        self.estimate = Some((offset, arrival_utime));
        if offset.abs() > MAX_OFFSET_US {
            return Err(ClockOffsetError { offset_us: offset });
        }
        Ok(stamp_utime.saturating_add(offset))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_of_late_samples_keeps_its_age_and_the_offset_follows_only_slowly() {
        // The source's clock is 3 ms behind; delivery takes 100–300 µs.
        let mut c = SourceClock::new();
        let behind = 3_000;
        for k in 0..500i64 {
            let sent = 1_000_000 + 2_000 * k;
            let arrival = sent + 100 + (k % 3) * 100;
            let t = c.local(sent - behind, arrival).expect("synchronised");
            // Its local time is within the delivery jitter of when it was sent.
            assert!((t - sent - 100).abs() <= 200 + 1, "{t} vs {sent}");
        }
        assert_eq!(c.offset_us(), Some(behind + 100));
        // One second without being scheduled, then the queued states at once: each is
        // as old as it really is.
        let stalled_at = 1_000_000 + 2_000 * 500;
        let woke = stalled_at + 1_000_000;
        for k in 0..100i64 {
            let sent = stalled_at + 2_000 * k;
            let t = c.local(sent - behind, woke).expect("synchronised");
            let age = woke - t;
            assert!(age >= 1_000_000 - 2_000 * k - 400, "sample {k} looks {age} µs old");
        }
        // The estimate rose by the drift allowance only.
        let rose = c.offset_us().expect("seen") - (behind + 100);
        assert!((0..=250).contains(&rose), "rose {rose} µs");
    }

    #[test]
    fn a_clock_half_a_second_off_is_refused_and_a_reset_starts_again() {
        let mut c = SourceClock::new();
        let e = c.local(1_000_000, 1_000_000 + MAX_OFFSET_US + 1).expect_err("too far");
        assert_eq!(e.offset_us, MAX_OFFSET_US + 1);
        assert!(e.to_string().contains("synchronise"));
        assert!(c.local(1_000_000, 1_000_000 - MAX_OFFSET_US - 1).is_err(), "ahead as well");
        c.reset();
        assert_eq!(c.local(5_000_000, 5_000_200), Ok(5_000_200));
    }
}
