//! The comparison table (paper beside pamexo) and the report files: figures (SVG, PNG, CSV),
//! `report.md`, a self-contained `report.html` and `results.json`.

use crate::figures::figure_csv;
use crate::outcome::Outcome;
use crate::paper::PaperResults;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// The stated argument for a row the shipped calibration misses, by row id (shown with the
/// computed profiles of the row's residual, [`crate::evidence`]).
pub const ARGUMENTS: &[(&str, &str)] = &[
    ("mode1.ru.angle_end_discharge", "Argument: the four muscles are alike and the radial/ulnar pressures equal the flexion/extension ones (the paper's Fig. 18 statement). The blocked muscle is isothermal, so p V is constant and equal pressures mean equal volumes, hence equal length changes of alike muscles at every instant, whatever the dynamics: r_ru theta_ru = r_fe theta_fe, so theta_ru / theta_fe = r_fe / r_ru = 2.07 at t = t_a (r_fe = 0.06 m, r_ru = 0.029 m, both from the paper's own force/torque pairs), not only once the joint has come to rest. The paper's own ratio is 0.48 to 0.51, close to r_ru / r_fe = 0.47: its angles scale like r. That is a finding about the paper; the section on the radial/ulnar angles computes it, and what the paper's angles would ask of the radial/ulnar muscles' own geometry."),
    ("mode1.fe.max_force_difference", "Argument: the largest |F1 - F2| comes where the joint moves fastest (about 0.15 s into the re-charge at the long timings, not at the start of the discharge), and it is the joint's own damping: by Eq. (8) F1 - F2 = (J theta'' + B theta') / r, and there B omega / r of the moving joint is most of it, J theta'' / r the rest. So the one bearing damping of the flexion/extension joint sets it, and the same damping sets mode 2's 52 N once oscillating: the two trade along B (the section on the force difference computes the split at every timing, the profile along the force-law scale and the profile along the damping)."),
    ("mode1.fe.max_torque", "Argument: it is the force difference times r_fe = 0.06 m; it moves with the force-difference row and trades the same way (the bearing damping)."),
    ("mode1.ru.max_force_difference", "Argument: the radial/ulnar pair has the same muscles and pressures, so its force difference at the start of the discharge follows the flexion/extension one; the paper's 2.8 N against 3.62 N needs the two joints to differ, which only their damping and inertia allow."),
    ("mode1.ru.max_torque", "Argument: the force difference times r_ru = 0.029 m; it trades with the row above."),
    ("mode1.fe.eq11_vs_eq8_max_steady_state_error", "Argument: the wrist's k_j = 3 N m/rad shifts the settled angle by about k_j theta / (k_j + K_m), K_m the muscles' stiffness about the joint (proportional to s r²). The difference falls as 1/s while the mode-1 force difference grows with s: the two rows trade."),
    ("mode2.fe.angle_amplitude", "Argument: each frequency has its own two openings (gridded for the calibrated muscle), but its three rows pull them apart: wider openings swing the joint further and raise the peak pressure and the imbalance at each switch; at the higher frequencies the half period (100 ms, 33 ms) leaves no opening that meets the paper's amplitude together with its lower peak pressure."),
    ("mode2.fe.max_force_difference", "Argument: the largest imbalance once oscillating comes at each switch and grows with the openings and the muscle strength; the openings that meet the paper's amplitude and peak pressure at a frequency set it, and a different strength loses the mode-1 rows."),
    ("mode2.max_pressure", "Argument: the peak pressure of the charging muscle within a half period is set by the charging opening; the opening that meets it trades against the amplitude at the same frequency."),
    ("mode2.fe.min_force_difference_at_limits_0p5hz", "Argument: Eq. (8) has no spring: where the joint rests, F1 = F2 exactly. A force difference on the plateaus (both pressures at their limits) is B_v omega / r of a joint still drifting; the paper's 2.7 N needs a slow drift that the same damping makes too slow for the mode-1 angles."),
    ("control.max_error_eq8", "Argument: the paper's controller design (its Sect. 6) is not available; pamexo's PD with acceleration feedforward and a 10 ms pressure lag has an error set by the lag and by how much pressure the agonist needs per degree, i.e. by the muscle's strength and stiffness, which the other rows fix."),
    ("control.max_error_eq11", "Argument: the paper's controller design (its Sect. 6) is not available. With pamexo's controller (the known wrist terms in the feedforward) both plants track alike; the error is the pressure source's 10 ms lag (an ideal source tracks to below 0.001 degree), so the paper's 5-fold smaller error with the wrist is not a property of the plant."),
];

