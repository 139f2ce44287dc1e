//! The live gate's access rules: the token a WebSocket upgrade request carries, and the
//! slowing of an address that keeps presenting wrong ones.
//!
//! A client presents the token as `?token=…` in the request's URL (what the Foxglove app and
//! browser clients can carry) or as `Authorization: Bearer …` (`roadlog watch`, scripts).
//! Every credential a request presents must match, so a request that carries a thousand
//! `token=` parameters is one guess, not a thousand. The token and the `Authorization`
//! headers are taken out of the request before it goes on to the SDK, which never sees them.
//!
//! An address (an IPv6 client's /64) with [`MAX_FAILURES`] refused attempts within
//! [`WINDOW`] waits until the oldest of them is a [`WINDOW`] old: its connections are
//! answered `429` (closed, with TLS) before they take a connection slot or are checked, so
//! a guesser gets at most ten tries a minute and never crowds out a client elsewhere.

use crate::config::live_access::LiveToken;
use std::collections::{HashMap, VecDeque};
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Refused attempts an address may make within [`WINDOW`] before it waits.
pub const MAX_FAILURES: usize = 10;
/// The window over which refused attempts are counted.
pub const WINDOW: Duration = Duration::from_secs(60);
/// Addresses remembered at once (the oldest forgotten first beyond this).
const MAX_ADDRESSES: usize = 4096;

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// No token in the URL's query nor an `Authorization: Bearer` header.
    Missing,
    /// A token that is not the live view's.
    Wrong,
}

impl Refusal {
    /// The HTTP response the client gets.
    pub fn response(self) -> Vec<u8> {
        let body = match self {
            Refusal::Missing => {
                "token refused: none given; this live view needs its token, as \
                 ws://HOST:PORT/?token=... or an Authorization: Bearer header\n"
            }
            Refusal::Wrong => "token refused: not this live view's token\n",
        };
        http_response(
            "401 Unauthorized",
            "WWW-Authenticate: Bearer realm=\"roadlog live view\"\r\n",
            body,
        )
    }
}

/// The `429` a waiting address gets.
pub fn too_many_response(wait: Duration) -> Vec<u8> {
    let s = wait.as_secs().max(1);
    http_response(
        "429 Too Many Requests",
        &format!("Retry-After: {s}\r\n"),
        &format!("too many refused tokens from this address; try again in {s} s\n"),
    )
}

fn http_response(status: &str, extra: &str, body: &str) -> Vec<u8> {
    format!(
        "HTTP/1.1 {status}\r\n{extra}Content-Type: text/plain; charset=utf-8\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .into_bytes()
}

/// Check the token of an upgrade request head (up to and including its blank line) and
/// return the head without its credentials, for the SDK.
pub fn check_token(head: &[u8], token: &LiveToken) -> Result<Vec<u8>, Refusal> {
    let (presented, stripped) = credentials(head);
    if presented.is_empty() {
        return Err(Refusal::Missing);
    }
    // Every one is compared (no early exit), and every one must match.
    let matched = presented.iter().filter(|p| token.matches(p)).count();
    if matched == presented.len() {
        Ok(stripped)
    } else {
        Err(Refusal::Wrong)
    }
}

/// The credentials a request head presents (each `token` query parameter, each
/// `Authorization: Bearer` value) and the head without them (also without any other
/// `Authorization` header).
pub fn credentials(head: &[u8]) -> (Vec<Vec<u8>>, Vec<u8>) {
    let mut presented = vec![];
    let mut out = Vec::with_capacity(head.len());
    let mut lines = head.split_inclusive(|&b| b == b'\n');
    if let Some(first) = lines.next() {
        out.extend_from_slice(&request_line_without_token(first, &mut presented));
    }
    for line in lines {
        let text = String::from_utf8_lossy(line);
        let auth = text
            .split_once(':')
            .filter(|(k, _)| k.trim().eq_ignore_ascii_case("authorization"));
        match auth {
            Some((_, v)) => {
                let v = v.trim();
                let bearer = v
                    .split_once(' ')
                    .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"));
                if let Some((_, t)) = bearer {
                    presented.push(t.trim().as_bytes().to_vec());
                }
            }
            None => out.extend_from_slice(line),
        }
    }
    (presented, out)
}

/// `GET /path?a=1&token=X HTTP/1.1\r\n` → `GET /path?a=1 HTTP/1.1\r\n`, `X` (percent-
/// decoded) pushed onto `presented`.
fn request_line_without_token(line: &[u8], presented: &mut Vec<Vec<u8>>) -> Vec<u8> {
    let text = String::from_utf8_lossy(line);
    let mut parts = text.splitn(3, ' ');
    let (Some(method), Some(target), Some(rest)) = (parts.next(), parts.next(), parts.next())
    else {
        return line.to_vec();
    };
    let Some((path, query)) = target.split_once('?') else {
        return line.to_vec();
    };
    let (query, fragment) = match query.split_once('#') {
        Some((q, f)) => (q, Some(f)),
        None => (query, None),
    };
    let mut kept = vec![];
    for param in query.split('&') {
        let (k, v) = param.split_once('=').unwrap_or((param, ""));
        if percent_decode(k) == b"token" {
            presented.push(percent_decode(v));
        } else {
            kept.push(param);
        }
    }
    let mut target = path.to_string();
    if !kept.is_empty() {
        target.push('?');
        target.push_str(&kept.join("&"));
    }
    if let Some(f) = fragment {
        target.push('#');
        target.push_str(f);
    }
    format!("{method} {target} {rest}").into_bytes()
}

/// `%XX` escapes decoded (a `%` not followed by two hex digits is kept as it is).
fn percent_decode(s: &str) -> Vec<u8> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && i + 2 < b.len()
            && let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2]))
        {
            out.push((h * 16 + l) as u8);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    out
}

