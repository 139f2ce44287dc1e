//! S3 credentials from a file named in the config (or given by systemd's `LoadCredential=`):
//! `access_key_id = …` and `secret_access_key = …` lines, with or without the `aws_` prefix
//! of the AWS credentials file, `[section]` headers and `#`/`;` comments ignored. The values
//! never appear in an error, a log line, a recording or the live view.

use std::path::Path;

/// A key pair (and an optional session token). `Debug` shows only the key id's first
/// characters.
#[derive(Clone)]
pub struct Credentials {
    pub access_key_id: String,
    pub secret_access_key: String,
    pub session_token: Option<String>,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let shown: String = self.access_key_id.chars().take(4).collect();
        write!(
            f,
            "Credentials {{ access_key_id: {shown}…, secret: hidden }}"
        )
    }
}

/// Read credentials from `path`; the error names the file and the missing key, never a value.
pub fn read(path: &Path) -> anyhow::Result<Credentials> {
    let text = crate::storage::regular::read_text_limited(
        path,
        super::reading::SMALL_FILE_LIMIT,
    )
    .map_err(|e| {
        anyhow::anyhow!(
            "upload credentials {}: cannot read ({e}); create it with access_key_id = … and secret_access_key = … lines",
            path.display()
        )
    })?;
    parse(&text).map_err(|what| anyhow::anyhow!("upload credentials {}: {what}", path.display()))
}

/// The credentials in a file's text, or what is wrong with it (without any value).
pub fn parse(text: &str) -> Result<Credentials, String> {
    let (mut id, mut secret, mut token) = (None, None, None);
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty()
            || line.starts_with('#')
            || line.starts_with(';')
            || line.starts_with('[')
        {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else {
            return Err(format!("line {}: expected `name = value`", n + 1));
        };
        let key = k.trim().to_ascii_lowercase();
        let value = v.trim().trim_matches('"').to_string();
        match key.strip_prefix("aws_").unwrap_or(&key) {
            "access_key_id" => id = Some(value),
            "secret_access_key" => secret = Some(value),
            "session_token" => token = Some(value),
            _ => return Err(format!("line {}: unknown name {:?}", n + 1, k.trim())),
        }
    }
    match (id, secret) {
        (Some(i), Some(s)) if !i.is_empty() && !s.is_empty() => Ok(Credentials {
            access_key_id: i,
            secret_access_key: s,
            session_token: token.filter(|t| !t.is_empty()),
        }),
        _ => Err("needs both access_key_id = … and secret_access_key = … (non-empty)".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_aws_file_form_and_the_short_form_both_read() {
        let a = parse("[default]\naws_access_key_id = AKIA1\naws_secret_access_key = s3cr3t\n")
            .unwrap();
        assert_eq!(
            (a.access_key_id.as_str(), a.secret_access_key.as_str()),
            ("AKIA1", "s3cr3t")
        );
        let b = parse("# box 7\naccess_key_id=k\nsecret_access_key=\"s\"\n").unwrap();
        assert_eq!(
            (b.access_key_id.as_str(), b.secret_access_key.as_str()),
            ("k", "s")
        );
    }

    #[test]
    fn errors_and_debug_never_show_the_secret() {
        let e = parse("access_key_id = k\n").unwrap_err();
        assert!(e.contains("secret_access_key"), "{e}");
        let e = parse("access_key_id = k\nsecret = TOPSECRET\n").unwrap_err();
        assert!(!e.contains("TOPSECRET"), "{e}");
        let c = parse("access_key_id = AKIAXYZ\nsecret_access_key = TOPSECRET\n").unwrap();
        let d = format!("{c:?}");
        assert!(!d.contains("TOPSECRET") && !d.contains("AKIAXYZ"), "{d}");
    }
}
