//! LCM event logs (the format lcm-logger writes), read by the project itself.
//!
//! Why not liblcm's reader: liblcm 1.5.3 trusts an event's length fields. A 142-byte
//! log whose one event claims a 0x7fffffff-byte payload made its event reader crash
//! the process (rc 139, inside `lcm_eventlog_read_next_event`), and the official
//! Python `EventLog`, built on the same C code, crashed too. Logs come from other
//! machines and other people; reading one must give an error, never a crash. So every
//! header is checked against what is left of the file before anything is read, and
//! [`validate`] walks a whole log the same way before it is handed to liblcm (the
//! `file://` provider, `lcm-logplayer`).
//!
//! The format, per event, big-endian: u32 sync word `0xEDA1DA01`, i64 event number,
//! i64 timestamp (µs since the epoch), i32 channel length, i32 data length, the
//! channel (no NUL), the data.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// The word that starts every event.
pub const SYNC: u32 = 0xEDA1_DA01;
/// Bytes of an event's header.
pub const HEADER_BYTES: u64 = 28;
/// LCM's longest channel name.
pub const MAX_CHANNEL_BYTES: usize = 63;
/// The largest message LCM sends (its UDP fragmentation limit is far above any message
/// of this project; lcm-logger records what arrived).
pub const MAX_DATA_BYTES: u64 = 256 * 1024 * 1024;

/// One event of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogEvent {
    /// Its number in the log (lcm-logger counts from 0).
    pub event_number: i64,
    /// When it was recorded, µs since the Unix epoch.
    pub utime: i64,
    /// The channel.
    pub channel: String,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// Why a log cannot be read.
#[derive(Debug)]
pub enum LogError {
    /// The file could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An event does not start with the sync word.
    BadSync {
        /// Byte offset of the event.
        offset: u64,
        /// What is there instead.
        found: u32,
    },
    /// A length field is negative, above its limit, or runs past the end of the file.
    BadLength {
        /// Byte offset of the event.
        offset: u64,
        /// Which length ("channel" or "data").
        field: &'static str,
        /// Its value.
        value: i64,
        /// Bytes left in the file after the header.
        left: u64,
    },
    /// The file ends inside an event's header.
    Truncated {
        /// Byte offset of the event.
        offset: u64,
        /// Bytes left.
        left: u64,
    },
    /// A channel name is not UTF-8.
    BadChannel {
        /// Byte offset of the event.
        offset: u64,
    },
}

impl std::fmt::Display for LogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LogError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            LogError::BadSync { offset, found } => {
                write!(f, "not an LCM log event at byte {offset}: {found:#010x} instead of the sync word {SYNC:#010x}")
            }
            LogError::BadLength { offset, field, value, left } => write!(
                f,
                "the event at byte {offset} claims {value} bytes of {field}; {left} bytes are left in the file"
            ),
            LogError::Truncated { offset, left } => {
                write!(f, "the log ends inside the event at byte {offset} ({left} of {HEADER_BYTES} header bytes)")
            }
            LogError::BadChannel { offset } => write!(f, "the channel of the event at byte {offset} is not UTF-8"),
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LogError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Reads a log event by event; every length is checked before it is used.
///
/// By default the first damaged event ends the log with its error. A reader made by
/// [`LogReader::salvaging`] goes on instead: it looks for the next sync word that starts
/// a well-formed event header and reads on from there, so every readable event of a
/// damaged or cut log is used; what it skipped is in [`LogReader::damage`].
pub struct LogReader {
    path: PathBuf,
    file: BufReader<File>,
    offset: u64,
    len: u64,
    failed: bool,
    salvage: bool,
    damage: Damage,
}

/// What a salvaging [`LogReader`] skipped.
#[derive(Debug, Default)]
pub struct Damage {
    /// Stretches of the file that held no readable event, each with the error that
    /// started it.
    pub regions: Vec<(u64, LogError)>,
    /// Bytes skipped in all.
    pub bytes_skipped: u64,
}

impl Damage {
    /// Whether the whole file was read.
    pub fn is_empty(&self) -> bool {
        self.regions.is_empty()
    }
}

impl std::fmt::Debug for LogReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader").field("path", &self.path).field("offset", &self.offset).finish()
    }
}

