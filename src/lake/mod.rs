//! The fleet lake: derived Parquet tables of every recording, hive-partitioned by vehicle
//! and day so that DuckDB, Spark, Athena and Trino read the whole fleet as one table
//! (`index`), and the fleet commands that read them back (`fleet summary`, `cycle build`
//! over a lake). The MCAP files stay the source of truth; the lake can be rebuilt from them.

pub mod columns;
pub mod compact;
pub mod compacted;
pub mod index;
pub mod indexing;
pub mod parquet_file;
pub mod part_check;
pub mod ranged;
pub mod read;
pub mod store;
pub mod summary;
pub mod tables;
pub mod trips;