/// One compared value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Result id.
    pub id: String,
    /// Index into the row's inputs.
    pub index: usize,
    /// The input value (t_a in s, frequency in Hz), if any.
    pub input: Option<f64>,
    /// The input's name and unit (`t_a`, `s`), if any.
    #[serde(skip)]
    pub input_unit: Option<(&'static str, &'static str)>,
    /// The paper's value.
    pub paper: f64,
    /// pamexo's value.
    pub pamexo: f64,
    /// Unit.
    pub unit: String,
    /// pamexo - paper.
    pub difference: f64,
    /// The tolerance rule in words.
    pub tolerance: String,
    /// Within tolerance.
    pub pass: bool,
    /// The report's figures that draw this value (by the paper's figure label).
    #[serde(skip)]
    pub figures: Vec<String>,
}

/// The report's figures that draw a row, from the paper's figure label (`17-a`, `20`,
/// `22-23, Table 5`, `24-26 c`: one figure per input, `27`) and the row's input index.
pub fn figure_names(label: &str, index: usize) -> Vec<String> {
    let head = label.split(',').next().unwrap_or("").trim();
    let (numbers, part) = match head.split_once(' ') {
        Some((n, p)) => (n, p.trim().to_string()),
        None => match head.split_once('-') {
            Some((n, p)) if p.chars().all(|c| c.is_ascii_alphabetic()) => (n, p.to_string()),
            _ => (head, String::new()),
        },
    };
    let range: Vec<u32> = match numbers.split_once('-') {
        Some((a, b)) => match (a.parse::<u32>(), b.parse::<u32>()) {
            (Ok(a), Ok(b)) if a <= b && b - a < 10 => (a..=b).collect(),
            _ => Vec::new(),
        },
        None => numbers.parse().ok().into_iter().collect(),
    };
    let names: Vec<String> = match (range.len(), part.is_empty()) {
        (0, _) => Vec::new(),
        // one figure per input (the frequencies of mode 2)
        (n, false) if n > 1 => range
            .get(index)
            .map(|f| vec![format!("fig{f}{part}")])
            .unwrap_or_default(),
        _ => range.iter().map(|f| format!("fig{f}{part}")).collect(),
    };
    let mut out = names.clone();
    if names.iter().any(|n| n == "fig27") {
        out.push("fig27-error".into());
    }
    out
}

/// One trend check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrendRow {
    /// Result id.
    pub id: String,
    /// The statement.
    pub what: String,
    /// Whether it holds.
    pub pass: bool,
    /// What was measured.
    pub detail: String,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Value rows.
    pub rows: Vec<Row>,
    /// Trend rows.
    pub trends: Vec<TrendRow>,
    /// The largest |torque| of each experiment over its whole run, N·m.
    pub torques: Vec<(String, f64)>,
}

impl Comparison {
    /// Compares an outcome with the paper.
    pub fn new(paper: &PaperResults, outcome: &Outcome) -> Self {
        let mut rows = Vec::new();
        let mut trends = Vec::new();
        for r in &paper.result {
            if r.is_trend() {
                let (pass, detail) = outcome
                    .trends
                    .get(&r.id)
                    .cloned()
                    .unwrap_or((false, "not evaluated".into()));
                trends.push(TrendRow {
                    id: r.id.clone(),
                    what: r.what.clone(),
                    pass,
                    detail,
                });
                continue;
            }
            let (inputs, input_unit): (Vec<f64>, _) = match r.input.as_deref() {
                Some("mode1_timings_s") => {
                    (paper.common.mode1_timings_s.clone(), Some(("t_a", "s")))
                }
                Some("mode2_frequencies_hz") => {
                    (paper.common.mode2_frequencies_hz.clone(), Some(("f", "Hz")))
                }
                _ => (Vec::new(), None),
            };
            let ours = outcome.values.get(&r.id);
            for (i, &p) in r.values.iter().enumerate() {
                let v = ours.and_then(|o| o.get(i)).copied().unwrap_or(f64::NAN);
                let tolerance = match r.tolerance(p) {
                    Some(t) => format!("±{}", trim(t)),
                    None => "factor 1.5".into(),
                };
                rows.push(Row {
                    id: r.id.clone(),
                    index: i,
                    input: inputs.get(i).copied(),
                    input_unit,
                    paper: p,
                    pamexo: v,
                    unit: r.unit.clone().unwrap_or_default(),
                    difference: v - p,
                    tolerance,
                    pass: r.within(p, v),
                    figures: figure_names(&r.figure, i),
                });
            }
        }
        Comparison {
            rows,
            trends,
            torques: outcome.torques.clone(),
        }
    }