/// The key an address is throttled by: an IPv4 address, or an IPv6 address's /64 (one
/// subscriber's network; an IPv4-mapped address as its IPv4).
fn address_key(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V4(_) => ip,
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let s = v6.segments();
                IpAddr::V6(std::net::Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
            }
        },
    }
}

/// Refused attempts per address, to slow a guesser (shared by the gate's tasks).
#[derive(Default)]
pub struct Throttle {
    failures: Mutex<HashMap<IpAddr, VecDeque<Instant>>>,
}

impl Throttle {
    /// How long `ip` must still wait (`None`: it may try now).
    pub fn wait(&self, ip: IpAddr, now: Instant) -> Option<Duration> {
        let map = self.failures.lock().ok()?;
        let times = map.get(&address_key(ip))?;
        // At most MAX_FAILURES are kept, oldest first: the address waits while all of them
        // are recent, until the oldest is a WINDOW old.
        let oldest = times.front()?;
        let recent = times.len() >= MAX_FAILURES && now.duration_since(*oldest) < WINDOW;
        recent.then(|| WINDOW.saturating_sub(now.duration_since(*oldest)))
    }

    /// Note a refused attempt of `ip`.
    pub fn failed(&self, ip: IpAddr, now: Instant) {
        let Ok(mut map) = self.failures.lock() else {
            return;
        };
        let key = address_key(ip);
        if !map.contains_key(&key) && map.len() >= MAX_ADDRESSES {
            map.retain(|_, t| t.back().is_some_and(|l| now.duration_since(*l) < WINDOW));
            if map.len() >= MAX_ADDRESSES
                && let Some(oldest) = map
                    .iter()
                    .min_by_key(|(_, t)| t.back().copied())
                    .map(|(k, _)| *k)
            {
                map.remove(&oldest);
            }
        }
        let times = map.entry(key).or_default();
        times.push_back(now);
        while times.len() > MAX_FAILURES {
            times.pop_front();
        }
    }

    /// A right credential from `ip`: its earlier mistakes are forgiven.
    pub fn succeeded(&self, ip: IpAddr) {
        if let Ok(mut map) = self.failures.lock() {
            map.remove(&address_key(ip));
        }
    }

