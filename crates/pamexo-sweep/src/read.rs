//! Reading a trace back: a CSV or Parquet table that pamexo (or an FMU run, or a measurement)
//! wrote, as named numeric columns for figures and comparisons. Empty cells and text read as
//! NaN; the time column `time_s` must be finite and never decrease. Every error names the
//! file, and the line and column where there is one.

use parquet::basic::{ConvertedType, LogicalType};
use parquet::column::reader::{ColumnReader, ColumnReaderImpl};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::schema::types::ColumnDescriptor;
use std::path::Path;

/// Cells a trace may hold at most (rows × columns): 50 million, 400 MB of numbers.
pub const MAX_CELLS: usize = 50_000_000;

/// A trace as read: column names and columns of equal length.
pub type Columns = (Vec<String>, Vec<Vec<f64>>);

/// An FMU run's output (FMPy's `write_csv`: `time` and the FMU's variables in SI units,
/// docs/fmu.md) renamed to pamexo's trace columns, in their units: `theta_<dof>` rad ->
/// `theta_<dof>_deg`, `omega_<dof>` rad/s -> `omega_<dof>_deg_per_s`, `torque_<dof>` N·m ->
/// `torque_<dof>_n_m`, `p_<muscle>` Pa abs -> `p_<muscle>_bar_abs`, `force_<muscle>` N ->
/// `force_<muscle>_n`, `valve_<muscle>` -> `valve_<muscle>_state`. A table with `time_s` is
/// pamexo's own and is left as it is.
fn from_fmu_names((mut names, mut columns): Columns) -> Columns {
    if names.iter().any(|n| n == "time_s") || !names.iter().any(|n| n == "time") {
        return (names, columns);
    }
    // (prefix, the unit's suffix, SI per unit)
    let rad_per_deg = std::f64::consts::PI / 180.0;
    let rules: [(&str, &str, f64); 6] = [
        ("theta_", "_deg", rad_per_deg),
        ("omega_", "_deg_per_s", rad_per_deg),
        ("torque_", "_n_m", 1.0),
        ("p_", "_bar_abs", 1e5),
        ("force_", "_n", 1.0),
        ("valve_", "_state", 1.0),
    ];
    for (name, column) in names.iter_mut().zip(columns.iter_mut()) {
        if name == "time" {
            *name = "time_s".into();
            continue;
        }
        if let Some((_, suffix, scale)) = rules.iter().find(|(p, _, _)| name.starts_with(p)) {
            *name = format!("{name}{suffix}");
            column.iter_mut().for_each(|v| *v /= scale);
        }
    }
    (names, columns)
}

/// Reads the trace at `path`: `.parquet` as Parquet, anything else as CSV; an FMU run's output
/// is renamed to pamexo's columns (FMU names in SI units to degrees and bar).
pub fn read_trace(path: &Path) -> Result<Columns, String> {
    let shown = path.display();
    let (names, columns) = from_fmu_names(if path.extension().is_some_and(|e| e == "parquet") {
        read_parquet(path)?
    } else {
        read_csv(path)?
    });
    let Some(t) = names
        .iter()
        .position(|n| n == "time_s")
        .map(|i| &columns[i])
    else {
        return Err(format!(
            "{shown}: no column `time_s` (expected a trace with a time column in s; it has {})",
            names.iter().take(6).cloned().collect::<Vec<_>>().join(", ")
        ));
    };
    if t.is_empty() {
        return Err(format!("{shown}: the trace has a header but no rows"));
    }
    for (i, w) in t.windows(2).enumerate() {
        if !w[1].is_finite() || w[1] < w[0] {
            return Err(format!(
                "{shown}: row {} (line {} of a CSV): time_s = {} after {}: expected finite times that never decrease",
                i + 2,
                i + 3,
                w[1],
                w[0]
            ));
        }
    }
    if !t[0].is_finite() {
        return Err(format!(
            "{shown}: row 1: time_s = {}: expected a finite time",
            t[0]
        ));
    }
    Ok((names, columns))
}

