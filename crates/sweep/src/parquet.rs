//! The sweep's results as one Parquet file, one row an episode, typed columns
//! ([`crate::table::columns`]): readable as is by pandas, polars and duckdb.
//!
//! Written from `episodes.jsonl` in two passes that read it line by line: the
//! first learns the columns ([`Layout`]: a parameter's type depends on all its
//! values), the second turns [`BATCH_RECORDS`] records at a time into columns
//! and hands them to the writer, which closes a row group every
//! [`ROW_GROUP_ROWS`] rows. So memory holds a few hundred parsed records and
//! one row group's encoded columns, whatever the episode count; a sweep of a
//! million episodes needs no more than one of a thousand.
//!
//! An id is one row, however often `episodes.jsonl` holds it (two writers of
//! a servo without the directory lock, a file pasted together by hand): the
//! first record of the id in file order wins, and later ones are skipped.
//! First-seen is what `servo report` and `servo sweep merge` keep too, and it
//! is deterministic: the file's order decides, not a clock.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, BooleanArray, Float64Array, Int64Array, StringArray, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::file::properties::WriterProperties;

use crate::ids::IdSet;
use crate::record::{records, Record};
use crate::table::{Column, Layout};
use crate::SweepError;

/// The Parquet file a sweep directory holds.
pub const PARQUET: &str = "episodes.parquet";

/// Rows of a row group (the last holds the rest): large enough for readers to
/// scan a column fast, small enough that the writer's buffers stay a few MB.
pub const ROW_GROUP_ROWS: usize = 4096;

/// Records parsed and turned into columns at a time. A record with its
/// summary takes about 14 KB parsed, so this bounds them to a few MB; the
/// row group gathers the encoded columns of several such batches.
pub const BATCH_RECORDS: usize = 256;

/// Writes the episodes of `jsonl` (a sweep of `episodes` episodes: an id at
/// or past it is an error naming the line) to `path`, replacing it through a
/// temporary file so that a reader never sees half a file. One row an id,
/// its first record in file order, rows in file order. Calls `each` on the
/// record of every row (the caller counts what it needs).
pub fn write(
    jsonl: &Path,
    episodes: u64,
    path: &Path,
    each: impl FnMut(&Record),
) -> Result<(), SweepError> {
    write_in_groups(jsonl, episodes, path, ROW_GROUP_ROWS, BATCH_RECORDS, each)
}

