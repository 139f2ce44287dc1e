//! What a user reads when nothing is found: a lake's filter that keeps nothing says so and
//! what the lake holds (it said "no derived/recordings tables (run `roadlog index …`
//! first)" though the tables were there), in `fleet summary` and in `cycle build`; and the
//! progress bars of long work, on a terminal only.

use crate::common;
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

/// Long work shows a bar on a terminal and nothing on a pipe: every command that reads a
/// day of recordings (`analyze`, `export` in each format, `index`, `cycle build`; `report`
/// in tests/it/report.rs, `upload` in tests/it/upload.rs).
#[test]
fn long_work_shows_progress_on_a_terminal_and_not_on_a_pipe() {
    use common::terminal::{stderr_on_a_pipe, stderr_on_a_terminal};
    let t = tempfile::tempdir().unwrap();
    // Ten minutes of driving with dyno CAN frames throughout: micro-trips, fixes, frames.
    let files = common::seeded_demo_with(
        &t.path().join("rec"),
        "drive,dyno",
        &["--duration", "600s", "--can-hz", "100"],
    );
    let out = |name: &str| t.path().join(name).display().to_string();
    let cases: Vec<(&str, Vec<String>)> = vec![
        ("analysing", vec!["analyze".into()]),
        ("analysing", vec!["analyze".into(), "--json".into()]),
        (
            "exporting",
            vec!["export".into(), "--format".into(), "vbo".into()],
        ),
        (
            "exporting",
            vec!["export".into(), "--format".into(), "candump".into()],
        ),
        (
            "analysing",
            vec!["export".into(), "--format".into(), "cycle-csv".into()],
        ),
        ("indexing", vec!["index".into()]),
        ("reading", vec!["cycle".into(), "build".into()]),
    ];
    for (i, (label, args)) in cases.iter().enumerate() {
        let command = |run: &str| {
            let mut c = bin();
            c.args(args).args(&files);
            match args[0].as_str() {
                "export" => c.arg("--out").arg(out(&format!("export-{i}-{run}"))),
                "index" | "cycle" => c.arg("--out").arg(out(&format!("out-{i}-{run}"))),
                _ => &mut c,
            };
            c
        };
        let (status, shown) = stderr_on_a_terminal(command("tty"));
        assert!(status.success(), "{args:?} on a terminal: {shown}");
        assert!(
            shown.contains(label) && shown.contains("MiB"),
            "{args:?}: no progress bar ({label:?}) on a terminal: {shown:?}"
        );
        let (status, piped) = stderr_on_a_pipe(command("pipe"));
        assert!(status.success(), "{args:?} on a pipe: {piped}");
        assert!(
            !piped.contains(label) && !piped.contains('\r') && !piped.contains('\u{1b}'),
            "{args:?}: a progress bar on a pipe: {piped:?}"
        );
    }
}
