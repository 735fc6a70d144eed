//! `request.timestamp` parsing (rule 5): ISO-8601 / RFC 3339 date-times and epoch
//! milliseconds, converted to milliseconds since the Unix epoch without a date crate.

use std::time::{SystemTime, UNIX_EPOCH};

use serde_json::Value;

/// Days from 1970-01-01 to the given proleptic Gregorian date (negative before it).
/// The month is 1–12 and the day 1–31; the caller checks ranges.
pub(crate) fn days_from_civil(year: i64, month: u32, day: u32) -> i64 {
    // Shift the year so that it starts in March: the leap day is then the last day of
    // the shifted year, and every month length before it is fixed.
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let year_of_era = y.rem_euclid(400); // 0..=399
    let shifted_month = i64::from((month + 9) % 12); // March = 0 … February = 11
    let day_of_year = (153 * shifted_month + 2) / 5 + i64::from(day) - 1; // 0..=365
    let day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year; // 0..=146096
    era * 146_097 + day_of_era - 719_468
}

fn is_leap(year: i64) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

fn days_in_month(year: i64, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if is_leap(year) => 29,
        _ => 28,
    }
}

/// A cursor over ASCII bytes for the fixed-width fields of a date-time.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Cursor<'_> {
    fn digits(&mut self, count: usize) -> Option<u32> {
        let field = self.bytes.get(self.pos..self.pos + count)?;
        let mut value = 0u32;
        for &b in field {
            if !b.is_ascii_digit() {
                return None;
            }
            value = value * 10 + u32::from(b - b'0');
        }
        self.pos += count;
        Some(value)
    }

    fn expect(&mut self, accepted: &[u8]) -> Option<u8> {
        let b = *self.bytes.get(self.pos)?;
        if accepted.contains(&b) {
            self.pos += 1;
            Some(b)
        } else {
            None
        }
    }

    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }
}

/// Parses `YYYY-MM-DDTHH:MM:SS[.fraction](Z|±hh:mm|±hhmm|±hh)` into milliseconds since
/// the Unix epoch. `T`/`Z` may be lower case; the fraction is truncated to milliseconds;
/// a leap second (`:60`) counts as the first second of the next minute.
pub(crate) fn parse_iso8601_ms(text: &str) -> Option<i64> {
    let mut c = Cursor { bytes: text.as_bytes(), pos: 0 };
    let year = c.digits(4)?;
    c.expect(b"-")?;
    let month = c.digits(2)?;
    c.expect(b"-")?;
    let day = c.digits(2)?;
    c.expect(b"Tt")?;
    let hour = c.digits(2)?;
    c.expect(b":")?;
    let minute = c.digits(2)?;
    c.expect(b":")?;
    let second = c.digits(2)?;
    let year = i64::from(year);
    if !(1..=12).contains(&month) || day == 0 || day > days_in_month(year, month) {
        return None;
    }
    if hour > 23 || minute > 59 || second > 60 {
        return None;
    }
    let mut millis = 0u32;
    if c.peek() == Some(b'.') {
        c.pos += 1;
        let mut count = 0;
        while let Some(b) = c.peek().filter(u8::is_ascii_digit) {
            if count < 3 {
                millis = millis * 10 + u32::from(b - b'0');
            }
            count += 1;
            c.pos += 1;
        }
        if count == 0 {
            return None;
        }
        for _ in count..3 {
            millis *= 10;
        }
    }
    let offset_minutes: i64 = match c.expect(b"Zz+-")? {
        b'Z' | b'z' => 0,
        sign => {
            let hours = c.digits(2)?;
            let minutes = match c.peek() {
                Some(b':') => {
                    c.pos += 1;
                    c.digits(2)?
                }
                Some(_) => c.digits(2)?,
                None => 0,
            };
            if hours > 23 || minutes > 59 {
                return None;
            }
            let total = i64::from(hours * 60 + minutes);
            if sign == b'-' { -total } else { total }
        }
    };
    if c.pos != c.bytes.len() {
        return None;
    }
    let days = days_from_civil(year, month, day);
    let seconds = days * 86_400 + i64::from(hour * 3600 + minute * 60 + second) - offset_minutes * 60;
    Some(seconds * 1000 + i64::from(millis))
}

/// Reads a `request.timestamp` value: an ISO-8601 string, a string of decimal digits
/// (epoch milliseconds), or a JSON number (epoch milliseconds; a float is accepted
/// only when it is a whole number).
pub(crate) fn timestamp_ms(value: &Value) -> Option<i64> {
    match value {
        Value::String(text) if !text.is_empty() && text.bytes().all(|b| b.is_ascii_digit()) => text.parse().ok(),
        Value::String(text) => parse_iso8601_ms(text),
        Value::Number(number) => {
            if let Some(ms) = number.as_i64() {
                return (ms >= 0).then_some(ms);
            }
            // Floats: only whole, non-negative values within i64, converted exactly.
            let ms = number.as_f64()?;
            if ms.is_finite() && ms.fract() == 0.0 && (0.0..9.0e18).contains(&ms) { Some(ms as i64) } else { None }
        }
        _ => None,
    }
}

