//! Who may open the live view: the `[live] token_file` secret, read and judged, and the rule
//! that keeps the view closed off the box by default.
//!
//! The token is read from a file (never from the config, whose text is recorded into every
//! file), kept only as its SHA-256 digest on the server side, and judged on its length and
//! alphabet: at least [`MIN_TOKEN_BITS`] bits, letters, digits and `-._~` only (the
//! characters a URL query carries unescaped, so `ws://HOST:8765/?token=…` works in every
//! client). No error, log line or `Debug` output shows it.

use sha2::{Digest, Sha256};
use std::net::SocketAddr;
use std::path::Path;

/// The least a live-view token must carry, in bits (length × log2 of its alphabet).
pub const MIN_TOKEN_BITS: f64 = 128.0;
/// The longest token read.
pub const MAX_TOKEN_CHARS: usize = 1024;
/// A token must have at least this many different characters (`aaaa…` is not a secret).
const MIN_DISTINCT_CHARS: usize = 8;

/// The live view's token as the server keeps it: its SHA-256 digest only.
#[derive(Clone, PartialEq, Eq)]
pub struct LiveToken {
    digest: [u8; 32],
}

impl std::fmt::Debug for LiveToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LiveToken(hidden)")
    }
}

impl LiveToken {
    /// The server's copy of `token` (already judged by [`judge`]).
    pub fn new(token: &str) -> Self {
        Self {
            digest: Sha256::digest(token.as_bytes()).into(),
        }
    }

    /// Whether `presented` is the token, in time that does not depend on where they differ
    /// (the digests are compared with `subtle`).
    pub fn matches(&self, presented: &[u8]) -> bool {
        use subtle::ConstantTimeEq;
        let d: [u8; 32] = Sha256::digest(presented).into();
        bool::from(d.ct_eq(&self.digest))
    }
}

/// The token text of a file: its first line without surrounding white space. The error
/// names the file, never its content.
pub fn read_token_text(what: &str, p: &Path) -> Result<String, String> {
    let text = crate::storage::regular::read_text_limited(p, super::reading::SMALL_FILE_LIMIT)
        .map_err(|e| format!("{what} {}: cannot read ({e})", p.display()))?;
    let line = text.lines().next().unwrap_or("").trim();
    if line.is_empty() {
        return Err(format!(
            "{what} {}: empty; put the token on its first line (e.g. openssl rand -hex 32)",
            p.display()
        ));
    }
    Ok(line.to_string())
}

/// Why `t` is not a good enough token (`None`: it is).
pub fn judge(t: &str) -> Option<String> {
    if t.len() > MAX_TOKEN_CHARS {
        return Some(format!(
            "longer than {MAX_TOKEN_CHARS} characters; 64 hex digits are plenty"
        ));
    }
    if !t.chars().all(is_token_char) {
        return Some(
            "has characters other than letters, digits and - . _ ~ (a URL query would need \
             them escaped); make one with openssl rand -hex 32"
                .into(),
        );
    }
    let bits = token_bits(t);
    if bits < MIN_TOKEN_BITS {
        return Some(format!(
            "carries about {bits:.0} bits (its length and alphabet); at least {MIN_TOKEN_BITS:.0} \
             are needed: make one with openssl rand -hex 32"
        ));
    }
    let mut distinct: Vec<char> = t.chars().collect();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len() < MIN_DISTINCT_CHARS {
        return Some(format!(
            "uses only {} different characters: not random; make one with openssl rand -hex 32",
            distinct.len()
        ));
    }
    None
}

/// The characters of a token: URL-unreserved ASCII.
pub fn is_token_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '-' | '.' | '_' | '~')
}

/// Bits a token of this length and alphabet can carry: digits only 10 symbols, hex digits
/// (one case) 16, else the sum of the classes it uses (10 digits, 26 lower, 26 upper, 4
/// symbols).
pub fn token_bits(t: &str) -> f64 {
    let all = |f: fn(char) -> bool| t.chars().all(f);
    let alphabet = if all(|c| c.is_ascii_digit()) {
        10
    } else if all(|c| c.is_ascii_digit() || ('a'..='f').contains(&c))
        || all(|c| c.is_ascii_digit() || ('A'..='F').contains(&c))
    {
        16
    } else {
        let any = |f: fn(&char) -> bool| t.chars().any(|c| f(&c));
        [
            (any(char::is_ascii_digit), 10),
            (any(char::is_ascii_lowercase), 26),
            (any(char::is_ascii_uppercase), 26),
            (any(|c| matches!(c, '-' | '.' | '_' | '~')), 4),
        ]
        .iter()
        .filter(|(used, _)| *used)
        .map(|(_, n)| n)
        .sum()
    };
    t.chars().count() as f64 * f64::from(alphabet.max(1)).log2()
}

