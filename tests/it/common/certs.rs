//! Test certificates made by `openssl`: a CA, and server or client certificates it signs.

use std::path::Path;
use std::process::Command;

fn openssl(dir: &Path, args: &[&str]) {
    let out = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("openssl (apt install openssl)");
    assert!(
        out.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `NAME.key` and `NAME.pem` signed by the CA in `dir`, for `cn` (and `san`).
pub fn signed_cert(dir: &Path, name: &str, cn: &str, san: Option<&str>) {
    let (key, csr, pem) = (
        format!("{name}.key"),
        format!("{name}.csr"),
        format!("{name}.pem"),
    );
    let subj = format!("/CN={cn}");
    openssl(
        dir,
        &[
            "req", "-newkey", "rsa:2048", "-nodes", "-keyout", &key, "-out", &csr, "-subj", &subj,
        ],
    );
    let ext = format!("{name}.ext");
    std::fs::write(
        dir.join(&ext),
        match san {
            Some(s) => format!("subjectAltName={s}\n"),
            None => "extendedKeyUsage=clientAuth\n".to_string(),
        },
    )
    .unwrap();
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &csr,
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-days",
            "2",
            "-sha256",
            "-extfile",
            &ext,
            "-out",
            &pem,
        ],
    );
}

/// `ca.key` and `ca.pem` (a self-signed CA) in `dir`, made if missing.
pub fn test_ca(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            "ca.key",
            "-out",
            "ca.pem",
            "-days",
            "2",
            "-subj",
            "/CN=roadlog test CA",
        ],
    );
}

/// `NAME.key` and `NAME.pem`: a client certificate signed by the CA in `dir`, valid from
/// `from` to `to` days from now (made by Python's `cryptography`: openssl 3.0 takes no
/// dates in the past).
pub fn dated_client_cert(dir: &Path, name: &str, from: i32, to: i32) {
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/make_cert.py"
        ))
        .arg(dir.join(format!("{name}.pem")))
        .arg(dir.join(format!("{name}.key")))
        .args([from.to_string(), to.to_string(), "rsa".into()])
        .arg(dir.join("ca.pem"))
        .arg(dir.join("ca.key"))
        .output()
        .expect("python3 with cryptography (pip install moto brings it)");
    assert!(
        out.status.success(),
        "make_cert.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}
