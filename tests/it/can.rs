//! CAN decoding and candump logs, against independent references.

use crate::common;

use common::pipeline::{WALL0, recording_pipeline, vbox_stream};
use common::{read_messages, roadlog_ok};
use rand::{Rng, SeedableRng};
use roadlog::core::decode::dbc::DbcDecoder;
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/can")
        .join(name)
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// `roadlog import sample.log --dbc sample.dbc` decodes every frame as `cantools` does
/// (fixtures/can/expected.json, made by fixtures/can/make_expected.py): exactly for integer
/// signals, within 1e-9 relative for scaled and float ones; unknown IDs are still recorded raw.
#[test]
fn decoded_signals_equal_cantools() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.mcap");
    let (log, dbc) = (fixture("sample.log"), fixture("sample.dbc"));
    roadlog_ok([
        OsStr::new("import"),
        log.as_os_str(),
        "--dbc".as_ref(),
        dbc.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let exp: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("expected.json")).unwrap()).unwrap();
    let frames = exp["frames"].as_array().unwrap();
    let msgs = read_messages(&out);
    let raw: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == "/can/raw")
        .map(|m| raw_frame_json(&m.data))
        .collect();
    assert_eq!(
        raw.len(),
        frames.len(),
        "every frame recorded raw, known ID or not"
    );
    for (r, e) in raw.iter().zip(frames) {
        assert_eq!(r["id"], e["id"]);
        assert_eq!(r["extended"], e["extended"]);
        assert_eq!(r["data"], e["data"]);
    }
    let decoded: Vec<(String, serde_json::Value)> = msgs
        .iter()
        .filter(|m| m.topic.starts_with("/can/") && m.topic != "/can/raw")
        .map(|m| match m.payload() {
            Some(roadlog::core::event::Payload::CanSignals(s)) => (
                m.topic[5..].to_string(),
                serde_json::to_value(&s.signals).unwrap(),
            ),
            other => panic!("{}: {other:?}", m.topic),
        })
        .collect();
    let known: Vec<&serde_json::Value> = frames
        .iter()
        .filter(|e| e.get("message").is_some())
        .collect();
    assert_eq!(decoded.len(), known.len());
    let mut compared = 0;
    for ((name, got), e) in decoded.iter().zip(known) {
        assert_eq!(name, e["message"].as_str().unwrap());
        let want = e["signals"].as_object().unwrap();
        let got_sigs: BTreeMap<&str, f64> = got
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, _)| !k.starts_with('_'))
            .map(|(k, v)| (k.as_str(), v.as_f64().unwrap()))
            .collect();
        assert_eq!(
            got_sigs.len(),
            want.len(),
            "{name}: {got_sigs:?} vs {want:?}"
        );
        for (k, w) in want {
            let (g, w) = (got_sigs[k.as_str()], w.as_f64().unwrap());
            assert!(close(g, w), "{name}.{k}: roadlog {g} vs cantools {w}");
            compared += 1;
        }
    }
    assert!(compared > 5000, "{compared}");
}