/// Milliseconds since the Unix epoch for a `SystemTime`, negative before it, saturating
/// far outside the `i64` range.
pub(crate) fn system_time_ms(now: SystemTime) -> i64 {
    match now.duration_since(UNIX_EPOCH) {
        Ok(after) => i64::try_from(after.as_millis()).unwrap_or(i64::MAX),
        Err(before) => i64::try_from(before.duration().as_millis()).map_or(i64::MIN, |ms| -ms),
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use serde_json::json;

    use super::*;

    #[test]
    fn days_from_civil_known_dates() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(1969, 12, 31), -1);
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
        assert_eq!(days_from_civil(2000, 2, 29), 11_016);
        assert_eq!(days_from_civil(2026, 12, 14), 20_801);
        assert_eq!(days_from_civil(1600, 1, 1), -135_140);
        assert_eq!(days_from_civil(9999, 12, 31), 2_932_896);
    }

    #[test]
    fn days_from_civil_is_consecutive() {
        let mut expected = days_from_civil(1899, 1, 1);
        for year in 1899..2101 {
            for month in 1..=12 {
                for day in 1..=days_in_month(year, month) {
                    assert_eq!(days_from_civil(year, month, day), expected, "{year}-{month}-{day}");
                    expected += 1;
                }
            }
        }
    }

    #[test]
    fn iso8601_forms() {
        let base = 1_797_228_425_000; // 2026-12-14T06:07:05Z
        assert_eq!(parse_iso8601_ms("2026-12-14T06:07:05Z"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-14t06:07:05z"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-14T06:07:05.5Z"), Some(base + 500));
        assert_eq!(parse_iso8601_ms("2026-12-14T06:07:05.123Z"), Some(base + 123));
        assert_eq!(parse_iso8601_ms("2026-12-14T06:07:05.123999999Z"), Some(base + 123));
        assert_eq!(parse_iso8601_ms("2026-12-14T07:07:05+01:00"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-14T07:37:05+0130"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-14T08:07:05+02"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-13T23:07:05-07:00"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-14T06:07:05+00:00"), Some(base));
        assert_eq!(parse_iso8601_ms("2026-12-14T06:07:05-00:00"), Some(base));
        assert_eq!(parse_iso8601_ms("2016-12-31T23:59:60Z"), parse_iso8601_ms("2017-01-01T00:00:00Z"));
        assert_eq!(parse_iso8601_ms("1970-01-01T00:00:00Z"), Some(0));
        assert_eq!(parse_iso8601_ms("1969-12-31T23:59:59.999Z"), Some(-1));
    }

    #[test]
    fn iso8601_garbage() {
        for text in [
            "",
            "garbage",
            "2026-12-14",
            "2026-12-14T06:07Z",
            "2026-12-14T06:07:05",
            "2026-12-14 06:07:05Z",
            "2026-12-14T06:07:05.Z",
            "2026-12-14T06:07:05ZZ",
            "2026-12-14T06:07:05Z ",
            "2026-13-14T06:07:05Z",
            "2026-00-14T06:07:05Z",
            "2026-02-29T06:07:05Z",
            "2026-04-31T06:07:05Z",
            "2026-12-00T06:07:05Z",
            "2026-12-14T24:00:00Z",
            "2026-12-14T06:60:05Z",
            "2026-12-14T06:07:61Z",
            "2026-12-14T06:07:05+24:00",
            "2026-12-14T06:07:05+01:60",
            "2026-12-14T06:07:05+1",
            "2026-12-14T06:07:05+01:0",
            "+2026-12-14T06:07:05Z",
            "２026-12-14T06:07:05Z",
        ] {
            assert_eq!(parse_iso8601_ms(text), None, "{text:?}");
        }
        assert!(parse_iso8601_ms("2024-02-29T00:00:00Z").is_some());
        assert!(parse_iso8601_ms("2000-02-29T00:00:00Z").is_some());
        assert_eq!(parse_iso8601_ms("1900-02-29T00:00:00Z"), None);
    }

    #[test]
    fn timestamp_values() {
        assert_eq!(timestamp_ms(&json!("2026-12-14T06:07:05Z")), Some(1_797_228_425_000));
        assert_eq!(timestamp_ms(&json!(1_797_228_425_123_i64)), Some(1_797_228_425_123));
        assert_eq!(timestamp_ms(&json!("1797228425123")), Some(1_797_228_425_123));
        assert_eq!(timestamp_ms(&json!(1_797_228_425_000.0)), Some(1_797_228_425_000));
        assert_eq!(timestamp_ms(&json!(1.5)), None);
        assert_eq!(timestamp_ms(&json!(-5)), None);
        assert_eq!(timestamp_ms(&json!("-5")), None);
        assert_eq!(timestamp_ms(&json!("99999999999999999999999")), None);
        assert_eq!(timestamp_ms(&json!(u64::MAX)), None);
        assert_eq!(timestamp_ms(&json!("")), None);
        assert_eq!(timestamp_ms(&json!(null)), None);
        assert_eq!(timestamp_ms(&json!(true)), None);
        assert_eq!(timestamp_ms(&json!({"t": 1})), None);
    }

    #[test]
    fn system_time_conversion() {
        assert_eq!(system_time_ms(UNIX_EPOCH), 0);
        assert_eq!(system_time_ms(UNIX_EPOCH + Duration::from_millis(1_797_228_425_123)), 1_797_228_425_123);
        assert_eq!(system_time_ms(UNIX_EPOCH - Duration::from_millis(1500)), -1500);
    }
}
