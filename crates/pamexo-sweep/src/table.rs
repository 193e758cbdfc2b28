//! Tables and their files: a sweep's results and a run's trace, as CSV (numbers written by
//! `ryu`, the shortest text that reads back to the same float) or Parquet (one row group of
//! flat, required columns, Snappy-compressed), written through the `parquet` crate's column
//! writers: no Arrow arrays are built on the way.

use pamexo_sim::Column;
use parquet::basic::{Compression, LogicalType, Repetition, Type as Physical};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use std::borrow::Cow;
use std::io::Write;
use std::sync::Arc;

/// One finished point of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Index of the point in the design.
    pub run: u64,
    /// The swept keys' values.
    pub values: Vec<f64>,
    /// The metrics (NaN where the run failed or a value does not exist).
    pub metrics: Vec<f64>,
    /// `ok`, or why the run failed.
    pub status: String,
    /// Right-hand-side evaluations of the run's integration.
    pub rhs_evaluations: u64,
}

/// A sweep's results: one row per finished point, in point order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// The swept keys (one column each).
    pub keys: Vec<String>,
    /// The metric names (one column each).
    pub metrics: Vec<String>,
    /// The rows.
    pub rows: Vec<Row>,
}

/// Output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Comma-separated text with a header.
    Csv,
    /// Apache Parquet.
    Parquet,
}

impl Format {
    /// The format a file name asks for (`.parquet` or `.csv`).
    pub fn from_path(path: &std::path::Path) -> Result<Format, String> {
        match path.extension().and_then(|e| e.to_str()) {
            Some("parquet") => Ok(Format::Parquet),
            Some("csv") => Ok(Format::Csv),
            _ => Err(format!(
                "{}: the output's extension must be .parquet or .csv",
                path.display()
            )),
        }
    }
}

/// Appends the shortest round-trip text of `v` (`NaN` for NaN).
pub fn push_number(line: &mut String, buffer: &mut ryu::Buffer, v: f64) {
    if v.is_finite() {
        line.push_str(buffer.format_finite(v));
    } else {
        line.push_str(if v.is_nan() {
            "NaN"
        } else if v > 0.0 {
            "inf"
        } else {
            "-inf"
        });
    }
}

impl Table {
    /// The column names, in file order: run, the keys, the metrics, status, rhs_evaluations.
    pub fn header(&self) -> Vec<String> {
        std::iter::once("run".to_string())
            .chain(self.keys.iter().cloned())
            .chain(self.metrics.iter().cloned())
            .chain(["status".to_string(), "rhs_evaluations".to_string()])
            .collect()
    }

    /// The numeric columns after `run`, in file order: each swept key, then each metric, with
    /// its name and one value per row.
    pub fn numeric_columns(&self) -> Vec<(&str, Vec<f64>)> {
        let keys = self.keys.iter().enumerate().map(|(j, name)| {
            (
                name.as_str(),
                self.rows.iter().map(|r| r.values[j]).collect(),
            )
        });
        let metrics = self.metrics.iter().enumerate().map(|(j, name)| {
            (
                name.as_str(),
                self.rows.iter().map(|r| r.metrics[j]).collect(),
            )
        });
        keys.chain(metrics).collect()
    }

    /// Writes the table in `format`.
    pub fn write(&self, format: Format, w: &mut dyn Write) -> std::io::Result<()> {
        match format {
            Format::Csv => self.write_csv(w),
            Format::Parquet => self.write_parquet(w),
        }
    }

    /// CSV with a header; the status is quoted when it needs to be.
    pub fn write_csv(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(self.header())?;
        let mut buffer = ryu::Buffer::new();
        let mut cell = String::new();
        for r in &self.rows {
            let mut record: Vec<String> = vec![r.run.to_string()];
            for v in r.values.iter().chain(&r.metrics) {
                cell.clear();
                push_number(&mut cell, &mut buffer, *v);
                record.push(cell.clone());
            }
            record.push(r.status.clone());
            record.push(r.rhs_evaluations.to_string());
            out.write_record(&record)?;
        }
        out.flush()
    }

    /// Parquet: `run` and `rhs_evaluations` as unsigned 64-bit integers, numbers as doubles,
    /// `status` as UTF-8 text.
    pub fn write_parquet(&self, w: &mut dyn Write) -> std::io::Result<()> {
        // unsigned integers are stored as INT64 with the unsigned annotation (the Parquet
        // format's rule): the bits are the same
        let count = |name, values: &dyn Fn(&Row) -> u64| {
            ParquetColumn::Unsigned(name, self.rows.iter().map(|r| values(r) as i64).collect())
        };
        let mut columns = vec![count("run", &|r| r.run)];
        for (name, values) in self.numeric_columns() {
            columns.push(ParquetColumn::Double(name, Cow::Owned(values)));
        }
        columns.push(ParquetColumn::Text(
            "status",
            self.rows
                .iter()
                .map(|r| ByteArray::from(r.status.as_str()))
                .collect(),
        ));
        columns.push(count("rhs_evaluations", &|r| r.rhs_evaluations));
        write_columns(&columns, w)
    }
}

