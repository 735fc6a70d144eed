//! What a bridge knows about itself, and the `bridge_status_t` made from it.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use hrc_bus::{BusError, Lcm, now_utime};
use hrc_msgs::{channels, hrc};

/// The state of a bridge's link to its device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connection {
    /// No link; the bridge will try again.
    Disconnected,
    /// Connecting or negotiating.
    Connecting,
    /// Samples flow.
    Connected,
}

/// Counters of one bridge. Times are on the monotonic clock; the status carries ages.
#[derive(Debug)]
pub struct Health {
    name: &'static str,
    connection: Connection,
    samples: i64,
    last_sample: Option<Instant>,
    /// Arrival times of the samples of the last second.
    window: VecDeque<Instant>,
    decode_errors: i64,
    /// Error kinds seen so far (each is logged once).
    kinds_seen: Vec<String>,
    forwarding: bool,
    detail: String,
    /// When the next periodic status is due.
    next_status: Instant,
}

/// Status period, s (2 Hz).
pub const STATUS_PERIOD_S: f64 = 0.5;

impl Health {
    /// A bridge called `name` ("ur-rtde", "natnet"), disconnected, nothing received.
    pub fn new(name: &'static str) -> Health {
        Health {
            name,
            connection: Connection::Disconnected,
            samples: 0,
            last_sample: None,
            window: VecDeque::with_capacity(1024),
            decode_errors: 0,
            kinds_seen: Vec::new(),
            forwarding: false,
            detail: String::new(),
            next_status: Instant::now(),
        }
    }

    /// The bridge's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Sets the connection state; `detail` says why when it is not connected.
    pub fn set_connection(&mut self, c: Connection, detail: &str) {
        if c != self.connection || detail != self.detail {
            let what = match c {
                Connection::Disconnected => "disconnected",
                Connection::Connecting => "connecting",
                Connection::Connected => "connected",
            };
            if detail.is_empty() {
                tracing::info!("{}: {what}", self.name);
            } else {
                tracing::warn!("{}: {what}: {detail}", self.name);
            }
            // A change is reported at the next chance, not at the next period.
            self.next_status = Instant::now();
        }
        self.connection = c;
        detail.clone_into(&mut self.detail);
        if c != Connection::Connected {
            self.forwarding = false;
        }
    }

    /// The connection state.
    pub fn connection(&self) -> Connection {
        self.connection
    }

    /// Whether commands reach the device (RTDE: robot running, safety normal, program
    /// alive; NatNet: always once connected, it has no commands).
    pub fn set_forwarding(&mut self, forwarding: bool, detail: &str) {
        if forwarding != self.forwarding {
            self.next_status = Instant::now();
            if forwarding {
                tracing::info!("{}: forwarding commands", self.name);
            } else {
                tracing::warn!("{}: not forwarding commands: {detail}", self.name);
            }
        }
        self.forwarding = forwarding;
        if !detail.is_empty() || forwarding {
            detail.clone_into(&mut self.detail);
        }
    }

    /// Whether commands are forwarded.
    pub fn forwarding(&self) -> bool {
        self.forwarding
    }

    /// A sample arrived at `at`.
    pub fn sample(&mut self, at: Instant) {
        self.samples += 1;
        self.last_sample = Some(at);
        self.window.push_back(at);
        self.trim(at);
    }

    /// Samples received so far.
    pub fn samples(&self) -> i64 {
        self.samples
    }

    /// A packet could not be decoded; the first error of each `kind` is logged with
    /// `message`, later ones are only counted.
    pub fn decode_error(&mut self, kind: &str, message: &str) {
        self.decode_errors += 1;
        if !self.kinds_seen.iter().any(|k| k == kind) {
            self.kinds_seen.push(kind.to_owned());
            tracing::warn!("{}: decode error ({kind}, logged once per kind): {message}", self.name);
        }
    }

    /// Decode errors so far.
    pub fn decode_errors(&self) -> i64 {
        self.decode_errors
    }

    fn trim(&mut self, now: Instant) {
        while self.window.front().is_some_and(|t| now.saturating_duration_since(*t) > Duration::from_secs(1)) {
            self.window.pop_front();
        }
    }

    /// Samples per second over the last second, at `now`.
    pub fn rate_hz(&mut self, now: Instant) -> f64 {
        self.trim(now);
        self.window.len() as f64
    }

    /// Publishes the status on `HRC_BRIDGE_STATUS` if one is due (every
    /// [`STATUS_PERIOD_S`]) or `now_too` (a change worth reporting at once).
    pub fn publish_status(&mut self, lcm: &Lcm, now_too: bool) -> Result<(), BusError> {
        let now = Instant::now();
        if now_too || now >= self.next_status {
            self.next_status = now + Duration::from_secs_f64(STATUS_PERIOD_S);
            lcm.publish(channels::BRIDGE_STATUS, &self.status(now, now_utime()))?;
        }
        Ok(())
    }

    /// The status at `now` (`utime` is the bus time stamp).
    pub fn status(&mut self, now: Instant, utime: i64) -> hrc::BridgeStatus {
        let rate = self.rate_hz(now);
        hrc::BridgeStatus {
            utime,
            bridge: self.name.to_owned(),
            connection: match self.connection {
                Connection::Disconnected => hrc::BridgeStatus::CONNECTION_DISCONNECTED,
                Connection::Connecting => hrc::BridgeStatus::CONNECTION_CONNECTING,
                Connection::Connected => hrc::BridgeStatus::CONNECTION_CONNECTED,
            },
            rate_hz: rate as f32,
            last_sample_age_us: self
                .last_sample
                .map_or(-1, |t| i64::try_from(now.saturating_duration_since(t).as_micros()).unwrap_or(i64::MAX)),
            samples: self.samples,
            decode_errors: self.decode_errors,
            forwarding: self.forwarding,
            detail: self.detail.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_age_and_errors_are_reported() {
        let mut h = Health::new("natnet");
        let t0 = Instant::now();
        let s = h.status(t0, 5);
        assert_eq!(s.connection, hrc::BridgeStatus::CONNECTION_DISCONNECTED);
        assert_eq!(s.last_sample_age_us, -1);
        assert!(!s.forwarding);
        h.set_connection(Connection::Connected, "");
        h.set_forwarding(true, "");
        for k in 0..240 {
            h.sample(t0 + Duration::from_micros(k * 8333));
        }
        let now = t0 + Duration::from_millis(2000);
        let s = h.status(now, 6);
        // Samples every 8.333 ms up to 1.992 s: those in [1.0, 2.0] s count (k = 121..239).
        assert_eq!(s.rate_hz, 119.0);
        assert_eq!(s.samples, 240);
        assert_eq!(s.last_sample_age_us, 2_000_000 - 239 * 8333);
        h.decode_error("truncated", "3 bytes short");
        h.decode_error("truncated", "3 bytes short");
        h.decode_error("unknown message", "id 99");
        let s = h.status(now, 7);
        assert_eq!(s.decode_errors, 3);
        assert_eq!(h.kinds_seen, ["truncated", "unknown message"]);
        // Losing the link stops forwarding and says why.
        h.set_connection(Connection::Disconnected, "connection reset");
        let s = h.status(now + Duration::from_secs(3), 8);
        assert!(!s.forwarding);
        assert_eq!(s.rate_hz, 0.0);
        assert_eq!(s.detail, "connection reset");
    }
}