/// An encoder written here from the DBC definition alone (not roadlog's): random raw values
/// per signal are packed into frames, and roadlog's decoder must return factor·raw + offset.
#[test]
fn property_decoder_inverts_an_independent_encoder() {
    let text = std::fs::read_to_string(fixture("sample.dbc")).unwrap();
    let dec = DbcDecoder::from_text(&text).unwrap();
    let dbc = can_dbc::Dbc::try_from(text.as_str()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    for m in &dbc.messages {
        let (id, ext) = match m.id {
            can_dbc::MessageId::Standard(i) => (i as u32, false),
            can_dbc::MessageId::Extended(i) => (i, true),
        };
        let is_float = |name: &str| {
            matches!(
                dbc.extended_value_type_for_signal(m.id, name),
                Some(can_dbc::SignalExtendedValueType::IEEEfloat32Bit)
            )
        };
        for _ in 0..500 {
            let mut data = [0u8; 8];
            let mux_val: u64 = rng.random_range(0..2);
            let mut want = BTreeMap::new();
            for s in &m.signals {
                let present = match s.multiplexer_indicator {
                    can_dbc::MultiplexIndicator::MultiplexedSignal(v) => v == mux_val,
                    _ => true,
                };
                let size = s.size as u32;
                let raw: u64 = match s.multiplexer_indicator {
                    can_dbc::MultiplexIndicator::Multiplexor => mux_val,
                    _ if is_float(&s.name) => (rng.random_range(-1e6f32..1e6f32)).to_bits() as u64,
                    _ if size == 64 => rng.random(),
                    _ => rng.random::<u64>() & ((1u64 << size) - 1),
                };
                if !present {
                    continue;
                }
                // Pack: Intel counts bits up from start_bit; Motorola counts down from the
                // MSB at start_bit, sawtooth across bytes.
                let mut bit = s.start_bit as u32;
                for i in 0..size {
                    let v = if s.byte_order == can_dbc::ByteOrder::LittleEndian {
                        (raw >> i) & 1
                    } else {
                        (raw >> (size - 1 - i)) & 1
                    };
                    data[(bit / 8) as usize] |= (v as u8) << (bit % 8);
                    bit = if s.byte_order == can_dbc::ByteOrder::LittleEndian {
                        bit + 1
                    } else if bit.is_multiple_of(8) {
                        bit + 15
                    } else {
                        bit - 1
                    };
                }
                let phys = if is_float(&s.name) {
                    f32::from_bits(raw as u32) as f64 * s.factor + s.offset
                } else if s.value_type == can_dbc::ValueType::Signed {
                    let sh = 64 - size;
                    (((raw << sh) as i64) >> sh) as f64 * s.factor + s.offset
                } else {
                    raw as f64 * s.factor + s.offset
                };
                want.insert(s.name.clone(), phys);
            }
            let got = dec.decode(id, ext, &data).unwrap();
            for (k, w) in &want {
                assert!(
                    close(got.signals[k.as_str()], *w),
                    "{}.{k}: {} vs {w}",
                    m.name,
                    got.signals[k.as_str()]
                );
                checked += 1;
            }
            assert_eq!(got.signals.len(), want.len(), "{}", m.name);
        }
    }
    assert!(checked > 5000);
}

/// The simulated session's dyno frames: `export --format candump` then `import` round-trips
/// every frame (same IDs, data, order), and the candump text itself round-trips identically.
#[test]
fn candump_export_then_import_round_trips_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    roadlog_ok([
        OsStr::new("demo"),
        "--quiet".as_ref(),
        "--speedup".as_ref(),
        "max".as_ref(),
        "--out".as_ref(),
        dir.path().as_os_str(),
    ]);
    let rec = common::mcaps(dir.path()).remove(0);
    let log = dir.path().join("dyno.log");
    roadlog_ok([
        OsStr::new("export"),
        rec.as_os_str(),
        "--format".as_ref(),
        "candump".as_ref(),
        "--out".as_ref(),
        log.as_os_str(),
    ]);
    let back = dir.path().join("back.mcap");
    let dbc = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dyno.dbc");
    roadlog_ok([
        OsStr::new("import"),
        log.as_os_str(),
        "--dbc".as_ref(),
        dbc.as_os_str(),
        "--out".as_ref(),
        back.as_os_str(),
    ]);
    let frames = |p: &Path| -> Vec<serde_json::Value> {
        read_messages(p)
            .into_iter()
            .filter(|m| m.topic == "/can/raw")
            .map(|m| {
                let mut v = raw_frame_json(&m.data);
                v.as_object_mut().unwrap().remove("interface");
                v
            })
            .collect()
    };
    let (a, b) = (frames(&rec), frames(&back));
    assert!(a.len() > 20_000);
    assert_eq!(a, b);
    let count = |p: &Path, t: &str| read_messages(p).iter().filter(|m| m.topic == t).count();
    assert_eq!(
        count(&rec, "/can/DynoTorque"),
        count(&back, "/can/DynoTorque")
    );
    // candump → MCAP → candump gives the same text.
    let again = dir.path().join("again.log");
    roadlog_ok([
        OsStr::new("export"),
        back.as_os_str(),
        "--format".as_ref(),
        "candump".as_ref(),
        "--out".as_ref(),
        again.as_os_str(),
    ]);
    assert_eq!(
        std::fs::read_to_string(&log).unwrap(),
        std::fs::read_to_string(&again).unwrap()
    );
}

