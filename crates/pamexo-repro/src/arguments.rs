//! The computations behind the stated reasons for two kinds of missed rows, as report
//! sections with figures:
//!
//! - **The mode-1 flexion/extension force difference** ([`fe_force_difference`]): where its
//!   largest value sits, its split by Eq. (8) into B ω / r and J θ'' / r, how little it moves
//!   with the force-law scale, and the bearing-damping trade-off between mode 1's 3.62 N and
//!   mode 2's 52 N.
//! - **The radial/ulnar angles** ([`ru_angles`], [`ru_geometry`]): the ratio of the two joints'
//!   angles at t = t_a against r_fe / r_ru (four alike muscles at the same pressures shorten
//!   alike), and what the paper's angles would ask of the radial/ulnar muscles' own geometry,
//!   profiled along each per-muscle key (`muscle.muscles.<muscle>.<key>`).

use crate::calibrate::{paper_residuals, TargetResidual};
use crate::experiments::{col, Group, Measurements, Setup, ALL_GROUPS, TIMINGS};
use crate::paper::PaperResults;
use pamexo_report::{Figure, Series, Style};
use pamexo_scenario::keys;
use rayon::prelude::*;

/// One demonstration: a report section (title, lines) and its figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    /// Section title.
    pub title: String,
    /// What was computed, line by line.
    pub lines: Vec<String>,
    /// Its figures.
    pub figures: Vec<Figure>,
}

fn get(setup: &Setup, key: &str) -> Result<f64, String> {
    keys::get_f64(&setup.spec, key)
}

/// How many value rows are within tolerance.
fn within(residuals: &[TargetResidual]) -> usize {
    residuals.iter().filter(|r| r.weighted.abs() <= 1.0).count()
}

/// pamexo's value of row `name` (`id[index]`), NaN when it has none.
fn row(residuals: &[TargetResidual], name: &str) -> f64 {
    residuals
        .iter()
        .find(|r| r.name == name)
        .map_or(f64::NAN, |r| r.model)
}

/// `m` with `pairs` set on the setup and `groups` re-run.
fn moved(
    setup: &Setup,
    m: &Measurements,
    pairs: &[(String, f64)],
    groups: &[Group],
) -> Result<Measurements, String> {
    let refs: Vec<(&str, f64)> = pairs.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    let spec = keys::set_many_f64(&setup.spec, &refs)?;
    let mut out = m.clone();
    out.update(&Setup::unchecked(spec), groups, false)?;
    Ok(out)
}

/// Where the largest mode-1 |F1 - F2| of flexion/extension sits at each timing, and its
/// Eq. (8) split F1 - F2 = tau / r = (J theta'' + B theta') / r (N): read from the mode-1
/// traces of `m` (kept for figures).
fn peak_lines(setup: &Setup, m: &Measurements) -> Result<Vec<String>, String> {
    let b = get(setup, "joints.fe.bearing_damping_n_m_s_per_rad")?;
    let j = get(setup, "joints.fe.inertia_kg_m2")?;
    let r = get(setup, "joints.fe.radius_m")?;
    let mut lines = Vec::new();
    for run in &m.mode1 {
        let cols = run
            .columns
            .as_ref()
            .ok_or("the mode-1 traces were not kept")?;
        let t = col(cols, "time_s")?;
        let df = col(cols, "force_difference_fe_n")?;
        let w = col(cols, "omega_fe_deg_per_s")?;
        let i = (0..df.len())
            .max_by(|&a, &c| df[a].abs().total_cmp(&df[c].abs()))
            .ok_or("an empty trace")?;
        let (lo, hi) = (i.saturating_sub(1), (i + 1).min(df.len() - 1));
        let alpha = (w[hi] - w[lo]).to_radians() / (t[hi] - t[lo]).max(1e-12);
        let omega = w[i].to_radians();
        let (ta, hold) = (run.ta, run.hold);
        let phase = if t[i] < ta {
            format!("{:.3} s into the discharge", t[i])
        } else if t[i] < ta + hold {
            format!("{:.3} s into the hold", t[i] - ta)
        } else if t[i] < 2.0 * ta + hold {
            format!("{:.3} s into the re-charge", t[i] - ta - hold)
        } else {
            format!("{:.3} s after the re-charge", t[i] - 2.0 * ta - hold)
        };
        lines.push(format!(
            "t_a = {ta} s: the largest |F1 - F2| is {:.2} N at t = {:.3} s ({phase}); there omega = {:.1} deg/s, and Eq. (8) splits it into B omega / r = {:.2} N and J theta'' / r = {:.2} N (B = {b} N m s/rad, J = {j} kg m², r = {r} m).",
            df[i].abs(),
            t[i],
            w[i],
            b * omega / r * df[i].signum(),
            j * alpha / r * df[i].signum(),
        ));
    }
    Ok(lines)
}

