//! The `rumqttc` options of an `[mqtt]` section: broker address, TLS with the configured CA
//! and client certificate, the password read from its file, keep-alive and the last will.
//! The password is read here once and lives only in the client's options; nothing here is
//! logged, recorded or served.

use crate::config::MqttSection;
use crate::config::named_files::MqttFiles;
use rumqttc::{LastWill, MqttOptions, QoS, TlsConfiguration, Transport};
use std::sync::Arc;
use std::time::Duration;
use tokio_rustls::rustls;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};

/// `roadlog/v1/VEHICLE/NAME`.
pub fn topic(vehicle: &str, name: &str) -> String {
    format!("roadlog/v1/{vehicle}/{name}")
}

pub use crate::config::named_files::read_password;

/// Client options for `m` publishing as `vehicle`, with `will` as its last will; `files`
/// are the section's files as `config::named_files` read and checked them.
pub fn options(
    m: &MqttSection,
    vehicle: &str,
    will: Vec<u8>,
    files: &MqttFiles,
) -> anyhow::Result<MqttOptions> {
    let a = m
        .address()
        .map_err(|e| anyhow::anyhow!("[mqtt] url: {e}"))?;
    let mut o = MqttOptions::new(format!("roadlog-{vehicle}"), a.host, a.port);
    o.set_keep_alive(Duration::from_secs(m.keepalive_s));
    o.set_clean_session(true);
    o.set_last_will(LastWill::new(
        topic(vehicle, "status"),
        will,
        QoS::AtLeastOnce,
        true,
    ));
    let missing = |key: &str| anyhow::anyhow!("[mqtt] {key}: not read (check the config first)");
    if m.password_file.is_some() {
        let user = m.username.clone().unwrap_or_else(|| vehicle.to_string());
        let pw = files
            .password
            .clone()
            .ok_or_else(|| missing("password_file"))?;
        o.set_credentials(user, pw);
    }
    if a.tls {
        let client_auth = match (&m.client_cert, &m.client_key) {
            (Some(_), Some(_)) => Some(files.client.clone().ok_or_else(|| missing("client_cert"))?),
            _ => None,
        };
        let ca = match &m.ca_file {
            Some(_) => Some(files.ca.as_deref().ok_or_else(|| missing("ca_file"))?),
            None if client_auth.is_none() => None,
            None => anyhow::bail!("[mqtt] client_cert needs ca_file (the broker's CA)"),
        };
        let tls = client_tls(ca, client_auth.as_ref())?;
        o.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(
            Arc::new(tls),
        )));
    }
    Ok(o)
}

/// The TLS client of the broker link: trusting `ca` (PEM; `None`: the system's CA
/// certificates), with the client certificate and key (PEM) when given. Built here rather
/// than by rumqttc, whose own set-up panics when the system's certificates cannot be read
/// and uses whichever cryptography provider is the process's default.
fn client_tls(
    ca: Option<&[u8]>,
    client: Option<&(Vec<u8>, Vec<u8>)>,
) -> anyhow::Result<rustls::ClientConfig> {
    let mut roots = rustls::RootCertStore::empty();
    match ca {
        Some(pem) => {
            for c in CertificateDer::pem_slice_iter(pem) {
                let c = c.map_err(|e| anyhow::anyhow!("[mqtt] ca_file: {e}"))?;
                roots
                    .add(c)
                    .map_err(|e| anyhow::anyhow!("[mqtt] ca_file: {e}"))?;
            }
            anyhow::ensure!(!roots.is_empty(), "[mqtt] ca_file: no CA certificate in it");
        }
        None => {
            let found = rustls_native_certs::load_native_certs();
            roots.add_parsable_certificates(found.certs);
            anyhow::ensure!(
                !roots.is_empty(),
                "[mqtt]: no system CA certificate could be read; set ca_file to the broker's CA"
            );
        }
    }
    let builder =
        rustls::ClientConfig::builder_with_provider(crate::config::named_files::tls_provider())
            .with_safe_default_protocol_versions()
            .map_err(|e| anyhow::anyhow!("[mqtt] TLS set-up: {e}"))?
            .with_root_certificates(roots);
    Ok(match client {
        None => builder.with_no_client_auth(),
        Some((cert, key)) => {
            let chain = CertificateDer::pem_slice_iter(cert)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| anyhow::anyhow!("[mqtt] client_cert: {e}"))?;
            let key = PrivateKeyDer::from_pem_slice(key)
                .map_err(|e| anyhow::anyhow!("[mqtt] client_key: {e}"))?;
            builder
                .with_client_auth_cert(chain, key)
                .map_err(|e| anyhow::anyhow!("[mqtt] client_cert and client_key: {e}"))?
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_password_is_the_first_line_and_an_empty_file_is_an_error() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("pw");
        std::fs::write(&p, "s3cret\r\nignored\n").unwrap();
        assert_eq!(read_password(&p).unwrap(), "s3cret");
        std::fs::write(&p, "\n").unwrap();
        let e = read_password(&p).unwrap_err().to_string();
        assert!(e.contains("empty") && !e.contains("s3cret"), "{e}");
        assert!(read_password(&d.path().join("none")).is_err());
    }
}
