//! Who sent a message, and whether a holder of the cell key did.
//!
//! LCM itself has no authentication: any process that reaches the multicast group can
//! publish on any channel. The channels that can move the arm or change what it may do
//! ([`AUTHENTICATED`]) therefore carry `auth_t` as their last field: the sender's
//! instance id, a per-sender sequence number and an HMAC-SHA256 under the cell key over
//! the channel name and the encoded message up to the MAC. Because the field is last,
//! its bytes are the last [`AUTH_LEN`] bytes of every such message whatever its type, so
//! [`Signer::stamp`] fills them into an encoded buffer and [`Guard::check`] reads them
//! from raw bytes before anything is decoded. Messages stay ordinary LCM messages:
//! lcm-spy, lcm-logger and the official decoders read them as any other field.
//!
//! Every one of these channels' types also starts with `int64_t utime`, read from the
//! bytes after the fingerprint ([`utime_of`]).
//!
//! A [`Guard`] at a receiver drops what it must not take, and says why ([`Refusal`]):
//! with a key, unsigned messages, bad MACs and replays (a sequence number not above the
//! sender's last); with `one_source`, messages of a second sender while the followed one
//! still speaks (another sender is followed only after the first fell silent).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};

use hrc_msgs::channels;

/// Bytes of `auth_t` on the wire: sender id, sender sequence, MAC.
pub const AUTH_LEN: usize = 8 + 8 + MAC_LEN;
/// Bytes of the MAC.
pub const MAC_LEN: usize = 32;
/// Bytes of a cell key.
pub const KEY_LEN: usize = 32;

/// The channels whose messages end with `auth_t`.
pub const AUTHENTICATED: [&str; 7] = [
    channels::UR10E_STATE,
    channels::JOINT_VELOCITY_COMMAND,
    channels::MOCAP,
    channels::ACTIVE_TASK,
    channels::CONTROL_STATUS,
    channels::OPERATOR_REQUEST,
    channels::PREDICTION_RESULT,
];

/// Whether `channel`'s messages end with `auth_t`.
pub fn is_authenticated(channel: &str) -> bool {
    AUTHENTICATED.contains(&channel)
}

/// A key or key file that cannot be used.
#[derive(Debug)]
#[non_exhaustive]
pub enum KeyError {
    /// The file could not be read or written.
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a key: one line of 64 hexadecimal digits (lines starting with
    /// `#` are comments).
    Format {
        /// The file.
        path: String,
    },
    /// Others than its owner may read the file.
    Permissions {
        /// The file.
        path: String,
        /// Its mode.
        mode: u32,
    },
    /// The operating system's random generator failed.
    Random,
}

impl std::fmt::Display for KeyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KeyError::Io { path, source } => write!(f, "{path}: {source}"),
            KeyError::Format { path } => {
                write!(
                    f,
                    "{path}: not a cell key (one line of {} hexadecimal digits; make one with `hrc key new`)",
                    2 * KEY_LEN
                )
            }
            KeyError::Permissions { path, mode } => write!(
                f,
                "{path}: others may read the cell key (mode {mode:o}); make it readable by its owner only (chmod 600)"
            ),
            KeyError::Random => f.write_str("the system's random generator failed"),
        }
    }
}

impl std::error::Error for KeyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            KeyError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// The cell key: holding it is what makes a process part of the cell.
#[derive(Clone)]
pub struct CellKey {
    key: ring::hmac::Key,
    fingerprint: String,
}