/// The mode-1 flexion/extension force difference along the force-law scale (0.25 to 1, the
/// rest held): it is B omega / r of the moving joint, so it barely follows the strength.
fn scale_line(setup: &Setup, m: &Measurements, paper: &PaperResults) -> Result<String, String> {
    let key = "muscle.force_scale".to_string();
    let points: Vec<(f64, f64)> = [0.25, 0.5, 0.75, 1.0]
        .par_iter()
        .map(|&s| {
            let at = moved(setup, m, &[(key.clone(), s)], &[Group::Mode1])?;
            let res = paper_residuals(paper, &at);
            Ok((s, row(&res, "mode1.fe.max_force_difference[0]")))
        })
        .collect::<Result<_, String>>()?;
    let text = points
        .iter()
        .map(|(s, f)| format!("s = {s}: {f:.2} N"))
        .collect::<Vec<_>>()
        .join(", ");
    Ok(format!(
        "Along the force-law scale alone (the rest held), the mode-1 flexion/extension force difference is {text} (the paper: 3.62 N): a factor four in strength moves it by {:.0} %.",
        100.0 * (points[3].1 / points[0].1 - 1.0)
    ))
}

/// Bearing dampings of the flexion/extension profile, N·m·s/rad.
const DAMPINGS: [f64; 8] = [0.1, 0.2, 0.4, 0.8, 1.2, 1.6, 2.4, 3.2];

/// The flexion/extension rows along the joint's bearing damping (every experiment but the
/// P_init sweep re-run at each point): (damping, mode-1 force difference, the three mode-2 force
/// differences, 5 Hz amplitude, 5 Hz peak pressure, rows within).
type DampingPoint = (f64, f64, [f64; 3], f64, f64, usize);

fn damping_profile(
    setup: &Setup,
    m: &Measurements,
    paper: &PaperResults,
) -> Result<Vec<DampingPoint>, String> {
    let key = "joints.fe.bearing_damping_n_m_s_per_rad".to_string();
    let groups: Vec<Group> = ALL_GROUPS
        .into_iter()
        .filter(|g| *g != Group::PInit)
        .collect();
    let mut values = DAMPINGS.to_vec();
    values.push(get(setup, &key)?);
    values.sort_by(f64::total_cmp);
    values.dedup();
    values
        .par_iter()
        .map(|&b| {
            let at = moved(setup, m, &[(key.clone(), b)], &groups)?;
            let res = paper_residuals(paper, &at);
            let v = |name: &str| row(&res, name);
            Ok((
                b,
                v("mode1.fe.max_force_difference[0]"),
                [0, 1, 2].map(|k| v(&format!("mode2.fe.max_force_difference[{k}]"))),
                v("mode2.fe.angle_amplitude[1]"),
                v("mode2.max_pressure[1]"),
                within(&res),
            ))
        })
        .collect()
}

/// Where along the damping profile the mode-1 force difference (3.62 N ± 10 %) and all three
/// mode-2 force differences (52 N ± 10 %) are met, in words.
fn damping_conclusion(points: &[DampingPoint]) -> String {
    let band = |ok: &dyn Fn(&DampingPoint) -> bool| {
        let v: Vec<String> = points
            .iter()
            .filter(|p| ok(p))
            .map(|p| format!("{:.3}", p.0))
            .collect();
        if v.is_empty() {
            "no point of the profile".to_string()
        } else {
            v.join(", ")
        }
    };
    let mode1 = |p: &DampingPoint| (p.1 - 3.62).abs() <= 0.362;
    let mode2 = |p: &DampingPoint| p.2.iter().all(|f| (f - 52.0).abs() <= 5.2);
    format!(
        "The one bearing damping of the flexion/extension joint sets both: the joint that moves in mode 1 carries B omega / r, so its force difference rises with B, while the mode-2 force differences move with B too. Mode 1's 3.62 N is met at B_fe = {} N m s/rad, mode 2's 52 N at all three frequencies at {}, both at {}.",
        band(&mode1),
        band(&mode2),
        band(&|p| mode1(p) && mode2(p))
    )
}

