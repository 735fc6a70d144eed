//! The `SignatureCertChainUrl` check (rule 2): a small, strict parser for the one URL
//! shape Amazon uses, `https://s3.amazonaws.com/echo.api/<file>`.

use std::fmt;

/// The only host a certificate chain is downloaded from.
pub const CERT_HOST: &str = "s3.amazonaws.com";
/// The only port a certificate chain is downloaded from.
pub const CERT_PORT: u16 = 443;
/// The path prefix every certificate chain URL must have after normalisation
/// (compared case-sensitively).
pub const CERT_PATH_PREFIX: &str = "/echo.api/";
/// Longest `SignatureCertChainUrl` accepted, in bytes.
pub const MAX_CERT_URL_LEN: usize = 2048;

const ORIGIN: &str = "https://s3.amazonaws.com";

/// A `SignatureCertChainUrl` that passed every rule, in normalised form:
/// `https://s3.amazonaws.com` followed by the path with `.`/`..` segments resolved and
/// percent-encoding normalised. The port (always 443) is not part of the string.
///
/// Two headers that differ only in letter case of scheme or host, an explicit `:443`,
/// or dot segments give equal `CertUrl`s; this is the key of the chain cache.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct CertUrl {
    url: String,
}

/// Why a `SignatureCertChainUrl` was refused. Nothing is downloaded for a refused URL.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CertUrlError {
    /// Longer than [`MAX_CERT_URL_LEN`].
    TooLong,
    /// A byte outside printable ASCII (space, control, non-ASCII) anywhere, or a
    /// character that is not allowed in a URL path.
    BadCharacter,
    /// No `scheme://` at the start.
    NotAUrl,
    /// The scheme is not `https`.
    SchemeNotHttps,
    /// The authority has a `user:password@` part.
    UserInfo,
    /// The host is not `s3.amazonaws.com`.
    WrongHost,
    /// A port other than 443 (written exactly as `443`) is given.
    WrongPort,
    /// The URL has a query (`?`) or a fragment (`#`).
    QueryOrFragment,
    /// A `%` not followed by two hexadecimal digits.
    BadPercentEncoding,
    /// After normalisation the path does not start with `/echo.api/`, or names no file.
    WrongPath,
}

impl CertUrlError {
    /// A short human reason, suitable for a log line or an HTTP 400 body.
    pub fn reason(&self) -> &'static str {
        match self {
            Self::TooLong => "certificate URL too long",
            Self::BadCharacter => "certificate URL has a character that is not allowed",
            Self::NotAUrl => "certificate URL is not an absolute URL",
            Self::SchemeNotHttps => "certificate URL scheme is not https",
            Self::UserInfo => "certificate URL has user information",
            Self::WrongHost => "certificate URL host is not s3.amazonaws.com",
            Self::WrongPort => "certificate URL port is not 443",
            Self::QueryOrFragment => "certificate URL has a query or fragment",
            Self::BadPercentEncoding => "certificate URL has a bad percent-encoding",
            Self::WrongPath => "certificate URL path does not start with /echo.api/",
        }
    }
}

impl fmt::Display for CertUrlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.reason())
    }
}

impl std::error::Error for CertUrlError {}

