//! What a user reads when nothing is found: a lake's filter that keeps nothing says so and
//! what the lake holds (it said "no derived/recordings tables (run `roadlog index …`
//! first)" though the tables were there), in `fleet summary` and in `cycle build`.

mod common;
use common::{bin, output_text, roadlog_ok};

#[test]
fn a_lake_filter_that_keeps_nothing_says_so_and_what_the_lake_holds() {
    let t = tempfile::tempdir().unwrap();
    let rec = t.path().join("rec");
    common::seeded_demo_with(&rec, "drive", &["--duration", "300s"]);
    let lake = t.path().join("lake");
    roadlog_ok([
        "index",
        "--vehicle",
        "rick-01",
        rec.to_str().unwrap(),
        "--out",
        lake.to_str().unwrap(),
    ]);
    let lake = lake.to_str().unwrap();
    let day = "2025-12-15"; // --start-unix-s 1765800000
    for (cmd, args) in [
        (vec!["fleet", "summary", lake], vec!["--vehicles", "nope"]),
        (
            vec!["fleet", "summary", lake],
            vec!["--from", "2026-11-20", "--to", "2026-11-20"],
        ),
        (
            vec![
                "cycle",
                "build",
                lake,
                "--out",
                t.path().join("c").to_str().unwrap(),
            ],
            vec!["--vehicles", "nope"],
        ),
    ] {
        let o = bin().args(&cmd).args(&args).output().unwrap();
        let text = output_text(&o);
        assert_eq!(o.status.code(), Some(1), "{text}");
        assert!(text.contains("nothing matches"), "{cmd:?} {args:?}: {text}");
        assert!(
            text.contains(&args.join(" ")),
            "it names the filter: {text}"
        );
        assert!(
            text.contains("rick-01") && text.contains(day),
            "what the lake holds: {text}"
        );
        assert!(!text.contains("roadlog index"), "{text}");
    }
    // A folder with no lake in it still says to index first.
    let empty = t.path().join("empty");
    std::fs::create_dir_all(empty.join("derived")).unwrap();
    let o = bin()
        .args(["fleet", "summary", empty.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        output_text(&o).contains("roadlog index"),
        "{}",
        output_text(&o)
    );
}