/// A VBOX 3i wired to CAN feeds `/gnss/fix` (East positive near Bengaluru) through the
/// built-in DBC, and its decoded messages are recorded on `/can/VBOX_*`.
#[test]
fn vbox_on_can_feeds_gnss_fix() {
    use roadlog::core::decode::dbc::encode;
    use roadlog::core::decode::vbox_can::VBOX_CAN_DBC;
    use roadlog::core::event::CanFrame;

    use roadlog::runtime::pipeline::Input;

    let dir = tempfile::tempdir().unwrap();
    let stream = roadlog::core::stream::StreamOptions {
        vbox_can: true,
        ..vbox_stream()
    };
    let mut p = recording_pipeline(dir.path(), WALL0, stream);
    let d = DbcDecoder::from_text(VBOX_CAN_DBC).unwrap();
    for i in 0..100u64 {
        let t = i * 10_000_000;
        let frames: [(u32, BTreeMap<&str, f64>); 2] = [
            (
                0x301,
                [
                    ("Satellites", 10.0),
                    ("TimeSinceMidnight", 3600.0 + i as f64 * 0.01),
                    ("Latitude", 12.97),
                ]
                .into(),
            ),
            (
                0x302,
                [("Longitude", 77.59), ("Velocity", 5.0), ("Heading", 10.0)].into(),
            ),
        ];
        for (id, vals) in frames {
            let data = encode(d.message(id, false).unwrap(), &vals);
            p.handle(Input::Can {
                t_mono_ns: t,
                kernel_ns: None,
                frame: CanFrame::new("can0", id, false, &data),
            });
        }
    }
    // (GNSS time 01:00 vs the host's 05:46 re-anchors the time base backwards: a new file.)
    let files = p.finish().files;
    let msgs: Vec<_> = files.iter().flat_map(|f| read_messages(f)).collect();
    let fixes: Vec<serde_json::Value> = msgs
        .iter()
        .filter(|m| m.topic == "/gnss/fields")
        .map(|m| common::payload_json(&m.topic, &m.data))
        .collect();
    assert_eq!(fixes.len(), 100, "the last epoch is ended at shutdown");
    assert!((fixes[0]["longitude_deg"].as_f64().unwrap() - 77.59).abs() < 1e-6);
    assert_eq!(fixes[0]["protocol"], "vbox3i-can");
    assert_eq!(msgs.iter().filter(|m| m.topic == "/gnss/fix").count(), 100);
    assert_eq!(
        msgs.iter().filter(|m| m.topic == "/can/VBOX_1").count(),
        100
    );
}

/// A `/can/raw` record (protobuf) as the frame's JSON form (payload as hex).
fn raw_frame_json(data: &[u8]) -> serde_json::Value {
    match roadlog::core::codec::decode("/can/raw", data) {
        Some(roadlog::core::event::Payload::CanFrame(f)) => serde_json::to_value(f).unwrap(),
        other => panic!("/can/raw record does not decode: {other:?}"),
    }
}

/// `export --format candump` writes a log python-can's `LogReader` opens (it knows the
/// format by the `.log` suffix, and refused `X.candump` with "unknown log format"): an
/// `--out` without a suffix gets `.log`, another suffix is warned about; python-can reads
/// every frame with our IDs and bytes.
#[test]
fn python_can_reads_the_candump_export() {
    let dir = tempfile::tempdir().unwrap();
    let rec = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim-coastdown-dyno.mcap");
    let rec = vec![rec];
    let out = common::export(&rec, "candump", &dir.path().join("dyno"));
    let log = dir.path().join("dyno.log");
    assert!(log.is_file(), "{}", common::output_text(&out));
    let py = "import can, json, sys\nrows = [[m.arbitration_id, m.is_extended_id, m.data.hex()] for m in can.LogReader(sys.argv[1])]\nprint(json.dumps(rows))";
    let o = std::process::Command::new("python3")
        .args(["-c", py])
        .arg(&log)
        .output()
        .expect("python3 with python-can (pip install python-can==4.5.0)");
    assert!(o.status.success(), "{}", common::output_text(&o));
    let theirs: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    let ours: Vec<serde_json::Value> = read_messages(&rec[0])
        .into_iter()
        .filter(|m| m.topic == "/can/raw")
        .map(|m| {
            let v = raw_frame_json(&m.data);
            serde_json::json!([v["id"], v["extended"], v["data"]])
        })
        .collect();
    assert!(ours.len() > 1000);
    assert_eq!(theirs, ours);
    let o = common::export(&rec, "candump", &dir.path().join("x.candump"));
    assert!(String::from_utf8_lossy(&o.stderr).contains(".log suffix"));
}
