//! A trace's page: one self-contained HTML file (no network access, no external file) with the
//! trace's figures inline, a time cursor on every figure, and the moving wrist: each DOF seen
//! along its axis, the hand turning by the joint angle and the muscles drawn as bodies that
//! shorten and thicken as they contract, coloured by their pressure, with the valve states,
//! the permitted ranges, and play, pause and scrub. `#t=SECONDS` (or `#t=end`) in the address
//! opens it at that time.

use crate::trace::{Decor, Trace};
use crate::{Axes, Figure, FigureError, SIZE};
use std::fmt::Write as _;

/// Frames of the animation at most: the trace is sampled evenly in time.
const MAX_FRAMES: usize = 1500;

/// HTML-escapes `s`.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `s` as a JSON string that cannot close a script element.
fn json_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Numbers as a JSON array (NaN and infinities as null).
fn json_numbers(v: impl IntoIterator<Item = f64>) -> String {
    let items: Vec<String> = v
        .into_iter()
        .map(|x| {
            if x.is_finite() {
                format!("{}", (x * 1e4).round() / 1e4)
            } else {
                "null".into()
            }
        })
        .collect();
    format!("[{}]", items.join(","))
}

/// Which side of its joint a muscle pulls: +1 towards positive angles (extension, ulnar
/// deviation), −1 towards negative ones; by its name, else by its order within the DOF.
fn side(muscle: &str, index_in_dof: usize) -> i32 {
    let m = muscle.to_ascii_lowercase();
    if m.contains("ext") || m.contains("uln") {
        1
    } else if m.contains("flex") || m.contains("rad") {
        -1
    } else if index_in_dof == 0 {
        1
    } else {
        -1
    }
}

/// The animation's data as a JavaScript object literal.
fn animation_data(trace: &Trace, decor: &Decor) -> Result<String, String> {
    let time = trace.time()?;
    let (t0, t1) = (time[0], time[time.len() - 1]);
    let n = time.len().clamp(1, MAX_FRAMES);
    let times: Vec<f64> = (0..n)
        .map(|i| t0 + (t1 - t0) * i as f64 / (n.max(2) - 1) as f64)
        .collect();
    let sample = |name: &str| json_numbers(times.iter().map(|&t| trace.at(name, t)));
    // valve states hold until the next row: the value at or before t
    let hold = |name: &str| {
        let v = trace.column(name).unwrap_or(&[]);
        json_numbers(times.iter().map(|&t| {
            let k = time.partition_point(|&x| x <= t);
            v.get(k.saturating_sub(1)).copied().unwrap_or(f64::NAN)
        }))
    };
    let mut js = format!("{{\"t\":{},\"dofs\":[", json_numbers(times.iter().copied()));
    for (k, dof) in trace.dofs().iter().enumerate() {
        let range = decor.ranges.iter().find(|r| &r.0 == dof);
        let _ = write!(
            js,
            "{}{{\"name\":{},\"angle\":{},\"range\":{},\"muscles\":[",
            if k > 0 { "," } else { "" },
            json_string(dof),
            sample(&format!("theta_{dof}_deg")),
            range.map_or("null".into(), |r| json_numbers([r.1, r.2]))
        );
        let muscles: Vec<String> = trace
            .muscles()
            .into_iter()
            .filter(|m| m.starts_with(&format!("{dof}_")))
            .collect();
        for (i, m) in muscles.iter().enumerate() {
            let contraction = format!("contraction_{m}_percent");
            let _ = write!(
                js,
                "{}{{\"name\":{},\"side\":{},\"p\":{},\"valve\":{},\"contraction\":{}}}",
                if i > 0 { "," } else { "" },
                json_string(m),
                side(m, i),
                sample(&format!("p_{m}_bar_abs")),
                hold(&format!("valve_{m}_state")),
                if trace.column(&contraction).is_some() {
                    sample(&contraction)
                } else {
                    "null".into()
                }
            );
        }
        js.push_str("]}");
    }
    js.push_str("]}");
    Ok(js)
}

/// One figure inline, with its cursor and the pixel map the cursor follows.
fn figure_block(fig: &Figure, svg: &str, axes: &Axes, links: bool) -> String {
    let body = svg.find("<svg").map_or(svg, |i| &svg[i..]).replacen(
        "<svg",
        &format!(
            "<svg viewBox=\"0 0 {} {}\" preserveAspectRatio=\"xMinYMin meet\"",
            SIZE.0, SIZE.1
        ),
        1,
    );
    // plotters writes a fixed width and height: the view box scales it to the page instead
    let body = body
        .replacen(&format!("width=\"{}\"", SIZE.0), "width=\"100%\"", 1)
        .replacen(&format!("height=\"{}\"", SIZE.1), "", 1);
    format!(
        "<figure class=\"fig\" id=\"fig-{name}\" data-w=\"{}\" data-h=\"{}\" data-x0=\"{}\" data-x1=\"{}\" data-px0=\"{}\" data-px1=\"{}\" data-py0=\"{}\" data-py1=\"{}\">\n<div class=\"plot\">{body}<div class=\"cursor\"></div></div>\n<figcaption>{}{}</figcaption></figure>\n",
        SIZE.0,
        SIZE.1,
        axes.x.0,
        axes.x.1,
        axes.px.0,
        axes.px.1,
        axes.py.0,
        axes.py.1,
        escape(&fig.title),
        if links {
            format!(
                " (<a href=\"{name}.svg\">SVG</a>, <a href=\"{name}.png\">PNG</a>)",
                name = escape(&fig.name)
            )
        } else {
            String::new()
        },
        name = escape(&fig.name),
    )
}

