//! Where a lake (or raw recordings) lives: `s3://bucket/prefix` on an S3-compatible server
//! (the `object_store` crate), or a local folder through the same trait, so every lake
//! command runs the same code on both. The server and its credentials come from
//! `--endpoint`/`--credentials` or a config file's `[upload]` section; the key pair is read
//! from its file and never printed.

use anyhow::Context;
use object_store::ObjectStore;
use object_store::aws::AmazonS3Builder;
use object_store::local::LocalFileSystem;
use std::path::PathBuf;
use std::sync::Arc;

/// How to reach an S3-compatible server.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct S3Args {
    /// `http(s)://host:port` of the S3-compatible server (default: the `--s3-config` file's
    /// `[upload] endpoint`).
    #[arg(long)]
    pub endpoint: Option<String>,
    /// A credentials file (`access_key_id = …`, `secret_access_key = …`; default: the
    /// `--s3-config` file's `[upload] credentials_file`).
    #[arg(long)]
    pub credentials: Option<PathBuf>,
    /// The server's region (default: the `--s3-config` file's, else `us-east-1`).
    #[arg(long)]
    pub region: Option<String>,
    /// A roadlog config file whose `[upload]` section names the server.
    // Its own id: a command may also take `--config`, and two arguments must not share one.
    #[arg(long = "s3-config", id = "s3_config", value_name = "FILE")]
    pub config: Option<PathBuf>,
}

pub use crate::upload::store_error::{StoreResult, store_error};

/// An object store and the key prefix under it.
#[derive(Clone)]
pub struct Place {
    pub store: Arc<dyn ObjectStore>,
    /// Without leading or trailing `/` (`""`: the root).
    pub prefix: String,
    /// What the user wrote (for messages).
    pub shown: String,
    /// The local folder, when the place is one.
    pub local: Option<PathBuf>,
}

impl Place {
    /// `prefix/rest` as an object path.
    pub fn key(&self, rest: &str) -> object_store::path::Path {
        let rest = rest.trim_matches('/');
        if self.prefix.is_empty() {
            object_store::path::Path::from(rest)
        } else {
            object_store::path::Path::from(format!("{}/{rest}", self.prefix))
        }
    }
}

/// Whether `s` names an object store rather than a local path.
pub fn is_url(s: &str) -> bool {
    s.starts_with("s3://")
}

/// The one lake among the inputs of `cycle build` (or `fleet`), if they are one: a
/// folder with `derived/` or an `s3://` URL.
pub fn lake_input(files: &[std::path::PathBuf]) -> Option<String> {
    let [f] = files else { return None };
    let s = f.to_string_lossy().into_owned();
    let root = std::path::PathBuf::from(lake_root(&s));
    (is_url(&s) || root.join("derived").is_dir()).then_some(s)
}

/// The lake's root from what the user wrote (`…/derived` is accepted too).
pub fn lake_root(s: &str) -> String {
    let t = s.trim_end_matches('/');
    t.strip_suffix("/derived")
        .or_else(|| (t == "derived").then_some("."))
        .unwrap_or(t)
        .to_string()
}

/// Open `s3://bucket/prefix` or a local folder (`create`: make it if missing).
pub fn open(s: &str, s3: &S3Args, create: bool) -> anyhow::Result<Place> {
    if let Some(rest) = s.strip_prefix("s3://") {
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        anyhow::ensure!(!bucket.is_empty(), "{s}: no bucket; use s3://BUCKET/PREFIX");
        anyhow::ensure!(
            crate::config::valid_bucket(bucket),
            "{s}: `{bucket}` is not an S3 bucket name (3–63 of a-z, 0-9, '.', '-')"
        );
        return Ok(Place {
            store: Arc::new(s3_store(bucket, s3)?),
            prefix: prefix.trim_matches('/').to_string(),
            shown: s.to_string(),
            local: None,
        });
    }
    let dir = PathBuf::from(s);
    if create {
        std::fs::create_dir_all(&dir).with_context(|| format!("{s}: cannot create the folder"))?;
    }
    anyhow::ensure!(
        dir.is_dir(),
        "{s}: no such folder (or use s3://BUCKET/PREFIX)"
    );
    let store = LocalFileSystem::new_with_prefix(&dir)
        .with_context(|| format!("{s}: cannot open the folder"))?;
    Ok(Place {
        store: Arc::new(store),
        prefix: String::new(),
        shown: s.to_string(),
        local: Some(dir),
    })
}

fn s3_store(bucket: &str, a: &S3Args) -> anyhow::Result<object_store::aws::AmazonS3> {
    let section = match &a.config {
        Some(c) => crate::config::Config::load(c)?.upload,
        None => None,
    };
    let endpoint = a
        .endpoint
        .clone()
        .or_else(|| section.as_ref().map(|u| u.endpoint.clone()))
        .context(
            "s3://: give the server with --endpoint URL (or --s3-config FILE with [upload])",
        )?;
    let cred_file = a
        .credentials
        .clone()
        .or_else(|| section.as_ref().map(|u| u.credentials_file.clone()))
        .context(
            "s3://: give the key pair with --credentials FILE (or --s3-config FILE with [upload])",
        )?;
    let region = a
        .region
        .clone()
        .or_else(|| section.as_ref().map(|u| u.region.clone()))
        .unwrap_or_else(|| "us-east-1".into());
    // Checked here too: --endpoint and --region come from the command line.
    crate::config::urls::check_endpoint(&endpoint)
        .map_err(|e| anyhow::anyhow!("S3 endpoint: {e}"))?;
    crate::config::urls::check_region(&region).map_err(|e| anyhow::anyhow!("S3 region: {e}"))?;
    let c = crate::upload::credentials::read(&cred_file)?;
    let http = endpoint.starts_with("http://");
    crate::config::named_files::install_tls_provider();
    let mut b = AmazonS3Builder::new()
        .with_endpoint(&endpoint)
        .with_bucket_name(bucket)
        .with_region(region)
        .with_access_key_id(c.access_key_id)
        .with_secret_access_key(c.secret_access_key)
        .with_allow_http(http)
        .with_client_options(object_store::ClientOptions::new().with_allow_http(http));
    if let Some(t) = c.session_token {
        b = b.with_token(t);
    }
    b.build()
        .with_context(|| format!("S3 endpoint {}", crate::config::urls::shown(&endpoint)))
}