    /// Addresses remembered now.
    #[cfg(test)]
    fn addresses(&self) -> usize {
        self.failures.lock().map_or(0, |m| m.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: &str = "3f9c1a7be04d2c8856f1e9a0b7d3c462";

    fn head(line: &str, headers: &str) -> Vec<u8> {
        format!("{line}\r\nHost: box:8765\r\n{headers}Upgrade: websocket\r\n\r\n").into_bytes()
    }

    #[test]
    fn the_token_in_the_query_or_a_bearer_header_admits_and_is_taken_out() {
        let t = LiveToken::new(T);
        let h = head(&format!("GET /?token={T} HTTP/1.1"), "");
        let out = String::from_utf8(check_token(&h, &t).unwrap()).unwrap();
        assert!(
            out.starts_with("GET / HTTP/1.1\r\nHost: box:8765\r\n"),
            "{out}"
        );
        assert!(!out.contains(T) && out.ends_with("\r\n\r\n"), "{out}");
        // Other parameters stay; the token may be percent-encoded.
        let h = head(
            &format!("GET /live?a=1&token=%33{}&b=2 HTTP/1.1", &T[1..]),
            "",
        );
        let out = String::from_utf8(check_token(&h, &t).unwrap()).unwrap();
        assert!(out.starts_with("GET /live?a=1&b=2 HTTP/1.1\r\n"), "{out}");
        let h = head("GET / HTTP/1.1", &format!("authorization: bearer {T}\r\n"));
        let out = String::from_utf8(check_token(&h, &t).unwrap()).unwrap();
        assert!(!out.to_lowercase().contains("authorization"), "{out}");
    }

    #[test]
    fn missing_wrong_and_many_tokens_are_refused() {
        let t = LiveToken::new(T);
        let none = head("GET / HTTP/1.1", "Authorization: Basic dXNlcjpwdw==\r\n");
        assert_eq!(check_token(&none, &t), Err(Refusal::Missing));
        let wrong = head("GET /?token=nope HTTP/1.1", "");
        assert_eq!(check_token(&wrong, &t), Err(Refusal::Wrong));
        // Many guesses in one request are one attempt: all must match.
        let many = head(&format!("GET /?token=a&token={T}&token=b HTTP/1.1"), "");
        assert_eq!(check_token(&many, &t), Err(Refusal::Wrong));
        let mixed = head(
            &format!("GET /?token={T} HTTP/1.1"),
            "Authorization: Bearer guess\r\n",
        );
        assert_eq!(check_token(&mixed, &t), Err(Refusal::Wrong));
        let both = head(
            &format!("GET /?token={T} HTTP/1.1"),
            &format!("Authorization: Bearer {T}\r\n"),
        );
        assert!(check_token(&both, &t).is_ok());
        // A prefix of the token is not the token.
        let prefix = head(&format!("GET /?token={} HTTP/1.1", &T[..31]), "");
        assert_eq!(check_token(&prefix, &t), Err(Refusal::Wrong));
        let r = String::from_utf8(Refusal::Wrong.response()).unwrap();
        assert!(r.starts_with("HTTP/1.1 401 Unauthorized\r\n") && r.contains("token refused"));
    }

    #[test]
    fn ten_failures_a_minute_make_an_address_wait_and_others_do_not() {
        let th = Throttle::default();
        let (a, b): (IpAddr, IpAddr) = ("10.0.0.7".parse().unwrap(), "10.0.0.8".parse().unwrap());
        let t0 = Instant::now();
        for i in 0..MAX_FAILURES as u64 {
            assert_eq!(th.wait(a, t0 + Duration::from_secs(i)), None);
            th.failed(a, t0 + Duration::from_secs(i));
        }
        let w = th.wait(a, t0 + Duration::from_secs(10)).unwrap();
        assert_eq!(w, Duration::from_secs(50));
        assert_eq!(th.wait(b, t0 + Duration::from_secs(10)), None);
        // A minute after the first failure, one more try.
        assert_eq!(th.wait(a, t0 + Duration::from_secs(60)), None);
        // One IPv6 network is one address.
        let (c, d): (IpAddr, IpAddr) = (
            "2001:db8::1".parse().unwrap(),
            "2001:db8::2:3".parse().unwrap(),
        );
        for _ in 0..MAX_FAILURES {
            th.failed(c, t0);
        }
        assert!(th.wait(d, t0).is_some());
        th.succeeded(d);
        assert_eq!(th.wait(c, t0), None);
    }

    #[test]
    fn the_throttle_remembers_a_bounded_number_of_addresses() {
        let th = Throttle::default();
        let t0 = Instant::now();
        for i in 0..(MAX_ADDRESSES as u32 + 500) {
            th.failed(IpAddr::V4(std::net::Ipv4Addr::from(i)), t0);
        }
        assert!(th.addresses() <= MAX_ADDRESSES, "{}", th.addresses());
    }
}