/// The events and breaches as a table (numbered as on the figures).
fn events_table(decor: &Decor) -> String {
    if decor.events.is_empty() && decor.breaches.is_empty() {
        return String::new();
    }
    let mut html = String::from(
        "<h2>Events</h2>\n<table class=\"events\"><tr><th>#</th><th>time (s)</th><th>event</th></tr>\n",
    );
    for (i, (t, what)) in decor.events.iter().enumerate() {
        let _ = writeln!(
            html,
            "<tr><td>{}</td><td>{t:.4}</td><td>{}</td></tr>",
            i + 1,
            escape(what)
        );
    }
    for (a, b, what) in &decor.breaches {
        let _ = writeln!(
            html,
            "<tr class=\"breach\"><td>breach</td><td>{a:.4} to {b:.4}</td><td>{}</td></tr>",
            escape(what)
        );
    }
    html.push_str("</table>\n");
    html
}

/// The page: `title`, `intro` (HTML, e.g. a summary table), the moving wrist, the figures and
/// the events. `figures` are rendered here; each caption links its SVG and PNG file beside the
/// page (written by [`write_trace_dir`]).
pub fn trace_page(
    title: &str,
    intro: &str,
    trace: &Trace,
    figures: &[Figure],
    decor: &Decor,
) -> Result<String, FigureError> {
    page(title, intro, trace, figures, decor, true)
}

/// [`trace_page`] without links to figure files: the page is all there is (a session's report).
pub fn trace_page_inline(
    title: &str,
    intro: &str,
    trace: &Trace,
    figures: &[Figure],
    decor: &Decor,
) -> Result<String, FigureError> {
    page(title, intro, trace, figures, decor, false)
}

fn page(
    title: &str,
    intro: &str,
    trace: &Trace,
    figures: &[Figure],
    decor: &Decor,
    links: bool,
) -> Result<String, FigureError> {
    let data = animation_data(trace, decor).map_err(|message| FigureError {
        name: "index".into(),
        message,
    })?;
    let mut blocks = String::new();
    for f in figures {
        let (svg, axes) = f.to_svg_with_axes()?;
        blocks.push_str(&figure_block(f, &svg, &axes, links));
    }
    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'\">\n<title>{t}</title>\n<style>{STYLE}</style></head>\n<body>\n<h1>{t}</h1>\n{intro}\n<section id=\"wrist\"><h2>The moving wrist</h2>\n<div id=\"views\"></div>\n<div id=\"controls\"><button id=\"play\" type=\"button\">play</button>\n<input id=\"scrub\" type=\"range\" min=\"0\" value=\"0\" step=\"1\" aria-label=\"time\">\n<label>speed <select id=\"speed\"><option value=\"0.25\">0.25×</option><option value=\"1\" selected>1×</option><option value=\"4\">4×</option></select></label>\n<output id=\"clock\"></output></div>\n<p class=\"note\">Muscles are coloured by their pressure (bar abs, scale beside); a contracting muscle shortens and thickens. The shaded wedge is the permitted range. Click a figure to move the cursor there.</p></section>\n<section id=\"figures\"><h2>Figures</h2>\n{blocks}</section>\n{events}<script>const DATA = {data};\n{WRIST_VIEW_JS}\n{SCRIPT}</script>\n</body></html>\n",
        t = escape(title),
        events = events_table(decor),
    ))
}

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;max-width:1100px;color:#222}\
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.5em}\
.fig{margin:0 0 1.5em 0}.plot{position:relative;cursor:crosshair}.plot svg{display:block;width:100%;height:auto}\
.cursor{position:absolute;width:2px;background:#d62728;pointer-events:none}\
#views{display:flex;flex-wrap:wrap;gap:1em}#views svg{border:1px solid #ccc;background:#fcfcfc}\
#controls{display:flex;gap:1em;align-items:center;margin:.5em 0}#scrub{flex:1}\
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}\
tr.breach td{background:#fbe3e3}.note{color:#555;font-size:.9em}pre.summary{white-space:pre-wrap}";

/// The moving wrist's views (also drawn live by the therapist's console).
pub const WRIST_VIEW_JS: &str = include_str!("wrist-view.js");

/// The page's script: moves the views and the cursors with the time.
const SCRIPT: &str = include_str!("wrist.js");

/// Writes the figures of `trace` (and `other`, compared) into `dir`: each as SVG and PNG, and
/// `index.html` with all of them and the moving wrist. Returns the files written.
pub fn write_trace_dir(
    dir: &std::path::Path,
    title: &str,
    intro: &str,
    trace: &Trace,
    other: Option<&Trace>,
    decor: &Decor,
) -> Result<Vec<std::path::PathBuf>, FigureError> {
    let fail = |name: &str, e: &dyn std::fmt::Display| FigureError {
        name: name.into(),
        message: format!("{}: {e}", dir.display()),
    };
    let figures =
        crate::trace::trace_figures(trace, other, decor).map_err(|message| FigureError {
            name: "trace".into(),
            message,
        })?;
    std::fs::create_dir_all(dir).map_err(|e| fail("index", &e))?;
    let mut written = Vec::new();
    for f in &figures {
        let svg = f.to_svg()?;
        let path = dir.join(format!("{}.svg", f.name));
        std::fs::write(&path, svg).map_err(|e| fail(&f.name, &e))?;
        written.push(path);
        let png = dir.join(format!("{}.png", f.name));
        f.write_png(&png)?;
        written.push(png);
    }
    let html = trace_page(title, intro, trace, &figures, decor)?;
    let index = dir.join("index.html");
    std::fs::write(&index, html).map_err(|e| fail("index", &e))?;
    written.push(index);
    Ok(written)
}
