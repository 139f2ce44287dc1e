//! Arrow columns in and out: a record batch built column by column from plain values, and
//! typed columns read back by name (a missing column reads as all-null, so a reader of
//! schema version N reads files of version N−1).

use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int32Array, Int64Array, RecordBatch, StringArray,
    TimestampMicrosecondArray,
};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use std::sync::Arc;

/// A record batch under construction.
#[derive(Default)]
pub struct Columns {
    fields: Vec<Field>,
    arrays: Vec<ArrayRef>,
}

impl Columns {
    fn push(&mut self, name: &str, nullable: bool, a: ArrayRef) {
        self.fields
            .push(Field::new(name, a.data_type().clone(), nullable));
        self.arrays.push(a);
    }
    pub fn f64(&mut self, name: &str, v: impl IntoIterator<Item = Option<f64>>) -> &mut Self {
        // NaN and infinities are not numbers a query should average: stored as null.
        let a: Float64Array = v.into_iter().map(|x| x.filter(|x| x.is_finite())).collect();
        self.push(name, true, Arc::new(a));
        self
    }
    pub fn i64(&mut self, name: &str, v: impl IntoIterator<Item = Option<i64>>) -> &mut Self {
        let a: Int64Array = v.into_iter().collect();
        self.push(name, true, Arc::new(a));
        self
    }
    pub fn i32(&mut self, name: &str, v: impl IntoIterator<Item = i32>) -> &mut Self {
        let a: Int32Array = v.into_iter().map(Some).collect();
        self.push(name, false, Arc::new(a));
        self
    }
    pub fn str(&mut self, name: &str, v: impl IntoIterator<Item = Option<String>>) -> &mut Self {
        let a: StringArray = v.into_iter().collect();
        self.push(name, true, Arc::new(a));
        self
    }
    pub fn bool(&mut self, name: &str, v: impl IntoIterator<Item = Option<bool>>) -> &mut Self {
        let a: BooleanArray = v.into_iter().collect();
        self.push(name, true, Arc::new(a));
        self
    }
    /// UTC instants given in ns since the Unix epoch, stored in µs: Spark and Athena read
    /// no nanosecond timestamps (Spark 4: `PARQUET_TYPE_ILLEGAL … TIMESTAMP(NANOS,true)`).
    pub fn utc(&mut self, name: &str, v: impl IntoIterator<Item = Option<i64>>) -> &mut Self {
        let us: Vec<Option<i64>> = v
            .into_iter()
            .map(|x| x.map(|ns| ns.div_euclid(1000)))
            .collect();
        let a = TimestampMicrosecondArray::from(us).with_timezone("UTC");
        self.push(name, true, Arc::new(a));
        self
    }
    pub fn batch(self) -> anyhow::Result<RecordBatch> {
        let schema = Arc::new(Schema::new(self.fields));
        Ok(RecordBatch::try_new(schema, self.arrays)?)
    }
}

/// Typed views of a batch's columns by name.
pub struct Read<'a>(pub &'a RecordBatch);

impl Read<'_> {
    fn col(&self, name: &str) -> Option<&ArrayRef> {
        self.0.column_by_name(name)
    }
    pub fn len(&self) -> usize {
        self.0.num_rows()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn f64(&self, name: &str) -> Vec<Option<f64>> {
        let n = self.len();
        let Some(c) = self.col(name) else {
            return vec![None; n];
        };
        if let Some(a) = c.as_any().downcast_ref::<Float64Array>() {
            return (0..n).map(|i| a.is_valid(i).then(|| a.value(i))).collect();
        }
        self.i64(name)
            .into_iter()
            .map(|v| v.map(|v| v as f64))
            .collect()
    }
    pub fn i64(&self, name: &str) -> Vec<Option<i64>> {
        let n = self.len();
        let Some(c) = self.col(name) else {
            return vec![None; n];
        };
        let any = c.as_any();
        if let Some(a) = any.downcast_ref::<Int64Array>() {
            return (0..n).map(|i| a.is_valid(i).then(|| a.value(i))).collect();
        }
        if let Some(a) = any.downcast_ref::<Int32Array>() {
            return (0..n)
                .map(|i| a.is_valid(i).then(|| a.value(i) as i64))
                .collect();
        }
        vec![None; n]
    }
    /// A UTC timestamp column in ns since the Unix epoch.
    pub fn utc_ns(&self, name: &str) -> Vec<Option<i64>> {
        let n = self.len();
        match self
            .col(name)
            .and_then(|c| c.as_any().downcast_ref::<TimestampMicrosecondArray>())
        {
            Some(a) => (0..n)
                .map(|i| a.is_valid(i).then(|| a.value(i) * 1000))
                .collect(),
            None => vec![None; n],
        }
    }
    pub fn str(&self, name: &str) -> Vec<Option<String>> {
        let n = self.len();
        match self
            .col(name)
            .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        {
            Some(a) => (0..n)
                .map(|i| a.is_valid(i).then(|| a.value(i).to_string()))
                .collect(),
            None => vec![None; n],
        }
    }
    pub fn bool(&self, name: &str) -> Vec<Option<bool>> {
        let n = self.len();
        match self
            .col(name)
            .and_then(|c| c.as_any().downcast_ref::<BooleanArray>())
        {
            Some(a) => (0..n).map(|i| a.is_valid(i).then(|| a.value(i))).collect(),
            None => vec![None; n],
        }
    }
}

/// The Arrow type of a UTC timestamp column (for schema checks in tests).
pub fn utc_type() -> DataType {
    DataType::Timestamp(TimeUnit::Microsecond, Some("UTC".into()))
}
