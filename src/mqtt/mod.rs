//! Live summaries, status and events of this box over MQTT (`rumqttc`), for a fleet view.
//!
//! Topics (`VEHICLE` is `[mqtt] vehicle_id`):
//! * `roadlog/v1/VEHICLE/status`, retained, QoS 1: `online` (version, boot time, start time,
//!   session) on every connection; the last will `offline` (the broker publishes it when the
//!   box vanishes, after 1.5 keep-alives); `offline` with reason `stopped` at a clean stop.
//! * `roadlog/v1/VEHICLE/summary`, QoS 0: the latest values ([`summary`]) at 1 Hz while
//!   moving, every 10 s at rest.
//! * `roadlog/v1/VEHICLE/event`, QoS 1: coast-down set accepted, fix lost and regained, write
//!   errors (disk full), uploads and their failures.
//!
//! Recording never waits for it: the pipeline offers envelopes to a bounded queue
//! (`try_send`; fixes and power decimated to 5 a second), and the client's own request queue
//! is bounded too (`[mqtt] queue`); what does not fit is dropped and counted (status
//! component `mqtt`, and `mqtt_dropped` in each summary). Two threads: `mqtt` builds and
//! queues messages, `mqtt-net` drives the connection and reconnects with a growing pause.

pub mod connect;
pub mod summary;

use crate::config::MqttSection;
use crate::core::event::{Envelope, Status};
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use rumqttc::{Client, Event, Outgoing, Packet, QoS};
use serde_json::json;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Envelopes waiting for the `mqtt` thread.
const FEED: usize = 1024;
/// At most this many fixes (and power samples) a second go to the `mqtt` thread.
const DECIMATE_NS: u64 = 200_000_000;
/// How long a stop waits for the `offline` message to reach the broker.
const STOP_GRACE: Duration = Duration::from_secs(3);

#[derive(Debug, Default)]
struct Counters {
    connected: AtomicBool,
    connections: AtomicU64,
    summaries: AtomicU64,
    events: AtomicU64,
    dropped: AtomicU64,
    last_error: Mutex<String>,
}

/// What the birth message says about this run.
#[derive(Debug, Clone, Default)]
pub struct Birth {
    pub session: Option<u32>,
    pub mode: String,
}

/// The running MQTT publisher, fed by the pipeline.
pub struct MqttSink {
    feed: Option<Sender<Envelope>>,
    counters: Arc<Counters>,
    last_fix_ns: u64,
    last_power_ns: u64,
    worker: Option<std::thread::JoinHandle<()>>,
    net_done: Receiver<()>,
    stopping: Arc<AtomicBool>,
}

fn status_message(state: &str, vehicle: &str, birth: &Birth, reason: &str) -> Vec<u8> {
    json!({
        "schema": summary::STATUS_SCHEMA,
        "state": state,
        "reason": reason,
        "vehicle": vehicle,
        "version": env!("CARGO_PKG_VERSION"),
        "host": crate::os::host_name(),
        "mode": birth.mode,
        "session": birth.session.map(|n| format!("{n:04}")),
        "boot_time": boot_time_ns().map(summary::utc_text),
        "started": summary::utc_text(crate::os::clock::wall_ns()),
    })
    .to_string()
    .into_bytes()
}

/// When the machine booted (`btime` of `/proc/stat`), ns since the Unix epoch.
fn boot_time_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/stat").ok()?;
    let t: u64 = s
        .lines()
        .find_map(|l| l.strip_prefix("btime "))?
        .trim()
        .parse()
        .ok()?;
    Some(t * 1_000_000_000)
}

