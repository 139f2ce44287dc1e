//! Running tests/py/ubx_reference.py (pyubx2 beside roadlog) from the UBX tests.

#![allow(dead_code)]

use std::ffi::OsStr;
use std::process::Command;

/// Run `ubx_reference.py ARGS…`, failing the test with its stderr; its stdout.
pub fn run<S: AsRef<OsStr> + std::fmt::Debug>(args: &[S]) -> Vec<u8> {
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/ubx_reference.py"
        ))
        .args(args)
        .output()
        .expect("python3 runs (pip install pyubx2==1.4.0 mcap==1.6.0 mcap-protobuf-support)");
    assert!(
        out.status.success(),
        "ubx_reference.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Its JSON answer.
pub fn json<S: AsRef<OsStr> + std::fmt::Debug>(args: &[S]) -> serde_json::Value {
    serde_json::from_slice(&run(args)).expect("ubx_reference.py prints JSON")
}