impl LogReader {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<LogReader, LogError> {
        let io = |source| LogError::Io { path: path.to_owned(), source };
        let file = File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        Ok(LogReader {
            path: path.to_owned(),
            file: BufReader::new(file),
            offset: 0,
            len,
            failed: false,
            salvage: false,
            damage: Damage::default(),
        })
    }

    /// Opens `path` to read every readable event, skipping damaged stretches.
    pub fn salvaging(path: &Path) -> Result<LogReader, LogError> {
        Ok(LogReader { salvage: true, ..LogReader::open(path)? })
    }

    /// What has been skipped so far (only a salvaging reader skips).
    pub fn damage(&self) -> &Damage {
        &self.damage
    }

    /// Bytes of the file read or skipped so far, and the file's length.
    pub fn progress(&self) -> (u64, u64) {
        (self.offset, self.len)
    }

    /// After a damaged event at `at`: the offset of the next sync word after it that
    /// starts a well-formed header, or the end of the file. The reader is left there.
    fn resync(&mut self, at: u64) -> Result<(), LogError> {
        let io = |path: &Path, source| LogError::Io { path: path.to_owned(), source };
        let mut pos = at + 1;
        self.file.seek(SeekFrom::Start(pos)).map_err(|e| io(&self.path, e))?;
        let mut window = 0u32;
        let mut have = 0u32;
        let mut byte = [0u8; 1];
        loop {
            if pos >= self.len {
                self.offset = self.len;
                return Ok(());
            }
            self.file.read_exact(&mut byte).map_err(|e| io(&self.path, e))?;
            pos += 1;
            window = (window << 8) | u32::from(byte[0]);
            have += 1;
            if have >= 4 && window == SYNC {
                let start = pos - 4;
                self.offset = start;
                self.file.seek(SeekFrom::Start(start)).map_err(|e| io(&self.path, e))?;
                if self.header().is_ok() {
                    self.file.seek(SeekFrom::Start(start)).map_err(|e| io(&self.path, e))?;
                    return Ok(());
                }
                self.file.seek(SeekFrom::Start(pos)).map_err(|e| io(&self.path, e))?;
            }
        }
    }

    /// The next event's header, checked: (event number, utime, channel length, data
    /// length), or `None` at the end of the file.
    fn header(&mut self) -> Result<Option<(i64, i64, usize, usize)>, LogError> {
        let at = self.offset;
        let left = self.len.saturating_sub(at);
        if left == 0 {
            return Ok(None);
        }
        if left < HEADER_BYTES {
            return Err(LogError::Truncated { offset: at, left });
        }
        let mut h = [0u8; HEADER_BYTES as usize];
        self.file.read_exact(&mut h).map_err(|source| LogError::Io { path: self.path.clone(), source })?;
        let be32 = |i: usize| u32::from_be_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        let be64 = |i: usize| i64::from_be_bytes(std::array::from_fn(|k| h[i + k]));
        let sync = be32(0);
        if sync != SYNC {
            return Err(LogError::BadSync { offset: at, found: sync });
        }
        let (number, utime) = (be64(4), be64(12));
        let channel_len = i64::from(be32(20) as i32);
        let data_len = i64::from(be32(24) as i32);
        let after_header = left - HEADER_BYTES;
        if !(1..=MAX_CHANNEL_BYTES as i64).contains(&channel_len) || channel_len as u64 > after_header {
            return Err(LogError::BadLength { offset: at, field: "channel", value: channel_len, left: after_header });
        }
        let room = after_header - channel_len as u64;
        if data_len < 0 || data_len as u64 > room.min(MAX_DATA_BYTES) {
            return Err(LogError::BadLength { offset: at, field: "data", value: data_len, left: room });
        }
        Ok(Some((number, utime, channel_len as usize, data_len as usize)))
    }

    /// The next event, or `None` at the end of the log. After an error it gives none;
    /// a salvaging reader gives no error but the I/O error of the file itself, and
    /// records what it skipped.
    pub fn next_event(&mut self) -> Result<Option<LogEvent>, LogError> {
        loop {
            if self.failed {
                return Ok(None);
            }
            let at = self.offset;
            match self.read_event() {
                Err(e) if self.salvage && !matches!(e, LogError::Io { .. }) => {
                    self.resync(at)?;
                    self.damage.bytes_skipped += self.offset - at;
                    self.damage.regions.push((at, e));
                }
                r => {
                    self.failed = r.is_err();
                    return r;
                }
            }
        }
    }

