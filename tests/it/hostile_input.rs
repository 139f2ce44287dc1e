//! Input that must be rejected or bounded: imports from FIFOs and process substitution, endless
//! or huge inputs, impossible values, impossible dates, cycle times far in the future.

use crate::common;

use common::{bin, read_messages};
use roadlog::core::decode::vbox3i::encode_frame;
use roadlog::core::event::GnssFix;
use std::path::Path;
use std::process::Stdio;

const VBO: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/road-america-run05-60s.vbo"
);

fn fixes_in(mcap: &Path) -> Vec<GnssFix> {
    read_messages(mcap)
        .into_iter()
        .filter(|m| m.topic == "/gnss/fields")
        .map(|m| match roadlog::core::codec::decode(&m.topic, &m.data) {
            Some(roadlog::core::event::Payload::Gnss(f)) => *f,
            other => panic!("{other:?}"),
        })
        .collect()
}

fn import(args: &[&str]) -> (i32, String, String) {
    let out = bin().arg("import").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn expected_fixes() -> usize {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("x.mcap");
    let (code, so, se) = import(&[VBO, "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{so}{se}");
    fixes_in(&out).len()
}

#[test]
fn import_reads_a_fifo_once() {
    let d = tempfile::tempdir().unwrap();
    let fifo = d.path().join("in.vbo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let f2 = fifo.clone();
    let writer = std::thread::spawn(move || {
        let bytes = std::fs::read(VBO).unwrap();
        std::fs::write(&f2, bytes).unwrap();
    });
    let out = d.path().join("x.mcap");
    let mut child = bin()
        .args(["import"])
        .arg(&fifo)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(t0.elapsed().as_secs() < 60, "import from a FIFO hangs");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    writer.join().unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(fixes_in(&out).len(), expected_fixes());
}

#[test]
fn import_reads_process_substitution() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("x.mcap");
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "'{}' import <(cat '{VBO}') --out '{}'",
            env!("CARGO_BIN_EXE_roadlog"),
            out.display()
        ))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(fixes_in(&out).len(), expected_fixes());
}

