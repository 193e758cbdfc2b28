//! `pamexo profile`: what a patient profile's wrist is. It prints the passive moment's
//! stiffness per quadrant and the published points it was fitted to, and with `--out` draws the
//! passive moment maps (each DOF's moment over its angle at several angles of the other, and
//! the stiffness ellipse per quadrant) as SVG and PNG.

use crate::Failure;
use pamexo_model::passive::principal;
use pamexo_report::{Figure, Series, Span, Style};
use pamexo_therapy::profile::Passive;
use pamexo_therapy::Profile;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `pamexo profile`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Patient profile: a file, or a built-in (passive, stiff, healthy).
    #[arg(default_value = "healthy")]
    pub patient: String,
    /// Output directory for the figures (SVG and PNG).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the figures of an earlier `pamexo profile` in the output directory.
    #[arg(long)]
    pub force: bool,
}

/// The sides of each DOF in the model's order, with their sign of θ.
const SIDES: [[(&str, f64); 2]; 2] = [
    [("flexion", -1.0), ("extension", 1.0)],
    [("radial", -1.0), ("ulnar", 1.0)],
];

/// Runs the command.
pub fn run(args: &Args) -> Result<(), Failure> {
    let profile = Profile::load(&args.patient).map_err(Failure::input)?;
    crate::console::stdout(&describe(&profile))?;
    let Some(out) = &args.out else {
        return Ok(());
    };
    let figures = figures(&profile);
    crate::output::stage_dir(out, args.force, |tmp| write_figures(tmp, &figures))?;
    crate::console::note!(
        "{} figure(s) of profile {} written into {}",
        figures.len(),
        profile.name,
        out.display()
    );
    Ok(())
}

fn write_figures(dir: &Path, figures: &[Figure]) -> std::io::Result<()> {
    for f in figures {
        let svg = f.to_svg().map_err(std::io::Error::other)?;
        std::fs::write(dir.join(format!("{}.svg", f.name)), svg)?;
        f.write_png(&dir.join(format!("{}.png", f.name)))
            .map_err(std::io::Error::other)?;
    }
    Ok(())
}

/// The profile's wrist in words and numbers.
pub fn describe(profile: &Profile) -> String {
    let mut s = format!("profile {}: {}\n", profile.name, profile.description);
    for (dof, name) in ["fe", "ru"].iter().enumerate() {
        let w = profile.wrist[dof];
        let (lo, hi) = profile.range[dof];
        let _ = writeln!(
            s,
            "  {name}: Eq. (11) k_j = {} N m/rad, B_j = {} N m s/rad; permitted {:.1} to {:.1} degrees",
            w.stiffness,
            w.damping,
            lo.to_degrees(),
            hi.to_degrees()
        );
    }
    match &profile.passive {
        None => s.push_str("  no passive wrist over both angles: the linear Eq. (11) patient\n"),
        Some(p) => passive_lines(&mut s, profile, p),
    }
    s
}

fn passive_lines(s: &mut String, profile: &Profile, p: &Passive) {
    let w = &p.wrist;
    s.push_str("  passive wrist (moment over both angles):\n");
    for (fname, fsign) in &SIDES[0] {
        for (rname, rsign) in &SIDES[1] {
            let k = w.stiffness(0.01 * fsign, 0.01 * rsign);
            let (least, most, axis) = principal(k);
            let _ = writeln!(
                s,
                "    {fname}-{rname}: K = [[{:.3}, {:.3}], [{:.3}, {:.3}]] N m/rad; principal {least:.3} and {most:.3}, the least stiff axis at {axis:.1} degrees from flexion/extension",
                k[0][0], k[0][1], k[1][0], k[1][1]
            );
        }
    }
    for (dof, sides) in p.spec.sides().iter().enumerate() {
        for (i, (name, side)) in sides.iter().enumerate() {
            let sign = SIDES[dof][i].1;
            let end = &w.sides[dof][i].end;
            let limit = if sign < 0.0 {
                profile.range[dof].0
            } else {
                profile.range[dof].1
            };
            let _ = writeln!(
                s,
                "    {name}: slope {} N m/rad, end range from {} degrees (scale {} degrees, amplitude {:.4} N m) fitted to {} N m at {} degrees; {:.3} N m at the permitted {:.0} degrees",
                side.slope_n_m_per_rad,
                side.onset_deg,
                side.scale_deg,
                end.amplitude,
                side.moment_n_m,
                side.angle_deg,
                profile.elastic_moment(dof, limit),
                limit.abs().to_degrees()
            );
        }
    }
    let _ = writeln!(
        s,
        "    least stiffness over the quadrants: {:.3} N m/rad (the spasm envelope's bound)",
        w.least_stiffness()
    );
}

/// The moment figures of a profile: one per DOF, and the stiffness ellipses.
pub fn figures(profile: &Profile) -> Vec<Figure> {
    vec![
        moment_figure(profile, 0, &[-20.0, 0.0, 30.0]),
        moment_figure(profile, 1, &[-50.0, 0.0, 50.0]),
        ellipse_figure(profile),
    ]
}