fn read_csv(path: &Path) -> Result<Columns, String> {
    let shown = path.display();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_path(path)
        .map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let names: Vec<String> = reader
        .headers()
        .map_err(|e| format!("{shown}: line 1 (the header): {e}"))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    if names.is_empty() || names.iter().all(String::is_empty) {
        return Err(format!(
            "{shown}: line 1: no header (expected column names such as time_s)"
        ));
    }
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    let mut record = csv::StringRecord::new();
    let mut line = 1;
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(format!("{shown}: {e}")),
        }
        line += 1;
        if record.len() != names.len() {
            return Err(format!(
                "{shown}: line {line}: {} fields, expected {} (the header's)",
                record.len(),
                names.len()
            ));
        }
        if (line - 1) * names.len() > MAX_CELLS {
            return Err(format!(
                "{shown}: more than {MAX_CELLS} cells by line {line}: expected a trace of at most that size (thin it first)"
            ));
        }
        for (c, cell) in columns.iter_mut().zip(record.iter()) {
            c.push(cell.trim().parse::<f64>().unwrap_or(f64::NAN));
        }
    }
    Ok((names, columns))
}

/// A Parquet file's top-level columns: each flat numeric column by value (see [`Numbers`]),
/// every other one (text, nested, dates and times) as NaN.
fn read_parquet(path: &Path) -> Result<Columns, String> {
    let shown = path.display();
    let file = std::fs::File::open(path).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let reader =
        SerializedFileReader::new(file).map_err(|e| format!("{shown}: not a Parquet file: {e}"))?;
    let meta = reader.metadata().file_metadata();
    let rows = meta.num_rows().max(0) as usize;
    let schema = meta.schema_descr();
    let fields = schema.root_schema().get_fields();
    let names: Vec<String> = fields.iter().map(|f| f.name().to_string()).collect();
    if rows.saturating_mul(names.len()) > MAX_CELLS {
        return Err(format!(
            "{shown}: {rows} rows × {} columns: expected at most {MAX_CELLS} cells (thin it first)",
            names.len()
        ));
    }
    // the leaf that stands for each top-level field: only a flat field has one of its own
    let mut leaf: Vec<Option<usize>> = vec![None; fields.len()];
    for (i, c) in schema.columns().iter().enumerate() {
        if c.path().parts().len() == 1 && c.max_rep_level() == 0 {
            leaf[schema.get_column_root_idx(i)] = Some(i);
        }
    }
    let mut columns: Vec<Vec<f64>> = vec![Vec::with_capacity(rows); names.len()];
    for g in 0..reader.num_row_groups() {
        let group = reader
            .get_row_group(g)
            .map_err(|e| format!("{shown}: cannot read row group {g}: {e}"))?;
        let group_rows = group.metadata().num_rows().max(0) as usize;
        for ((out, leaf), name) in columns.iter_mut().zip(&leaf).zip(&names) {
            let Some(i) = *leaf else {
                out.extend(std::iter::repeat_n(f64::NAN, group_rows));
                continue;
            };
            let descr = schema.column(i);
            let (numbers, max_def) = (Numbers::of(&descr), descr.max_def_level());
            let column = group
                .get_column_reader(i)
                .map_err(|e| format!("{shown}: column {name}: cannot read: {e}"))?;
            read_numbers(column, numbers, max_def, group_rows, out)
                .map_err(|e| format!("{shown}: column {name}: cannot read: {e}"))?;
        }
    }
    Ok((names, columns))
}

/// How a flat Parquet column's values read as numbers.
#[derive(Clone, Copy)]
enum Numbers {
    /// As they are: floats, booleans and plain or signed integers.
    Plain,
    /// Unsigned integers, whose bits the file keeps in a signed type.
    Unsigned,
    /// Decimals: the stored integer over 10^scale.
    Decimal(i32),
    /// Not numbers (text, dates, times, intervals): NaN.
    Not,
}