#[test]
fn endless_or_huge_input_is_rejected_in_bounded_memory() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("x.mcap");
    let (code, rss, err) =
        common::run_peak_rss(&["import", "/dev/zero", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("unknown format"), "{err}");
    assert!(rss < 40 * 1024, "/dev/zero: {rss} KiB");
    // 300 MB of zeros (sparse).
    let big = d.path().join("zeros.vbo");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(300_000_000)
        .unwrap();
    let (code, rss, err) = common::run_peak_rss(&[
        "import",
        big.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(rss < 40 * 1024, "300 MB of zeros: {rss} KiB");
    assert!(!out.exists());
    let (code, rss, err) = common::run_peak_rss(&["cycle", "stats", big.to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    assert!(rss < 120 * 1024, "cycle stats of 300 MB: {rss} KiB");
    eprintln!(
        "import /dev/zero and 300 MB of zeros: max RSS under {} MB",
        40
    );
}

#[test]
fn a_huge_vbo_streams_in_bounded_memory() {
    // The real 60 s file repeated 200 times (~100 MB): memory must not follow the size.
    let text = std::fs::read_to_string(VBO).unwrap();
    let (head, data) = text.split_at(text.find("[data]").unwrap() + "[data]".len());
    let rows: Vec<&str> = data.lines().filter(|l| !l.trim().is_empty()).collect();
    let d = tempfile::tempdir().unwrap();
    let big = d.path().join("big.vbo");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&big).unwrap());
    use std::io::Write;
    writeln!(f, "{head}").unwrap();
    for _ in 0..40 {
        for r in &rows {
            writeln!(f, "{r}").unwrap();
        }
    }
    drop(f);
    let size = std::fs::metadata(&big).unwrap().len();
    let out = d.path().join("x.mcap");
    let (code, rss, err) = common::run_peak_rss(&[
        "import",
        big.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    eprintln!(
        "import of a {} MB .vbo: max RSS {} MB",
        size / 1_000_000,
        rss / 1024
    );
    assert!(rss * 1024 < size, "RSS {rss} KiB for a {size}-byte input");
}

#[test]
fn impossible_values_are_counted_as_malformed_never_recorded() {
    let text = std::fs::read_to_string(VBO).unwrap();
    let (head, data) = text.split_at(text.find("[data]").unwrap() + "[data]".len());
    let rows: Vec<&str> = data
        .lines()
        .filter(|l| !l.trim().is_empty())
        .take(50)
        .collect();
    let n_cols = rows[0].split_whitespace().count();
    let cols: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("[column names]"))
        .nth(1)
        .unwrap()
        .split_whitespace()
        .collect();
    assert_eq!(cols.len(), n_cols);
    let with = |name: &str, value: &str, row: &str| -> String {
        let i = cols.iter().position(|c| *c == name).unwrap();
        let mut f: Vec<String> = row.split_whitespace().map(String::from).collect();
        f[i] = value.to_string();
        f.join(" ")
    };
    let bad = [
        with("lat", "NaN", rows[1]),
        with("velocity", "inf", rows[2]),
        with("lat", "99999999999", rows[3]), // 1 666 666 666°
        with("sats", "10000", rows[4]),
        with("heading", "655.35", rows[5]),
    ];
    let mut body = format!("{head}\r\n");
    for (i, r) in rows.iter().enumerate() {
        match bad.get(i.wrapping_sub(1)).filter(|_| (1..=5).contains(&i)) {
            Some(b) => body.push_str(b),
            None => body.push_str(r),
        }
        body.push_str("\r\n");
    }
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("bad.vbo");
    std::fs::write(&f, &body).unwrap();
    let out = d.path().join("x.mcap");
    let (code, so, se) = import(&[f.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{so}{se}");
    assert!(so.contains("45 fixes, 5 malformed rows skipped"), "{so}");
    let fixes = fixes_in(&out);
    assert_eq!(fixes.len(), 45);
    assert!(fixes.iter().all(|f| f.implausible().is_none()));
    assert!(
        fixes
            .iter()
            .all(|f| f.cumulative_distance_m.unwrap().is_finite())
    );
    // Every row malformed: nothing to import, exit 1, no output left behind.
    let mut all_bad = format!("{head}\r\n");
    for b in &bad {
        all_bad.push_str(b);
        all_bad.push_str("\r\n");
    }
    let f = d.path().join("all-bad.vbo");
    std::fs::write(&f, all_bad).unwrap();
    let out2 = d.path().join("y.mcap");
    let (code, so, se) = import(&[f.to_str().unwrap(), "--out", out2.to_str().unwrap()]);
    assert_eq!(code, 1, "{so}{se}");
    assert!(se.contains("nothing usable"), "{se}");
    assert!(!out2.exists());
}

/// CRC-16/XMODEM (the `$VBOX3i` frame check), written out for the test.
fn crc16_xmodem(b: &[u8]) -> u16 {
    let mut crc = 0u16;
    for &x in b {
        crc ^= (x as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

fn vbox_capture(tods: &[f64], heading: f64) -> Vec<u8> {
    let mut b = vec![];
    for (k, &tod) in tods.iter().enumerate() {
        let f = GnssFix {
            satellites: Some(11),
            time_of_day_s: Some(tod),
            latitude_deg: Some(12.97 + k as f64 * 1e-6),
            longitude_deg: Some(77.59),
            speed_mps: Some(10.0),
            heading_deg: Some(heading),
            ..Default::default()
        };
        b.extend(encode_frame(0xff, &f));
    }
    b
}

#[test]
fn dates_are_valid_and_glitches_do_not_move_the_day() {
    let d = tempfile::tempdir().unwrap();
    // One minute at 10:00 UTC, with two glitch frames stamped 23:59:50 in it.
    let mut tods: Vec<f64> = (0..600).map(|k| 36_000.0 + k as f64 * 0.1).collect();
    tods[200] = 86_390.0;
    tods[400] = 86_390.0;
    let cap = d.path().join("raw.bin");
    std::fs::write(&cap, vbox_capture(&tods, 90.0)).unwrap();
    let out = d.path().join("x.mcap");
    let (code, so, se) = import(&[
        cap.to_str().unwrap(),
        "--date",
        "2025-02-28",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{so}{se}");
    let fixes = fixes_in(&out);
    let day = |f: &GnssFix| f.utc_ns.unwrap() / 86_400_000_000_000;
    let d0 = day(&fixes[0]);
    assert!(
        fixes.iter().all(|f| day(f) == d0),
        "one day: {:?}",
        fixes
            .iter()
            .map(day)
            .collect::<std::collections::BTreeSet<_>>()
    );
    assert_eq!(d0, 20_147, "2025-02-28 is day 20147 since 1970");
    // An impossible date is an error, not 2 March.
    let (code, _, se) = import(&[
        cap.to_str().unwrap(),
        "--date",
        "2025-02-30",
        "--out",
        d.path().join("y.mcap").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(se.contains("not a date"), "{se}");
    // A VBOX heading of 655.35° (its 0xFFFF) and a frame with mask 0 (stamped 1970 before)
    // are malformed.
    let cap2 = d.path().join("raw2.bin");
    let mut b = vbox_capture(&tods[..100], 90.0);
    let mut h = vbox_capture(&[36_100.0], 0.0);
    h[31..33].copy_from_slice(&[0xFF, 0xFF]); // heading: after sats, time, lat, lon, speed
    let n = h.len();
    let crc = crc16_xmodem(&h[..n - 2]);
    h[n - 2..].copy_from_slice(&crc.to_be_bytes());
    b.extend(h);
    b.extend(encode_frame(0, &GnssFix::default()));
    std::fs::write(&cap2, b).unwrap();
    let out3 = d.path().join("z.mcap");
    let (code, so, se) = import(&[
        cap2.to_str().unwrap(),
        "--date",
        "2025-02-28",
        "--out",
        out3.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{so}{se}");
    assert!(so.contains("100 fixes, 2 malformed"), "{so}");
}

#[test]
fn a_config_date_that_is_not_a_date_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[gnss]\ndevice = \"/dev/null\"\ndate = \"yesterday\"\n",
    )
    .unwrap();
    let o = bin().arg("check-config").arg(&cfg).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(":3:8: gnss.date: `yesterday` is not a date"),
        "{err}"
    );
}

#[test]
fn cycle_times_far_apart_are_malformed_not_an_allocation() {
    let d = tempfile::tempdir().unwrap();
    let csv = d.path().join("c.csv");
    std::fs::write(&csv, "time_s,speed_kmh\n0,0\n1,10\n2,20\n1e10,5\n3,0\n").unwrap();
    let (code, rss, err) = common::run_peak_rss(&["cycle", "stats", csv.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("1 malformed rows skipped"), "{err}");
    assert!(rss < 40 * 1024, "{rss} KiB");
    let out = d.path().join("x.mcap");
    let (code, rss, err) = common::run_peak_rss(&[
        "import",
        csv.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(rss < 40 * 1024, "{rss} KiB");
}