impl MqttSink {
    /// Connect (in the background) and start publishing; an error is a bad section or an
    /// unreadable certificate or password file.
    pub fn start(
        m: &MqttSection,
        vehicle: &str,
        birth: Birth,
        files: &crate::config::named_files::MqttFiles,
    ) -> anyhow::Result<Self> {
        let will = status_message("offline", vehicle, &birth, "connection lost");
        let opts = connect::options(m, vehicle, will, files)?;
        let (client, mut connection) = Client::new(opts, m.queue);
        let counters = Arc::new(Counters::default());
        let stopping = Arc::new(AtomicBool::new(false));
        let (done_tx, net_done) = crossbeam_channel::bounded(1);
        let online = status_message("online", vehicle, &birth, "");
        let status_topic = connect::topic(vehicle, "status");
        {
            let (client, counters, stopping) = (client.clone(), counters.clone(), stopping.clone());
            let (addr, topic) = (m.url.clone(), status_topic.clone());
            std::thread::Builder::new()
                .name("mqtt-net".into())
                .spawn(move || {
                    let mut pause = Duration::from_secs(1);
                    for ev in connection.iter() {
                        match ev {
                            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                                counters.connected.store(true, Ordering::Relaxed);
                                counters.connections.fetch_add(1, Ordering::Relaxed);
                                tracing::info!("mqtt: connected to {addr}");
                                pause = Duration::from_secs(1);
                                if !stopping.load(Ordering::Relaxed)
                                    && client
                                        .try_publish(&topic, QoS::AtLeastOnce, true, online.clone())
                                        .is_err()
                                {
                                    counters.dropped.fetch_add(1, Ordering::Relaxed);
                                }
                            }
                            Ok(Event::Outgoing(Outgoing::Disconnect)) => break,
                            Ok(_) => {}
                            Err(e) => {
                                let was = counters.connected.swap(false, Ordering::Relaxed);
                                let text = e.to_string();
                                let mut last = counters
                                    .last_error
                                    .lock()
                                    .unwrap_or_else(|p| p.into_inner());
                                if was || *last != text {
                                    tracing::warn!(
                                        "mqtt: {addr}: {text}; trying again in {} s",
                                        pause.as_secs()
                                    );
                                }
                                *last = text;
                                drop(last);
                                if stopping.load(Ordering::Relaxed) {
                                    break;
                                }
                                std::thread::sleep(pause);
                                pause = (pause * 2).min(Duration::from_secs(30));
                            }
                        }
                    }
                    let _ = done_tx.send(());
                })?;
        }
        let (feed, rx) = crossbeam_channel::bounded(FEED);
        let worker = {
            let (counters, stopping) = (counters.clone(), stopping.clone());
            let (vehicle, birth) = (vehicle.to_string(), birth);
            std::thread::Builder::new()
                .name("mqtt".into())
                .spawn(move || {
                    publish_loop(&client, &rx, &vehicle, &counters);
                    let bye = status_message("offline", &vehicle, &birth, "stopped");
                    stopping.store(true, Ordering::Relaxed);
                    let _ = client.try_publish(
                        connect::topic(&vehicle, "status"),
                        QoS::AtLeastOnce,
                        true,
                        bye,
                    );
                    let _ = client.try_disconnect();
                })?
        };
        Ok(Self {
            feed: Some(feed),
            counters,
            last_fix_ns: 0,
            last_power_ns: 0,
            worker: Some(worker),
            net_done,
            stopping,
        })
    }

    /// Offer one envelope (never blocks; what does not fit is counted).
    pub fn send(&mut self, env: &Envelope) {
        if !summary::wanted(&env.payload) {
            return;
        }
        if summary::decimated(&env.payload) {
            let last = match env.payload {
                crate::core::event::Payload::Gnss(_) => &mut self.last_fix_ns,
                _ => &mut self.last_power_ns,
            };
            if env.log_time_ns < last.saturating_add(DECIMATE_NS) && env.log_time_ns >= *last {
                return;
            }
            *last = env.log_time_ns;
        }
        if let Some(f) = &self.feed
            && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
                f.try_send(env.clone())
        {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Component `mqtt` on `/roadlog/status`.
    pub fn status(&self) -> Status {
        let c = &self.counters;
        let connected = c.connected.load(Ordering::Relaxed);
        let n = |a: &AtomicU64| a.load(Ordering::Relaxed) as f64;
        Status {
            component: "mqtt".into(),
            state: if connected { "connected" } else { "connecting" }.into(),
            counters: BTreeMap::from([
                ("connections".to_string(), n(&c.connections)),
                ("summaries".to_string(), n(&c.summaries)),
                ("events".to_string(), n(&c.events)),
                ("dropped".to_string(), n(&c.dropped)),
            ]),
            detail: if connected {
                String::new()
            } else {
                c.last_error
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone()
            },
        }
    }

    /// Publish `offline` (reason `stopped`) and disconnect, waiting a few seconds at most.
    pub fn stop(&mut self) {
        self.feed.take();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
        if self.net_done.recv_timeout(STOP_GRACE).is_err() {
            self.stopping.store(true, Ordering::Relaxed);
            tracing::warn!("mqtt: the broker did not take the offline message in time");
        }
    }
}

impl Drop for MqttSink {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Build summaries and events from the feed until it closes.
fn publish_loop(client: &Client, rx: &Receiver<Envelope>, vehicle: &str, c: &Counters) {
    let (summary_topic, event_topic) = (
        connect::topic(vehicle, "summary"),
        connect::topic(vehicle, "event"),
    );
    let mut s = summary::Summary::default();
    let mut next = Instant::now() + Duration::from_secs(1);
    let try_publish = |topic: &str, qos: QoS, body: serde_json::Value, n: &AtomicU64| {
        match client.try_publish(topic, qos, false, body.to_string().into_bytes()) {
            Ok(()) => n.fetch_add(1, Ordering::Relaxed),
            Err(_) => c.dropped.fetch_add(1, Ordering::Relaxed),
        };
    };
    loop {
        match rx.recv_timeout(next.saturating_duration_since(Instant::now())) {
            Ok(env) => {
                let was_moving = s.moving();
                if let Some(ev) = s.update(&env) {
                    try_publish(&event_topic, QoS::AtLeastOnce, ev, &c.events);
                }
                // Pulling away is news: the summary goes now, not at the end of the pause.
                if s.moving() && !was_moving {
                    next = Instant::now();
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return,
        }
        if Instant::now() >= next {
            let msg = s.message(c.dropped.load(Ordering::Relaxed));
            try_publish(&summary_topic, QoS::AtMostOnce, msg, &c.summaries);
            let every = if s.moving() { 1 } else { 10 };
            next = Instant::now() + Duration::from_secs(every);
        }
    }
}

impl crate::sinks::forward::Forward for MqttSink {
    fn send(&mut self, env: &Envelope) {
        MqttSink::send(self, env)
    }
    fn status(&self) -> Status {
        MqttSink::status(self)
    }
    fn stop(&mut self) {
        MqttSink::stop(self)
    }
}
