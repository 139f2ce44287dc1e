//! `roadlog watch [ws://HOST:PORT]`: a terminal live view over the Foxglove WebSocket
//! protocol, for a laptop without Foxglove.
//!
//! Shows speed, grade, tractive power and RMS so far, wheel torque, the dyno's CAN signals,
//! the coast-down state and last fit, the recording state and source health. Redraws in
//! place on a terminal (plain screens separated by blank lines otherwise), reconnects when
//! the daemon restarts, exits cleanly on Ctrl-C.

use crate::core::analysis::Output;
use crate::core::codec;
use crate::core::event::{Payload, Status};
use crate::runtime::ws_client::{self, Flow, Received};
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// The daemon's live view.
    #[arg(default_value = "ws://127.0.0.1:8765")]
    pub url: String,
    /// Redraw at most this often, seconds.
    #[arg(long, default_value_t = 0.5)]
    pub interval_s: f64,
    /// Exit after this many screens (for scripts and tests).
    #[arg(long)]
    pub count: Option<u64>,
}

#[derive(Default)]
struct View {
    speed_kmh: Option<f64>,
    grade: Option<f64>,
    sats: Option<u32>,
    power: Option<crate::core::analysis::power::PowerSample>,
    stats: Option<crate::core::analysis::power::PowerStats>,
    coast_state: Option<crate::core::analysis::CoastState>,
    coast_set: Option<crate::core::analysis::coastdown::CoastSet>,
    last_run: Option<crate::core::analysis::coastdown::CoastRun>,
    can: BTreeMap<String, BTreeMap<String, f64>>,
    status: BTreeMap<String, (Instant, Status)>,
    rates: BTreeMap<String, f64>,
    messages: u64,
}

fn want(topic: &str) -> bool {
    topic == codec::TOPIC_GNSS_FIELDS
        || topic == codec::TOPIC_STATUS
        || (topic.starts_with("/analysis/") && topic != "/analysis/report")
        || (topic.starts_with(codec::CAN_SIGNALS_PREFIX) && topic != codec::TOPIC_CAN_RAW)
}

impl View {
    fn update(&mut self, m: Received) {
        self.messages += 1;
        match codec::decode(&m.topic, &m.data) {
            Some(Payload::Gnss(f)) => {
                self.speed_kmh = f.speed_mps.map(|v| v * 3.6);
                self.grade = f.grade.or(self.grade);
                self.sats = f.satellites;
            }
            Some(Payload::Analysis(o)) => match o {
                Output::Power(p) => self.power = Some(p),
                Output::PowerStats(s) => self.stats = Some(s),
                Output::CoastState(s) => self.coast_state = Some(s),
                Output::CoastSet(s) => self.coast_set = Some(s),
                Output::CoastRun(r) => self.last_run = Some(r),
                _ => {}
            },
            Some(Payload::CanSignals(s)) => {
                let e = self.can.entry(s.message.to_string()).or_default();
                for (k, v) in s.signals {
                    e.insert(k.to_string(), v);
                }
            }
            Some(Payload::Status(s)) => {
                let now = Instant::now();
                if let Some((t0, old)) = self.status.get(&s.component) {
                    let dt = now.duration_since(*t0).as_secs_f64();
                    if let (Some(a), Some(b)) =
                        (old.counters.get("frames"), s.counters.get("frames"))
                        && dt > 0.0
                    {
                        self.rates.insert(s.component.clone(), (b - a) / dt);
                    }
                }
                self.status.insert(s.component.clone(), (now, s));
            }
            _ => {}
        }
    }

