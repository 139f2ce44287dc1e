//! Object-store errors as one line a user can act on (the uploader's and the lake's).

/// An object-store error as one line: `op`, then what went wrong once (the crate's error
/// repeats its cause at every level: "Error performing HEAD … 403 Forbidden: : Error
/// performing HEAD … 403 Forbidden: : Server returned … 403 Forbidden"); refused
/// credentials name what to check.
pub fn store_error(op: &str, e: &object_store::Error) -> anyhow::Error {
    use object_store::Error as E;
    let mut root: &dyn std::error::Error = e;
    while let Some(s) = root.source() {
        root = s;
    }
    let cause = root.to_string();
    let cause = cause.trim().trim_end_matches(':').trim();
    match e {
        E::PermissionDenied { .. } | E::Unauthenticated { .. } => anyhow::anyhow!(
            "{op}: the server refused these credentials ({cause}); check the key pair in [upload] credentials_file (or --credentials) and its rights on the bucket"
        ),
        E::NotFound { .. } => anyhow::anyhow!("{op}: not found ({cause})"),
        _ => anyhow::anyhow!("{op}: {cause}"),
    }
}

/// An object-store result with [`store_error`]'s message.
pub trait StoreResult<T> {
    fn during(self, op: impl FnOnce() -> String) -> anyhow::Result<T>;
}

impl<T> StoreResult<T> for Result<T, object_store::Error> {
    fn during(self, op: impl FnOnce() -> String) -> anyhow::Result<T> {
        self.map_err(|e| store_error(&op(), &e))
    }
}
