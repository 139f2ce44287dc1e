//! The crates' dependency rules of ARCHITECTURE.md, checked with `cargo tree`: the core
//! depends on no I/O crate and ARCHITECTURE.md lists its direct dependencies; the MCAP
//! reader crate and the fuzz targets stay free of the daemon's and the fleet's crates.

use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `cargo tree` of the core (normal dependencies), one crate name per line.
fn core_tree(depth: Option<u32>) -> Vec<String> {
    package_tree("roadlog-core", depth)
}

fn package_tree(package: &str, depth: Option<u32>) -> Vec<String> {
    let mut cmd = std::process::Command::new(env!("CARGO"));
    cmd.current_dir(ROOT).args([
        "tree",
        "--offline",
        "-p",
        package,
        "-e",
        "normal",
        "--prefix",
        "none",
        "--format",
        "{p}",
    ]);
    if let Some(d) = depth {
        cmd.args(["--depth", &d.to_string()]);
    }
    let out = cmd.output().expect("cargo tree runs");
    crate::common::assert_success(&out);
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

/// `package`'s whole dependency tree (normal edges) holds it and none of `banned`.
fn assert_tree_free_of(package: &str, banned: &[&str]) {
    let all = package_tree(package, None);
    assert!(all.iter().any(|c| c == package), "{all:?}");
    for b in banned {
        assert!(
            !all.iter().any(|c| c == b),
            "{package} pulls in {b}: {all:?}"
        );
    }
}

#[test]
fn the_core_depends_on_no_io_crate_and_architecture_md_lists_its_dependencies() {
    assert_tree_free_of(
        "roadlog-core",
        &[
            "tokio",
            "mio",
            "serialport",
            "socketcan",
            "tracing-subscriber",
            "tempfile",
            "walkdir",
            "notify",
            "tokio-tungstenite",
            "getrandom",
            "foxglove",
            "mcap",
            "tracing",
            "parking_lot",
        ],
    );
    let page = std::fs::read_to_string(Path::new(ROOT).join("ARCHITECTURE.md")).unwrap();
    let direct: Vec<String> = core_tree(Some(1))
        .into_iter()
        .filter(|c| c != "roadlog-core")
        .collect();
    assert!(direct.len() >= 8, "{direct:?}");
    for c in &direct {
        assert!(
            page.contains(&format!("`{c}`")),
            "ARCHITECTURE.md does not list the core's dependency `{c}`"
        );
    }
}

/// The MCAP reader crate is what the `mcap` fuzz target builds with sanitizers: it must stay
/// free of the daemon's and the fleet's crates (the whole root package took 30 min 49 s of
/// CI to build that way), and the fuzz crate must not depend on the root package.
#[test]
fn the_mcap_reader_crate_and_the_fuzz_targets_stay_light() {
    assert_tree_free_of(
        "roadlog-mcap",
        &[
            "roadlog",
            "tokio",
            "arrow",
            "parquet",
            "object_store",
            "rumqttc",
            "tokio-tungstenite",
            "plotters",
            "serialport",
            "socketcan",
        ],
    );
    let fuzz = std::fs::read_to_string(Path::new(ROOT).join("fuzz/Cargo.toml")).unwrap();
    let deps = fuzz
        .split("[dependencies]")
        .nth(1)
        .and_then(|d| d.split("\n[").next())
        .unwrap_or_default();
    assert!(
        !deps
            .lines()
            .any(|l| l.trim_start().starts_with("roadlog ")
                || l.trim_start().starts_with("roadlog=")),
        "fuzz/Cargo.toml depends on the root package: {deps}"
    );
    assert!(deps.contains("roadlog-mcap"), "{deps}");
}