impl std::fmt::Debug for CellKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellKey").field("fingerprint", &self.fingerprint).finish_non_exhaustive()
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl CellKey {
    /// A key from its bytes.
    pub fn from_bytes(bytes: &[u8; KEY_LEN]) -> CellKey {
        // The fingerprint names a key in logs without revealing it: the first bytes of
        // its HMAC of a fixed label.
        let key = ring::hmac::Key::new(ring::hmac::HMAC_SHA256, bytes);
        let tag = ring::hmac::sign(&key, b"hrc cell key fingerprint");
        CellKey { key, fingerprint: hex(&tag.as_ref()[..4]) }
    }

    /// A new random key and its bytes.
    pub fn generate() -> Result<(CellKey, [u8; KEY_LEN]), KeyError> {
        let mut b = [0u8; KEY_LEN];
        ring::rand::SecureRandom::fill(&ring::rand::SystemRandom::new(), &mut b).map_err(|_| KeyError::Random)?;
        Ok((CellKey::from_bytes(&b), b))
    }

    /// Writes a new key to `path` (readable by its owner only); refuses to overwrite.
    pub fn write_new(path: &Path) -> Result<CellKey, KeyError> {
        use std::io::Write;
        let io = |source| KeyError::Io { path: path.display().to_string(), source };
        let (key, bytes) = CellKey::generate()?;
        let mut opts = std::fs::OpenOptions::new();
        opts.write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut opts, 0o600);
        let mut f = opts.open(path).map_err(io)?;
        writeln!(f, "# hrc cell key {}: every process that holds it speaks for the cell", key.fingerprint)
            .and_then(|()| writeln!(f, "{}", hex(&bytes)))
            .map_err(io)?;
        Ok(key)
    }

    /// Reads a key written by [`CellKey::write_new`]; refuses a file others may read.
    pub fn read(path: &Path) -> Result<CellKey, KeyError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| KeyError::Io { path: name.clone(), source })?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path)
                .map_err(|source| KeyError::Io { path: name.clone(), source })?
                .permissions()
                .mode();
            if mode & 0o077 != 0 {
                return Err(KeyError::Permissions { path: name, mode: mode & 0o777 });
            }
        }
        CellKey::parse(&text).ok_or(KeyError::Format { path: name })
    }

    /// A key from the text of a key file.
    pub fn parse(text: &str) -> Option<CellKey> {
        let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#'));
        let line = lines.next()?;
        if lines.next().is_some() || line.len() != 2 * KEY_LEN {
            return None;
        }
        let mut b = [0u8; KEY_LEN];
        for (i, byte) in b.iter_mut().enumerate() {
            *byte = u8::from_str_radix(line.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        Some(CellKey::from_bytes(&b))
    }

    /// Eight hexadecimal digits that name the key (not secret).
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    fn mac(&self, channel: &str, body: &[u8]) -> ring::hmac::Tag {
        let mut ctx = ring::hmac::Context::with_key(&self.key);
        ctx.update(channel.as_bytes());
        // A separator that no channel name contains, so that channel and body cannot
        // trade bytes.
        ctx.update(&[0]);
        ctx.update(body);
        ctx.sign()
    }
}

/// The sender id and sequence number of a raw message of an authenticated channel
/// (`None`: too short to hold them).
pub fn sender_of(encoded: &[u8]) -> Option<(i64, i64)> {
    let n = encoded.len();
    if n < 8 + 8 + AUTH_LEN {
        return None;
    }
    let at = |i: usize| i64::from_be_bytes(encoded[i..i + 8].try_into().unwrap_or([0; 8]));
    Some((at(n - AUTH_LEN), at(n - AUTH_LEN + 8)))
}

/// The `utime` of a raw message of an authenticated channel (its first field, after
/// the fingerprint).
pub fn utime_of(encoded: &[u8]) -> Option<i64> {
    encoded.get(8..16).and_then(|b| b.try_into().ok()).map(i64::from_be_bytes)
}

/// Stamps one sender's outgoing messages: its id, a sequence number per channel, and
/// the MAC when it holds the key.
#[derive(Debug)]
pub struct Signer {
    sender_id: i64,
    key: Option<Arc<CellKey>>,
    seqs: [AtomicI64; AUTHENTICATED.len()],
}

impl Signer {
    /// A signer for sender `sender_id` (a node's instance id), with the cell key or
    /// without one (the MAC is then left zero).
    pub fn new(sender_id: i64, key: Option<Arc<CellKey>>) -> Signer {
        Signer { sender_id, key, seqs: Default::default() }
    }

    /// The sender id it stamps.
    pub fn sender_id(&self) -> i64 {
        self.sender_id
    }

    /// Whether it signs with a key.
    pub fn has_key(&self) -> bool {
        self.key.is_some()
    }

    /// Fills sender id, sequence number and MAC into the last [`AUTH_LEN`] bytes of
    /// `encoded`, a message of `channel`. Returns false (and leaves the bytes alone)
    /// for a channel that is not authenticated or a buffer too short.
    pub fn stamp(&self, channel: &str, encoded: &mut [u8]) -> bool {
        let Some(k) = AUTHENTICATED.iter().position(|c| *c == channel) else { return false };
        let n = encoded.len();
        if n < 8 + 8 + AUTH_LEN {
            return false;
        }
        let seq = self.seqs[k].fetch_add(1, Ordering::Relaxed) + 1;
        encoded[n - AUTH_LEN..n - AUTH_LEN + 8].copy_from_slice(&self.sender_id.to_be_bytes());
        encoded[n - AUTH_LEN + 8..n - MAC_LEN].copy_from_slice(&seq.to_be_bytes());
        match &self.key {
            Some(key) => {
                let tag = key.mac(channel, &encoded[..n - MAC_LEN]);
                encoded[n - MAC_LEN..].copy_from_slice(tag.as_ref());
            }
            None => encoded[n - MAC_LEN..].fill(0),
        }
        true
    }
}

/// Why a [`Guard`] dropped a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Too short to carry `auth_t`, or (with a key) the sender id is 0.
    Unsigned,
    /// The MAC does not match the cell key.
    BadMac,
    /// The sender's sequence number did not rise (a replay, or a duplicate).
    Replay,
    /// The message's time is further from the receiver's clock than allowed.
    Stale,
    /// Two sources send under the followed sender's id (its sequence keeps going back).
    Spoofed {
        /// The sender id they share.
        sender: i64,
    },
    /// Another sender is followed on this one-source stream.
    SecondSource {
        /// The sender refused.
        sender: i64,
        /// The sender followed.
        followed: i64,
    },
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Unsigned => f.write_str("not signed"),
            Refusal::BadMac => f.write_str("its MAC does not match the cell key"),
            Refusal::Replay => f.write_str("a replayed sequence number"),
            Refusal::Stale => f.write_str("its time is too far from this host's clock"),
            Refusal::SecondSource { sender, followed } => {
                write!(f, "a second source ({sender:x}) while {followed:x} is followed")
            }
            Refusal::Spoofed { sender } => write!(f, "two sources send as {sender:x}"),
        }
    }
}