impl CertUrl {
    /// Checks a `SignatureCertChainUrl` header value and normalises it.
    ///
    /// The rules, in order:
    /// - printable ASCII only, at most [`MAX_CERT_URL_LEN`] bytes;
    /// - scheme `https`, any letter case;
    /// - no user information (`user@`);
    /// - host `s3.amazonaws.com`, any letter case (no trailing dot, no IP literal);
    /// - port absent or exactly `443`;
    /// - no query and no fragment: Amazon never sends them, and a query would reach S3
    ///   (`?versionId=` selects another object version), so both are refused rather
    ///   than stripped;
    /// - the path is normalised as RFC 3986 section 6.2.2 says: percent-encoded
    ///   unreserved characters are decoded (so `%2E%2E` is a dot segment), other
    ///   percent-encodings get upper-case hex, then `.` and `..` segments are removed;
    /// - the normalised path starts with `/echo.api/` (case-sensitive) and does not end
    ///   with `/`.
    pub fn parse(raw: &str) -> Result<Self, CertUrlError> {
        if raw.len() > MAX_CERT_URL_LEN {
            return Err(CertUrlError::TooLong);
        }
        if !raw.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(CertUrlError::BadCharacter);
        }
        let (scheme, rest) = raw.split_once("://").ok_or(CertUrlError::NotAUrl)?;
        if scheme.is_empty() || !scheme.bytes().all(|b| b.is_ascii_alphanumeric() || b"+-.".contains(&b)) {
            return Err(CertUrlError::NotAUrl);
        }
        if !scheme.eq_ignore_ascii_case("https") {
            return Err(CertUrlError::SchemeNotHttps);
        }
        let authority_end = rest.find(['/', '?', '#']).unwrap_or(rest.len());
        let (authority, after) = rest.split_at(authority_end);
        if authority.contains('@') {
            return Err(CertUrlError::UserInfo);
        }
        let (host, port) = match authority.split_once(':') {
            Some((host, port)) => (host, Some(port)),
            None => (authority, None),
        };
        if !host.eq_ignore_ascii_case(CERT_HOST) {
            return Err(CertUrlError::WrongHost);
        }
        if port.is_some_and(|p| p != "443") {
            return Err(CertUrlError::WrongPort);
        }
        if after.contains(['?', '#']) {
            return Err(CertUrlError::QueryOrFragment);
        }
        if after.is_empty() {
            return Err(CertUrlError::WrongPath);
        }
        let path = remove_dot_segments(&normalise_percent(after)?);
        if !path.starts_with(CERT_PATH_PREFIX) || path.ends_with('/') {
            return Err(CertUrlError::WrongPath);
        }
        let mut url = String::with_capacity(ORIGIN.len() + path.len());
        url.push_str(ORIGIN);
        url.push_str(&path);
        Ok(Self { url })
    }

    /// The normalised URL, e.g. `https://s3.amazonaws.com/echo.api/echo-api-cert.pem`.
    pub fn as_str(&self) -> &str {
        &self.url
    }

    /// The host to connect to and to name in SNI and `Host`: always `s3.amazonaws.com`.
    pub fn host(&self) -> &'static str {
        CERT_HOST
    }

    /// The port to connect to: always 443.
    pub fn port(&self) -> u16 {
        CERT_PORT
    }

    /// The normalised path, starting with `/echo.api/`.
    pub fn path(&self) -> &str {
        &self.url[ORIGIN.len()..]
    }
}

impl fmt::Display for CertUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.url)
    }
}

fn is_unreserved(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b"-._~".contains(&b)
}

/// Characters allowed literally in a path: RFC 3986 `pchar` (less `%`, handled apart)
/// and `/`.
fn is_path_char(b: u8) -> bool {
    is_unreserved(b) || b"!$&'()*+,;=:@/".contains(&b)
}

fn hex_value(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Decodes percent-encoded unreserved characters, upper-cases the hex digits of the
/// others, and refuses characters a path may not hold.
fn normalise_percent(path: &str) -> Result<String, CertUrlError> {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let bytes = path.as_bytes();
    let mut out = String::with_capacity(path.len());
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if b == b'%' {
            let hi = bytes.get(i + 1).copied().and_then(hex_value).ok_or(CertUrlError::BadPercentEncoding)?;
            let lo = bytes.get(i + 2).copied().and_then(hex_value).ok_or(CertUrlError::BadPercentEncoding)?;
            let decoded = hi * 16 + lo;
            if is_unreserved(decoded) {
                out.push(char::from(decoded));
            } else {
                out.push('%');
                out.push(char::from(HEX[usize::from(hi)]));
                out.push(char::from(HEX[usize::from(lo)]));
            }
            i += 3;
        } else if is_path_char(b) {
            out.push(char::from(b));
            i += 1;
        } else {
            return Err(CertUrlError::BadCharacter);
        }
    }
    Ok(out)
}