/// One required column of a Parquet file, with its name.
enum ParquetColumn<'a> {
    /// Doubles (a trace's columns are borrowed, not copied).
    Double(&'a str, Cow<'a, [f64]>),
    /// Unsigned 64-bit integers, their bits as INT64.
    Unsigned(&'a str, Vec<i64>),
    /// UTF-8 text.
    Text(&'a str, Vec<ByteArray>),
}

impl ParquetColumn<'_> {
    /// The column's schema: a required leaf of the message.
    fn schema(&self) -> parquet::errors::Result<Type> {
        let (name, physical, logical) = match self {
            ParquetColumn::Double(n, _) => (n, Physical::DOUBLE, None),
            ParquetColumn::Unsigned(n, _) => {
                (n, Physical::INT64, Some(LogicalType::integer(64, false)))
            }
            ParquetColumn::Text(n, _) => (n, Physical::BYTE_ARRAY, Some(LogicalType::String)),
        };
        Type::primitive_type_builder(name, physical)
            .with_repetition(Repetition::REQUIRED)
            .with_logical_type(logical)
            .build()
    }
}

/// Writes `columns` (of equal length) as one Snappy-compressed row group.
fn write_columns(columns: &[ParquetColumn], w: &mut dyn Write) -> std::io::Result<()> {
    let io = |e: parquet::errors::ParquetError| std::io::Error::other(e.to_string());
    let fields = columns
        .iter()
        .map(|c| c.schema().map(Arc::new))
        .collect::<Result<Vec<_>, _>>()
        .map_err(io)?;
    let schema = Type::group_type_builder("schema")
        .with_fields(fields)
        .build()
        .map_err(io)?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    // the file writer needs a Send sink: write into memory, then out
    let mut buffer = Vec::new();
    let mut file =
        SerializedFileWriter::new(&mut buffer, Arc::new(schema), Arc::new(props)).map_err(io)?;
    let mut group = file.next_row_group().map_err(io)?;
    for c in columns {
        let mut writer = group
            .next_column()
            .map_err(io)?
            .ok_or_else(|| std::io::Error::other("the Parquet schema has fewer columns"))?;
        match c {
            ParquetColumn::Double(_, v) => writer.typed::<DoubleType>().write_batch(v, None, None),
            ParquetColumn::Unsigned(_, v) => writer.typed::<Int64Type>().write_batch(v, None, None),
            ParquetColumn::Text(_, v) => writer.typed::<ByteArrayType>().write_batch(v, None, None),
        }
        .map_err(io)?;
        writer.close().map_err(io)?;
    }
    group.close().map_err(io)?;
    file.close().map_err(io)?;
    w.write_all(&buffer)
}

/// Writes trace columns as CSV: the header, then one line per output time; valve states as
/// integers, every other number in its shortest round-trip form.
pub fn write_trace_csv(w: &mut dyn Write, columns: &[Column]) -> std::io::Result<()> {
    let header: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
    writeln!(w, "{}", header.join(","))?;
    let rows = columns.first().map_or(0, |c| c.values.len());
    let valve: Vec<bool> = columns
        .iter()
        .map(|c| c.name.starts_with("valve_"))
        .collect();
    let mut buffer = ryu::Buffer::new();
    let mut line = String::with_capacity(columns.len() * 20);
    for r in 0..rows {
        line.clear();
        for (j, c) in columns.iter().enumerate() {
            if j > 0 {
                line.push(',');
            }
            let v = c.values[r];
            if valve[j] {
                match v as i64 {
                    -1 => line.push_str("-1"),
                    0 => line.push('0'),
                    1 => line.push('1'),
                    other => line.push_str(&other.to_string()),
                }
            } else {
                push_number(&mut line, &mut buffer, v);
            }
        }
        line.push('\n');
        w.write_all(line.as_bytes())?;
    }
    Ok(())
}

/// Writes trace columns as Parquet (every column a double).
pub fn write_trace_parquet(w: &mut dyn Write, columns: &[Column]) -> std::io::Result<()> {
    let columns: Vec<ParquetColumn> = columns
        .iter()
        .map(|c| ParquetColumn::Double(&c.name, Cow::Borrowed(&c.values)))
        .collect();
    write_columns(&columns, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortest_round_trip_numbers() {
        let mut b = ryu::Buffer::new();
        for v in [0.1, 1.0 / 3.0, -2.5e-300, 6.0, 1e21] {
            let mut s = String::new();
            push_number(&mut s, &mut b, v);
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
        let mut s = String::new();
        push_number(&mut s, &mut b, f64::NAN);
        assert_eq!(s, "NaN");
    }

    #[test]
    fn a_table_round_trips_through_csv() {
        let t = Table {
            keys: vec!["a.b".into()],
            metrics: vec!["max:x".into()],
            rows: vec![Row {
                run: 3,
                values: vec![0.5],
                metrics: vec![f64::NAN],
                status: "failed, at t = 1".into(),
                rhs_evaluations: 7,
            }],
        };
        let mut out = Vec::new();
        t.write_csv(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(
            text,
            "run,a.b,max:x,status,rhs_evaluations\n3,0.5,NaN,\"failed, at t = 1\",7\n"
        );
        let mut pq = Vec::new();
        t.write_parquet(&mut pq).unwrap();
        assert_eq!(&pq[..4], b"PAR1");
    }
}