/// Counters of a [`Guard`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GuardStats {
    /// Messages taken.
    pub accepted: u64,
    /// Dropped as unsigned.
    pub unsigned: u64,
    /// Dropped for a bad MAC.
    pub bad_mac: u64,
    /// Dropped as replays.
    pub replayed: u64,
    /// Dropped as too old or too new.
    pub stale: u64,
    /// Dropped as from a second source.
    pub second_source: u64,
    /// Dropped because two sources share the followed sender id (its sequence number
    /// went back again and again: a spoofed id).
    pub spoofed: u64,
    /// The last second source refused (0: none).
    pub last_second_source: i64,
    /// The sender followed (one-source streams; 0: none yet).
    pub followed: i64,
    /// Times the followed sender changed after the previous one fell silent.
    pub switches: u64,
}

/// Senders remembered for replay detection (the least recently heard is forgotten).
const MAX_SENDERS: usize = 32;

/// What a receiver takes on one channel; see the module documentation.
#[derive(Debug, Clone)]
pub struct Guard {
    key: Option<Arc<CellKey>>,
    /// One sender at a time; another after the followed one is silent this long, µs.
    one_source_switch_us: Option<i64>,
    /// Largest |message utime − receiver clock| taken, µs (`None`: not checked).
    max_skew_us: Option<i64>,
    /// (sender, last sequence, last utime).
    senders: Vec<(i64, i64, i64)>,
    followed: Option<(i64, i64)>,
    /// The followed sender's sequence went back: (times in the window, window start µs).
    backwards: (u32, i64),
    /// Everything of the followed sender is refused until then, µs (a spoofed id).
    spoofed_until: i64,
    stats: GuardStats,
}

/// On a one-source stream, this many sequence numbers going back within
/// [`SPOOF_WINDOW_US`] mean two sources share one sender id.
const SPOOF_BACKWARDS: u32 = 3;
/// See [`SPOOF_BACKWARDS`], µs.
const SPOOF_WINDOW_US: i64 = 100_000;
/// A spoofed sender id is refused for this long after it was last seen going back, µs.
const SPOOF_HOLD_US: i64 = 1_000_000;

impl Guard {
    /// A guard that takes every message that carries `auth_t`; with `key`, only messages
    /// it signed, in rising order per sender.
    pub fn new(key: Option<Arc<CellKey>>) -> Guard {
        Guard {
            key,
            one_source_switch_us: None,
            max_skew_us: None,
            senders: Vec::with_capacity(MAX_SENDERS),
            followed: None,
            backwards: (0, i64::MIN),
            spoofed_until: i64::MIN,
            stats: GuardStats::default(),
        }
    }