    fn read_event(&mut self) -> Result<Option<LogEvent>, LogError> {
        let at = self.offset;
        let Some((event_number, utime, channel_len, data_len)) = self.header()? else { return Ok(None) };
        let io = |source| LogError::Io { path: self.path.clone(), source };
        let mut channel = vec![0u8; channel_len];
        self.file.read_exact(&mut channel).map_err(io)?;
        let mut data = vec![0u8; data_len];
        self.file.read_exact(&mut data).map_err(io)?;
        self.offset = at + HEADER_BYTES + channel_len as u64 + data_len as u64;
        let channel = String::from_utf8(channel).map_err(|_| LogError::BadChannel { offset: at })?;
        Ok(Some(LogEvent { event_number, utime, channel, data }))
    }

    /// Skips the next event after checking its header; false at the end of the log.
    fn skip_event(&mut self) -> Result<bool, LogError> {
        let at = self.offset;
        let Some((_, _, channel_len, data_len)) = self.header()? else { return Ok(false) };
        self.offset = at + HEADER_BYTES + channel_len as u64 + data_len as u64;
        self.file
            .seek(SeekFrom::Start(self.offset))
            .map_err(|source| LogError::Io { path: self.path.clone(), source })?;
        Ok(true)
    }
}

impl Iterator for LogReader {
    type Item = Result<LogEvent, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_event().transpose()
    }
}

/// Checks every event header of the log at `path` against the file; the number of
/// events if the whole log is well formed.
pub fn validate(path: &Path) -> Result<u64, LogError> {
    let mut r = LogReader::open(path)?;
    let mut n = 0;
    while r.skip_event()? {
        n += 1;
    }
    Ok(n)
}