impl Numbers {
    fn of(c: &ColumnDescriptor) -> Numbers {
        match c.logical_type_ref() {
            Some(LogicalType::Integer(t)) if !t.is_signed => Numbers::Unsigned,
            Some(LogicalType::Integer(_)) => Numbers::Plain,
            Some(LogicalType::Decimal(d)) => Numbers::Decimal(d.scale),
            Some(_) => Numbers::Not,
            None => match c.converted_type() {
                ConvertedType::NONE
                | ConvertedType::INT_8
                | ConvertedType::INT_16
                | ConvertedType::INT_32
                | ConvertedType::INT_64 => Numbers::Plain,
                ConvertedType::UINT_8
                | ConvertedType::UINT_16
                | ConvertedType::UINT_32
                | ConvertedType::UINT_64 => Numbers::Unsigned,
                ConvertedType::DECIMAL => Numbers::Decimal(c.type_scale()),
                _ => Numbers::Not,
            },
        }
    }
}

/// Appends `rows` values of one column chunk to `out` as numbers; a null (a definition level
/// below `max_def`) reads as NaN.
fn read_numbers(
    column: ColumnReader,
    numbers: Numbers,
    max_def: i16,
    rows: usize,
    out: &mut Vec<f64>,
) -> parquet::errors::Result<()> {
    use ColumnReader as C;
    use Numbers::{Decimal, Plain, Unsigned};
    match (column, numbers) {
        (C::BoolColumnReader(r), Plain) => {
            read_chunk(r, max_def, rows, out, |b| f64::from(u8::from(b)))
        }
        (C::Int32ColumnReader(r), Plain) => read_chunk(r, max_def, rows, out, f64::from),
        (C::Int32ColumnReader(r), Unsigned) => {
            read_chunk(r, max_def, rows, out, |v| v as u32 as f64)
        }
        (C::Int32ColumnReader(r), Decimal(s)) => {
            read_chunk(r, max_def, rows, out, |v| f64::from(v) / 10f64.powi(s))
        }
        (C::Int64ColumnReader(r), Plain) => read_chunk(r, max_def, rows, out, |v| v as f64),
        (C::Int64ColumnReader(r), Unsigned) => {
            read_chunk(r, max_def, rows, out, |v| v as u64 as f64)
        }
        (C::Int64ColumnReader(r), Decimal(s)) => {
            read_chunk(r, max_def, rows, out, |v| v as f64 / 10f64.powi(s))
        }
        (C::FloatColumnReader(r), Plain) => read_chunk(r, max_def, rows, out, f64::from),
        (C::DoubleColumnReader(r), Plain) => read_chunk(r, max_def, rows, out, |v| v),
        // text, INT96 timestamps, fixed-length bytes, and anything annotated as not a number
        _ => {
            out.extend(std::iter::repeat_n(f64::NAN, rows));
            Ok(())
        }
    }
}

