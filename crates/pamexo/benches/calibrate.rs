//! `cargo bench --bench calibrate`: the global calibration of the wrist against the paper.
//!
//! 1. Throughput: evaluations of every experiment of Sect. 7 (one objective value) per second on
//!    1 and 2 worker threads, on the same 32 Latin-hypercube points of the default box,
//!    interleaved (1, 2, 1, 2, ...) and repeated; median and spread.
//! 2. The full default calibration from the generic start (`pamexo calibrate`), wall time on
//!    all cores (goal: under 5 minutes on a 2-core machine), and its count. With
//!    `PAMEXO_BENCH_QUICK=1` the search is cut to a tenth (a smoke run, not the goal).

use pamexo_repro::calibrate::{
    calibrate_paper, default_parameters, generic_start, latin_hypercube, GlobalOptions,
    PaperObjective,
};
use pamexo_repro::PaperResults;
use pamexo_scenario::keys;
use rayon::prelude::*;
use std::time::Instant;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool")
}

fn summary(v: &mut [f64]) -> String {
    v.sort_by(f64::total_cmp);
    format!(
        "median {:.1}, min {:.1}, max {:.1}",
        v[v.len() / 2],
        v[0],
        v[v.len() - 1]
    )
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let paper = PaperResults::shipped();
    let params = default_parameters();
    let mut spec = pamexo_repro::Setup::shipped().spec;
    for (k, v) in generic_start() {
        spec = keys::set_f64(&spec, k, v).expect("a default key");
    }
    let mut tight = spec.clone();
    tight.solver.rtol = GlobalOptions::default().rtol;
    let objective = PaperObjective::new(&tight, &params, &paper);
    let points = latin_hypercube(&params, 32, 7);

    let reps = if quick { 2 } else { 5 };
    let (mut one, mut two) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        for (threads, out) in [(1, &mut one), (2, &mut two)] {
            let t0 = Instant::now();
            let n = pool(threads).install(|| {
                points
                    .par_iter()
                    .map(|p| objective.evaluate(p).score.within)
                    .count()
            });
            out.push(n as f64 / t0.elapsed().as_secs_f64());
        }
    }
    let ratio: Vec<f64> = two.iter().zip(&one).map(|(b, a)| b / a).collect();
    println!(
        "evaluations per second, 1 thread: {} ({reps} runs of 32)",
        summary(&mut one)
    );
    println!("evaluations per second, 2 threads: {}", summary(&mut two));
    println!("speed-up 2 / 1 threads: {}", summary(&mut ratio.clone()));

    let mut options = GlobalOptions::default();
    if quick {
        options.samples /= 10;
        options.generations /= 10;
        options.polish = 1;
        options.max_iterations = 2;
    }
    let t0 = Instant::now();
    let c = calibrate_paper(&spec, &params, &paper, &options, &|_| {}).expect("a calibration");
    let wall = t0.elapsed().as_secs_f64();
    let s = c.score.expect("a paper score");
    println!(
        "full calibration ({} samples, {} generations, {} polished): {wall:.1} s wall on {} threads, {} evaluations ({:.1} per second), {} of 41 rows within, {} trends (goal: under 300 s){}",
        options.samples,
        options.generations,
        options.polish,
        rayon::current_num_threads(),
        c.evaluations,
        c.evaluations as f64 / wall,
        s.within,
        s.trends,
        if quick { " [quick: not the goal's setting]" } else { "" }
    );
}
