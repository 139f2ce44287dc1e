//! Every file a config names — the DBC, the live view's certificate and key, the upload
//! credentials, the MQTT password, CA and client pair — read once, by the one function that
//! both `check-config` and `run` call, so the two can never disagree: `check-config` said
//! "ok" for `tls_cert = "/dev/zero"` (then `run` read it until the OOM killer came), for a
//! certificate and key that do not belong together, for an expired certificate and for an
//! MQTT CA file that was a key.
//!
//! Each file is opened as a regular file and read with a size limit
//! (`storage::regular::read_limited`); certificates and keys are parsed as PEM of the right
//! kind, the live view's pair is matched (rustls compares the key with the certificate's
//! public key), and every certificate's validity is checked: expired or not yet valid is an
//! error, expiring within [`EXPIRY_WARNING_DAYS`] a warning with the days left.

use super::{Config, MqttSection};
use crate::core::decode::dbc::DbcDecoder;
use crate::storage::regular::read_limited;
use std::path::Path;
use std::sync::Arc;
use tokio_rustls::rustls;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};

pub use super::reading::SMALL_FILE_LIMIT;
/// The largest DBC file read (large production DBCs are a few MB).
pub const DBC_LIMIT: u64 = 64 << 20;
/// A certificate that expires within this many days gives a warning.
pub const EXPIRY_WARNING_DAYS: i64 = 30;

/// One problem with a named file, at its config key.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    pub section: &'static str,
    pub key: &'static str,
    pub message: String,
    /// A warning (the config still runs), not an error.
    pub warning: bool,
}

/// What the named files hold, parsed and checked.
#[derive(Default)]
pub struct NamedFiles {
    pub dbc: Option<DbcDecoder>,
    /// The live view's TLS set-up (certificate and key matched; with `client_ca`, a
    /// verifier that admits only clients with a certificate from that CA).
    pub live_tls: Option<Arc<rustls::ServerConfig>>,
    /// The live view's token (`[live] token_file`), as its digest.
    pub live_token: Option<super::live_access::LiveToken>,
    pub mqtt: MqttFiles,
    /// The `[upload] credentials_file` key pair.
    pub upload_credentials: Option<super::credentials::Credentials>,
}

/// The MQTT section's files, as `rumqttc` takes them.
#[derive(Default, Clone)]
pub struct MqttFiles {
    pub password: Option<String>,
    pub ca: Option<Vec<u8>>,
    pub client: Option<(Vec<u8>, Vec<u8>)>,
}

/// Read and check every file `cfg` names that `purpose` uses: all of them for the daemon,
/// the S3 key pair for `upload`, none for an analysis.
pub fn load(cfg: &Config, purpose: super::reading::Purpose) -> (NamedFiles, Vec<Finding>) {
    use super::reading::Purpose;
    let mut out = NamedFiles::default();
    let mut f = Findings(vec![]);
    if purpose == Purpose::Analysis {
        return (out, f.0);
    }
    if let Some(u) = &cfg.upload {
        let key_pair = super::credentials::read(&u.credentials_file).map_err(|e| format!("{e:#}"));
        out.upload_credentials = f.ok("upload", "credentials_file", key_pair);
    }
    if purpose == Purpose::Upload {
        return (out, f.0);
    }
    if let Some(p) = cfg.can.as_ref().and_then(|c| c.dbc.as_ref()) {
        out.dbc = f.ok("can", "dbc", dbc(p));
    }
    if let Some(l) = &cfg.live {
        if let (Some(c), Some(k)) = (&l.tls_cert, &l.tls_key) {
            out.live_tls = live_tls(c, k, l.client_ca.as_deref(), &mut f);
        }
        if let Some(t) = &l.token_file {
            out.live_token = f.ok(
                "live",
                "token_file",
                super::live_access::read_server_token(t),
            );
            if let Some(w) = super::live_access::token_file_mode_warning(t) {
                f.warn("live", "token_file", w);
            }
        }
    }
    if let Some(m) = &cfg.mqtt {
        out.mqtt = mqtt(m, &mut f);
    }
    (out, f.0)
}

struct Findings(Vec<Finding>);

impl Findings {
    fn error(&mut self, section: &'static str, key: &'static str, message: String) {
        self.0.push(Finding {
            section,
            key,
            message,
            warning: false,
        });
    }
    fn warn(&mut self, section: &'static str, key: &'static str, message: String) {
        self.0.push(Finding {
            section,
            key,
            message,
            warning: true,
        });
    }
    fn ok<T>(
        &mut self,
        section: &'static str,
        key: &'static str,
        r: Result<T, String>,
    ) -> Option<T> {
        r.map_err(|e| self.error(section, key, e)).ok()
    }
}

fn read(section: &str, key: &str, p: &Path, limit: u64) -> Result<Vec<u8>, String> {
    read_limited(p, limit).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidInput | std::io::ErrorKind::InvalidData => {
            format!("[{section}] {key}: {e}")
        }
        _ => format!("[{section}] {key}: cannot read {}: {e}", p.display()),
    })
}