    fn render(&self, url: &str, connected: bool) -> String {
        let f = |x: Option<f64>, d: usize| x.map_or("—".into(), |v| format!("{v:.d$}"));
        let mut s = String::new();
        s.push_str(&format!(
            "roadlog watch  {url}  {}  ({} messages)\n\n",
            if connected {
                "connected"
            } else {
                "disconnected, retrying"
            },
            self.messages
        ));
        s.push_str(&format!(
            "speed      {:>8} km/h    grade {:>7} %    satellites {}\n",
            f(self.speed_kmh, 1),
            f(self.grade.map(|g| g * 100.0), 2),
            self.sats.map_or("—".into(), |n| n.to_string())
        ));
        let p = self.power.as_ref();
        s.push_str(&format!(
            "power      {:>8} kW      wheel torque {:>7} N·m   accel {:>6} m/s²\n",
            f(p.map(|p| p.power_kw), 2),
            f(p.map(|p| p.wheel_torque_nm), 1),
            f(p.map(|p| p.accel_mps2), 2)
        ));
        let st = self.stats.as_ref();
        s.push_str(&format!(
            "so far     RMS {} kW (P≥0 {} kW), peak {} kW, traction {} Wh, over {} min\n",
            f(st.and_then(|s| s.rms_kw), 2),
            f(st.and_then(|s| s.rms_positive_kw), 2),
            f(st.and_then(|s| s.peak_kw), 2),
            f(st.map(|s| s.energy_traction_wh), 1),
            f(st.map(|s| s.duration_s / 60.0), 1)
        ));
        for (msg, sigs) in &self.can {
            let vals: Vec<String> = sigs.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
            s.push_str(&format!("can        {msg}: {}\n", vals.join(", ")));
        }
        let state = match &self.coast_state {
            Some(c) if c.state == "in run" => format!(
                "in run since {} s from {} km/h",
                f(c.since_s, 1),
                f(c.v_start_kmh, 1)
            ),
            _ => "idle".into(),
        };
        s.push_str(&format!("coast-down {state}\n"));
        if let Some(r) = &self.last_run {
            s.push_str(&format!(
                "           last run {:.1}→{:.1} km/h: {}\n",
                r.v_start_kmh,
                r.v_end_kmh,
                if r.valid {
                    "valid".into()
                } else {
                    r.reason.clone()
                }
            ));
        }
        if let Some(c) = &self.coast_set {
            s.push_str(&format!(
                "           fit: {} pairs, Crr {}, Cd {}, precision {} %{}\n",
                c.pairs,
                f(c.crr, 5),
                f(c.cd, 4),
                f(c.precision_pct, 2),
                if c.accepted { ", accepted" } else { "" }
            ));
        }
        if let Some((_, r)) = self.status.get("recorder") {
            s.push_str(&format!(
                "recording  {} {}  {} MB, last flush {} s ago, {} dropped\n",
                r.state,
                r.detail,
                f(r.counters.get("file_bytes").map(|b| b / 1e6), 1),
                f(r.counters.get("since_flush_s").copied(), 1),
                r.counters.get("dropped").copied().unwrap_or(0.0)
            ));
        }
        for (name, (_, st)) in &self.status {
            if name == "recorder" {
                continue;
            }
            let keys = ["crc_failures", "kernel_drops", "dropped", "gaps", "clients"];
            let extra: Vec<String> = keys
                .iter()
                .filter_map(|k| st.counters.get(*k).map(|v| format!("{k} {v}")))
                .collect();
            s.push_str(&format!(
                "source     {name:<10} {:<10} {} frames/s  {}\n",
                st.state,
                f(self.rates.get(name).copied(), 0),
                extra.join(", ")
            ));
        }
        s
    }
}

pub fn run(a: WatchArgs) -> anyhow::Result<u8> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let tty = std::io::stdout().is_terminal();
        let mut view = View::default();
        let mut screens = 0u64;
        let mut last = Instant::now() - Duration::from_secs(10);
        let interval = Duration::from_secs_f64(a.interval_s.max(0.05));
        let draw = |view: &View, connected: bool, screens: &mut u64| {
            let text = view.render(&a.url, connected);
            let mut out = std::io::stdout().lock();
            if tty {
                // Home, clear to the end, draw.
                let _ = write!(out, "\x1b[H\x1b[J{text}");
            } else {
                let _ = writeln!(out, "{text}");
            }
            let _ = out.flush();
            *screens += 1;
        };
        if tty {
            print!("\x1b[?25l\x1b[2J");
        }
        // One listener for the whole run: a Ctrl-C while reconnecting is not lost.
        use tokio::signal::unix::{SignalKind, signal};
        let mut sigint = signal(SignalKind::interrupt())?;
        let mut sigterm = signal(SignalKind::terminate())?;
        let result = loop {
            let session = ws_client::run(&a.url, want, |m| {
                view.update(m);
                if last.elapsed() >= interval {
                    last = Instant::now();
                    draw(&view, true, &mut screens);
                }
                if a.count.is_some_and(|c| screens >= c) {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            });
            let stopped = tokio::select! {
                r = session => matches!(r, Ok(true)),
                _ = sigint.recv() => break Ok(0),
                _ = sigterm.recv() => break Ok(0),
            };
            if stopped {
                break Ok(0);
            }
            draw(&view, false, &mut screens);
            if a.count.is_some_and(|c| screens >= c) {
                break Ok(0);
            }
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                _ = sigint.recv() => break Ok(0),
                _ = sigterm.recv() => break Ok(0),
            }
        };
        if tty {
            println!("\x1b[?25h");
        }
        result
    })
}