    /// Whether the row named `id[index]` (or any index of `id`) misses.
    pub fn missed(&self, name: &str) -> bool {
        self.rows
            .iter()
            .any(|r| !r.pass && (r.id == name || format!("{}[{}]", r.id, r.index) == name))
    }

    /// Values within tolerance, of all values.
    pub fn passed(&self) -> (usize, usize) {
        (self.rows.iter().filter(|r| r.pass).count(), self.rows.len())
    }
}

fn trim(v: f64) -> String {
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "n/a".into()
    }
}

/// `report.md`.
pub fn markdown(c: &Comparison, outcome: &Outcome, notes: &[(String, String)]) -> String {
    let mut s = String::new();
    let (ok, all) = c.passed();
    let tr = c.trends.iter().filter(|t| t.pass).count();
    writeln!(s, "# pamexo reproduction of the paper's Sect. 7\n").unwrap();
    writeln!(
        s,
        "{ok} of {all} reported values within tolerance; {tr} of {} trends hold.\n",
        c.trends.len()
    )
    .unwrap();
    writeln!(s, "## Values\n").unwrap();
    writeln!(
        s,
        "| id | input index | input | paper | pamexo | difference | unit | tolerance | within |"
    )
    .unwrap();
    writeln!(s, "|---|---|---|---|---|---|---|---|---|").unwrap();
    for r in &c.rows {
        writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.id,
            r.index,
            input_text(r),
            fmt(r.paper),
            fmt(r.pamexo),
            fmt(r.difference),
            r.unit,
            r.tolerance,
            if r.pass { "yes" } else { "**no**" }
        )
        .unwrap();
    }
    writeln!(s, "\n## Trends\n").unwrap();
    writeln!(s, "| id | statement | holds | measured |").unwrap();
    writeln!(s, "|---|---|---|---|").unwrap();
    for t in &c.trends {
        writeln!(
            s,
            "| {} | {} | {} | {} |",
            t.id,
            t.what,
            if t.pass { "yes" } else { "**no**" },
            t.detail
        )
        .unwrap();
    }
    writeln!(
        s,
        "\n## Settings that differ between experiments (device knobs)\n"
    )
    .unwrap();
    for st in &outcome.settings {
        writeln!(s, "- {st}").unwrap();
    }
    if !notes.is_empty() {
        writeln!(s, "\n## Why values are missed\n").unwrap();
        for (id, why) in notes {
            if c.missed(id) {
                writeln!(s, "- `{id}`: {why}").unwrap();
            }
        }
    }
    for (title, lines) in &outcome.sections {
        writeln!(s, "\n## {title}\n").unwrap();
        for l in lines {
            writeln!(s, "- {l}").unwrap();
        }
    }
    writeln!(s, "\n## Figures\n").unwrap();
    for f in &outcome.figures {
        writeln!(
            s,
            "### {}\n\n![{}]({}.svg)\n\nData: [{}.csv]({}.csv)\n",
            f.title, f.name, f.name, f.name, f.name
        )
        .unwrap();
    }
    s
}

