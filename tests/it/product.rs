//! The box as a product: what `--version` says of the build, and the package's pieces
//! (`[package.metadata.deb]` in Cargo.toml, the maintainer scripts, the unit) agreeing with
//! each other and with the tree. The package itself is built and installed by `.ci/run`
//! (tests/deb/install.sh); these fail early, on any machine, when a piece moves.

use crate::common::bin;
use std::path::Path;
use std::process::Command;

fn manifest() -> toml::Table {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml"))
        .expect("Cargo.toml");
    text.parse().expect("Cargo.toml parses")
}

fn deb() -> toml::Table {
    manifest()["package"]["metadata"]["deb"]
        .as_table()
        .expect("[package.metadata.deb]")
        .clone()
}

#[test]
fn the_version_names_the_commit_and_the_features_built_in() {
    let out = bin().arg("--version").output().unwrap();
    assert!(out.status.success());
    let v = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(
        v.starts_with(&format!("roadlog {} (git ", env!("CARGO_PKG_VERSION"))),
        "{v}"
    );
    let head = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    match head {
        Ok(h) if h.status.success() => {
            let commit = String::from_utf8_lossy(&h.stdout).trim().to_string();
            assert!(
                v.contains(&format!("git {commit};")),
                "{v} does not name {commit}"
            );
        }
        _ => assert!(v.contains("git unknown;"), "{v}"),
    }
    // The test binary needs the whole tool: every feature is named.
    assert!(v.ends_with("; features: report upload mqtt lake)"), "{v}");
}

#[test]
fn the_build_script_names_every_feature_cargo_toml_declares() {
    let features: Vec<String> = manifest()["features"]
        .as_table()
        .unwrap()
        .keys()
        .filter(|k| *k != "default")
        .cloned()
        .collect();
    let script =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("build.rs")).unwrap();
    for f in &features {
        assert!(
            script.contains(&format!("\"{f}\"")),
            "build.rs does not report feature `{f}` in --version"
        );
    }
    let mut d: Vec<String> = manifest()["features"]["default"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| v.as_str().map(str::to_string))
        .collect();
    d.sort();
    let mut sorted = features.clone();
    sorted.sort();
    assert_eq!(d, sorted, "the default build is the whole tool");
}

#[test]
fn every_package_asset_is_in_the_tree_and_the_unit_starts_the_packaged_binary() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let deb = deb();
    let mut dests = vec![];
    for a in deb["assets"].as_array().unwrap() {
        let a = a.as_array().unwrap();
        let (src, dest) = (a[0].as_str().unwrap(), a[1].as_str().unwrap());
        dests.push(dest.to_string());
        if src.starts_with("target/") {
            continue; // built by cargo
        }
        match src.strip_suffix("/*") {
            Some(dir) => assert!(
                std::fs::read_dir(root.join(dir)).is_ok_and(|mut d| d.next().is_some()),
                "asset {src}: no files"
            ),
            None => assert!(root.join(src).is_file(), "asset {src} is not in the tree"),
        }
    }
    // The binary goes where the unit starts it, the config where the unit reads it.
    assert!(dests.iter().any(|d| d == "usr/bin/"), "{dests:?}");
    assert!(
        dests.iter().any(|d| d == "etc/roadlog/roadlog.toml"),
        "{dests:?}"
    );
    let unit = std::fs::read_to_string(root.join("systemd/roadlog.service")).unwrap();
    assert!(
        unit.lines()
            .any(|l| l
                .starts_with("ExecStart=/usr/bin/roadlog run --config /etc/roadlog/roadlog.toml")),
        "the unit does not start /usr/bin/roadlog with /etc/roadlog/roadlog.toml"
    );
    // The shipped config's relative names resolve beside it in /etc/roadlog.
    let cfg: toml::Table = std::fs::read_to_string(root.join("config/roadlog.toml"))
        .unwrap()
        .parse()
        .unwrap();
    let dbc = cfg["can"]["dbc"].as_str().unwrap();
    assert!(
        dests.iter().any(|d| d == &format!("etc/roadlog/{dbc}")),
        "[can] dbc = {dbc:?} is not installed beside the config"
    );
    assert_eq!(cfg["live"]["token_file"].as_str(), Some("live.token"));
    assert_eq!(cfg["recorder"]["dir"].as_str(), Some("/var/lib/roadlog"));
}

#[test]
fn the_maintainer_scripts_parse_and_make_the_token_the_config_names() {
    let dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(deb()["maintainer-scripts"].as_str().unwrap());
    for script in ["postinst", "postrm"] {
        let p = dir.join(script);
        let text = std::fs::read_to_string(&p).unwrap();
        // cargo-deb puts the unit's part where this token stands, and at every place it does.
        assert_eq!(text.matches("#DEBHELPER#").count(), 1, "{script}");
        let sh = Command::new("sh").arg("-n").arg(&p).output().unwrap();
        assert!(
            sh.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&sh.stderr)
        );
    }
    let postinst = std::fs::read_to_string(dir.join("postinst")).unwrap();
    for needed in [
        "token=/etc/roadlog/live.token",
        "chgrp roadlog",
        "chmod 0640",
        "--groups dialout roadlog",
        "install -d -m 0750 -o roadlog -g roadlog /var/lib/roadlog",
    ] {
        assert!(postinst.contains(needed), "postinst lacks `{needed}`");
    }
    let postrm = std::fs::read_to_string(dir.join("postrm")).unwrap();
    assert!(postrm.contains("rm -f /etc/roadlog/live.token"));
    let commands: Vec<&str> = postrm
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .collect();
    assert!(
        !commands.iter().any(|l| l.contains("/var/lib/roadlog")),
        "purge must not touch the recordings"
    );
}

#[test]
fn the_token_the_package_makes_is_one_the_daemon_accepts() {
    // The postinst's recipe, run here: 32 random bytes as 64 hex digits.
    let d = tempfile::tempdir().unwrap();
    let token = d.path().join("live.token");
    let made = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "od -An -tx1 -N32 /dev/urandom | tr -d ' \\n' > {0} && echo >> {0} && chmod 0640 {0}",
            token.display()
        ))
        .status()
        .unwrap();
    assert!(made.success());
    let cfg = d.path().join("roadlog.toml");
    std::fs::write(
        &cfg,
        "[live]\nbind = \"0.0.0.0:8765\"\ntoken_file = \"live.token\"\n",
    )
    .unwrap();
    let out = bin().arg("check-config").arg(&cfg).output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(!text.contains("token"), "the token was judged: {text}");
}