fn damping_figure(points: &[DampingPoint]) -> Figure {
    let line = |label: &str, color: usize, f: &dyn Fn(&DampingPoint) -> f64| Series {
        label: label.into(),
        points: points.iter().map(|p| (p.0, f(p))).collect(),
        style: Style::Line,
        color,
    };
    let (lo, hi) = (points[0].0, points[points.len() - 1].0);
    let paper = |label: &str, value: f64, color: usize| Series {
        label: label.into(),
        points: vec![(lo, value), (hi, value)],
        style: Style::ThinLine,
        color,
    };
    Figure {
        name: "argument-fe-damping".into(),
        title: "Flexion/extension force differences along the bearing damping (the rest held)"
            .into(),
        x_label: "bearing damping B_fe (N m s/rad)".into(),
        y_label: "largest |F1 - F2| (N)".into(),
        series: vec![
            line("mode 1 (largest of the four timings)", 0, &|p| p.1),
            line("mode 2, 0.5 Hz", 1, &|p| p.2[0]),
            line("mode 2, 5 Hz", 2, &|p| p.2[1]),
            line("mode 2, 15 Hz", 3, &|p| p.2[2]),
            paper("paper, mode 1: 3.62 N", 3.62, 0),
            paper("paper, mode 2: 52 N", 52.0, 7),
        ],
        ..Default::default()
    }
}

/// The demonstration for `mode1.fe.max_force_difference` (and its torque): `m` must hold the
/// mode-1 traces.
pub fn fe_force_difference(
    setup: &Setup,
    m: &Measurements,
    paper: &PaperResults,
) -> Result<Demonstration, String> {
    let mut lines = peak_lines(setup, m)?;
    lines.push(scale_line(setup, m, paper)?);
    let points = damping_profile(setup, m, paper)?;
    for p in &points {
        lines.push(format!(
            "B_fe = {:.3} N m s/rad: mode 1 {:.2} N (paper 3.62), mode 2 {:.1} / {:.1} / {:.1} N at 0.5 / 5 / 15 Hz (paper 52), 5 Hz amplitude {:.2} degrees (paper 6.5), 5 Hz peak pressure {:.2} bar (paper 5.0); {} rows within.",
            p.0, p.1, p.2[0], p.2[1], p.2[2], p.3, p.4, p.5
        ));
    }
    lines.push(damping_conclusion(&points));
    Ok(Demonstration {
        title: "The mode-1 flexion/extension force difference and the bearing damping (computed)"
            .into(),
        lines,
        figures: vec![damping_figure(&points)],
    })
}

/// The demonstration for `mode1.ru.angle_end_discharge`: the two joints' angles at t = t_a.
/// The blocked muscle is isothermal (p V constant), so equal pressures on both pairs mean equal
/// volumes and so equal length changes of alike muscles, whatever the dynamics:
/// r_ru theta_ru = r_fe theta_fe.
pub fn ru_angles(
    setup: &Setup,
    m: &Measurements,
    paper: &PaperResults,
) -> Result<Vec<String>, String> {
    let (r_fe, r_ru) = (
        get(setup, "joints.fe.radius_m")?,
        get(setup, "joints.ru.radius_m")?,
    );
    let value = |id: &str| {
        paper
            .result
            .iter()
            .find(|r| r.id == id)
            .map(|r| r.values.clone())
            .ok_or(format!("{id}: not in the paper's results"))
    };
    let (fe, ru) = (
        value("mode1.fe.angle_end_discharge")?,
        value("mode1.ru.angle_end_discharge")?,
    );
    let mut lines = vec![format!(
        "r_fe / r_ru = {r_fe} / {r_ru} = {:.2}; the paper's own theta_ru / theta_fe is {}, close to r_ru / r_fe = {:.2}: its angles scale like r, not like 1/r.",
        r_fe / r_ru,
        fe.iter()
            .zip(&ru)
            .map(|(a, b)| format!("{:.2}", b / a))
            .collect::<Vec<_>>()
            .join(", "),
        r_ru / r_fe
    )];
    for (k, run) in m.mode1.iter().enumerate() {
        let (a, b) = (run.fe.angle_at_ta, run.ru.angle_at_ta);
        lines.push(format!(
            "t_a = {} s: at t = t_a theta_fe = {a:.3} and theta_ru = {b:.3} degrees, theta_ru / theta_fe = {:.3}; the muscles' length changes r theta are {:.3} mm (fe) and {:.3} mm (ru); blocked-muscle pressures {:.3} and {:.3} bar abs (paper: theta_ru = {} degrees).",
            TIMINGS[k],
            b / a,
            r_fe * a.to_radians() * 1e3,
            r_ru * b.to_radians() * 1e3,
            run.fe.blocked_end_discharge,
            run.ru.blocked_end_discharge,
            ru[k]
        ));
    }
    Ok(lines)
}

/// The per-muscle geometry keys profiled for the radial/ulnar muscles, with the box of each.
const RU_KEYS: [(&str, f64, f64); 5] = [
    ("rest_length_m", 0.10, 0.30),
    ("rest_braid_angle_deg", 15.0, 30.0),
    ("rest_diameter_mm", 8.0, 12.0),
    ("mount_contraction_percent", 0.0, 15.0),
    ("dead_volume_ml", 0.0, 20.0),
];

/// Points of each radial/ulnar geometry profile.
const RU_POINTS: usize = 9;

