//! A real MQTT broker for the fleet tests: Debian's mosquitto on 127.0.0.1 with TLS
//! (a CA, server and client certificates made by `openssl` here), a password file
//! (`mosquitto_passwd`) and an ACL tying each user to its own topics
//! (`pattern readwrite roadlog/v1/%u/#`). Two listeners: one with passwords, one that wants
//! a client certificate and takes its CN as the user name. [`Subscriber`] is
//! `mosquitto_sub` as user `fleet` (reads everything): an independent client of ours.

use super::free_port;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Passwords of the test users (vehicles and the fleet reader).
pub const USERS: [(&str, &str); 3] = [
    ("rick-01", "mqtt-pass-rick01-Xy7"),
    ("rick-02", "mqtt-pass-rick02-Qw3"),
    ("fleet", "mqtt-pass-fleet-Lm9"),
];

pub fn password(user: &str) -> &'static str {
    USERS.iter().find(|u| u.0 == user).unwrap().1
}

pub struct Mosquitto {
    child: Option<Child>,
    pub dir: PathBuf,
    /// Password listener and client-certificate listener.
    pub port: u16,
    pub cert_port: u16,
}

impl Mosquitto {
    /// Certificates, users, ACL and config in `dir`; the broker started and answering.
    pub fn start(dir: &Path) -> Self {
        super::certs::test_ca(dir);
        super::certs::signed_cert(dir, "server", "127.0.0.1", Some("IP:127.0.0.1"));
        for (u, _) in USERS {
            super::certs::signed_cert(dir, u, u, None);
        }
        let pw = dir.join("passwd");
        std::fs::write(&pw, "").unwrap();
        for (u, p) in USERS {
            let st = Command::new("mosquitto_passwd")
                .args(["-b"])
                .arg(&pw)
                .args([u, p])
                .status()
                .expect("mosquitto_passwd (apt install mosquitto)");
            assert!(st.success());
        }
        std::fs::write(
            dir.join("acl"),
            "user fleet\ntopic read #\n\npattern readwrite roadlog/v1/%u/#\n",
        )
        .unwrap();
        let (port, cert_port) = (free_port(), free_port());
        let d = dir.display();
        // As root mosquitto switches to user `mosquitto`, who cannot read this folder.
        // SAFETY: geteuid has no preconditions.
        let user = if unsafe { libc::geteuid() } == 0 {
            "user root\n"
        } else {
            ""
        };
        std::fs::write(
            dir.join("mosquitto.conf"),
            format!(
                "{user}per_listener_settings true\npersistence false\nlog_dest stderr\nlog_type all\n\
                 listener {port} 127.0.0.1\nallow_anonymous false\npassword_file {d}/passwd\n\
                 acl_file {d}/acl\ncafile {d}/ca.pem\ncertfile {d}/server.pem\nkeyfile {d}/server.key\n\n\
                 listener {cert_port} 127.0.0.1\nallow_anonymous false\nacl_file {d}/acl\n\
                 cafile {d}/ca.pem\ncertfile {d}/server.pem\nkeyfile {d}/server.key\n\
                 require_certificate true\nuse_identity_as_username true\n"
            ),
        )
        .unwrap();
        let mut m = Self {
            child: None,
            dir: dir.to_path_buf(),
            port,
            cert_port,
        };
        m.spawn();
        m
    }

    fn spawn(&mut self) {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.dir.join("broker.log"))
            .unwrap();
        let child = Command::new("mosquitto")
            .arg("-c")
            .arg(self.dir.join("mosquitto.conf"))
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("mosquitto (apt install mosquitto)");
        self.child = Some(child);
        let t0 = Instant::now();
        while std::net::TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "mosquitto did not listen: {}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Kill it and start it again on the same ports (retained messages are gone: no
    /// persistence).
    pub fn restart(&mut self) {
        self.stop();
        self.spawn();
    }

    /// The broker's own log so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("broker.log")).unwrap_or_default()
    }

    pub fn url(&self) -> String {
        format!("mqtts://127.0.0.1:{}", self.port)
    }

    /// An `[mqtt]` section for `vehicle` logging in as `user` with its password file
    /// (`DIR/USER.password`), keep-alive `keepalive_s`.
    pub fn password_section(
        &self,
        dir: &Path,
        vehicle: &str,
        user: &str,
        keepalive_s: u64,
    ) -> String {
        let pw = dir.join(format!("{user}.password"));
        std::fs::write(&pw, format!("{}\n", password(user))).unwrap();
        format!(
            "[mqtt]\nurl = \"{}\"\nvehicle_id = \"{vehicle}\"\nusername = \"{user}\"\n\
             password_file = \"{}\"\nca_file = \"{}/ca.pem\"\nkeepalive_s = {keepalive_s}\n",
            self.url(),
            pw.display(),
            self.dir.display()
        )
    }

    /// An `[mqtt]` section for `vehicle` with its client certificate, on the other listener.
    pub fn cert_section(&self, vehicle: &str, keepalive_s: u64) -> String {
        let d = self.dir.display();
        format!(
            "[mqtt]\nurl = \"mqtts://127.0.0.1:{}\"\nvehicle_id = \"{vehicle}\"\n\
             ca_file = \"{d}/ca.pem\"\nclient_cert = \"{d}/{vehicle}.pem\"\n\
             client_key = \"{d}/{vehicle}.key\"\nkeepalive_s = {keepalive_s}\n",
            self.cert_port
        )
    }

    /// `mosquitto_sub` as the fleet reader on `topic`.
    pub fn subscribe(&self, topic: &str) -> Subscriber {
        let mut child = Command::new("mosquitto_sub")
            .args(["-h", "127.0.0.1", "-p", &self.port.to_string()])
            .arg("--cafile")
            .arg(self.dir.join("ca.pem"))
            .args(["-u", "fleet", "-P", password("fleet"), "-t", topic])
            .args(["-q", "1", "-F", "%r %t %p"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto_sub (apt install mosquitto-clients)");
        let lines = Arc::new(Mutex::new(vec![]));
        let out = child.stdout.take().unwrap();
        let l = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                l.lock().unwrap().push((Instant::now(), line));
            }
        });
        // Let it subscribe before anything is published.
        std::thread::sleep(Duration::from_millis(300));
        Subscriber { child, lines }
    }
}

impl Drop for Mosquitto {
    fn drop(&mut self) {
        self.stop();
    }
}

/// One message as `mosquitto_sub -F "%r %t %p"` printed it.
#[derive(Debug, Clone)]
pub struct Message {
    pub at: Instant,
    pub retained: bool,
    pub topic: String,
    pub payload: String,
}

impl Message {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.payload)
            .unwrap_or_else(|e| panic!("{e}: {} {}", self.topic, self.payload))
    }
}

pub struct Subscriber {
    child: Child,
    lines: Arc<Mutex<Vec<(Instant, String)>>>,
}

impl Subscriber {
    pub fn messages(&self) -> Vec<Message> {
        self.lines
            .lock()
            .unwrap()
            .iter()
            .filter_map(|(at, l)| {
                let (r, rest) = l.split_once(' ')?;
                let (topic, payload) = rest.split_once(' ')?;
                Some(Message {
                    at: *at,
                    retained: r == "1",
                    topic: topic.to_string(),
                    payload: payload.to_string(),
                })
            })
            .collect()
    }

    /// Wait (up to `limit`) for a message that `want` accepts.
    pub fn wait_for(&self, limit: Duration, want: impl Fn(&Message) -> bool) -> Option<Message> {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if let Some(m) = self.messages().into_iter().find(&want) {
                return Some(m);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
