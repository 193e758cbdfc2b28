//! What a checked `set` of one key costs, part by part, on the wrist-paper preset: the key's
//! section of the typed spec through a TOML value and back (`keys::set_f64`: the file's type
//! and key checks) and the compile (the range checks). Best of 7 rounds of 2,000, a floor for
//! this machine.
//!
//!     cargo run --release -p pamexo-scenario --example set_cost

use std::hint::black_box;
use std::time::Instant;

fn best_of(rounds: usize, n: usize, mut f: impl FnMut(usize)) -> f64 {
    (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for i in 0..n {
                f(i);
            }
            t.elapsed().as_secs_f64() / n as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let spec = pamexo_scenario::load("wrist-paper").expect("preset").0.spec;
    let key = "joints.fe.wrist_stiffness_n_m_per_rad";
    let compile = best_of(7, 2_000, |_| {
        black_box(
            pamexo_scenario::compile(black_box(spec.clone()), "wrist-paper").expect("compile"),
        );
    });
    let clone = best_of(7, 2_000, |_| {
        black_box(spec.clone());
    });
    let round_trip = best_of(7, 2_000, |i| {
        let v = 0.3 + i as f64 * 1e-6;
        black_box(pamexo_scenario::keys::set_f64(&spec, key, v).expect("set"));
    });
    println!(
        "the compile (range checks, the model): {:.1} µs, of which the spec's clone {:.1} µs",
        compile * 1e6,
        clone * 1e6
    );
    println!(
        "the key's section through a TOML value and back (keys::set_f64): {:.1} µs",
        round_trip * 1e6
    );
}
