//! Helpers shared by the integration test binaries.
#![allow(dead_code)]

pub mod certs;
pub mod chromium;
pub mod damaged;
pub mod lake_fleet;
pub mod lake_scale;
pub mod mosquitto;
pub mod numbers;
pub mod pipeline;
pub mod power_trace;
pub mod proxy;
pub mod s3;
pub mod svg;
pub mod terminal;
pub mod ubx_reference;
pub mod vbox;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `roadlog` under test: this build's, or `ROADLOG_TEST_BIN` (to show that a test
/// fails on an older build, as docs/measured.md does).
pub fn bin() -> Command {
    match std::env::var_os("ROADLOG_TEST_BIN") {
        Some(b) => Command::new(b),
        None => Command::new(env!("CARGO_BIN_EXE_roadlog")),
    }
}

/// Run `roadlog ARGS...` and require success (stderr in the failure message).
pub fn roadlog_ok<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let out = bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The finished `.mcap` files in a folder, sorted by name.
/// The recording id `roadlog inspect` gives a file (its `recording_id`, or one derived from
/// its content).
#[allow(dead_code)]
pub fn recording_id(file: &Path) -> String {
    let o = roadlog_ok([
        OsStr::new("inspect"),
        OsStr::new("--json"),
        file.as_os_str(),
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("inspect --json");
    v["recording"]["id"]
        .as_str()
        .expect("inspect names the recording")
        .to_string()
}

/// A copy of the lake part `part` at `orphan`, every row's `recording_id` the new file's
/// stem (written by DuckDB): a part of a recording whose `recordings` row never came, as a
/// killed `index` can leave.
#[allow(dead_code)]
pub fn orphan_copy(part: &Path, orphan: &Path) {
    let id = orphan.file_stem().unwrap().to_string_lossy();
    let sql = format!(
        "import duckdb; duckdb.sql(\"COPY (SELECT * REPLACE ('{id}' AS recording_id) FROM read_parquet('{}')) TO '{}' (FORMAT parquet)\")",
        part.display(),
        orphan.display()
    );
    let ok = Command::new("python3").args(["-c", &sql]).status().unwrap();
    assert!(ok.success(), "duckdb could not write {}", orphan.display());
}

pub fn mcaps(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    v.sort();
    v
}

pub struct Msg {
    pub topic: String,
    pub sequence: u32,
    pub log_time: u64,
    pub data: Vec<u8>,
    /// The decoded-CAN layout of the channel's schema, when it has one.
    pub layout: Option<std::sync::Arc<roadlog::core::can_schema::CanLayout>>,
}

impl Msg {
    /// The payload, decoded by our codec with the channel's layout.
    pub fn payload(&self) -> Option<roadlog::core::event::Payload> {
        roadlog::core::codec::decode_in(&self.topic, self.layout.as_ref(), &self.data)
    }
}

/// Every message of a file, in file order (Rust `mcap` reader).
pub fn read_messages(path: &Path) -> Vec<Msg> {
    let f = std::fs::File::open(path).unwrap();
    let mut layouts = std::collections::HashMap::new();
    mcap::io::MessageReader::new(std::io::BufReader::new(f))
        .map(|m| {
            let m = m.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let c = &m.channel;
            let layout = layouts
                .entry(c.id)
                .or_insert_with(|| {
                    c.schema.as_ref().and_then(|s| {
                        roadlog::core::codec::channel_layout(
                            &c.topic,
                            &c.message_encoding,
                            &s.name,
                            &s.data,
                        )
                    })
                })
                .clone();
            Msg {
                topic: m.channel.topic.clone(),
                sequence: m.sequence,
                log_time: m.log_time,
                data: m.data.into_owned(),
                layout,
            }
        })
        .collect()
}

/// The independent check with Python's `mcap` reader (tests/py/check_mcap.py).
pub fn python_check(file: &Path, extra: &[&str]) -> serde_json::Value {
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/check_mcap.py"
        ))
        .arg(file)
        .args(extra)
        .output()
        .expect("python3 runs (install: pip install mcap==1.6.0 mcap-protobuf-support==0.6.0)");
    assert!(
        out.status.success(),
        "Python mcap check failed on {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `roadlog export FILES --format FORMAT --out OUT`, which must succeed.
pub fn export(files: &[PathBuf], format: &str, out: &Path) -> Output {
    let mut args = vec![OsStr::new("export")];
    args.extend(files.iter().map(|f| f.as_os_str()));
    args.extend([
        OsStr::new("--format"),
        OsStr::new(format),
        OsStr::new("--out"),
        out.as_os_str(),
    ]);
    roadlog_ok(args)
}

/// A fresh live-view token: 32 random bytes from the kernel as 64 hex digits.
pub fn random_token() -> String {
    let mut b = [0u8; 32];
    std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom").unwrap(), &mut b).unwrap();
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// A pseudo-terminal's device name, held open for the whole test binary: the GNSS device of
/// configs that must pass the check that a serial device is a terminal.
pub fn held_tty() -> &'static str {
    static TTY: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TTY.get_or_init(|| {
        let (master, slave) = pty_pair();
        let name = serialport::SerialPort::name(&slave).unwrap_or_default();
        Box::leak(Box::new((master, slave)));
        name
    })
}

/// The text a command printed, stdout then stderr.
pub fn output_text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A pseudo-terminal pair. `TTYPort::pair()` opens the master without O_CLOEXEC; a spawned
/// daemon would inherit it and keep the pty alive after the test closes its end, hiding an
/// unplug — so both ends are marked close-on-exec.
pub fn pty_pair() -> (serialport::TTYPort, serialport::TTYPort) {
    use std::os::fd::AsRawFd;
    let (m, s) = serialport::TTYPort::pair().expect("pty pair");
    for fd in [m.as_raw_fd(), s.as_raw_fd()] {
        // SAFETY: setting a descriptor flag on fds we own.
        unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
    }
    (m, s)
}

/// `roadlog run --quiet --config CFG` with stderr piped (the live URL and the log are read
/// from it): add environment or other pipes, then spawn.
pub fn run_command(cfg: &Path) -> Command {
    let mut c = bin();
    c.args(["run", "--quiet", "--config"])
        .arg(cfg)
        .stderr(std::process::Stdio::piped());
    c
}

/// SIGTERM to `child`, then its end: the exit status and its stderr (when piped and not
/// taken by a reader).
pub fn sigterm(child: &mut std::process::Child) -> (std::process::ExitStatus, String) {
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().expect("the child ends");
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    (status, err)
}

/// [`sigterm`], failing the test (with the stderr) unless the child exited 0; its stderr.
pub fn stop_cleanly(child: &mut std::process::Child) -> String {
    let (status, err) = sigterm(child);
    assert!(status.success(), "{status:?}: {err}");
    err
}

/// [`run_command`], spawned.
pub fn spawn_run(cfg: &Path) -> std::process::Child {
    run_command(cfg).spawn().expect("roadlog run starts")
}

/// `DIR/roadlog.toml` of a daemon reading a GNSS receiver of `protocol` on the pty
/// `slave_path`, recording to `DIR/rec` with a 0.5 s flush, then the sections of `more`.
pub fn pty_daemon_config(dir: &Path, slave_path: &str, protocol: &str, more: &str) -> PathBuf {
    let cfg = dir.join("roadlog.toml");
    std::fs::write(
        &cfg,
        format!(
            "[gnss]\ndevice = \"{slave_path}\"\nprotocol = \"{protocol}\"\n\
             [recorder]\ndir = \"rec\"\nflush_interval_s = 0.5\n{more}"
        ),
    )
    .unwrap();
    cfg
}

/// `roadlog run` reading a GNSS receiver of `protocol` on the pty `slave_path`, recording to
/// `DIR/rec` with a 0.5 s flush; stderr piped. Waits 0.7 s for it to open the port.
pub fn run_daemon_on_pty(dir: &Path, slave_path: &str, protocol: &str) -> std::process::Child {
    let cfg = pty_daemon_config(dir, slave_path, protocol, "");
    let child = spawn_run(&cfg);
    std::thread::sleep(std::time::Duration::from_millis(700)); // let it open the port
    child
}

/// A recorded message as JSON, whatever its encoding (decoded by our codec; the payload's
/// serde form, e.g. a GnssFix's field names). `Null` for channels the codec does not decode.
pub fn payload_json(topic: &str, data: &[u8]) -> serde_json::Value {
    use roadlog::core::event::Payload;
    match roadlog::core::codec::decode(topic, data) {
        Some(Payload::Gnss(f)) => serde_json::to_value(f).unwrap(),
        Some(Payload::CanFrame(f)) => serde_json::to_value(f).unwrap(),
        Some(Payload::CanSignals(s)) => serde_json::to_value(s).unwrap(),
        Some(Payload::Status(s)) => serde_json::to_value(s).unwrap(),
        Some(Payload::Event(n)) => serde_json::to_value(n).unwrap(),
        Some(Payload::Clock(c)) => serde_json::to_value(c).unwrap(),
        Some(Payload::Analysis(o)) => serde_json::to_value(o).unwrap(),
        None => serde_json::from_slice(data).unwrap_or_default(),
    }
}

/// Exit code, peak resident memory (KiB, the binary's own VmHWM) and stderr of
/// `roadlog ARGS`.
pub fn run_peak_rss<S: AsRef<OsStr>>(args: &[S]) -> (i32, u64, String) {
    run_peak_rss_within(args, None)
}

/// `roadlog` whose address space is limited to `mib` MiB (`ulimit -v`): a case that could
/// take unbounded memory fails its own allocation instead of waking the kernel's OOM killer,
/// which takes other processes on the machine too.
pub fn bin_within(mib: u64) -> Command {
    within(bin(), mib)
}

/// `c` with its address space limited to `mib` MiB (see [`bin_within`]).
pub fn within(mut c: Command, mib: u64) -> Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: setrlimit(2) is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        c.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: mib << 20,
                rlim_max: mib << 20,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    c
}

/// [`run_peak_rss`] with the address space limited to `limit_mib` MiB when given.
pub fn run_peak_rss_within<S: AsRef<OsStr>>(
    args: &[S],
    limit_mib: Option<u64>,
) -> (i32, u64, String) {
    let out = limit_mib
        .map_or_else(bin, bin_within)
        .args(args)
        .env("ROADLOG_PRINT_PEAK_RSS", "1")
        .stdout(std::process::Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let rss = err
        .lines()
        .find_map(|l| l.strip_prefix("peak_rss_kib "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no peak_rss_kib line: {err}"));
    (out.status.code().unwrap_or(-1), rss, err)
}

/// The demo of `parts` at full speed into `dir`, started at a fixed UTC time so every run
/// records the same session (no live server, no live line); its MCAP files.
pub fn seeded_demo(dir: &Path, parts: &str) -> Vec<PathBuf> {
    seeded_demo_with(dir, parts, &[])
}

/// [`seeded_demo`] with more `demo` flags (`--seed`, `--gnss-hz`, …).
pub fn seeded_demo_with(dir: &Path, parts: &str, extra: &[&str]) -> Vec<PathBuf> {
    let mut args = vec![OsStr::new("demo"), OsStr::new("--out"), dir.as_os_str()];
    let flags = [
        "--speedup",
        "max",
        "--quiet",
        "--no-live",
        "--start-unix-s",
        "1765800000",
    ];
    args.extend(flags.iter().map(OsStr::new));
    args.extend([OsStr::new("--parts"), OsStr::new(parts)]);
    args.extend(extra.iter().map(OsStr::new));
    roadlog_ok(args);
    mcaps(dir)
}

/// The figures every report draws (file names without extension).
pub const REPORT_FIGURES: [&str; 6] = [
    "fig1-drive-cycle",
    "fig3a-coastdown-runs",
    "fig3b-road-load",
    "fig4a-power",
    "fig4b-power-histogram",
    "fig5-dyno-torque",
];

/// A child's stderr, kept as it comes ([`live_url_keeping_log`]).
pub type Log = std::sync::Arc<std::sync::Mutex<String>>;

/// Counts per topic of the recordings in a folder.
pub fn topic_counts(dir: &Path) -> std::collections::BTreeMap<String, u64> {
    let mut c = std::collections::BTreeMap::new();
    for f in mcaps(dir) {
        for m in read_messages(&f) {
            *c.entry(m.topic).or_insert(0) += 1;
        }
    }
    c
}

/// The URL a daemon or demo prints on its `live view: …` line (stderr piped, then drained
/// on a thread), within 30 s.
pub fn live_url(child: &mut std::process::Child) -> String {
    live_url_keeping_log(child).0
}

/// [`live_url`], and every line the child writes to stderr, kept as it comes.
pub fn live_url_keeping_log(child: &mut std::process::Child) -> (String, Log) {
    use std::io::BufRead;
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let log = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let kept = log.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if let Some(rest) = line.strip_prefix("live view: ") {
                let url = rest.split_whitespace().next().unwrap_or("").to_string();
                let _ = tx.send(url);
            }
            if let Ok(mut l) = kept.lock() {
                l.push_str(&line);
                l.push('\n');
            }
        }
    });
    let url = rx
        .recv_timeout(std::time::Duration::from_secs(30))
        .expect("the daemon prints its live URL");
    (url, log)
}

/// `roadlog demo --quiet --out DIR ARGS…`, which must succeed.
pub fn demo(dir: &Path, args: &[&str]) -> std::process::Output {
    let out = bin()
        .args(["demo", "--quiet", "--out"])
        .arg(dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "demo failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// |a − b| relative to b.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b
}

/// A child process killed (and reaped) when the test ends, however it ends: an orphan daemon
/// would hold the test harness's output open.
pub struct Daemon(pub std::process::Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A TCP port on 127.0.0.1 that nothing listens on right now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port on 127.0.0.1")
}

/// Poll `ok` every 50 ms until it holds; fail the test naming `what` after `limit`.
pub fn wait_until(limit: std::time::Duration, what: &str, ok: impl Fn() -> bool) {
    let t0 = std::time::Instant::now();
    while !ok() {
        assert!(t0.elapsed() < limit, "waited {limit:?} for {what}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// A one-second demo at full speed, no live view: what makes a leftover's next session.
pub const ONE_SECOND_DEMO: [&str; 7] = [
    "demo",
    "--quiet",
    "--no-live",
    "--speedup",
    "max",
    "--duration",
    "1s",
];

/// A demo session at full speed into `out` (a folder), with its seed, start, length and
/// parts: one of the many recordings a fleet test makes. Fails the test if it fails.
pub fn fleet_demo(out: &Path, seed: u64, start_unix_s: u64, duration: &str, parts: &str) {
    let (seed, start) = (seed.to_string(), start_unix_s.to_string());
    let args = [
        "--speedup",
        "max",
        "--no-live",
        "--duration",
        duration,
        "--parts",
        parts,
        "--seed",
        &seed,
        "--start-unix-s",
        &start,
    ];
    demo(out, &args);
}

/// [`ONE_SECOND_DEMO`] into `dir`; its output, whatever its exit.
pub fn one_second_demo(dir: &Path) -> Output {
    bin()
        .args(ONE_SECOND_DEMO)
        .arg("--out")
        .arg(dir)
        .output()
        .expect("roadlog demo runs")
}

/// Fail the test with the command's stderr unless it succeeded.
pub fn assert_success(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