    /// Follows one sender at a time; another one is taken after the followed one has
    /// been silent for `switch_after_us` (by the messages' own times).
    pub fn one_source(mut self, switch_after_us: i64) -> Guard {
        self.one_source_switch_us = Some(switch_after_us);
        self
    }

    /// Drops messages whose `utime` is more than `max_skew_us` from the receiver's
    /// clock (replays of old recordings; a sender whose clock is off).
    pub fn max_skew(mut self, max_skew_us: i64) -> Guard {
        self.max_skew_us = Some(max_skew_us);
        self
    }

    /// Whether it checks MACs.
    pub fn has_key(&self) -> bool {
        self.key.is_some()
    }

    /// The counters.
    pub fn stats(&self) -> GuardStats {
        self.stats
    }

    /// Checks a raw message of `channel` at the receiver's time `now_utime`; returns
    /// its sender, or why it is dropped (counted).
    pub fn check(&mut self, channel: &str, encoded: &[u8], now_utime: i64) -> Result<i64, Refusal> {
        let r = self.check_inner(channel, encoded, now_utime);
        match r {
            Ok(_) => self.stats.accepted += 1,
            Err(Refusal::Unsigned) => self.stats.unsigned += 1,
            Err(Refusal::BadMac) => self.stats.bad_mac += 1,
            Err(Refusal::Replay) => self.stats.replayed += 1,
            Err(Refusal::Stale) => self.stats.stale += 1,
            Err(Refusal::SecondSource { sender, .. }) => {
                self.stats.second_source += 1;
                self.stats.last_second_source = sender;
            }
            Err(Refusal::Spoofed { .. }) => self.stats.spoofed += 1,
        }
        r
    }

