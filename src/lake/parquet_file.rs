//! One table part as a Parquet file: written whole into memory (a recording's tables are
//! small: a day at 1 Hz is 86 400 rows) with zstd, read back from bytes.

use arrow_array::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

/// The Parquet bytes of `batch` (zstd level 3, one row group).
pub fn encode(batch: &RecordBatch) -> anyhow::Result<Vec<u8>> {
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3)?))
        .set_created_by(format!("roadlog {}", crate::VERSION))
        .build();
    // The writer over a `Vec<u8>`, as `lake::compact`'s: one instance of the Parquet writer
    // in the binary (each writer type is a copy of its code).
    let mut w = ArrowWriter::try_new(Vec::new(), batch.schema(), Some(props))?;
    w.write(batch)?;
    w.finish()?;
    Ok(std::mem::take(w.inner_mut()))
}

/// Rows per batch read back.
pub const BATCH_ROWS: usize = 64 * 1024;

/// A Parquet file's rows, a batch of at most [`BATCH_ROWS`] at a time.
pub fn batches(
    bytes: bytes::Bytes,
) -> anyhow::Result<parquet::arrow::arrow_reader::ParquetRecordBatchReader> {
    Ok(ParquetRecordBatchReaderBuilder::try_new(bytes)?
        .with_batch_size(BATCH_ROWS)
        .build()?)
}

/// Every row of a Parquet file's bytes, as batches.
pub fn decode(bytes: bytes::Bytes) -> anyhow::Result<Vec<RecordBatch>> {
    Ok(batches(bytes)?.collect::<Result<Vec<_>, _>>()?)
}