/// [`write`] with row groups of `group` rows, columns made `batch` records at a time.
fn write_in_groups(
    jsonl: &Path,
    episodes: u64,
    path: &Path,
    group: usize,
    batch: usize,
    mut each: impl FnMut(&Record),
) -> Result<(), SweepError> {
    let fail = |message: String| SweepError::Format {
        path: path.to_path_buf(),
        message,
    };
    let mut layout = Layout::default();
    let mut seen = IdSet::new();
    for record in records(jsonl, episodes)? {
        let record = record?;
        if seen.insert(record.episode.id) {
            layout.observe(&record);
        }
    }
    let fields: Vec<Field> = layout
        .columns(&[])
        .into_iter()
        .map(|(name, column)| {
            let (data_type, nullable, _) = array(column);
            Field::new(name, data_type, nullable)
        })
        .collect();
    let schema = Arc::new(Schema::new(fields));
    let temporary = path.with_extension("parquet.partial");
    let file = std::fs::File::create(&temporary).map_err(|source| SweepError::Io {
        path: temporary.clone(),
        source,
    })?;
    let properties = WriterProperties::builder()
        .set_max_row_group_row_count(Some(group))
        .build();
    let mut writer = ArrowWriter::try_new(file, schema.clone(), Some(properties))
        .map_err(|e| fail(e.to_string()))?;
    let mut flush = |records: &[Record]| {
        let arrays = layout
            .columns(records)
            .into_iter()
            .map(|(_, column)| array(column).2)
            .collect();
        let batch =
            RecordBatch::try_new(schema.clone(), arrays).map_err(|e| fail(e.to_string()))?;
        writer.write(&batch).map_err(|e| fail(e.to_string()))
    };
    let mut written = IdSet::new();
    let mut pending = Vec::with_capacity(batch);
    for record in records(jsonl, episodes)? {
        let record = record?;
        if !written.insert(record.episode.id) {
            continue;
        }
        each(&record);
        pending.push(record);
        if pending.len() == batch {
            flush(&pending)?;
            pending.clear();
        }
    }
    if !pending.is_empty() {
        flush(&pending)?;
    }
    writer.close().map_err(|e| fail(e.to_string()))?;
    std::fs::rename(&temporary, path).map_err(|source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A column as Arrow holds it: its type, whether it may hold nulls (ids may
/// not), and its values.
fn array(column: Column) -> (DataType, bool, ArrayRef) {
    match column {
        Column::U64(v) => (DataType::UInt64, false, Arc::new(UInt64Array::from(v))),
        Column::I64(v) => (DataType::Int64, true, Arc::new(Int64Array::from(v))),
        Column::F64(v) => (DataType::Float64, true, Arc::new(Float64Array::from(v))),
        Column::Bool(v) => (DataType::Boolean, true, Arc::new(BooleanArray::from(v))),
        Column::Str(v) => (DataType::Utf8, true, Arc::new(StringArray::from(v))),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::io::Write;

    use arrow::array::Array;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    use serde_json::{json, Value};

    use super::*;
    use crate::plan::Episode;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("servo-parquet-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Episode `id` with parameter `k` set to `value` (absent when null), converged or not.
    fn record(id: u64, value: Value, converged: bool) -> Record {
        let mut params = BTreeMap::new();
        params.insert("seed".to_owned(), json!(id * 7));
        if !value.is_null() {
            params.insert("k".to_owned(), value);
        }
        Record {
            episode: Episode {
                id,
                case: id / 2,
                controller: ["robust", "ibvs"][id as usize % 2].into(),
                params,
                overrides: vec![],
            },
            summary: Some(json!({
                "controller": "robust",
                "stop_reason": if converged { "converged" } else { "timeout" },
                "converged": converged,
                "sim_time_s": 1.5,
                "final_error_window": { "translation_m": 1e-4, "rotation_deg": 0.01 },
            })),
            error: None,
        }
    }

    fn jsonl(dir: &Path, records: &[Record]) -> std::path::PathBuf {
        let path = dir.join("episodes.jsonl");
        let mut file = std::fs::File::create(&path).unwrap();
        for r in records {
            writeln!(file, "{}", serde_json::to_string(r).unwrap()).unwrap();
        }
        path
    }

    /// A column: its name, type and values as JSON.
    type Read = Vec<(String, DataType, Vec<Value>)>;

    /// The file read back, and its row groups.
    fn read_back(path: &Path) -> (Read, usize) {
        let builder =
            ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(path).unwrap()).unwrap();
        let groups = builder.metadata().num_row_groups();
        let schema = builder.schema().clone();
        let batches: Vec<RecordBatch> = builder.build().unwrap().map(Result::unwrap).collect();
        let batch = arrow::compute::concat_batches(&schema, &batches).unwrap();
        let columns = schema
            .fields()
            .iter()
            .zip(batch.columns())
            .map(|(field, array)| (field.name().clone(), field.data_type().clone(), json(array)))
            .collect();
        (columns, groups)
    }

    fn json(array: &ArrayRef) -> Vec<Value> {
        let any = array.as_any();
        (0..array.len())
            .map(|row| {
                if array.is_null(row) {
                    Value::Null
                } else if let Some(a) = any.downcast_ref::<UInt64Array>() {
                    json!(a.value(row))
                } else if let Some(a) = any.downcast_ref::<Int64Array>() {
                    json!(a.value(row))
                } else if let Some(a) = any.downcast_ref::<Float64Array>() {
                    json!(a.value(row))
                } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
                    json!(a.value(row))
                } else {
                    json!(any.downcast_ref::<StringArray>().unwrap().value(row))
                }
            })
            .collect()
    }

    /// The old all-in-memory writer's columns: [`crate::table::columns`] of
    /// all the records at once, as [`read_back`] gives them.
    fn in_memory(records: &[Record]) -> Read {
        crate::table::columns(records)
            .into_iter()
            .map(|(name, column)| {
                let (data_type, _, values) = array(column);
                (name, data_type, json(&values))
            })
            .collect()
    }

    #[test]
    fn an_id_twice_in_the_jsonl_is_one_row_its_first_record() {
        let dir = temp("duplicates");
        let first = record(1, json!(0.5), true);
        let second = record(1, json!(0.9), false);
        let input = [
            record(0, json!(0.1), true),
            first.clone(),
            record(2, json!(0.3), false),
            second,
        ];
        let parquet = dir.join(PARQUET);
        let mut seen = Vec::new();
        write(&jsonl(&dir, &input), 3, &parquet, |r| {
            seen.push(r.episode.id)
        })
        .unwrap();
        assert_eq!(seen, [0, 1, 2]);
        let (columns, _) = read_back(&parquet);
        let column = |name: &str| &columns.iter().find(|c| c.0 == name).unwrap().2;
        assert_eq!(column("id"), &[json!(0), json!(1), json!(2)]);
        assert_eq!(column("k")[1], json!(0.5), "the first record of id 1 wins");
        assert_eq!(column("converged")[1], json!(true));
        let once = [input[0].clone(), first, input[2].clone()];
        assert_eq!(columns, in_memory(&once));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn row_groups_hold_the_columns_that_all_the_rows_make() {
        let dir = temp("groups");
        // `k` is an integer in the first group, absent in the second and a
        // number in the last: the column is float64 throughout, so a value
        // that only a later group holds types the earlier groups' rows.
        let input: Vec<Record> = (0..7)
            .map(|id| {
                let k = match id {
                    0..=2 => json!(id),
                    3 | 4 => Value::Null,
                    _ => json!(id as f64 + 0.25),
                };
                record(id, k, id % 3 == 0)
            })
            .collect();
        let parquet = dir.join(PARQUET);
        // Columns made two records at a time, row groups of three rows.
        write_in_groups(&jsonl(&dir, &input), 7, &parquet, 3, 2, |_| {}).unwrap();
        let (columns, groups) = read_back(&parquet);
        assert_eq!(groups, 3);
        let k = columns.iter().find(|c| c.0 == "k").unwrap();
        assert_eq!(k.1, DataType::Float64);
        assert_eq!((&k.2[1], &k.2[3]), (&json!(1.0), &Value::Null));
        assert_eq!(columns, in_memory(&input));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
