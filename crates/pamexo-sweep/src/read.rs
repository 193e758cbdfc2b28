//! Reading a trace back: a CSV or Parquet table that pamexo (or an FMU run, or a measurement)
//! wrote, as named numeric columns for figures and comparisons. Empty cells and text read as
//! NaN; the time column `time_s` must be finite and never decrease. Every error names the
//! file, and the line and column where there is one.

use arrow_array::{Array, ArrayRef};
use arrow_schema::DataType;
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

fn read_parquet(path: &Path) -> Result<Columns, String> {
    let shown = path.display();
    let file = std::fs::File::open(path).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| format!("{shown}: not a Parquet file: {e}"))?;
    let rows = builder.metadata().file_metadata().num_rows().max(0) as usize;
    let names: Vec<String> = builder
        .schema()
        .fields()
        .iter()
        .map(|f| f.name().clone())
        .collect();
    if rows.saturating_mul(names.len()) > MAX_CELLS {
        return Err(format!(
            "{shown}: {rows} rows × {} columns: expected at most {MAX_CELLS} cells (thin it first)",
            names.len()
        ));
    }
    let mut columns: Vec<Vec<f64>> = vec![Vec::with_capacity(rows); names.len()];
    let reader = builder
        .build()
        .map_err(|e| format!("{shown}: cannot read: {e}"))?;
    for batch in reader {
        let batch = batch.map_err(|e| format!("{shown}: cannot read: {e}"))?;
        for (c, array) in columns.iter_mut().zip(batch.columns()) {
            push_numbers(c, array);
        }
    }
    Ok((names, columns))
}

/// Appends an Arrow column as numbers: floats, integers and booleans by value, anything else
/// (text) as NaN; nulls as NaN.
fn push_numbers(out: &mut Vec<f64>, a: &ArrayRef) {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{
        Float32Type, Float64Type, Int16Type, Int32Type, Int64Type, Int8Type, UInt16Type,
        UInt32Type, UInt64Type, UInt8Type,
    };
    macro_rules! prim {
        ($t:ty) => {{
            let p = a.as_primitive::<$t>();
            out.extend((0..p.len()).map(|i| {
                if p.is_null(i) {
                    f64::NAN
                } else {
                    p.value(i) as f64
                }
            }));
        }};
    }
    match a.data_type() {
        DataType::Float64 => prim!(Float64Type),
        DataType::Float32 => prim!(Float32Type),
        DataType::Int8 => prim!(Int8Type),
        DataType::Int16 => prim!(Int16Type),
        DataType::Int32 => prim!(Int32Type),
        DataType::Int64 => prim!(Int64Type),
        DataType::UInt8 => prim!(UInt8Type),
        DataType::UInt16 => prim!(UInt16Type),
        DataType::UInt32 => prim!(UInt32Type),
        DataType::UInt64 => prim!(UInt64Type),
        DataType::Boolean => {
            let b = a.as_boolean();
            out.extend((0..b.len()).map(|i| {
                if b.is_null(i) {
                    f64::NAN
                } else {
                    f64::from(u8::from(b.value(i)))
                }
            }));
        }
        _ => out.extend(std::iter::repeat_n(f64::NAN, a.len())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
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
        let p = dir.path().join("t.parquet");
        std::fs::write(&p, bytes).unwrap();
        let (names, cols) = read_trace(&p).unwrap();
        assert_eq!(names, ["time_s", "valve_fe_ext_state"]);
        assert_eq!(cols[1], [1.0, 0.0, -1.0]);
    }
}
