//! Fit the Sarosi force law (the paper's Eq. 3) to a force map and print the coefficients:
//! `cargo run --release -p pamexo --example fit [map.csv]` (default: the shipped DMSP-10-250).

use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
use pamexo_ident::{fit, FitOptions, Law};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let map = match std::env::args().nth(1) {
        Some(path) => ForceMap::read(std::path::Path::new(&path), None)?,
        None => ForceMap::parse(BUILTIN_CSV, "dmsp-10-250 (built in)", None)?,
    };
    let r = fit(&map, Law::Sarosi, &FitOptions::default())?;
    println!(
        "{}: {} points, R² = {:.5}, rmse = {:.2} N",
        map.source, r.points, r.r2, r.rmse
    );
    for e in &r.estimates {
        match e.ci95 {
            Some((lo, hi)) => println!(
                "  {} = {:.6} {}  (95 %: {lo:.6} .. {hi:.6})",
                e.name, e.value, e.unit
            ),
            None => println!(
                "  {} = {:.6} {}  (no interval: singular)",
                e.name, e.value, e.unit
            ),
        }
    }
    Ok(())
}