/// The DBC, read and parsed (its mapped signals are checked by the caller).
pub fn dbc(p: &Path) -> Result<DbcDecoder, String> {
    let bytes = read("can", "dbc", p, DBC_LIMIT)?;
    DbcDecoder::from_bytes(&bytes).map_err(|e| format!("[can] dbc {}: {e}", p.display()))
}

/// A PEM file's bytes and its certificates (at least one), each within its validity.
type Pem<T> = (Vec<u8>, T);

fn certificates(
    section: &'static str,
    key: &'static str,
    p: &Path,
    f: &mut Findings,
) -> Option<Pem<Vec<CertificateDer<'static>>>> {
    use rustls::pki_types::pem::PemObject;
    let bytes = f.ok(section, key, read(section, key, p, SMALL_FILE_LIMIT))?;
    let certs: Vec<_> = match CertificateDer::pem_slice_iter(&bytes).collect() {
        Ok(c) => c,
        Err(e) => {
            f.error(
                section,
                key,
                format!("[{section}] {key} {}: {e}", p.display()),
            );
            return None;
        }
    };
    if certs.is_empty() {
        let what = if PrivateKeyDer::from_pem_slice(&bytes).is_ok() {
            "it holds a private key, not a certificate"
        } else {
            "no PEM certificate (-----BEGIN CERTIFICATE-----) in it"
        };
        f.error(
            section,
            key,
            format!("[{section}] {key} {}: {what}", p.display()),
        );
        return None;
    }
    for (i, c) in certs.iter().enumerate() {
        match validity(c, crate::os::clock::unix_s()) {
            Ok(None) => {}
            Ok(Some(w)) => f.warn(
                section,
                key,
                format!("[{section}] {key} {}: {w}", p.display()),
            ),
            Err(e) => {
                let which = if i == 0 {
                    String::new()
                } else {
                    format!(" (certificate {} of the chain)", i + 1)
                };
                f.error(
                    section,
                    key,
                    format!("[{section}] {key} {}{which}: {e}", p.display()),
                );
                return None;
            }
        }
    }
    Some((bytes, certs))
}

/// The private key of a PEM file.
fn private_key(
    section: &'static str,
    key: &'static str,
    p: &Path,
    f: &mut Findings,
) -> Option<Pem<PrivateKeyDer<'static>>> {
    use rustls::pki_types::pem::PemObject;
    let bytes = f.ok(section, key, read(section, key, p, SMALL_FILE_LIMIT))?;
    match PrivateKeyDer::from_pem_slice(&bytes) {
        Ok(k) => Some((bytes, k)),
        Err(e) => {
            let what = if CertificateDer::pem_slice_iter(&bytes).next().is_some() {
                "it holds a certificate, not a private key".to_string()
            } else {
                format!("no PEM private key in it ({e})")
            };
            f.error(
                section,
                key,
                format!("[{section}] {key} {}: {what}", p.display()),
            );
            None
        }
    }
}

/// Whether a certificate is valid at `now_s` (Unix seconds): `Err` when it is not yet or no
/// longer valid, a warning when it expires within [`EXPIRY_WARNING_DAYS`].
pub fn validity(cert: &CertificateDer, now_s: i64) -> Result<Option<String>, String> {
    let (_, c) = x509_parser::parse_x509_certificate(cert.as_ref())
        .map_err(|e| format!("not an X.509 certificate ({e})"))?;
    let v = c.validity();
    let (from, to) = (v.not_before.timestamp(), v.not_after.timestamp());
    let day = |t: i64| {
        let (y, m, d) = crate::core::time::civil_from_days(t.div_euclid(86_400));
        format!("{y:04}-{m:02}-{d:02}")
    };
    if now_s < from {
        return Err(format!(
            "the certificate is not valid before {} (check the box's clock, or the certificate)",
            day(from)
        ));
    }
    if now_s > to {
        return Err(format!(
            "the certificate expired on {} ({} days ago); renew it",
            day(to),
            (now_s - to) / 86_400
        ));
    }
    let left = (to - now_s) / 86_400;
    Ok((left < EXPIRY_WARNING_DAYS).then(|| {
        format!(
            "the certificate expires on {} (in {left} days); renew it soon",
            day(to)
        )
    }))
}

