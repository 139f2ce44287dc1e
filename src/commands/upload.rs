//! `roadlog upload DIR|FILE… [--config F]`: the daemon's uploader as a command, to backfill
//! recording folders or to upload from a laptop. Exit 3 when a file could not be uploaded
//! (it is kept, and the next run resumes it).

use crate::config::checked::Purpose;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct UploadArgs {
    /// Recording folders (their closed `.mcap` files) or single `.mcap` files.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// The config file with the `[upload]` section.
    #[arg(long, default_value = "/etc/roadlog/roadlog.toml")]
    pub config: PathBuf,
}

pub fn run(a: UploadArgs) -> anyhow::Result<u8> {
    // The one config check (`check-config --for upload` makes the same).
    let checked = crate::config::checked::load(&a.config, Purpose::Upload)?;
    let (Some(u), Some(key_pair)) = (
        checked.cfg.upload.as_ref(),
        checked.named.upload_credentials,
    ) else {
        anyhow::bail!("{}: no [upload] section", a.config.display());
    };
    let mut files = vec![];
    let mut dirs = vec![];
    let mut done = vec![];
    for i in &a.inputs {
        if i.is_dir() {
            files.extend(crate::upload::pending(i));
            done.extend(crate::upload::uploaded(i));
            dirs.push(i.clone());
        } else if i.is_file() {
            files.push(i.clone());
        } else {
            match crate::storage::regular::not_regular(i) {
                Some(why) if i.exists() => anyhow::bail!("{why}"),
                _ => anyhow::bail!("{}: no such file or folder", i.display()),
            }
        }
    }
    let mut target = crate::upload::target(u, key_pair)?;
    target.lake_hook = crate::lake::index::lake_hook_for(u);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let pb = crate::offline::progress::labelled_progress_bar(&files, "uploading");
    let parallel = u.parallel;
    let results = rt.block_on(async {
        use futures_util::StreamExt;
        for d in &dirs {
            let n = target.abort_orphans(d).await;
            if n > 0 {
                pb.println(format!(
                    "{}: aborted {n} unfinished upload(s) of deleted files",
                    d.display()
                ));
            }
        }
        let progress = |n: u64| pb.inc(n);
        futures_util::stream::iter(files.iter())
            .map(|f| {
                let (t, p) = (&target, &progress);
                async move { (f.clone(), t.upload(f, p).await) }
            })
            .buffer_unordered(parallel)
            .collect::<Vec<_>>()
            .await
    });
    pb.finish_and_clear();
    let mut failed = 0;
    for (f, r) in results {
        match r {
            Ok(up) => say(&up.describe()),
            Err(e) => {
                failed += 1;
                say(&format!("{}: not uploaded: {e:#}", f.display()));
            }
        }
    }
    // What an earlier run uploaded (its marker in `.upload/`), one line each, as fleet.md
    // describes; only then "nothing new".
    for f in &done {
        say(&format!(
            "{}: already uploaded (its marker is in .upload/)",
            f.display()
        ));
    }
    if files.is_empty() {
        say(if done.is_empty() {
            "nothing to upload: no closed .mcap file in the input"
        } else {
            "nothing new to upload"
        });
    }
    Ok(if failed > 0 { super::EXIT_LOSSY } else { 0 })
}

/// A line on stdout; a closed reader (`| head`) is not an error here. SIGPIPE stays ignored
/// for this command (see main.rs): a cut link must be a retried error, not a death.
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{line}");
}