/// The live view's token, read and judged (`[live] token_file`).
pub fn read_server_token(p: &Path) -> Result<LiveToken, String> {
    let t = read_token_text("[live] token_file", p)?;
    match judge(&t) {
        Some(why) => Err(format!(
            "[live] token_file {}: the token {why}",
            p.display()
        )),
        None => Ok(LiveToken::new(&t)),
    }
}

/// A warning when the token file can be read by every user of the box.
pub fn token_file_mode_warning(p: &Path) -> Option<String> {
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(p).ok()?.permissions().mode();
    (mode & 0o004 != 0).then(|| {
        format!(
            "[live] token_file {}: readable by every user (mode {:04o}); chmod 0640 and give \
             it to the roadlog group",
            p.display(),
            mode & 0o7777
        )
    })
}

/// Why serving the live view on `bind` would let anyone who can reach it watch (`None`:
/// it is closed enough): a non-loopback address with neither a token nor client
/// certificates, unless `allow_anyone` says so on purpose.
pub fn open_to_anyone(
    bind: SocketAddr,
    token: bool,
    client_ca: bool,
    allow_anyone: bool,
) -> Option<String> {
    if bind.ip().is_loopback() || token || client_ca || allow_anyone {
        return None;
    }
    Some(format!(
        "the live view on {bind} would let anyone on that network watch the vehicle; set \
         [live] token_file (or client_ca with tls_cert), bind 127.0.0.1, or set \
         allow_anyone = true on purpose"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_judged_on_length_alphabet_and_variety() {
        // openssl rand -hex 16 / 32, and a 22-character base62 token: enough.
        assert_eq!(judge("3f9c1a7be04d2c8856f1e9a0b7d3c462"), None);
        assert_eq!(judge(&"0123456789abcdef".repeat(4)), None);
        assert_eq!(judge("Zq7Lx2Vb9Np4Rt6Wm1Kc8H"), None);
        // 31 hex digits: 124 bits.
        let short = judge("3f9c1a7be04d2c8856f1e9a0b7d3c46").unwrap();
        assert!(short.contains("124 bits"), "{short}");
        // 38 decimal digits: 126 bits; 39: 129.
        assert!(judge("12345678901234567890123456789012345678").is_some());
        assert_eq!(judge("123456789012345678901234567890123456789"), None);
        // Long but one letter repeated.
        let same = judge(&"ab".repeat(40)).unwrap();
        assert!(same.contains("2 different"), "{same}");
        // A base64 token with + / = needs escaping in a URL.
        assert!(
            judge("q1w2e3r4t5y6u7i8o9p0+/==abcdEFGH")
                .unwrap()
                .contains("- . _ ~")
        );
        assert!(judge(&"a1".repeat(600)).unwrap().contains("longer"));
    }

    #[test]
    fn the_token_matches_only_itself_and_never_shows() {
        let t = LiveToken::new("3f9c1a7be04d2c8856f1e9a0b7d3c462");
        assert!(t.matches(b"3f9c1a7be04d2c8856f1e9a0b7d3c462"));
        assert!(!t.matches(b"3f9c1a7be04d2c8856f1e9a0b7d3c463"));
        assert!(!t.matches(b""));
        assert_eq!(format!("{t:?}"), "LiveToken(hidden)");
    }

    #[test]
    fn a_reachable_bind_needs_a_way_to_keep_people_out() {
        let lo: SocketAddr = "127.0.0.1:8765".parse().unwrap();
        let lo6: SocketAddr = "[::1]:8765".parse().unwrap();
        let wifi: SocketAddr = "192.168.4.1:8765".parse().unwrap();
        let any: SocketAddr = "0.0.0.0:8765".parse().unwrap();
        assert_eq!(open_to_anyone(lo, false, false, false), None);
        assert_eq!(open_to_anyone(lo6, false, false, false), None);
        assert!(open_to_anyone(wifi, false, false, false).is_some());
        assert!(open_to_anyone(any, false, false, false).is_some());
        assert_eq!(open_to_anyone(wifi, true, false, false), None);
        assert_eq!(open_to_anyone(wifi, false, true, false), None);
        assert_eq!(open_to_anyone(wifi, false, false, true), None);
    }
}
