//! Force maps: measured (pressure, contraction, force) points read from CSV.
//!
//! The header names each column with its unit: a pressure column (`pressure_kpa`,
//! `pressure_bar`, `pressure_pa`: gauge; add `_abs` for absolute), a contraction column
//! (`contraction` as a fraction, `contraction_percent`, or `length_m` / `length_mm`, which need the
//! nominal length) and `force_n`. Lines starting with `#` are comments; `# key = value` comments
//! carry metadata: `nominal_length_m` and `atmosphere_kpa` (default 101.325, used to turn absolute
//! pressures into gauge).

use std::collections::BTreeSet;
use thiserror::Error;

/// Name of the built-in measured map (Festo DMSP-10-250, Martens and Boblan 2017).
pub const BUILTIN_NAME: &str = "dmsp-10-250";

/// The built-in measured map's CSV text.
pub const BUILTIN_CSV: &str = include_str!("../../../data/dmsp-10-250-force-map.csv");

/// Largest contraction a point may have: McKibben muscles reach 25 to 35 % (Tondu 2012); more
/// is a unit mistake (a length column in the wrong unit).
pub const MAX_CONTRACTION: f64 = 0.4;

/// The largest gauge pressure a force map may hold, Pa (100 bar: ten times a PAM's rating).
pub const MAX_GAUGE_PA: f64 = 100e5;

/// The largest force a force map may hold, N (100 kN: far beyond the largest PAMs' 6 kN).
pub const MAX_FORCE_N: f64 = 1e5;

/// Default atmosphere for absolute-pressure data, kPa (standard atmosphere).
pub const DEFAULT_ATMOSPHERE_KPA: f64 = 101.325;

/// A data file that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DataError {
    /// The file could not be read.
    #[error("{file}: cannot read: {message}")]
    Read {
        /// File name.
        file: String,
        /// Reason.
        message: String,
    },
    /// A problem at a line (and column).
    #[error("{file}:{line}: {column}: {message}")]
    At {
        /// File name.
        file: String,
        /// 1-based line.
        line: usize,
        /// Column name (or `header`, `metadata`).
        column: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A problem of the whole data set.
    #[error("{file}: {message}")]
    Set {
        /// File name.
        file: String,
        /// What is wrong.
        message: String,
    },
}

/// One measured point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Gauge pressure, Pa.
    pub pressure: f64,
    /// Contraction, fraction.
    pub contraction: f64,
    /// Measured force, N.
    pub force: f64,
    /// Line of the file it came from (1-based).
    pub line: usize,
}

/// A measured force map.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceMap {
    /// The points in file order.
    pub points: Vec<Point>,
    /// Nominal (rest) length L0, m, when known.
    pub nominal_length: Option<f64>,
    /// Where it came from.
    pub source: String,
    /// What the reader ignored (unknown columns), for the user.
    pub notices: Vec<String>,
}

#[derive(Clone, Copy)]
enum PressureCol {
    Pa(f64, bool),
}

#[derive(Clone, Copy)]
enum ContractionCol {
    Fraction(f64),
    Length(f64),
}

impl ForceMap {
    /// Reads a CSV file. `nominal_length` (m) overrides the file's metadata.
    pub fn read(path: &std::path::Path, nominal_length: Option<f64>) -> Result<Self, DataError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| DataError::Read {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &file, nominal_length)
    }

    /// Parses CSV text; `file` names it in errors. Read with the `csv` crate: a UTF-8
    /// byte-order mark is skipped, the delimiter is `,` or `;` (whichever the header uses),
    /// cells may be quoted, and columns pamexo does not know are ignored with a notice
    /// ([`ForceMap::notices`]).
    pub fn parse(text: &str, file: &str, nominal_length: Option<f64>) -> Result<Self, DataError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let cx = Context { file };
        let meta = cx.metadata(text)?;
        let (names, rows) = cx.records(text, &meta)?;
        let cols = cx.columns(&names, meta.header_line)?;
        let length = nominal_length.or(meta.length);
        if let (ContractionCol::Length(_), None) = (cols.contraction.1, length) {
            return Err(DataError::At {
                file: file.to_string(),
                line: meta.header_line,
                column: names[cols.contraction.0].clone(),
                message: "lengths need the nominal length: add a `# nominal_length_m = ...` line or pass --nominal-length-m".into(),
            });
        }
        let points = rows
            .iter()
            .map(|(n, cells)| cx.point(*n, cells, &names, &cols, meta.atmosphere_kpa, length))
            .collect::<Result<Vec<_>, _>>()?;
        if points.is_empty() {
            return Err(DataError::Set {
                file: file.to_string(),
                message: "no data rows".into(),
            });
        }
        Ok(ForceMap {
            points,
            nominal_length: length,
            source: file.to_string(),
            notices: cols.notices,
        })
    }

    /// Distinct pressure levels (Pa gauge), sorted.
    pub fn pressure_levels(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.points.iter().map(|p| p.pressure).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    }

    /// Distinct contractions, sorted.
    pub fn contraction_levels(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.points.iter().map(|p| p.contraction).collect();
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        v
    }

    /// Number of points with zero measured force (slack muscle).
    pub fn zero_force_points(&self) -> usize {
        self.points.iter().filter(|p| p.force == 0.0).count()
    }
}