/// The live view's server TLS: the certificate chain and its key, matched; with a client
/// CA, clients must present a certificate that chains to it (rustls' WebPKI verifier: the
/// chain, its dates and the client-auth key usage are checked in every handshake).
fn live_tls(
    cert: &Path,
    key: &Path,
    client_ca: Option<&Path>,
    f: &mut Findings,
) -> Option<Arc<rustls::ServerConfig>> {
    let certs = certificates("live", "tls_cert", cert, f);
    let k = private_key("live", "tls_key", key, f);
    let provider = tls_provider();
    let verifier = match client_ca {
        Some(p) => Some(client_verifier(p, provider.clone(), f)?),
        None => None,
    };
    let ((_, certs), (_, k)) = (certs?, k?);
    let built = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| e.to_string())
        .and_then(|b| {
            match verifier {
                Some(v) => b.with_client_cert_verifier(v),
                None => b.with_no_client_auth(),
            }
            .with_single_cert(certs, k)
            .map_err(|e| e.to_string())
        });
    match built {
        Ok(c) => Some(Arc::new(c)),
        Err(e) => {
            let msg = format!(
                "[live] tls_cert {} and tls_key {} do not go together: {e}",
                cert.display(),
                key.display()
            );
            f.error("live", "tls_key", msg);
            None
        }
    }
}

/// The verifier of the live view's client certificates: every certificate of `p` is a
/// trusted root.
fn client_verifier(
    p: &Path,
    provider: Arc<rustls::crypto::CryptoProvider>,
    f: &mut Findings,
) -> Option<Arc<dyn rustls::server::danger::ClientCertVerifier>> {
    let (_, cas) = certificates("live", "client_ca", p, f)?;
    let mut roots = rustls::RootCertStore::empty();
    let (added, _) = roots.add_parsable_certificates(cas);
    let built = (added > 0)
        .then_some(())
        .ok_or_else(|| "no usable CA certificate in it".to_string())
        .and_then(|()| {
            rustls::server::WebPkiClientVerifier::builder_with_provider(Arc::new(roots), provider)
                .build()
                .map_err(|e| e.to_string())
        });
    match built {
        Ok(v) => Some(v),
        Err(e) => {
            f.error(
                "live",
                "client_ca",
                format!("[live] client_ca {}: {e}", p.display()),
            );
            None
        }
    }
}

/// The first line of a password file, without its line end (never shown in an error).
pub fn read_password(p: &Path) -> anyhow::Result<String> {
    let text = crate::storage::regular::read_text_limited(p, SMALL_FILE_LIMIT)
        .map_err(|e| anyhow::anyhow!("[mqtt] password_file: cannot read {}: {e}", p.display()))?;
    let line = text.lines().next().unwrap_or("").trim_end_matches('\r');
    if line.is_empty() {
        anyhow::bail!(
            "[mqtt] password_file {}: empty; put the password on its first line",
            p.display()
        );
    }
    Ok(line.to_string())
}

/// The MQTT password, CA and client pair, each of the right kind.
fn mqtt(m: &MqttSection, f: &mut Findings) -> MqttFiles {
    let mut out = MqttFiles::default();
    if let Some(p) = &m.password_file {
        out.password = f.ok(
            "mqtt",
            "password_file",
            read_password(p).map_err(|e| format!("{e:#}")),
        );
    }
    if let Some(p) = &m.ca_file {
        out.ca = certificates("mqtt", "ca_file", p, f).map(|(bytes, _)| bytes);
    }
    if let (Some(c), Some(k)) = (&m.client_cert, &m.client_key) {
        let certs = certificates("mqtt", "client_cert", c, f);
        let key = private_key("mqtt", "client_key", k, f);
        if let (Some((cb, certs)), Some((kb, key))) = (certs, key) {
            match client_pair_matches(certs, key) {
                Ok(()) => out.client = Some((cb, kb)),
                Err(e) => f.error(
                    "mqtt",
                    "client_key",
                    format!("[mqtt] client_cert and client_key do not go together: {e}"),
                ),
            }
        }
    }
    out
}

/// The cryptography of every TLS link roadlog makes or takes (the live view, `watch`, MQTT,
/// S3): rustls with *ring*, one provider for all, so no link depends on which other crates
/// are built in.
///
/// *ring* rather than aws-lc-rs, which rustls now prefers for its post-quantum key exchange
/// (hence `allow(deprecated)`): *ring* is built anyway (rumqttc's certificate checks use
/// it), while aws-lc-rs adds a C library of its own, 99 s of a clean build's CPU and 1.5 MB
/// of the binary (docs/measured.md). The links go to the box's own laptop, broker and
/// bucket; when a harvest-now-decrypt-later attacker matters to them, this function and the
/// `tokio-rustls` feature are the two places to change.
#[allow(deprecated)]
pub fn tls_provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// Make [`tls_provider`] the process's default too, for the libraries that take that one
/// (reqwest, under object_store's S3 client). Idempotent.
pub fn install_tls_provider() {
    // An error only says a default is installed already.
    let _ = Arc::unwrap_or_clone(tls_provider()).install_default();
}

/// Whether a client certificate chain and key belong together.
fn client_pair_matches(
    certs: Vec<CertificateDer<'static>>,
    key: PrivateKeyDer<'static>,
) -> Result<(), String> {
    rustls::sign::CertifiedKey::from_der(certs, key, &tls_provider())
        .map(|_| ())
        .map_err(|e| e.to_string())
}
