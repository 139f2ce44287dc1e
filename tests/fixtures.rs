//! Golden replay fixtures: recorded MCAP files in `fixtures/` with their expected outputs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// `roadlog inspect --json` of a fixture, without the path, must equal the committed expected
/// file (set ROADLOG_BLESS=1 to rewrite it).
#[test]
fn fixture_inspection_matches_expected() {
    let f = fixture("sim-drive-60s.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(["inspect", "--json"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(out.status.success());
    let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v.as_object_mut().unwrap().remove("file");
    let got = serde_json::to_string_pretty(&v).unwrap() + "\n";
    let expected_path = fixture("sim-drive-60s.inspect.json");
    if std::env::var_os("ROADLOG_BLESS").is_some() {
        std::fs::write(&expected_path, &got).unwrap();
    }
    let expected = std::fs::read_to_string(&expected_path)
        .unwrap_or_else(|_| panic!("missing expected file {}", expected_path.display()));
    assert_eq!(
        got, expected,
        "inspect output changed; bless it if intended"
    );
}

/// Every recorded payload decodes and re-encodes to the same bytes: the codec the recorder
/// and replay share has not drifted from what is on disk.
#[test]
fn fixture_payloads_round_trip_through_the_codec() {
    use roadlog::core::codec;
    use roadlog::sources::replay::Replay;
    let mut replay = Replay::open(&[fixture("sim-drive-60s.mcap")]).unwrap();
    let mut checked = 0;
    for r in replay.by_ref() {
        if r.topic == codec::TOPIC_FIX {
            continue;
        }
        let env = r
            .envelope()
            .unwrap_or_else(|| panic!("{} does not decode", r.topic));
        let enc = codec::encode(&env);
        let same = enc.iter().find(|e| e.topic == r.topic).expect("same topic");
        assert_eq!(same.data, r.data, "{}", r.topic);
        checked += 1;
    }
    assert!(replay.report.unfinished.is_empty());
    assert!(checked > 6000, "{checked}");
}