/// What the `# key = value` lines and the first other line of a force map say.
struct Metadata {
    /// `nominal_length_m`, m.
    length: Option<f64>,
    /// `atmosphere_kpa`, kPa.
    atmosphere_kpa: f64,
    /// The header's 1-based line.
    header_line: usize,
    /// The header's text.
    header: String,
}

/// The roles of a force map's columns: (index, unit) of the pressure and the contraction, the
/// force's index, and the notices about ignored columns.
struct Columns {
    pressure: (usize, PressureCol),
    contraction: (usize, ContractionCol),
    force: usize,
    notices: Vec<String>,
}

/// The file a force map is read from, for its errors.
struct Context<'a> {
    file: &'a str,
}

impl Context<'_> {
    fn at(&self, line: usize, column: &str, message: String) -> DataError {
        DataError::At {
            file: self.file.to_string(),
            line,
            column: column.to_string(),
            message,
        }
    }

    /// The metadata lines (`# nominal_length_m = ...`, `# atmosphere_kpa = ...`) and the
    /// header line.
    fn metadata(&self, text: &str) -> Result<Metadata, DataError> {
        let mut length = None;
        let mut atmosphere_kpa = DEFAULT_ATMOSPHERE_KPA;
        let mut header_line = None;
        for (i, raw) in text.lines().enumerate() {
            let n = i + 1;
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            let Some(comment) = line.strip_prefix('#') else {
                header_line.get_or_insert((n, line.to_string()));
                continue;
            };
            if let Some((k, v)) = comment.split_once('=') {
                let (k, v) = (k.trim(), v.trim());
                let parse = |v: &str| -> Result<f64, DataError> {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite() && *x > 0.0)
                        .ok_or_else(|| {
                            self.at(
                                n,
                                k,
                                format!("metadata value {v:?} is not a positive number"),
                            )
                        })
                };
                match k {
                    "nominal_length_m" => length = Some(parse(v)?),
                    "atmosphere_kpa" => atmosphere_kpa = parse(v)?,
                    _ => {}
                }
            }
        }
        let (header_line, header) = header_line.ok_or_else(|| DataError::Set {
            file: self.file.to_string(),
            message:
                "no header line: expected columns such as pressure_kpa,contraction_percent,force_n"
                    .into(),
        })?;
        Ok(Metadata {
            length,
            atmosphere_kpa,
            header_line,
            header,
        })
    }

    /// The header's names and the non-empty records with their 1-based lines.
    #[allow(clippy::type_complexity)]
    fn records(
        &self,
        text: &str,
        meta: &Metadata,
    ) -> Result<(Vec<String>, Vec<(usize, Vec<String>)>), DataError> {
        let first = &meta.header;
        let delimiter = if first.contains(';') && !first.contains(',') {
            b';'
        } else {
            b','
        };
        let mut reader = csv::ReaderBuilder::new()
            .delimiter(delimiter)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .flexible(true)
            .has_headers(true)
            .from_reader(text.as_bytes());
        // the 1-based line of a record from its byte offset (the csv crate's own line count
        // skips blank lines), by a binary search in the newlines' offsets: linear in the file
        let bytes = text.as_bytes();
        let newlines: Vec<usize> = (0..bytes.len()).filter(|&i| bytes[i] == b'\n').collect();
        let line_of = |byte: u64| {
            // a record's position may be the blank line before it: count to its first cell
            let mut b = (byte as usize).min(bytes.len());
            while b < bytes.len() && bytes[b].is_ascii_whitespace() {
                b += 1;
            }
            newlines.partition_point(|&p| p < b) + 1
        };
        let csv_error = |e: csv::Error| {
            let line = e.position().map_or(meta.header_line, |p| line_of(p.byte()));
            self.at(line, "row", format!("not valid CSV: {e}"))
        };
        let names: Vec<String> = reader
            .headers()
            .map_err(csv_error)?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows: Vec<(usize, Vec<String>)> = Vec::new();
        for record in reader.records() {
            let record = record.map_err(csv_error)?;
            let line = record.position().map_or(0, |p| line_of(p.byte()));
            if record.iter().all(str::is_empty) {
                continue;
            }
            rows.push((line, record.iter().map(str::to_string).collect()));
        }
        Ok((names, rows))
    }

    /// Which column is the pressure, the contraction and the force (header on line `hline`).
    fn columns(&self, names: &[String], hline: usize) -> Result<Columns, DataError> {
        let file = self.file;
        let mut notices = Vec::new();
        let mut seen = BTreeSet::new();
        let (mut pcol, mut ccol, mut fcol) = (None, None, None);
        for (j, name) in names.iter().enumerate() {
            if !seen.insert(name.clone()) {
                return Err(self.at(hline, name, "column appears twice".into()));
            }
            let p = match name.as_str() {
                "pressure_pa" => Some(PressureCol::Pa(1.0, false)),
                "pressure_kpa" => Some(PressureCol::Pa(1e3, false)),
                "pressure_bar" => Some(PressureCol::Pa(1e5, false)),
                "pressure_pa_abs" => Some(PressureCol::Pa(1.0, true)),
                "pressure_kpa_abs" => Some(PressureCol::Pa(1e3, true)),
                "pressure_bar_abs" => Some(PressureCol::Pa(1e5, true)),
                _ => None,
            };
            let c = match name.as_str() {
                "contraction" => Some(ContractionCol::Fraction(1.0)),
                "contraction_percent" => Some(ContractionCol::Fraction(0.01)),
                "length_m" => Some(ContractionCol::Length(1.0)),
                "length_mm" => Some(ContractionCol::Length(1e-3)),
                _ => None,
            };
            let twice = |what: &str| {
                self.at(
                    hline,
                    name,
                    format!("a second {what} column; give exactly one"),
                )
            };
            if let Some(p) = p {
                if pcol.is_some() {
                    return Err(twice("pressure"));
                }
                pcol = Some((j, p));
            } else if let Some(c) = c {
                if ccol.is_some() {
                    return Err(twice("contraction or length"));
                }
                ccol = Some((j, c));
            } else if name == "force_n" {
                fcol = Some(j);
            } else {
                notices.push(format!("{file}:{hline}: column {name:?} ignored (pamexo reads pressure_kpa, pressure_bar, pressure_pa (gauge; or with _abs), contraction, contraction_percent, length_m, length_mm, force_n)"));
            }
        }
        let missing = |what: &str| DataError::At {
            file: file.to_string(),
            line: hline,
            column: "header".into(),
            message: format!("missing {what} column"),
        };
        let pressure =
            pcol.ok_or_else(|| missing("a pressure (pressure_kpa, pressure_bar, pressure_pa)"))?;
        let contraction = ccol.ok_or_else(|| {
            missing("a contraction (contraction, contraction_percent, length_m, length_mm)")
        })?;
        let force = fcol.ok_or_else(|| missing("the force_n"))?;
        Ok(Columns {
            pressure,
            contraction,
            force,
            notices,
        })
    }

    /// The point of the record `cells` on line `n`: every cell a finite number, the pressure
    /// above vacuum, the contraction in [0, `MAX_CONTRACTION`], the force not negative.
    fn point(
        &self,
        n: usize,
        cells: &[String],
        names: &[String],
        cols: &Columns,
        atmosphere_kpa: f64,
        length: Option<f64>,
    ) -> Result<Point, DataError> {
        if cells.len() != names.len() {
            return Err(self.at(
                n,
                "row",
                format!(
                    "{} cells, expected {} (one per header column)",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        let num = |j: usize| -> Result<f64, DataError> {
            let v: f64 = cells[j]
                .parse()
                .map_err(|_| self.at(n, &names[j], format!("{:?} is not a number", cells[j])))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(self.at(n, &names[j], format!("{} is not finite", cells[j])))
            }
        };
        let ((pj, PressureCol::Pa(scale, abs)), (cj, ckind), fj) =
            (cols.pressure, cols.contraction, cols.force);
        let mut pressure = num(pj)? * scale;
        if abs {
            if pressure <= 0.0 {
                return Err(self.at(n, &names[pj], format!("{} is not above vacuum", cells[pj])));
            }
            pressure -= atmosphere_kpa * 1e3;
        }
        if pressure <= -atmosphere_kpa * 1e3 {
            return Err(self.at(
                n,
                &names[pj],
                format!(
                    "{} is at or below vacuum (gauge must exceed -{atmosphere_kpa} kPa)",
                    cells[pj]
                ),
            ));
        }
        let contraction = match ckind {
            ContractionCol::Fraction(s) => num(cj)? * s,
            ContractionCol::Length(s) => {
                let l = num(cj)? * s;
                let l0 = length.unwrap_or(1.0);
                (l0 - l) / l0
            }
        };
        if !(0.0..1.0).contains(&contraction) {
            return Err(self.at(
                n,
                &names[cj],
                format!(
                    "{} gives contraction {contraction:.4}, outside [0, 1) (0 = nominal length)",
                    cells[cj]
                ),
            ));
        }
        if contraction > MAX_CONTRACTION {
            return Err(self.at(n, &names[cj], format!("{} gives contraction {:.1} %, beyond what a McKibben muscle reaches (at most {:.0} %): is the unit of the column right?", cells[cj], contraction * 100.0, MAX_CONTRACTION * 100.0)));
        }
        if pressure > MAX_GAUGE_PA {
            return Err(self.at(
                n,
                &names[pj],
                format!(
                    "{} gives {:.4e} bar gauge, beyond any muscle's (at most {} bar): is the unit of the column right?",
                    cells[pj],
                    pressure / 1e5,
                    MAX_GAUGE_PA / 1e5
                ),
            ));
        }
        let force = num(fj)?;
        if force > MAX_FORCE_N {
            return Err(self.at(
                n,
                &names[fj],
                format!(
                    "{} N is beyond any muscle's force (at most {MAX_FORCE_N:e} N): is the unit of the column right?",
                    cells[fj]
                ),
            ));
        }
        if force < 0.0 {
            return Err(self.at(
                n,
                &names[fj],
                format!(
                    "{} is negative: a muscle only pulls (forces must be >= 0)",
                    cells[fj]
                ),
            ));
        }
        Ok(Point {
            pressure,
            contraction,
            force,
            line: n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_and_units_are_converted() {
        let m = ForceMap::parse(
            "# nominal_length_m = 0.25\npressure_bar,length_mm,force_n\n2,200,10\n",
            "x.csv",
            None,
        )
        .unwrap();
        let p = m.points[0];
        assert_eq!(p.pressure, 2e5);
        assert!((p.contraction - 0.2).abs() < 1e-12);
        assert_eq!(p.line, 3);
        let abs = ForceMap::parse(
            "pressure_kpa_abs,contraction_percent,force_n\n301.325,5,1\n",
            "x.csv",
            None,
        )
        .unwrap();
        assert!((abs.points[0].pressure - 2e5).abs() < 1e-6);
        assert!((abs.points[0].contraction - 0.05).abs() < 1e-12);
    }

    #[test]
    fn bad_cells_name_the_line_and_column() {
        let e = ForceMap::parse(
            "pressure_kpa,contraction,force_n\n1,0.1,2\n1,x,2\n",
            "d.csv",
            None,
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "d.csv:3: contraction: \"x\" is not a number");
        let e = ForceMap::parse(
            "pressure_kpa,contraction,force_n\n1,0.1,-2\n",
            "d.csv",
            None,
        )
        .unwrap_err();
        assert!(e
            .to_string()
            .starts_with("d.csv:2: force_n: -2 is negative"));
        let e = ForceMap::parse("pressure_kpa,contraction,force_n\n", "d.csv", None).unwrap_err();
        assert!(e.to_string().contains("no data rows"), "{e}");
        let e = ForceMap::parse("pressure_kpa,force_n\n1,2\n", "d.csv", None).unwrap_err();
        assert!(e.to_string().contains("missing a contraction"));
        let e =
            ForceMap::parse("pressure_kpa,length_m,force_n\n1,0.2,2\n", "d.csv", None).unwrap_err();
        assert!(e.to_string().contains("nominal length"));
        // metres in a millimetre column: contraction near 100 %, a unit mistake
        let e = ForceMap::parse(
            "# nominal_length_m = 0.25\npressure_bar,length_mm,force_n\n2,0.2,10\n",
            "d.csv",
            None,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("is the unit of the column right"),
            "{e}"
        );
        // numbers no muscle makes: the line, the column and the bound
        let e = ForceMap::parse(
            "pressure_kpa,contraction,force_n\n100,0.1,2\n100,0.1,1e308\n",
            "d.csv",
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("d.csv:3: force_n: 1e308 N is beyond"), "{e}");
        let e = ForceMap::parse(
            "pressure_kpa,contraction,force_n\n1e308,0.1,2\n",
            "d.csv",
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("d.csv:2: pressure_kpa: 1e308 gives"), "{e}");
    }

    #[test]
    fn spreadsheet_csv_reads_with_a_bom_semicolons_quotes_and_extra_columns() {
        let text = "\u{feff}# nominal_length_m = 0.25\n\"pressure_bar\";\"contraction_percent\";\"force_n\";\"temp_c\"\n2;5;10;21\n\n3;10;20;22\n";
        let m = ForceMap::parse(text, "excel.csv", None).unwrap();
        assert_eq!(m.points.len(), 2);
        assert_eq!(m.points[1].pressure, 3e5);
        assert!((m.points[1].contraction - 0.1).abs() < 1e-12);
        assert_eq!(m.points[1].line, 5);
        assert_eq!(m.notices.len(), 1);
        assert!(
            m.notices[0].contains("\"temp_c\" ignored"),
            "{:?}",
            m.notices
        );
    }
}
