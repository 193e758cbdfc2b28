//! Fits on the shipped measured map and on synthetic maps with known coefficients.

use pamexo_ident::data::{ForceMap, Point};
use pamexo_ident::{fit, FitOptions, Law};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DMSP: &str = include_str!("../../../data/dmsp-10-250-force-map.csv");

fn dmsp() -> ForceMap {
    ForceMap::parse(DMSP, "dmsp-10-250-force-map.csv", None).unwrap()
}

#[test]
fn sarosi_fits_the_measured_dmsp_map_with_r2_above_0_999() {
    let res = fit(&dmsp(), Law::Sarosi, &FitOptions::default()).unwrap();
    assert!(res.r2 >= 0.999, "R² = {}", res.r2);
    assert!(res.r > 0.9995);
    assert!(
        res.starts_at_best >= 2,
        "more than one start reaches the best cost"
    );
    assert_eq!(res.points, 85);
    assert!(res.zero_force_points > 30);
}

#[test]
fn the_result_does_not_depend_on_the_order_of_the_rows_and_the_seed_reproduces_it() {
    let map = dmsp();
    let a = fit(&map, Law::Sarosi, &FitOptions::default()).unwrap();
    let again = fit(&map, Law::Sarosi, &FitOptions::default()).unwrap();
    assert_eq!(a, again, "same seed, same result, bit for bit");
    let mut shuffled = map.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for i in (1..shuffled.points.len()).rev() {
        let j = rng.gen_range(0..=i);
        shuffled.points.swap(i, j);
    }
    shuffled.points.reverse();
    let b = fit(&shuffled, Law::Sarosi, &FitOptions::default()).unwrap();
    for (x, y) in a.values().iter().zip(b.values()) {
        assert!((x - y).abs() <= 1e-6 * x.abs().max(1e-3), "{x} vs {y}");
    }
    assert!((a.r2 - b.r2).abs() < 1e-12);
}

/// A synthetic Sarosi map on the DMSP grid of pressures and contractions, with Gaussian noise.
fn synthetic(theta: &[f64], sigma: f64, rng: &mut ChaCha8Rng) -> ForceMap {
    let mut points = Vec::new();
    let mut line = 1;
    for p_kpa in [100.0, 200.0, 300.0, 400.0, 500.0, 600.0] {
        for eps in [0.0, 0.03, 0.06, 0.09, 0.12, 0.15] {
            let f = Law::Sarosi.force(theta, 1.0, eps, p_kpa * 1e3);
            // Box-Muller noise
            let (u1, u2): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
            let noise = sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
            let force = (f + noise).max(0.0);
            line += 1;
            points.push(Point {
                pressure: p_kpa * 1e3,
                contraction: eps,
                force,
                line,
            });
        }
    }
    ForceMap {
        points,
        nominal_length: None,
        source: "synthetic".into(),
        notices: Vec::new(),
    }
}

#[test]
fn known_coefficients_are_recovered_inside_their_95_percent_intervals() {
    // a muscle that pulls everywhere on the grid, so every point is informative
    let truth = [-2.0, 150.0, -0.3, -1.5, 90.0, -100.0];
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let (mut inside, mut total) = (0, 0);
    for _ in 0..40 {
        let map = synthetic(&truth, 2.0, &mut rng);
        let res = fit(
            &map,
            Law::Sarosi,
            &FitOptions {
                starts: 4,
                ..FitOptions::default()
            },
        )
        .unwrap();
        for (e, t) in res.estimates.iter().zip(truth) {
            let (lo, hi) = e.ci95.expect("intervals exist");
            total += 1;
            if lo <= t && t <= hi {
                inside += 1;
            }
        }
    }
    let coverage = inside as f64 / total as f64;
    // 95 % intervals: over 240 intervals, coverage far below 0.95 means they are too narrow
    assert!((0.88..=1.0).contains(&coverage), "coverage {coverage}");
}

#[test]
fn noise_free_synthetic_data_give_the_coefficients_back() {
    let truth = [-2.0, 150.0, -0.3, -1.5, 90.0, -100.0];
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let map = synthetic(&truth, 0.0, &mut rng);
    let res = fit(&map, Law::Sarosi, &FitOptions::default()).unwrap();
    for (v, t) in res.values().iter().zip(truth) {
        assert!((v - t).abs() < 1e-6 * t.abs(), "{v} vs {t}");
    }
}

#[test]
fn geometric_laws_fit_with_physical_parameters() {
    let map = dmsp();
    for law in [Law::ChouHannaford, Law::TonduLopez] {
        let res = fit(&map, law, &FitOptions::default()).unwrap();
        assert!(res.r2 > 0.9, "{law:?}: R² = {}", res.r2);
        assert!(res.values().iter().all(|v| *v > 0.0));
        if law == Law::ChouHannaford {
            assert!(res.values()[0] > 0.25, "thread longer than the muscle");
        }
    }
}

#[test]
fn a_single_pressure_is_not_identifiable_for_sarosi() {
    let mut map = dmsp();
    map.points.retain(|p| p.pressure == 650e3);
    let err = fit(&map, Law::Sarosi, &FitOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("single pressure level (650 kPa)") && err.contains("a and b"),
        "{err}"
    );
}

#[test]
fn intervals_that_leave_the_physical_range_are_flagged() {
    use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
    use pamexo_ident::{fit, FitOptions, Law};
    let map = ForceMap::parse(BUILTIN_CSV, "dmsp", None).unwrap();
    let tondu = fit(&map, Law::TonduLopez, &FitOptions::default()).unwrap();
    let flagged = tondu.intervals_outside_bounds();
    assert!(
        flagged.iter().any(|f| f.starts_with("rest_radius")),
        "{flagged:?}"
    );
    let sarosi = fit(&map, Law::Sarosi, &FitOptions::default()).unwrap();
    assert!(sarosi.intervals_outside_bounds().is_empty());
}