/// A row's input with its name and unit (`t_a = 1.5 s`, `f = 5 Hz`), or `-`.
fn input_text(r: &Row) -> String {
    match (r.input, r.input_unit) {
        (Some(v), Some((name, unit))) => format!("{name} = {} {unit}", trim(v)),
        (Some(v), None) => trim(v),
        _ => "-".into(),
    }
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The table of contents of report.html: its sections and every figure.
fn contents(outcome: &Outcome, svgs: &[(String, String)]) -> String {
    let mut s = String::from("<nav><h2>Contents</h2><ul><li><a href=\"#values\">Values</a></li><li><a href=\"#trends\">Trends</a></li><li><a href=\"#settings\">Settings that differ between experiments</a></li><li><a href=\"#missed\">Why values are missed</a></li>");
    for (k, (title, _)) in outcome.sections.iter().enumerate() {
        write!(s, "<li><a href=\"#section-{k}\">{}</a></li>", escape(title)).unwrap();
    }
    s.push_str("<li><a href=\"#figures\">Figures</a><ul>");
    for (name, _) in svgs {
        let n = escape(name);
        write!(s, "<li><a href=\"#fig-{n}\">{n}</a></li>").unwrap();
    }
    s.push_str("</ul></li></ul></nav>\n");
    s
}

/// A self-contained `report.html`: the tables and every figure inline as SVG.
pub fn html(
    c: &Comparison,
    outcome: &Outcome,
    notes: &[(String, String)],
    svgs: &[(String, String)],
) -> String {
    let mut s = String::new();
    let (ok, all) = c.passed();
    s.push_str("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>pamexo reproduction</title>\n<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}td:first-child,th:first-child{text-align:left}.no{background:#fde2e2}.yes{background:#e2f5e2}figure{margin:1.5em 0}svg{max-width:100%;height:auto}</style></head><body>\n");
    writeln!(s, "<h1>pamexo reproduction of the paper's Sect. 7</h1><p>{ok} of {all} reported values within tolerance; {} of {} trends hold.</p>", c.trends.iter().filter(|t| t.pass).count(), c.trends.len()).unwrap();
    s.push_str(&contents(outcome, svgs));
    s.push_str("<h2 id=\"values\">Values</h2><p>Each value with the paper's, the difference in the value's unit, and the tolerance; the input is the experiment's t_a (mode 1) or frequency (mode 2).</p><table><tr><th>id</th><th>input index</th><th>input</th><th>paper</th><th>pamexo</th><th>difference</th><th>unit</th><th>tolerance</th><th>within</th><th>figure</th></tr>\n");
    let drawn = |n: &String| svgs.iter().any(|(name, _)| name == n);
    for r in &c.rows {
        let cls = if r.pass { "yes" } else { "no" };
        let links: Vec<String> = r
            .figures
            .iter()
            .filter(|n| drawn(n))
            .map(|n| format!("<a href=\"#fig-{0}\">{0}</a>", escape(n)))
            .collect();
        writeln!(
            s,
            "<tr class=\"{cls}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{cls}</td><td>{}</td></tr>",
            escape(&r.id),
            r.index,
            input_text(r),
            fmt(r.paper),
            fmt(r.pamexo),
            fmt(r.difference),
            escape(&r.unit),
            escape(&r.tolerance),
            links.join(" ")
        )
        .unwrap();
    }
    s.push_str("</table><h2 id=\"trends\">Trends</h2><table><tr><th>id</th><th>statement</th><th>holds</th><th>measured</th></tr>\n");
    for t in &c.trends {
        let cls = if t.pass { "yes" } else { "no" };
        writeln!(s, "<tr class=\"{cls}\"><td>{}</td><td style=\"text-align:left\">{}</td><td>{cls}</td><td style=\"text-align:left\">{}</td></tr>", escape(&t.id), escape(&t.what), escape(&t.detail)).unwrap();
    }
    s.push_str("</table><h2 id=\"settings\">Settings that differ between experiments</h2><ul>\n");
    for st in &outcome.settings {
        writeln!(s, "<li>{}</li>", escape(st)).unwrap();
    }
    s.push_str("</ul>\n");
    let missed: Vec<_> = notes.iter().filter(|(id, _)| c.missed(id)).collect();
    if !missed.is_empty() {
        s.push_str("<h2 id=\"missed\">Why values are missed</h2><ul>\n");
        for (id, why) in missed {
            writeln!(s, "<li><code>{}</code>: {}</li>", escape(id), escape(why)).unwrap();
        }
        s.push_str("</ul>\n");
    }
    for (k, (title, lines)) in outcome.sections.iter().enumerate() {
        writeln!(s, "<h2 id=\"section-{k}\">{}</h2><ul>", escape(title)).unwrap();
        for l in lines {
            writeln!(s, "<li>{}</li>", escape(l)).unwrap();
        }
        s.push_str("</ul>\n");
    }
    s.push_str("<h2 id=\"figures\">Figures</h2>\n");
    for (name, svg) in svgs {
        let body = svg.find("<svg").map_or(svg.as_str(), |i| &svg[i..]);
        let n = escape(name);
        writeln!(
            s,
            "<figure id=\"fig-{n}\">{body}<figcaption>{n}: {}<a href=\"{n}.svg\">SVG</a>, <a href=\"{n}.png\">PNG</a>, data in <a href=\"{n}.csv\">{n}.csv</a> (columns named with their units)</figcaption></figure>",
            caption_status(c, name)
        )
        .unwrap();
    }
    s.push_str("</body></html>\n");
    s
}

/// Which of the paper's values a figure draws are within their tolerance and which are missed,
/// for its caption (empty when it draws none).
fn caption_status(c: &Comparison, figure: &str) -> String {
    let rows: Vec<&Row> = c
        .rows
        .iter()
        .filter(|r| r.figures.iter().any(|f| f == figure))
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let list = |pass: bool| -> String {
        let names: Vec<String> = rows
            .iter()
            .filter(|r| r.pass == pass)
            .map(|r| format!("{}[{}]", r.id, r.index))
            .collect();
        if names.is_empty() {
            "none".into()
        } else {
            escape(&names.join(", "))
        }
    };
    format!(
        "<span class=\"yes\">within: {}</span>; <span class=\"no\">missed: {}</span>. ",
        list(true),
        list(false)
    )
}

/// `results.json`: every value row with the keys `id`, `index`, `paper`, `pamexo`, `unit`,
/// `pass` (and more), the trends, and the largest torque of each experiment
/// (`largest_torque_n_m`, beside `torque_limit_n_m`).
pub fn json(c: &Comparison) -> serde_json::Value {
    let num = |v: f64| {
        if v.is_finite() {
            serde_json::json!(v)
        } else {
            serde_json::Value::Null
        }
    };
    let rows: Vec<_> = c
        .rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "id": r.id, "index": r.index, "input": r.input, "paper": r.paper, "pamexo": num(r.pamexo),
                "unit": r.unit, "difference": num(r.difference), "tolerance": r.tolerance, "pass": r.pass,
            })
        })
        .collect();
    let (ok, all) = c.passed();
    let torques: serde_json::Map<String, serde_json::Value> = c
        .torques
        .iter()
        .map(|(e, t)| (e.clone(), num(*t)))
        .collect();
    serde_json::json!({
        "values": rows, "trends": c.trends, "within": ok, "total": all,
        "largest_torque_n_m": torques,
        "torque_limit_n_m": crate::experiments::TORQUE_LIMIT_N_M,
    })
}

