//! Build script: what `roadlog --version` says of the build: the features built in
//! (`ROADLOG_FEATURES`) and the git commit (`ROADLOG_GIT_COMMIT`: the short hash, or `unknown` outside a git
//! checkout, e.g. from a source tarball). Changes not yet committed are not marked: asking
//! git for them (`git status`) rewrites its index, which would run this script every build.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).filter(|c| !c.is_empty());
    let text = commit.unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=ROADLOG_GIT_COMMIT={text}");
    let on = |f: &str| std::env::var_os(format!("CARGO_FEATURE_{}", f.to_uppercase())).is_some();
    let features: Vec<&str> = ["report", "upload", "mqtt", "lake"]
        .into_iter()
        .filter(|f| on(f))
        .collect();
    let features = if features.is_empty() {
        "none (logging only)".to_string()
    } else {
        features.join(" ")
    };
    println!("cargo:rustc-env=ROADLOG_FEATURES={features}");
    // Run again when HEAD moves (a commit, a checkout, a branch's ref packed).
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        let dir = Path::new(&dir);
        for f in ["HEAD", "packed-refs"] {
            println!("cargo:rerun-if-changed={}", dir.join(f).display());
        }
        if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
            println!("cargo:rerun-if-changed={}", dir.join(r).display());
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
