//! `[mqtt]`: live summaries, status and events of this box to an MQTT broker.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MqttSection {
    /// `mqtts://HOST:PORT` (TLS, the default port 8883) or `mqtt://HOST:PORT` (plain TCP,
    /// for a broker on the box itself or behind a tunnel).
    pub url: String,
    /// This box's name in the topics (`roadlog/v1/ID/…`); default: `[upload] vehicle_id`.
    #[serde(default)]
    pub vehicle_id: Option<String>,
    /// The user name given with `password_file` (default: the vehicle id, which an ACL
    /// `pattern readwrite roadlog/v1/%u/#` then ties to its own topics).
    #[serde(default)]
    pub username: Option<String>,
    /// A file holding the password (first line). Relative paths: `$CREDENTIALS_DIRECTORY`
    /// first, then beside the config.
    #[serde(default)]
    pub password_file: Option<PathBuf>,
    /// The CA certificate (PEM) the broker's certificate must chain to (`mqtts://`).
    #[serde(default)]
    pub ca_file: Option<PathBuf>,
    /// This box's certificate and key (PEM) for a broker that wants client certificates.
    #[serde(default)]
    pub client_cert: Option<PathBuf>,
    #[serde(default)]
    pub client_key: Option<PathBuf>,
    /// MQTT keep-alive: the broker publishes the last will `offline` when it has heard
    /// nothing for 1.5 times this.
    #[serde(default = "default_keepalive")]
    pub keepalive_s: u64,
    /// Messages waiting for the broker (summaries and events); when full, new ones are
    /// dropped and counted.
    #[serde(default = "default_queue")]
    pub queue: usize,
}

fn default_keepalive() -> u64 {
    10
}
fn default_queue() -> usize {
    256
}

/// Where the host and port of an MQTT URL are, and whether it is TLS.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerAddress {
    pub host: String,
    pub port: u16,
    pub tls: bool,
}

impl MqttSection {
    pub(super) fn resolve_paths(&mut self, base: &Path) {
        for p in [
            &mut self.password_file,
            &mut self.ca_file,
            &mut self.client_cert,
            &mut self.client_key,
        ]
        .into_iter()
        .flatten()
        {
            *p = super::resolve_credentials(p, base);
        }
    }

    /// The vehicle id of the topics: this section's, else the uploader's.
    pub fn vehicle<'a>(&'a self, upload: Option<&'a super::UploadSection>) -> Option<&'a str> {
        self.vehicle_id
            .as_deref()
            .or(upload.map(|u| u.vehicle_id.as_str()))
    }

    /// `mqtt(s)://HOST[:PORT]`, or what is wrong with it.
    pub fn address(&self) -> Result<BrokerAddress, String> {
        let (host, port, tls) = super::urls::mqtt_broker(&self.url)?;
        Ok(BrokerAddress { host, port, tls })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(url: &str) -> MqttSection {
        toml::from_str(&format!("url = {url:?}")).unwrap()
    }

    #[test]
    fn urls_give_host_port_and_tls() {
        let a = section("mqtts://broker.example").address().unwrap();
        assert_eq!(
            (a.host.as_str(), a.port, a.tls),
            ("broker.example", 8883, true)
        );
        let a = section("mqtt://127.0.0.1:1884/").address().unwrap();
        assert_eq!((a.host.as_str(), a.port, a.tls), ("127.0.0.1", 1884, false));
        for bad in ["http://x", "mqtts://", "mqtts://h:99999", "mqtt://u:p@h"] {
            assert!(section(bad).address().is_err(), "{bad}");
        }
    }
}
