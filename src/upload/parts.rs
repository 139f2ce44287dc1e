//! The rules of a multipart upload's parts: how many may be in memory at once (all files of
//! one uploader share the room), and which of the server's answers mean its journal is
//! wrong and the upload starts over.

/// Bytes of parts in memory at once, all files of one uploader together: three parts of the
/// default 8 MiB in flight, within the box's 45 MB while it uploads (issue 36).
pub const PARTS_BUDGET: u64 = 24 << 20;

/// How many parts of `part_size` bytes the budget holds (at least one).
pub fn parts_in_budget(part_size: u64) -> usize {
    (PARTS_BUDGET / part_size.max(1)).clamp(1, 16) as usize
}

/// The server contradicted a multipart journal; its upload is aborted and starts over.
#[derive(Debug)]
pub(super) struct StartedOver(pub(super) String);

impl std::fmt::Display for StartedOver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for StartedOver {}

/// Whether an S3 error is the server's answer about the request itself (the upload or a part
/// it does not know, a part it will not take) rather than a network or server failure worth
/// retrying as it is.
pub(super) fn server_refused(e: &object_store::Error) -> bool {
    if matches!(e, object_store::Error::NotFound { .. }) {
        return true;
    }
    let text = format!("{e:#}");
    [
        "InvalidPart",
        "InvalidPartOrder",
        "NoSuchUpload",
        "EntityTooSmall",
        "400 Bad Request",
        "404 Not Found",
    ]
    .iter()
    .any(|c| text.contains(c))
}