/// RFC 3986 section 5.2.4 for an absolute path (one that starts with `/`): `.` segments
/// vanish, `..` removes the segment before it (never climbing above the root), and a
/// trailing dot segment leaves a trailing `/`.
fn remove_dot_segments(path: &str) -> String {
    let Some(rest) = path.strip_prefix('/') else {
        return path.to_owned();
    };
    let segments: Vec<&str> = rest.split('/').collect();
    let last = segments.len() - 1;
    let mut out: Vec<&str> = Vec::with_capacity(segments.len());
    for (i, segment) in segments.iter().enumerate() {
        match *segment {
            "." => {}
            ".." => {
                out.pop();
            }
            other => {
                out.push(other);
                continue;
            }
        }
        if i == last {
            out.push("");
        }
    }
    let mut normalised = String::with_capacity(path.len());
    for segment in out {
        normalised.push('/');
        normalised.push_str(segment);
    }
    if normalised.is_empty() {
        normalised.push('/');
    }
    normalised
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(raw: &str) -> String {
        match CertUrl::parse(raw) {
            Ok(url) => url.as_str().to_owned(),
            Err(e) => panic!("{raw:?} refused: {e}"),
        }
    }

    fn err(raw: &str) -> CertUrlError {
        match CertUrl::parse(raw) {
            Ok(url) => panic!("{raw:?} accepted as {url}"),
            Err(e) => e,
        }
    }

    const CANONICAL: &str = "https://s3.amazonaws.com/echo.api/echo-api-cert.pem";

    #[test]
    fn amazon_valid_list() {
        assert_eq!(ok("https://s3.amazonaws.com/echo.api/echo-api-cert.pem"), CANONICAL);
        assert_eq!(ok("https://s3.amazonaws.com:443/echo.api/echo-api-cert.pem"), CANONICAL);
        assert_eq!(ok("https://s3.amazonaws.com/echo.api/../echo.api/echo-api-cert.pem"), CANONICAL);
        assert_eq!(ok("HTTPS://s3.amazonaws.com/echo.api/echo-api-cert.pem"), CANONICAL);
        assert_eq!(ok("https://S3.AMAZONAWS.COM/echo.api/echo-api-cert.pem"), CANONICAL);
    }

    #[test]
    fn amazon_invalid_list() {
        assert_eq!(err("http://s3.amazonaws.com/echo.api/echo-api-cert.pem"), CertUrlError::SchemeNotHttps);
        assert_eq!(err("https://notamazon.com/echo.api/echo-api-cert.pem"), CertUrlError::WrongHost);
        assert_eq!(err("https://s3.amazonaws.com/EcHo.aPi/echo-api-cert.pem"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/invalid.path/echo-api-cert.pem"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com:563/echo.api/echo-api-cert.pem"), CertUrlError::WrongPort);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/../cert"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/ECHO.API/cert"), CertUrlError::WrongPath);
        assert_eq!(err("https://very.bad/echo.api/echo-api-cert.pem"), CertUrlError::WrongHost);
        assert_eq!(err("badUrl"), CertUrlError::NotAUrl);
    }

    #[test]
    fn userinfo_is_refused() {
        assert_eq!(err("https://user@s3.amazonaws.com/echo.api/echo-api-cert.pem"), CertUrlError::UserInfo);
        assert_eq!(err("https://user:pw@s3.amazonaws.com/echo.api/echo-api-cert.pem"), CertUrlError::UserInfo);
        assert_eq!(err("https://s3.amazonaws.com:443@evil.example/echo.api/x.pem"), CertUrlError::UserInfo);
    }

    #[test]
    fn query_and_fragment_are_refused() {
        assert_eq!(
            err("https://s3.amazonaws.com/echo.api/echo-api-cert.pem?versionId=1"),
            CertUrlError::QueryOrFragment
        );
        assert_eq!(err("https://s3.amazonaws.com/echo.api/echo-api-cert.pem#frag"), CertUrlError::QueryOrFragment);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/echo-api-cert.pem?"), CertUrlError::QueryOrFragment);
        assert_eq!(err("https://s3.amazonaws.com?/echo.api/x.pem"), CertUrlError::QueryOrFragment);
    }

    #[test]
    fn host_tricks_are_refused() {
        assert_eq!(err("https://s3.amazonaws.com.evil.example/echo.api/x.pem"), CertUrlError::WrongHost);
        assert_eq!(err("https://s3.amazonaws.com./echo.api/x.pem"), CertUrlError::WrongHost);
        assert_eq!(err("https://evil.example/s3.amazonaws.com/echo.api/x.pem"), CertUrlError::WrongHost);
        assert_eq!(err("https:///echo.api/x.pem"), CertUrlError::WrongHost);
        assert_eq!(err("https://[::1]/echo.api/x.pem"), CertUrlError::WrongHost);
        assert_eq!(err("https://s3.amazonaws.com\\@evil.example/echo.api/x.pem"), CertUrlError::UserInfo);
    }

    #[test]
    fn port_must_be_exactly_443() {
        assert_eq!(err("https://s3.amazonaws.com:/echo.api/x.pem"), CertUrlError::WrongPort);
        assert_eq!(err("https://s3.amazonaws.com:0443/echo.api/x.pem"), CertUrlError::WrongPort);
        assert_eq!(err("https://s3.amazonaws.com:443:443/echo.api/x.pem"), CertUrlError::WrongPort);
        assert_eq!(err("https://s3.amazonaws.com:80/echo.api/x.pem"), CertUrlError::WrongPort);
    }

    #[test]
    fn characters_outside_printable_ascii_are_refused() {
        assert_eq!(err(" https://s3.amazonaws.com/echo.api/x.pem"), CertUrlError::BadCharacter);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/x .pem"), CertUrlError::BadCharacter);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/x\n.pem"), CertUrlError::BadCharacter);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/é.pem"), CertUrlError::BadCharacter);
        assert_eq!(err("https://s3.amazonaws.com/echo.api\\..\\x.pem"), CertUrlError::BadCharacter);
        assert_eq!(err(&format!("https://s3.amazonaws.com/echo.api/{}", "a".repeat(3000))), CertUrlError::TooLong);
    }

    #[test]
    fn scheme_forms() {
        assert_eq!(err("://s3.amazonaws.com/echo.api/x.pem"), CertUrlError::NotAUrl);
        assert_eq!(err("https:/s3.amazonaws.com/echo.api/x.pem"), CertUrlError::NotAUrl);
        assert_eq!(err("ftp://s3.amazonaws.com/echo.api/x.pem"), CertUrlError::SchemeNotHttps);
        assert_eq!(err("https+x://s3.amazonaws.com/echo.api/x.pem"), CertUrlError::SchemeNotHttps);
        assert_eq!(ok("hTtPs://s3.amazonaws.com/echo.api/x.pem"), "https://s3.amazonaws.com/echo.api/x.pem");
    }

    #[test]
    fn path_normalisation() {
        assert_eq!(ok("https://s3.amazonaws.com/echo.api/./x.pem"), "https://s3.amazonaws.com/echo.api/x.pem");
        assert_eq!(ok("https://s3.amazonaws.com/a/b/../../echo.api/x.pem"), "https://s3.amazonaws.com/echo.api/x.pem");
        assert_eq!(ok("https://s3.amazonaws.com/../../echo.api/x.pem"), "https://s3.amazonaws.com/echo.api/x.pem");
        assert_eq!(ok("https://s3.amazonaws.com/echo.api/a/../x.pem"), "https://s3.amazonaws.com/echo.api/x.pem");
        assert_eq!(ok("https://s3.amazonaws.com/%65cho.api/x.pem"), "https://s3.amazonaws.com/echo.api/x.pem");
        assert_eq!(ok("https://s3.amazonaws.com/echo.api/x%2fy.pem"), "https://s3.amazonaws.com/echo.api/x%2Fy.pem");
        assert_eq!(err("https://s3.amazonaws.com/echo.api/%2e%2e/cert"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/%2E./cert"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/x%2"), CertUrlError::BadPercentEncoding);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/x%zz"), CertUrlError::BadPercentEncoding);
        assert_eq!(err("https://s3.amazonaws.com//echo.api/x.pem"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/x/.."), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/echo.api/."), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/echo.api"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com"), CertUrlError::WrongPath);
        assert_eq!(err("https://s3.amazonaws.com/"), CertUrlError::WrongPath);
    }

    #[test]
    fn remove_dot_segments_follows_rfc_examples() {
        assert_eq!(remove_dot_segments("/a/b/c/./../../g"), "/a/g");
        assert_eq!(remove_dot_segments("/a/b/.."), "/a/");
        assert_eq!(remove_dot_segments("/a/b/."), "/a/b/");
        assert_eq!(remove_dot_segments("/.."), "/");
        assert_eq!(remove_dot_segments("/"), "/");
        assert_eq!(remove_dot_segments("/a//../b"), "/a/b");
        assert_eq!(remove_dot_segments("/a/.../b"), "/a/.../b");
    }

    #[test]
    fn accessors() {
        let url = CertUrl::parse("https://S3.amazonaws.com:443/echo.api/../echo.api/echo-api-cert-12.pem").unwrap();
        assert_eq!(url.host(), "s3.amazonaws.com");
        assert_eq!(url.port(), 443);
        assert_eq!(url.path(), "/echo.api/echo-api-cert-12.pem");
        assert_eq!(url.to_string(), "https://s3.amazonaws.com/echo.api/echo-api-cert-12.pem");
        assert_eq!(url, CertUrl::parse("https://s3.amazonaws.com/echo.api/echo-api-cert-12.pem").unwrap());
    }
}