/// Writes every report file into `dir` (which must exist).
pub fn write_all(
    dir: &Path,
    c: &Comparison,
    outcome: &Outcome,
    notes: &[(String, String)],
    progress: &mut dyn FnMut(&str),
) -> std::io::Result<()> {
    let mut svgs = Vec::new();
    for f in &outcome.figures {
        progress(&format!("figure {}", f.name));
        let svg = f.to_svg().map_err(std::io::Error::other)?;
        std::fs::write(dir.join(format!("{}.svg", f.name)), &svg)?;
        f.write_png(&dir.join(format!("{}.png", f.name)))
            .map_err(std::io::Error::other)?;
        std::fs::write(dir.join(format!("{}.csv", f.name)), figure_csv(f))?;
        svgs.push((f.name.clone(), svg));
    }
    std::fs::write(dir.join("report.md"), markdown(c, outcome, notes))?;
    std::fs::write(dir.join("report.html"), html(c, outcome, notes, &svgs))?;
    std::fs::write(
        dir.join("results.json"),
        serde_json::to_string_pretty(&json(c))? + "\n",
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::figure_names;

    #[test]
    fn a_paper_figure_label_names_the_report_figures_that_draw_it() {
        assert_eq!(figure_names("17-a", 2), ["fig17a"]);
        assert_eq!(figure_names("20", 0), ["fig20"]);
        assert_eq!(figure_names("22-23, Table 5", 0), ["fig22", "fig23"]);
        // one figure per frequency
        assert_eq!(figure_names("24-26 c", 1), ["fig25c"]);
        assert_eq!(figure_names("24 c", 0), ["fig24c"]);
        assert_eq!(figure_names("27", 0), ["fig27", "fig27-error"]);
        assert!(figure_names("Sect. 7.4", 0).is_empty());
    }
}
