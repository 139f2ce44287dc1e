//! The fleet upload: closed recordings to S3-compatible storage with the `object_store`
//! crate, each exactly once (deterministic keys, conditional puts, a resumable multipart
//! journal, a HEAD check of size and SHA-256 before anything local is deleted).
//!
//! The same [`Uploader`] runs in the daemon (on its own thread and tokio runtime, see
//! [`daemon`]) and as `roadlog upload DIR…`. Nothing here knows about the live stream.

/// The key pair, read by the config room (so `check-config` reads it as `run` does).
pub use crate::config::credentials;
pub mod daemon;
pub mod key;
mod pace;
pub mod parts;
pub mod store_error;
pub mod transfer;

use crate::config::UploadSection;
use anyhow::Context;
use object_store::aws::AmazonS3Builder;
use object_store::{BackoffConfig, ClientOptions, RetryConfig};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
pub use transfer::{How, Target, Uploaded};

/// Build the uploader of a checked `[upload]` section (`config::checked`: its endpoint and
/// region are checked, its key pair `c` read).
pub fn target(u: &UploadSection, c: credentials::Credentials) -> anyhow::Result<Target> {
    let client = ClientOptions::new()
        .with_timeout(Duration::from_secs_f64(u.request_timeout_s))
        .with_connect_timeout(Duration::from_secs(10))
        .with_allow_http(u.endpoint.starts_with("http://"));
    // The crate's own retries are kept short: a failed file is tried again by the caller
    // with a growing pause, and resumes where it stopped.
    let retry = RetryConfig {
        backoff: BackoffConfig {
            init_backoff: Duration::from_millis(200),
            max_backoff: Duration::from_secs(5),
            base: 2.0,
        },
        max_retries: 2,
        retry_timeout: Duration::from_secs(60),
    };
    crate::config::named_files::install_tls_provider();
    let mut b = AmazonS3Builder::new()
        .with_endpoint(&u.endpoint)
        .with_bucket_name(&u.bucket)
        .with_region(&u.region)
        .with_access_key_id(c.access_key_id)
        .with_secret_access_key(c.secret_access_key)
        .with_allow_http(u.endpoint.starts_with("http://"))
        .with_client_options(client)
        .with_retry(retry);
    if let Some(t) = c.session_token {
        b = b.with_token(t);
    }
    let store = b.build().with_context(|| {
        format!(
            "upload endpoint {}",
            crate::config::urls::shown(&u.endpoint)
        )
    })?;
    let part_size = (u.part_mb * 1024.0 * 1024.0) as u64;
    Ok(Target {
        store: Arc::new(store),
        prefix: u.prefix.clone(),
        vehicle_id: u.vehicle_id.clone(),
        part_size,
        parts_room: Arc::new(tokio::sync::Semaphore::new(parts::parts_in_budget(
            part_size,
        ))),
        pace: pace::Pace::new(u.max_kbps),
        delete_after_upload: u.delete_after_upload,
        lake_hook: None,
    })
}

/// The closed recordings in `dir` not yet uploaded and verified, oldest first (by name:
/// session then split). Open `.active` files, `damaged/` and `.upload/` are not looked at.
pub fn pending(dir: &Path) -> Vec<PathBuf> {
    closed_files(dir, false)
}

/// The closed recordings in `dir` already uploaded (their `.upload/NAME.done` marker
/// matches), sorted.
pub fn uploaded(dir: &Path) -> Vec<PathBuf> {
    closed_files(dir, true)
}

fn closed_files(dir: &Path, uploaded: bool) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return vec![];
    };
    let mut v: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.extension().is_some_and(|x| x == "mcap")
                && crate::storage::upload_ledger::is_uploaded(p) == uploaded
        })
        .collect();
    v.sort();
    v
}

/// The `file_uploaded` event's text (its facts travel typed too: `Notice::uploaded`).
pub fn uploaded_detail(
    path: &Path,
    key: &str,
    size: u64,
    sha256: &str,
    after_close: &str,
    deleted: bool,
) -> String {
    format!(
        "{} → {key} ({size} bytes, SHA-256 {sha256}, verified {after_close} after the file closed{})",
        path.display(),
        if deleted { "; local file deleted" } else { "" }
    )
}