    fn check_inner(&mut self, channel: &str, encoded: &[u8], now_utime: i64) -> Result<i64, Refusal> {
        let (sender, seq) = sender_of(encoded).ok_or(Refusal::Unsigned)?;
        // Without a key anything goes that carries the field (a tool that does not stamp
        // its messages is sender 0); with one, only what the key signed.
        if sender == 0 && self.key.is_some() {
            return Err(Refusal::Unsigned);
        }
        let utime = utime_of(encoded).ok_or(Refusal::Unsigned)?;
        if let Some(key) = &self.key {
            let n = encoded.len();
            let tag = key.mac(channel, &encoded[..n - MAC_LEN]);
            // Constant time: the comparison does not stop at the first differing byte.
            let diff = tag.as_ref().iter().zip(&encoded[n - MAC_LEN..]).fold(0u8, |d, (a, b)| d | (a ^ b));
            if diff != 0 {
                return Err(Refusal::BadMac);
            }
        }
        if let Some(skew) = self.max_skew_us
            && (utime - now_utime).abs() > skew
        {
            return Err(Refusal::Stale);
        }
        // Replays: only with a key is the sequence number the sender's own.
        let known = self.senders.iter().position(|(s, _, _)| *s == sender);
        if self.key.is_some()
            && let Some(i) = known
            && seq <= self.senders[i].1
        {
            return Err(Refusal::Replay);
        }
        if let Some(switch_us) = self.one_source_switch_us {
            // Two sources with one id (a forger copying the followed sender's id, with
            // or without a key to sign): its sequence goes back again and again. Then
            // nothing of that id is taken, and the robot's own watchdog stops the arm.
            if self.followed.is_some_and(|(f, _)| f == sender)
                && let Some(i) = known
                && seq < self.senders[i].1
            {
                let (n, from) = self.backwards;
                self.backwards = if utime.saturating_sub(from) > SPOOF_WINDOW_US { (1, utime) } else { (n + 1, from) };
                if self.backwards.0 >= SPOOF_BACKWARDS {
                    self.spoofed_until = utime.saturating_add(SPOOF_HOLD_US);
                }
            }
            if self.followed.is_some_and(|(f, _)| f == sender) && utime < self.spoofed_until {
                // The sequence is compared with the message before, so that the real
                // sender alone, rising again, is taken once the hold is over.
                if let Some(i) = known {
                    self.senders[i].1 = seq;
                }
                return Err(Refusal::Spoofed { sender });
            }
            match self.followed {
                Some((f, last)) if f != sender => {
                    if utime - last <= switch_us {
                        return Err(Refusal::SecondSource { sender, followed: f });
                    }
                    self.stats.switches += 1;
                    self.followed = Some((sender, utime));
                }
                _ => self.followed = Some((sender, utime.max(self.followed.map_or(i64::MIN, |(_, t)| t)))),
            }
            self.stats.followed = sender;
        }
        match known {
            Some(i) => self.senders[i] = (sender, seq, utime),
            None => {
                if self.senders.len() >= MAX_SENDERS
                    && let Some(oldest) = (0..self.senders.len()).min_by_key(|&i| self.senders[i].2)
                {
                    self.senders.swap_remove(oldest);
                }
                self.senders.push((sender, seq, utime));
            }
        }
        Ok(sender)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hrc_msgs::{Message, hrc};

    fn encoded(signer: &Signer, utime: i64) -> Vec<u8> {
        let cmd = hrc::JointVelocityCommand { utime, seq: 1, ..Default::default() };
        let mut b = cmd.encode().expect("encodes");
        assert!(signer.stamp(channels::JOINT_VELOCITY_COMMAND, &mut b));
        b
    }

    #[test]
    fn auth_is_the_last_field_of_every_authenticated_type() {
        let a = hrc::Auth { sender_id: 0x0102_0304_0506_0708, sender_seq: 9, mac: [0xab; 32] };
        let tail = a.encode().expect("encodes");
        // The nested encoding has no fingerprint of its own.
        let tail = &tail[8..];
        assert_eq!(tail.len(), AUTH_LEN);
        let check = |bytes: Vec<u8>| {
            assert_eq!(&bytes[bytes.len() - AUTH_LEN..], tail);
            assert_eq!(sender_of(&bytes), Some((0x0102_0304_0506_0708, 9)));
            assert_eq!(utime_of(&bytes), Some(77));
        };
        check(hrc::Ur10eState { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
        check(hrc::JointVelocityCommand { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
        check(hrc::MocapFrame { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
        check(hrc::ActiveTask { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
        check(hrc::ControlStatus { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
        check(hrc::OperatorRequest { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
        check(hrc::PredictionResult { utime: 77, auth: a.clone(), ..Default::default() }.encode().expect("e"));
    }

    #[test]
    fn a_signed_message_passes_and_a_changed_forged_or_replayed_one_does_not() {
        let key = Arc::new(CellKey::generate().expect("random").0);
        let signer = Signer::new(42, Some(key.clone()));
        let mut guard = Guard::new(Some(key.clone()));
        let b = encoded(&signer, 1000);
        assert_eq!(guard.check(channels::JOINT_VELOCITY_COMMAND, &b, 1000), Ok(42));
        assert_eq!(guard.check(channels::JOINT_VELOCITY_COMMAND, &b, 1000), Err(Refusal::Replay));
        // Another channel: the MAC covers the channel name.
        let b2 = encoded(&signer, 1000);
        assert_eq!(guard.check(channels::UR10E_STATE, &b2, 1000), Err(Refusal::BadMac));
        let mut changed = encoded(&signer, 1000);
        changed[20] ^= 1;
        assert_eq!(guard.check(channels::JOINT_VELOCITY_COMMAND, &changed, 1000), Err(Refusal::BadMac));
        // Without the key: a forger's own signer.
        let forger = Signer::new(43, Some(Arc::new(CellKey::generate().expect("random").0)));
        let f = encoded(&forger, 1000);
        assert_eq!(guard.check(channels::JOINT_VELOCITY_COMMAND, &f, 1000), Err(Refusal::BadMac));
        let unsigned = Signer::new(44, None);
        let u = encoded(&unsigned, 1000);
        assert_eq!(guard.check(channels::JOINT_VELOCITY_COMMAND, &u, 1000), Err(Refusal::BadMac));
        let zero = hrc::JointVelocityCommand::default().encode().expect("e");
        assert_eq!(guard.check(channels::JOINT_VELOCITY_COMMAND, &zero, 0), Err(Refusal::Unsigned));
        let s = guard.stats();
        assert_eq!((s.accepted, s.replayed, s.bad_mac, s.unsigned), (1, 1, 4, 1));
    }

    #[test]
    fn one_source_refuses_a_second_sender_until_the_first_falls_silent() {
        let (a, b) = (Signer::new(1, None), Signer::new(2, None));
        let mut guard = Guard::new(None).one_source(300_000);
        let ch = channels::JOINT_VELOCITY_COMMAND;
        assert_eq!(guard.check(ch, &encoded(&a, 1_000_000), 0), Ok(1));
        assert_eq!(guard.check(ch, &encoded(&b, 1_100_000), 0), Err(Refusal::SecondSource { sender: 2, followed: 1 }));
        assert_eq!(guard.check(ch, &encoded(&a, 1_200_000), 0), Ok(1));
        // a silent for more than 0.3 s by b's clock: b is followed from now on.
        assert_eq!(guard.check(ch, &encoded(&b, 1_600_000), 0), Ok(2));
        assert!(guard.check(ch, &encoded(&a, 1_650_000), 0).is_err());
        let s = guard.stats();
        assert_eq!((s.second_source, s.switches, s.followed, s.last_second_source), (2, 1, 2, 1));
    }

    #[test]
    fn a_message_far_from_the_receivers_clock_is_stale() {
        let key = Arc::new(CellKey::generate().expect("random").0);
        let signer = Signer::new(5, Some(key.clone()));
        let mut guard = Guard::new(Some(key)).max_skew(2_000_000);
        let ch = channels::JOINT_VELOCITY_COMMAND;
        assert_eq!(guard.check(ch, &encoded(&signer, 10_000_000), 13_000_000), Err(Refusal::Stale));
        assert_eq!(guard.check(ch, &encoded(&signer, 12_000_000), 13_000_000), Ok(5));
    }

    #[test]
    fn key_files_round_trip_and_bad_ones_are_named() {
        let dir = std::env::temp_dir().join(format!("hrc-key-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("cell.key");
        let k = CellKey::write_new(&path).expect("written");
        assert!(CellKey::write_new(&path).is_err(), "never overwrites");
        let r = CellKey::read(&path).expect("read back");
        assert_eq!(k.fingerprint(), r.fingerprint());
        std::fs::write(dir.join("bad.key"), "not a key\n").expect("write");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(dir.join("bad.key"), std::fs::Permissions::from_mode(0o600)).expect("chmod");
            assert!(matches!(CellKey::read(&dir.join("bad.key")), Err(KeyError::Format { .. })));
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
            assert!(matches!(CellKey::read(&path), Err(KeyError::Permissions { .. })));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn two_sources_under_one_sender_id_are_both_refused_for_a_second() {
        // Without a key (a host-local bus), a forger copies the controller's sender id and
        // sends higher sequence numbers.
        let (controller, forger) = (Signer::new(5, None), Signer::new(5, None));
        for _ in 0..1_000_000 {
            // The forger's own counter starts far ahead.
            forger.seqs[1].fetch_add(1, Ordering::Relaxed);
        }
        let ch = channels::JOINT_VELOCITY_COMMAND;
        let mut guard = Guard::new(None).one_source(300_000);
        let mut t = 1_000_000;
        for _ in 0..50 {
            t += 2_000;
            assert!(guard.check(ch, &encoded(&controller, t), t).is_ok());
        }
        let mut taken_after = Vec::new();
        for k in 0..100 {
            t += 1_000;
            let who = if k % 2 == 0 { &forger } else { &controller };
            taken_after.push(guard.check(ch, &encoded(who, t), t).is_ok());
        }
        // A few interleaved messages get through, then neither does.
        let last_taken = taken_after.iter().rposition(|ok| *ok).expect("some");
        assert!(last_taken < 8, "taken up to message {last_taken}");
        assert!(guard.stats().spoofed >= 90, "{:?}", guard.stats());
        assert_eq!(guard.check(ch, &encoded(&controller, t + 1_000), t + 1_000), Err(Refusal::Spoofed { sender: 5 }));
        // The controller alone: refused for a second after the last sequence went back,
        // then taken again.
        t += SPOOF_HOLD_US / 2;
        assert!(guard.check(ch, &encoded(&controller, t), t).is_err(), "within the hold");
        t += SPOOF_HOLD_US / 2 + 10_000;
        assert!(guard.check(ch, &encoded(&controller, t), t).is_ok(), "{:?}", guard.stats());
        assert!(Refusal::Spoofed { sender: 5 }.to_string().contains("two sources"));
    }
}
