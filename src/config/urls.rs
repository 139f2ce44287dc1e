//! The URLs and names a config gives to network libraries, parsed and checked once (by
//! config validation, and again by every command that takes them on its command line)
//! before any library sees them: `object_store` panicked on `http://127.0.0.1:99999`
//! (an `unwrap()` on the port), `http://user:password@host` put the password into every
//! recording's metadata and the logs, a region with a line break went into a signed header,
//! and `mqtt://[::1` was retried forever. Credentials belong in `credentials_file` and
//! `password_file`, never in a URL; an error never repeats a URL's user information.

/// A URL as shown in messages: its user information, if any, replaced by `***`.
pub fn shown(s: &str) -> String {
    match url::Url::parse(s) {
        Ok(mut u) if !u.username().is_empty() || u.password().is_some() => {
            let _ = u.set_username("***");
            let _ = u.set_password(None);
            u.to_string()
        }
        Ok(_) => s.to_string(),
        // Unparsable: show up to a `@`, which may follow a password.
        Err(_) => match s.rsplit_once('@') {
            Some((_, host)) => format!("***@{host}"),
            None => s.to_string(),
        },
    }
}

/// A parsed URL with one of `schemes`, a host, no user information, query or fragment.
fn checked(s: &str, schemes: &[&str], example: &str) -> Result<url::Url, String> {
    let u = url::Url::parse(s)
        .map_err(|e| format!("{:?} is not a URL ({e}); use {example}", shown(s)))?;
    if !schemes.contains(&u.scheme()) {
        return Err(format!(
            "{:?}: the scheme must be {}; use {example}",
            shown(s),
            schemes.join(" or ")
        ));
    }
    if !u.username().is_empty() || u.password().is_some() {
        return Err(format!(
            "{:?} has a user name or password in it; remove it (credentials go in the credentials or password file, never in a URL)",
            shown(s)
        ));
    }
    if u.host_str().is_none_or(str::is_empty) {
        return Err(format!("{:?} has no host; use {example}", shown(s)));
    }
    if u.query().is_some() || u.fragment().is_some() {
        return Err(format!(
            "{:?}: no query or fragment; use {example}",
            shown(s)
        ));
    }
    Ok(u)
}

/// An S3 endpoint: `http://HOST:PORT` or `https://HOST`, a path at most.
pub fn check_endpoint(s: &str) -> Result<(), String> {
    checked(s, &["http", "https"], "http://HOST:PORT or https://HOST").map(|_| ())
}

/// An S3 region: a plain name (it is signed into a request header).
pub fn check_region(s: &str) -> Result<(), String> {
    let ok = (1..=64).contains(&s.len())
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{s:?} is not a region name; use letters, digits and '-' (e.g. us-east-1)"
        ))
    }
}

/// An MQTT broker: (host without brackets, port, TLS).
pub fn mqtt_broker(s: &str) -> Result<(String, u16, bool), String> {
    let example = "mqtts://HOST:PORT (or mqtt:// without TLS)";
    let u = checked(s, &["mqtt", "mqtts"], example)?;
    if !matches!(u.path(), "" | "/") {
        return Err(format!("{:?}: no path; use {example}", shown(s)));
    }
    let tls = u.scheme() == "mqtts";
    let host = match u.host() {
        Some(url::Host::Ipv6(a)) => a.to_string(),
        Some(h) => h.to_string(),
        None => return Err(format!("{:?} has no host; use {example}", shown(s))),
    };
    let port = u.port().unwrap_or(if tls { 8883 } else { 1883 });
    if port == 0 {
        return Err(format!("{:?}: port 0 is not a broker's port", shown(s)));
    }
    Ok((host, port, tls))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_and_never_show_a_password() {
        assert!(check_endpoint("http://127.0.0.1:9000").is_ok());
        assert!(check_endpoint("https://s3.example.com").is_ok());
        for bad in [
            "http://127.0.0.1:99999",
            "ftp://host",
            "http://",
            "http://host/?x=1",
            "127.0.0.1:9000",
        ] {
            assert!(check_endpoint(bad).is_err(), "{bad}");
        }
        let e = check_endpoint("http://box:EndpointPw-777@127.0.0.1:27199").unwrap_err();
        assert!(
            !e.contains("EndpointPw-777") && e.contains("user name or password"),
            "{e}"
        );
        assert!(!shown("http://box:pw@[::1").contains("pw"));
    }

    #[test]
    fn regions_and_brokers() {
        assert!(check_region("us-east-1").is_ok());
        assert!(check_region("").is_err());
        assert!(check_region("us-east-1\nX-Evil: 1").is_err());
        assert_eq!(
            mqtt_broker("mqtt://[::1]:1884").unwrap(),
            ("::1".into(), 1884, false)
        );
        assert_eq!(
            mqtt_broker("mqtts://broker.example").unwrap(),
            ("broker.example".into(), 8883, true)
        );
        assert!(mqtt_broker("mqtt://[::1").is_err());
        assert!(mqtt_broker("mqtt://u:p@host").is_err());
    }
}
