//! `pamexo identify`: fit force laws to a measured force map; write fit.toml, fit.json, figures
//! and a Markdown summary into a directory, all or nothing.

use crate::output::stage_dir;
use crate::Failure;
use pamexo_ident::data::{ForceMap, BUILTIN_CSV, BUILTIN_NAME};
use pamexo_ident::fit::{FitError, FitResult};
use pamexo_ident::json::{best_by_aic, fit_json, ZERO_TREATMENT};
use pamexo_ident::{fit, FitOptions, Law};
use pamexo_repro::figures::{fit_figure, residual_figure};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `pamexo identify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Force map CSV (see docs/identification.md), or `dmsp-10-250` for the built-in measured
    /// map of a Festo DMSP-10-250 (the default).
    #[arg(default_value = BUILTIN_NAME)]
    pub data: String,
    /// Law to fit: sarosi, chou-hannaford, tondu-lopez or all.
    #[arg(long, default_value = "all")]
    pub law: String,
    /// Number of starts of the multi-start (the paper: 10).
    #[arg(long, default_value_t = 10)]
    pub starts: usize,
    /// Seed of the start generator (same seed, same result).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Nominal (rest) length of the muscle, m, when the data do not say it.
    #[arg(long)]
    pub nominal_length_m: Option<f64>,
    /// Output directory.
    #[arg(long, default_value = "pamexo-identification")]
    pub out: PathBuf,
    /// Write into an existing, non-empty output directory (replacing files of the same names).
    #[arg(long)]
    pub force: bool,
}

/// Runs the command.
pub fn run(args: &Args) -> Result<(), Failure> {
    let laws: Vec<Law> = if args.law == "all" {
        Law::ALL.to_vec()
    } else {
        vec![Law::from_name(&args.law).ok_or_else(|| {
            Failure::input(format!(
                "--law {:?}: expected sarosi, chou-hannaford, tondu-lopez or all",
                args.law
            ))
        })?]
    };
    if args.starts == 0 || args.starts > 100_000 {
        return Err(Failure::input(format!(
            "--starts {}: expected 1 to 100000",
            args.starts
        )));
    }
    if let Some(l) = args.nominal_length_m {
        if !(l.is_finite() && l > 0.0) {
            return Err(Failure::input(format!(
                "--nominal-length-m {l}: expected a length > 0 in m"
            )));
        }
    }
    crate::output::check_dir_target(&args.out, args.force)?;
    let map = if args.data == BUILTIN_NAME && !Path::new(&args.data).exists() {
        ForceMap::parse(
            BUILTIN_CSV,
            "dmsp-10-250-force-map.csv (built in)",
            args.nominal_length_m,
        )
    } else {
        ForceMap::read(Path::new(&args.data), args.nominal_length_m)
    }
    .map_err(Failure::input)?;
    for notice in &map.notices {
        crate::console::note!("notice: {notice}");
    }
    let options = FitOptions {
        starts: args.starts,
        seed: args.seed,
        ..FitOptions::default()
    };
    let mut results = Vec::new();
    let spinner = std::io::IsTerminal::is_terminal(&std::io::stderr()).then(|| {
        let pb = indicatif::ProgressBar::new(laws.len() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{spinner} [{pos}/{len}] {msg} ({elapsed})")
                .expect("a valid template"),
        );
        pb.enable_steady_tick(std::time::Duration::from_millis(100));
        pb
    });
    for &law in &laws {
        if let Some(pb) = &spinner {
            pb.set_message(format!(
                "fitting {} from {} starts",
                law.name(),
                options.starts
            ));
        }
        let result = fit(&map, law, &options);
        if let Some(pb) = &spinner {
            pb.inc(1);
        }
        match result {
            Ok(r) => results.push(r),
            Err(e @ (FitError::NotIdentifiable { .. } | FitError::NeedsLength { .. })) => {
                return Err(Failure::input(format!("{}: {e}", map.source)));
            }
            Err(e) => return Err(Failure::run(format!("{}: {e}", map.source))),
        }
    }
    if let Some(pb) = &spinner {
        pb.finish_and_clear();
    }
    let summary = markdown(&map, &results, &options);
    stage_dir(&args.out, args.force, |dir| {
        std::fs::write(dir.join("fit.toml"), fit_toml(&map, &results))?;
        let json = serde_json::to_string_pretty(&fit_json(&map, &results, &options))?;
        std::fs::write(dir.join("fit.json"), json + "\n")?;
        std::fs::write(dir.join("summary.md"), &summary)?;
        for r in &results {
            let name = r.law.name();
            for fig in [
                fit_figure(&map, r, &format!("fit-{name}")),
                residual_figure(&map, r, &format!("residuals-{name}")),
            ] {
                let svg = fig.to_svg().map_err(std::io::Error::other)?;
                std::fs::write(dir.join(format!("{}.svg", fig.name)), svg)?;
                fig.write_png(&dir.join(format!("{}.png", fig.name)))
                    .map_err(std::io::Error::other)?;
            }
        }
        Ok(())
    })?;
    crate::console::note!("wrote {}", args.out.display());
    crate::console::stdout(&summary)?;
    Ok(())
}

fn fmt_se(e: &pamexo_ident::fit::Estimate) -> String {
    match (e.standard_error, e.ci95) {
        (Some(s), Some((lo, hi))) => format!("± {s:.4e} (95 %: {lo:.6} .. {hi:.6})"),
        _ => "(no standard error: singular)".into(),
    }
}

/// The fitted coefficients as scenario fragments: the best law (lowest AIC) ready to paste,
/// the others commented out.
fn fit_toml(map: &ForceMap, results: &[FitResult]) -> String {
    let best = best_by_aic(results);
    let mut s = String::new();
    writeln!(s, "# pamexo identify: force laws fitted to {}", map.source).unwrap();
    writeln!(
        s,
        "# {} points ({} with zero force). Paste the block of your law into a scenario;",
        map.points.len(),
        map.zero_force_points()
    )
    .unwrap();
    writeln!(
        s,
        "# the keys above each sub-table belong in its [muscle] table. Lowest AIC first."
    )
    .unwrap();
    let mut order: Vec<usize> = (0..results.len()).collect();
    order.sort_by_key(|&i| i != best);
    for i in order {
        let r = &results[i];
        let mut block = String::new();
        writeln!(
            block,
            "\n# --- {} : R² = {:.6}, RMSE = {:.3} N, AIC = {:.2}, conditioning {} ---",
            r.law.name(),
            r.r2,
            r.rmse,
            r.aic,
            conditioning(r)
        )
        .unwrap();
        writeln!(block, "# [muscle] force_law = \"{}\"", r.law.name()).unwrap();
        let e = &r.estimates;
        match r.law {
            Law::Sarosi => {
                writeln!(block, "[muscle.sarosi]").unwrap();
                writeln!(block, "pressure_unit = \"bar\"          # gauge").unwrap();
                writeln!(block, "contraction_unit = \"percent\"").unwrap();
                for est in e {
                    writeln!(
                        block,
                        "{} = {:.9}   # {} {}",
                        est.name,
                        est.value,
                        est.unit,
                        fmt_se(est)
                    )
                    .unwrap();
                }
            }
            Law::ChouHannaford => {
                writeln!(block, "[muscle]").unwrap();
                writeln!(block, "rest_length_m = {}", r.nominal_length).unwrap();
                writeln!(
                    block,
                    "thread_length_m = {:.9}   # m {}",
                    e[0].value,
                    fmt_se(&e[0])
                )
                .unwrap();
                writeln!(block, "turns = {:.9}   # {}", e[1].value, fmt_se(&e[1])).unwrap();
            }
            Law::TonduLopez => {
                writeln!(block, "[muscle.tondu_lopez]").unwrap();
                writeln!(
                    block,
                    "rest_radius_m = {:.9}   # m {}",
                    e[0].value,
                    fmt_se(&e[0])
                )
                .unwrap();
                writeln!(
                    block,
                    "rest_braid_angle_deg = {:.9}   # deg {}",
                    e[1].value,
                    fmt_se(&e[1])
                )
                .unwrap();
                writeln!(block, "k = {:.9}   # {}", e[2].value, fmt_se(&e[2])).unwrap();
            }
        }
        if i == best {
            s.push_str(&block);
        } else {
            for line in block.lines() {
                if line.is_empty() || line.starts_with('#') {
                    writeln!(s, "{line}").unwrap();
                } else {
                    writeln!(s, "# {line}").unwrap();
                }
            }
        }
    }
    s
}

fn markdown(map: &ForceMap, results: &[FitResult], options: &FitOptions) -> String {
    let mut s = String::new();
    writeln!(s, "# Force-law identification: {}\n", map.source).unwrap();
    writeln!(
        s,
        "{} points at {} pressure levels; {} with zero force, treated by the {}.",
        map.points.len(),
        map.pressure_levels().len(),
        map.zero_force_points(),
        ZERO_TREATMENT
    )
    .unwrap();
    writeln!(
        s,
        "Levenberg-Marquardt, {} seeded starts (seed {}), tolerances {:e}.\n",
        options.starts, options.seed, options.lm.ftol
    )
    .unwrap();
    writeln!(s, "| law | parameters | RMSE (N) | max error (N) | R | R² | AIC | starts at best | conditioning |").unwrap();
    writeln!(s, "|---|---|---|---|---|---|---|---|---|").unwrap();
    for r in results {
        let params: Vec<String> = r
            .estimates
            .iter()
            .map(|e| format!("{} = {:.5} {}", e.name, e.value, e.unit))
            .collect();
        writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} | {:.6} | {:.6} | {:.2} | {}/{} | {} |",
            r.law.name(),
            params.join(", "),
            r.rmse,
            r.max_error,
            r.r,
            r.r2,
            r.aic,
            r.starts_at_best,
            r.starts,
            conditioning(r)
        )
        .unwrap();
    }
    if let Some(b) = results.get(best_by_aic(results)) {
        writeln!(s, "\nLowest AIC: {}.", b.law.name()).unwrap();
    }
    s
}

fn conditioning(r: &FitResult) -> String {
    let mut s = if r.ill_conditioned {
        format!("ILL-CONDITIONED ({:.1e})", r.condition_number)
    } else {
        format!("ok ({:.1e})", r.condition_number)
    };
    if !r.at_bounds.is_empty() {
        s.push_str(&format!("; at bound: {}", r.at_bounds.join(", ")));
    }
    let outside = r.intervals_outside_bounds();
    if !outside.is_empty() {
        s.push_str(&format!(
            "; NOT DETERMINED: {} (the map does not fix these parameters)",
            outside.join("; ")
        ));
    }
    s
}