/// The passive moment on DOF `dof` over its angle, at several angles of the other DOF
/// (degrees), with the published points and the permitted range.
fn moment_figure(profile: &Profile, dof: usize, others: &[f64]) -> Figure {
    let (dof_name, other_name, reach) = if dof == 0 {
        ("flexion/extension", "radial/ulnar", 90.0)
    } else {
        ("radial/ulnar deviation", "flexion/extension", 40.0)
    };
    let mut series = Vec::new();
    for (i, o) in others.iter().enumerate() {
        let points = (0..=360)
            .map(|j| {
                let a = -reach + 2.0 * reach * f64::from(j) / 360.0;
                (a, moment(profile, dof, a.to_radians(), o.to_radians()))
            })
            .collect();
        series.push(Series {
            label: format!("{other_name} at {o:+.0} deg"),
            points,
            style: if *o == 0.0 {
                Style::Line
            } else {
                Style::Dashed
            },
            color: i,
        });
    }
    if let Some(p) = &profile.passive {
        for (i, (name, side)) in p.spec.sides()[dof].iter().enumerate() {
            if side.moment_n_m > 0.0 {
                let sign = SIDES[dof][i].1;
                let y = -sign * side.moment_n_m;
                series.push(Series {
                    label: format!(
                        "published: {} N·m at {} deg {name} (fitted)",
                        side.moment_n_m, side.angle_deg
                    ),
                    points: vec![(sign * side.angle_deg, y)],
                    style: Style::Band { lo: y, hi: y },
                    color: 3 + i,
                });
            }
        }
    }
    let (lo, hi) = profile.range[dof];
    Figure {
        name: format!("passive-{}", ["fe", "ru"][dof]),
        title: format!(
            "{}: passive moment on {dof_name} (negative angles: {})",
            profile.name, SIDES[dof][0].0
        ),
        x_label: format!("{dof_name} angle (deg)"),
        y_label: "passive moment (N·m)".into(),
        series,
        spans: vec![Span {
            x: (lo.to_degrees(), hi.to_degrees()),
            y: None,
            rgb: (200, 230, 200),
            alpha: 0.35,
            label: "permitted range".into(),
            widens: false,
        }],
        ..Default::default()
    }
}

/// The elastic moment on `dof` at its angle `own` and the other DOF's `other` (rad), N·m.
fn moment(profile: &Profile, dof: usize, own: f64, other: f64) -> f64 {
    let mut at = [0.0; 2];
    at[dof] = own;
    at[1 - dof] = other;
    profile.elastic_moments(at[0], at[1])[dof]
}

/// The stiffness ellipse near neutral (Formica et al. 2012's form): for each unit displacement
/// d in the FE-RU plane, the restoring moment per radian K·d (N·m/rad), K the matrix of d's
/// quadrant. Its long axis is the stiffest direction.
fn ellipse_figure(profile: &Profile) -> Figure {
    let mut points = Vec::new();
    for j in 0..=720 {
        let phi = std::f64::consts::TAU * f64::from(j) / 720.0;
        let (f, r) = (phi.cos(), phi.sin());
        let k = match &profile.passive {
            Some(p) => p.wrist.stiffness(1e-3 * f, 1e-3 * r),
            None => [
                [profile.wrist[0].stiffness, 0.0],
                [0.0, profile.wrist[1].stiffness],
            ],
        };
        points.push((k[0][0] * f + k[0][1] * r, k[1][0] * f + k[1][1] * r));
    }
    // the same span on both axes, so that the ellipse's tilt is seen as it is
    let reach = points
        .iter()
        .fold(0.0f64, |m, (x, y)| m.max(x.abs()).max(y.abs()));
    Figure {
        name: "passive-stiffness".into(),
        title: format!(
            "{}: stiffness ellipse near neutral, K·d for unit displacements d",
            profile.name
        ),
        x_label: "moment per radian on flexion(-)/extension(+) (N·m/rad)".into(),
        y_label: "on radial(-)/ulnar(+) (N·m/rad)".into(),
        series: vec![Series {
            label: "K·d, d on the unit circle".into(),
            points,
            style: Style::Line,
            color: 0,
        }],
        x_range: Some((-1.1 * reach, 1.1 * reach)),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_healthy_profile_is_described_with_its_fitted_points() {
        let p = Profile::load("healthy").unwrap();
        let d = describe(&p);
        assert!(d.contains("fitted to 1.2 N m at 90 degrees"), "{d}");
        // the least stiff axis lies between ulnar flexion and radial extension, about 20 degrees
        // from the FE axis: negative angles towards ulnar when flexing
        let k = p.passive.as_ref().unwrap().wrist.stiffness(-0.01, 0.01);
        let (least, most, axis) = principal(k);
        assert!(least < most);
        assert!((-25.0..-15.0).contains(&axis), "{axis}");
        let figs = figures(&p);
        assert_eq!(figs.len(), 3);
        for f in &figs {
            f.to_svg().unwrap();
        }
        // the linear patient has no passive lines
        let linear = describe(&Profile::load("passive").unwrap());
        assert!(linear.contains("the linear Eq. (11) patient"));
    }
}