/// Reads up to `rows` records of a flat column, in batches, through `convert`; a record whose
/// definition level is below `max_def` is a null (NaN).
fn read_chunk<T: parquet::data_type::DataType>(
    mut r: ColumnReaderImpl<T>,
    max_def: i16,
    rows: usize,
    out: &mut Vec<f64>,
    convert: impl Fn(T::T) -> f64,
) -> parquet::errors::Result<()>
where
    T::T: Copy,
{
    const BATCH: usize = 8192;
    let nullable = max_def > 0;
    let (mut values, mut defs) = (Vec::with_capacity(BATCH), Vec::with_capacity(BATCH));
    let mut left = rows;
    while left > 0 {
        values.clear();
        defs.clear();
        let (records, _, _) = r.read_records(
            left.min(BATCH),
            nullable.then_some(&mut defs),
            None,
            &mut values,
        )?;
        if records == 0 {
            break;
        }
        if nullable {
            let mut next = values.iter();
            out.extend(
                defs.iter()
                    .map(|&d| match (d == max_def).then(|| next.next()).flatten() {
                        Some(&v) => convert(v),
                        None => f64::NAN,
                    }),
            );
        } else {
            out.extend(values.iter().map(|&v| convert(v)));
        }
        left -= records;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, contents: impl AsRef<[u8]>) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, contents).unwrap();
        p
    }

    #[test]
    fn a_csv_trace_reads_with_text_and_empty_cells_as_nan() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "t.csv",
            "time_s,theta_fe_deg,reaction\n0,1.5,\n0.001,2,vent\n",
        );
        let (names, cols) = read_trace(&p).unwrap();
        assert_eq!(names, ["time_s", "theta_fe_deg", "reaction"]);
        assert_eq!(cols[1], [1.5, 2.0]);
        assert!(cols[2].iter().all(|v| v.is_nan()));
    }

    #[test]
    fn an_fmu_output_reads_as_a_pamexo_trace_in_degrees_and_bar() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "fmu.csv",
            "\"time\",\"theta_fe\",\"p_fe_ext\",\"valve_fe_ext\"\n0,0.1,600000,1\n0.01,-0.2,500000,-1\n",
        );
        let (names, cols) = read_trace(&p).unwrap();
        assert_eq!(
            names,
            [
                "time_s",
                "theta_fe_deg",
                "p_fe_ext_bar_abs",
                "valve_fe_ext_state"
            ]
        );
        assert!((cols[1][1] + 0.2f64.to_degrees()).abs() < 1e-12);
        assert_eq!(cols[2], [6.0, 5.0]);
        assert_eq!(cols[3], [1.0, -1.0]);
    }

    #[test]
    fn bad_traces_are_refused_with_the_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        for (text, expected) in [
            ("a,b\n1,2\n", "no column `time_s`"),
            ("time_s,x\n", "no rows"),
            ("time_s,x\n0,1\n1\n", "line 3: 1 fields, expected 2"),
            ("time_s,x\n0,1\n0.5,1\n0.2,1\n", "line 4"),
            ("time_s,x\n0,1\nNaN,1\n", "expected finite times"),
        ] {
            let p = write(dir.path(), "bad.csv", text);
            let e = read_trace(&p).unwrap_err();
            assert!(
                e.contains("bad.csv") && e.contains(expected),
                "{text:?}: {e}"
            );
        }
        let p = write(dir.path(), "x.parquet", "not parquet");
        assert!(read_trace(&p).unwrap_err().contains("not a Parquet file"));
    }

    #[test]
    fn a_parquet_trace_reads_back_what_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let columns = vec![
            pamexo_sim::Column {
                name: "time_s".into(),
                values: vec![0.0, 0.5, 1.0],
            },
            pamexo_sim::Column {
                name: "valve_fe_ext_state".into(),
                values: vec![1.0, 0.0, -1.0],
            },
        ];
        let mut bytes = Vec::new();
        crate::table::write_trace_parquet(&mut bytes, &columns).unwrap();
        let p = write(dir.path(), "t.parquet", bytes);
        let (names, cols) = read_trace(&p).unwrap();
        assert_eq!(names, ["time_s", "valve_fe_ext_state"]);
        assert_eq!(cols[1], [1.0, 0.0, -1.0]);
    }

    #[test]
    fn a_sweep_table_in_parquet_reads_back_with_its_unsigned_counts_and_text_as_nan() {
        let t = crate::table::Table {
            keys: vec!["plant.supply_bar".into()],
            metrics: vec!["max:theta_fe_deg".into()],
            rows: vec![
                crate::table::Row {
                    run: 0,
                    values: vec![5.5],
                    metrics: vec![f64::NAN],
                    status: "failed".into(),
                    rhs_evaluations: 7,
                },
                crate::table::Row {
                    run: u64::MAX - 2047, // above i64::MAX: read as unsigned, not negative
                    values: vec![6.0],
                    metrics: vec![-3.25],
                    status: "ok".into(),
                    rhs_evaluations: 1 << 40,
                },
            ],
        };
        let mut bytes = Vec::new();
        t.write_parquet(&mut bytes).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "t.parquet", bytes);
        let (names, cols) = read_parquet(&p).unwrap();
        assert_eq!(
            names,
            [
                "run",
                "plant.supply_bar",
                "max:theta_fe_deg",
                "status",
                "rhs_evaluations"
            ]
        );
        assert_eq!(cols[0], [0.0, (u64::MAX - 2047) as f64]);
        assert_eq!(cols[1], [5.5, 6.0]);
        assert!(cols[2][0].is_nan() && cols[2][1] == -3.25);
        assert!(cols[3].iter().all(|v| v.is_nan()));
        assert_eq!(cols[4], [7.0, (1u64 << 40) as f64]);
    }

    #[test]
    fn foreign_parquet_columns_read_as_numbers_nulls_and_nan() {
        use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int32Type};
        use parquet::file::writer::SerializedFileWriter;
        let schema = parquet::schema::parser::parse_message_type(
            "message m {
                REQUIRED DOUBLE time_s;
                OPTIONAL DOUBLE x;
                REQUIRED INT32 cents (DECIMAL(9, 2));
                REQUIRED INT32 count (INTEGER(32, false));
                REQUIRED BOOLEAN on;
                REQUIRED BYTE_ARRAY note (UTF8);
                REQUIRED INT32 day (DATE);
                OPTIONAL group pair { REQUIRED DOUBLE a; REQUIRED DOUBLE b; }
            }",
        )
        .unwrap();
        let mut bytes = Vec::new();
        let props = std::sync::Arc::new(Default::default());
        let mut w = SerializedFileWriter::new(&mut bytes, schema.into(), props).unwrap();
        let mut g = w.next_row_group().unwrap();
        let mut col = |f: &mut dyn FnMut(&mut parquet::file::writer::SerializedColumnWriter)| {
            let mut c = g.next_column().unwrap().unwrap();
            f(&mut c);
            c.close().unwrap();
        };
        col(&mut |c| {
            c.typed::<DoubleType>()
                .write_batch(&[0.0, 1.0, 2.0], None, None)
                .unwrap();
        });
        col(&mut |c| {
            let defs = [1, 0, 1];
            c.typed::<DoubleType>()
                .write_batch(&[4.5, 6.5], Some(&defs), None)
                .unwrap();
        });
        col(&mut |c| {
            c.typed::<Int32Type>()
                .write_batch(&[125, -5, 0], None, None)
                .unwrap();
        });
        col(&mut |c| {
            c.typed::<Int32Type>()
                .write_batch(&[-1, 2, 3], None, None)
                .unwrap();
        });
        col(&mut |c| {
            c.typed::<BoolType>()
                .write_batch(&[true, false, true], None, None)
                .unwrap();
        });
        col(&mut |c| {
            let v: Vec<ByteArray> = ["a", "b", "c"].map(ByteArray::from).to_vec();
            c.typed::<ByteArrayType>()
                .write_batch(&v, None, None)
                .unwrap();
        });
        col(&mut |c| {
            c.typed::<Int32Type>()
                .write_batch(&[19000, 19001, 19002], None, None)
                .unwrap();
        });
        for _ in 0..2 {
            col(&mut |c| {
                let defs = [1, 1, 0];
                c.typed::<DoubleType>()
                    .write_batch(&[1.0, 2.0], Some(&defs), None)
                    .unwrap();
            });
        }
        g.close().unwrap();
        w.close().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "foreign.parquet", bytes);
        let (names, cols) = read_trace(&p).unwrap();
        assert_eq!(
            names,
            ["time_s", "x", "cents", "count", "on", "note", "day", "pair"]
        );
        assert!(cols[1][0] == 4.5 && cols[1][1].is_nan() && cols[1][2] == 6.5);
        assert_eq!(cols[2], [1.25, -0.05, 0.0]);
        assert_eq!(cols[3], [f64::from(u32::MAX), 2.0, 3.0]);
        assert_eq!(cols[4], [1.0, 0.0, 1.0]);
        for c in [5, 6, 7] {
            assert!(cols[c].iter().all(|v| v.is_nan()), "{}", names[c]);
        }
    }
}
