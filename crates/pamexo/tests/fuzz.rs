//! A seeded mutation fuzzer over every input pamexo reads: scenario files, force maps, patient
//! profiles and therapy protocols. Each case takes a valid shipped file and applies 1 to 3
//! mutations (a value replaced by a hostile token, a line deleted, duplicated or added, the text
//! cut short, stray bytes). Every case must end in a value or a clear error that names the
//! file: never a panic. The figures are printed (`--nocapture`) and quoted in the docs.

use pamexo_ident::data::{ForceMap, BUILTIN_CSV};
use pamexo_therapy::session::Protocol;
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TOKENS: &[&str] = &[
    "-1",
    "0",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "nan",
    "inf",
    "-inf",
    "\"x\"",
    "\"\"",
    "[]",
    "{}",
    "true",
    "1e300",
    "-0.0",
    "99999999999",
    "[1, 2]",
    "{ a = 1 }",
    "0.000001",
    "\"fe_ext\"",
    "[\"biceps\"]",
    "1.5",
    "2",
    "-2.5",
];

/// One mutation of `text`.
fn mutate(rng: &mut ChaCha8Rng, text: &str, delimiter: char) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        return text.to_string();
    }
    let i = rng.gen_range(0..lines.len());
    match rng.gen_range(0..7) {
        0 | 1 => {
            // a value replaced by a hostile token
            let tok = TOKENS[rng.gen_range(0..TOKENS.len())];
            let line = &lines[i];
            if let Some((k, _)) = line.split_once('=') {
                lines[i] = format!("{k}= {tok}");
            } else if line.contains(delimiter) {
                let mut cells: Vec<&str> = line.split(delimiter).collect();
                let j = rng.gen_range(0..cells.len());
                cells[j] = tok;
                lines[i] = cells.join(&delimiter.to_string());
            }
        }
        2 => {
            lines.remove(i);
        }
        3 => {
            let l = lines[i].clone();
            lines.insert(i, l);
        }
        4 => lines.insert(i, "bogus_key = 1".into()),
        5 => {
            let keep = rng.gen_range(0..=lines.len());
            lines.truncate(keep);
        }
        _ => {
            let junk = ["\u{feff}", "\0", "\"", "[", "]]", "é", "\t", ";", "=="];
            let l = &mut lines[i];
            let at = l
                .char_indices()
                .map(|(b, _)| b)
                .nth(rng.gen_range(0..=l.chars().count().max(1) - 1))
                .unwrap_or(0);
            l.insert_str(at, junk[rng.gen_range(0..junk.len())]);
        }
    }
    lines.join("\n") + "\n"
}

/// Runs `cases` mutants of `base` through `read`, which returns Ok or the error's text; counts
/// (accepted, refused) and checks every refusal names `origin`.
fn campaign(
    name: &str,
    base: &str,
    delimiter: char,
    cases: usize,
    seed: u64,
    origin: &str,
    read: &dyn Fn(&str) -> Result<(), String>,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut accepted, mut refused) = (0, 0);
    for case in 0..cases {
        let mut text = base.to_string();
        for _ in 0..rng.gen_range(1..=3) {
            text = mutate(&mut rng, &text, delimiter);
        }
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(&text)));
        match outcome {
            Err(_) => panic!("{name} case {case} panicked on:\n{text}"),
            Ok(Ok(())) => accepted += 1,
            Ok(Err(e)) => {
                refused += 1;
                if std::env::var_os("PAMEXO_FUZZ_SHOW").is_some() && e.contains("integrator") {
                    let changed: Vec<&str> = text.lines().filter(|l| !base.contains(*l)).collect();
                    eprintln!("{name} case {case}: {changed:?}");
                }
                assert!(
                    e.contains(origin) && e.len() > origin.len() + 5,
                    "{name} case {case}: the error does not name the file: {e:?}\n{text}"
                );
            }
        }
    }
    eprintln!("fuzz {name}: {cases} mutants, {accepted} accepted, {refused} refused with the file named, 0 panics");
}

#[test]
fn mutated_scenarios_never_panic_and_refusals_name_the_file() {
    let base = pamexo_scenario::presets::text("wrist-paper").unwrap();
    let slowest = std::cell::Cell::new(0.0f64);
    campaign("scenario", &base, ',', 3000, 1, "fuzz.toml", &|t| {
        let s = pamexo_scenario::parse(t, "fuzz.toml").map_err(|e| e.to_string())?;
        // an accepted file also runs: to its end or to a clear integrator error
        let started = std::time::Instant::now();
        let run = pamexo_sim::simulate(&s.simulation, &s.solver);
        slowest.set(slowest.get().max(started.elapsed().as_secs_f64()));
        run.map(|_| ()).map_err(|e| format!("fuzz.toml: {e}"))
    });
    eprintln!("fuzz scenario: slowest accepted run {:.2} s", slowest.get());
}

#[test]
fn mutated_force_maps_never_panic_and_refusals_name_the_file() {
    campaign("force map", BUILTIN_CSV, ',', 3000, 2, "fuzz.csv", &|t| {
        ForceMap::parse(t, "fuzz.csv", None)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn mutated_profiles_and_protocols_never_panic_and_refusals_name_the_file() {
    let profile = pamexo_therapy::profile::builtin("passive").unwrap();
    campaign("profile", profile, ',', 2000, 3, "fuzz.toml", &|t| {
        Profile::parse(t, "fuzz.toml")
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    // explicit settings (no planning) keep the protocol cases fast
    let protocol = "[session]\nprofile = \"passive\"\nperiod_ms = 1.0\npacing = \"fast\"\nprecharge_s = 2.0\nsettle_s = 1.0\n\n[[exercise]]\nname = \"swings\"\nmode2 = { direction = \"extension\", p_init_bar_abs = 6.0, frequency_hz = 0.5, cycles = 2 }\nrepetitions = 1\nrest_s = 0.5\n\n[[exercise]]\nmode1 = { direction = \"flexion\", p_init_bar_abs = 5.0, actuation_time_s = 0.5, hold_time_s = 1.0 }\n\n[[fault]]\nkind = \"leak\"\nat_s = 12.0\nmuscle = \"fe_ext\"\nleak_area_mm2 = 0.2\n";
    campaign("protocol", protocol, ',', 2000, 4, "fuzz.toml", &|t| {
        Protocol::parse(t, "fuzz.toml", None)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}