/// The log file of a `file://` provider URL that reads (`mode=r`, liblcm's default).
pub fn file_url_log(url: &str) -> Option<PathBuf> {
    let rest = url.strip_prefix("file://")?;
    let (path, query) = rest.split_once('?').unwrap_or((rest, ""));
    let writes = query.split('&').any(|kv| matches!(kv, "mode=w" | "mode=a"));
    (!writes && !path.is_empty()).then(|| PathBuf::from(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(channel: &[u8], data: &[u8], claim_channel: i32, claim_data: i32) -> Vec<u8> {
        let mut e = Vec::new();
        e.extend_from_slice(&SYNC.to_be_bytes());
        e.extend_from_slice(&7i64.to_be_bytes());
        e.extend_from_slice(&1_700_000_000_000_000i64.to_be_bytes());
        e.extend_from_slice(&claim_channel.to_be_bytes());
        e.extend_from_slice(&claim_data.to_be_bytes());
        e.extend_from_slice(channel);
        e.extend_from_slice(data);
        e
    }

    fn write(name: &str, bytes: &[u8]) -> PathBuf {
        let p = std::env::temp_dir().join(format!("hrc-log-{}-{name}.lcmlog", std::process::id()));
        std::fs::write(&p, bytes).expect("write");
        p
    }

    #[test]
    fn a_good_log_reads_event_by_event() {
        let mut bytes = event(b"A", b"xyz", 1, 3);
        bytes.extend(event(b"HRC_MOCAP", b"", 9, 0));
        let p = write("good", &bytes);
        let events: Vec<LogEvent> = LogReader::open(&p).expect("open").map(|e| e.expect("event")).collect();
        assert_eq!(events.len(), 2);
        assert_eq!(
            (events[0].channel.as_str(), events[0].data.as_slice(), events[0].event_number),
            ("A", &b"xyz"[..], 7)
        );
        assert_eq!((events[1].channel.as_str(), events[1].data.len()), ("HRC_MOCAP", 0));
        assert_eq!(validate(&p).expect("valid"), 2);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn lengths_beyond_the_file_a_bad_sync_and_a_cut_header_are_errors() {
        let good = event(b"A", b"xyz", 1, 3);
        // The crafted log of the report: one event claiming a 0x7fffffff-byte payload.
        let mut crafted = event(b"HRC_UR10E_STATE", &[0u8; 99], 15, 0x7fff_ffff);
        crafted.truncate(142);
        type Expect = fn(&LogError) -> bool;
        let cases: Vec<(&str, Vec<u8>, Expect)> = vec![
            ("huge-data", crafted, |e| matches!(e, LogError::BadLength { field: "data", value: 0x7fff_ffff, .. })),
            ("negative-data", event(b"A", b"xyz", 1, -5), |e| matches!(e, LogError::BadLength { field: "data", .. })),
            ("huge-channel", event(b"A", b"xyz", 0x7fff_ffff, 3), |e| {
                matches!(e, LogError::BadLength { field: "channel", .. })
            }),
            ("empty-channel", event(b"", b"xyz", 0, 3), |e| matches!(e, LogError::BadLength { field: "channel", .. })),
            (
                "bad-sync",
                [&good[..], b"\x00\x00\x00\x00garbage-after-a-good-event"].concat(),
                |e| matches!(e, LogError::BadSync { offset, .. } if *offset == 32),
            ),
            ("cut-header", [&good[..], &good[..10]].concat(), |e| matches!(e, LogError::Truncated { left: 10, .. })),
            ("bad-utf8", event(b"\xff\xfe", b"", 2, 0), |e| matches!(e, LogError::BadChannel { .. })),
        ];
        for (name, bytes, want) in cases {
            let p = write(name, &bytes);
            let mut r = LogReader::open(&p).expect("open");
            let err = loop {
                match r.next_event() {
                    Ok(Some(_)) => continue,
                    Ok(None) => panic!("{name}: read to the end without an error"),
                    Err(e) => break e,
                }
            };
            assert!(want(&err), "{name}: {err}");
            assert!(r.next_event().expect("after an error").is_none(), "{name}: no event after an error");
            if name != "bad-utf8" {
                assert!(validate(&p).is_err(), "{name}: validate");
            }
            let _ = std::fs::remove_file(p);
        }
    }

    #[test]
    fn a_salvaging_reader_reads_every_readable_event_and_counts_the_rest() {
        let a = event(b"A", b"xyz", 1, 3);
        let b = event(b"HRC_MOCAP", b"12345", 9, 5);
        // Good, garbage with a false sync word, a lying header, good, a cut event.
        let mut bytes = a.clone();
        bytes.extend_from_slice(b"\x00\x01garbage\xed\xa1\xda\x01more-garbage");
        bytes.extend(event(b"A", b"xyz", 1, 0x7fff_fff0));
        bytes.extend(b.clone());
        bytes.extend_from_slice(&a[..20]);
        let p = write("salvage", &bytes);
        let mut r = LogReader::salvaging(&p).expect("open");
        let mut channels = Vec::new();
        while let Some(e) = r.next_event().expect("salvaging gives no error") {
            channels.push(e.channel);
        }
        assert_eq!(channels, ["A", "HRC_MOCAP"]);
        let d = r.damage();
        assert_eq!(d.regions.len(), 2, "{:?}", d.regions);
        assert!(matches!(d.regions[0].1, LogError::BadSync { offset: 32, .. }), "{:?}", d.regions);
        assert!(matches!(d.regions[1].1, LogError::Truncated { left: 20, .. }), "{:?}", d.regions);
        let between = bytes.len() - a.len() - b.len();
        assert_eq!(d.bytes_skipped, between as u64);
        assert_eq!(r.progress(), (bytes.len() as u64, bytes.len() as u64));
        // The strict reader stops at the first damage.
        assert_eq!(LogReader::open(&p).expect("open").filter(Result::is_ok).count(), 1);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn file_urls_that_read_name_their_log() {
        assert_eq!(file_url_log("file://run/a.lcmlog?mode=r&speed=0"), Some(PathBuf::from("run/a.lcmlog")));
        assert_eq!(file_url_log("file://run/a.lcmlog"), Some(PathBuf::from("run/a.lcmlog")));
        assert_eq!(file_url_log("file://run/a.lcmlog?mode=w"), None);
        assert_eq!(file_url_log("udpm://239.255.76.67:7667?ttl=0"), None);
    }
}