/// One point of a radial/ulnar geometry profile: (value, the four radial/ulnar angles, largest
/// |r| of them, whether Fig. 18's pressures still equal, rows within).
type RuPoint = (f64, [f64; 4], f64, bool, usize);

/// What the paper's radial/ulnar angles would ask of the radial/ulnar muscles: each per-muscle
/// geometry key set on both of them (`muscle.muscles.ru_uln.<key>`, `ru_rad`), profiled over
/// its box with mode 1 re-run. Evidence only: the paper describes four alike muscles.
pub fn ru_geometry(
    setup: &Setup,
    m: &Measurements,
    paper: &PaperResults,
) -> Result<Demonstration, String> {
    let profiles: Vec<(&str, Vec<RuPoint>)> = RU_KEYS
        .par_iter()
        .map(|&(key, lo, hi)| {
            let points = (0..RU_POINTS)
                .map(|k| {
                    let v = lo + (hi - lo) * k as f64 / (RU_POINTS - 1) as f64;
                    let pairs =
                        ["ru_uln", "ru_rad"].map(|n| (format!("muscle.muscles.{n}.{key}"), v));
                    let at = moved(setup, m, &pairs, &[Group::Mode1])?;
                    let res = paper_residuals(paper, &at);
                    let angles: Vec<&TargetResidual> = res
                        .iter()
                        .filter(|r| r.name.starts_with("mode1.ru.angle_end_discharge["))
                        .collect();
                    let worst = angles.iter().map(|r| r.weighted.abs()).fold(0.0, f64::max);
                    let equal = crate::rows::mode1_ru_pressures_equal_fe(&at).0;
                    Ok((
                        v,
                        [0, 1, 2, 3].map(|i| angles[i].model),
                        worst,
                        equal,
                        within(&res),
                    ))
                })
                .collect::<Result<Vec<_>, String>>()?;
            Ok((key, points))
        })
        .collect::<Result<_, String>>()?;
    let mut lines = vec!["Each key set on both radial/ulnar muscles (muscle.muscles.ru_uln and ru_rad), the flexion/extension muscles kept; mode 1 re-run at each point. Evidence only: the paper describes four alike muscles.".to_string()];
    for (key, points) in &profiles {
        let best = points
            .iter()
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .expect("a profile has points");
        let met: Vec<String> = points
            .iter()
            .filter(|p| p.2 <= 1.0)
            .map(|p| format!("{}", p.0))
            .collect();
        lines.push(format!(
            "{key}: from {} to {}, the largest |r| of the four radial/ulnar angles is at best {:.2} at {} (angles {} degrees; the paper -4.5, -4.1, -2.45, -1.5), Fig. 18's equal pressures {} there, {} rows within; all four met at {}.",
            points[0].0,
            points[points.len() - 1].0,
            best.2,
            best.0,
            best.1.map(|a| format!("{a:.2}")).join(", "),
            if best.3 { "hold" } else { "fail" },
            best.4,
            if met.is_empty() { "no point of the box".to_string() } else { met.join(", ") }
        ));
    }
    Ok(Demonstration {
        title:
            "What the paper's radial/ulnar angles would ask of the radial/ulnar muscles (computed)"
                .into(),
        lines,
        figures: vec![ru_figure(&profiles)],
    })
}

fn ru_figure(profiles: &[(&str, Vec<RuPoint>)]) -> Figure {
    let mut series: Vec<Series> = profiles
        .iter()
        .enumerate()
        .map(|(c, (key, points))| {
            let (lo, hi) = (points[0].0, points[points.len() - 1].0);
            Series {
                label: format!("{key} ({lo} to {hi})"),
                points: points
                    .iter()
                    .map(|p| ((p.0 - lo) / (hi - lo), p.2))
                    .collect(),
                style: Style::Line,
                color: c,
            }
        })
        .collect();
    series.push(crate::evidence::tolerance_line());
    Figure {
        name: "argument-ru-geometry".into(),
        title: "Radial/ulnar angles along the radial/ulnar muscles' own geometry".into(),
        x_label: "position in the key's box (0 = lower bound, 1 = upper)".into(),
        y_label: "largest |r| of the four radial/ulnar angles".into(),
        series,
        ..Default::default()
    }
}

/// Every demonstration, from `m` measured with traces on `setup`.
pub fn all(
    setup: &Setup,
    m: &Measurements,
    paper: &PaperResults,
) -> Result<Vec<Demonstration>, String> {
    let mut out = vec![fe_force_difference(setup, m, paper)?];
    let mut ru = ru_geometry(setup, m, paper)?;
    let mut lines = ru_angles(setup, m, paper)?;
    lines.append(&mut ru.lines);
    ru.lines = lines;
    ru.title = "Why the radial/ulnar angles are missed (computed)".into();
    out.push(ru);
    Ok(out)
}
