//! End-to-end tests of `pamexo sweep` and of `pamexo simulate --set / --no-trace`.

use std::path::Path;
mod common;

use common::{pamexo, stderr};

const GRID: &str = r#"
[sweep]
base = "wrist-paper-ta0.3"
metrics = ["range:theta_fe_deg", "peak_abs:torque_fe_n_m"]

[design]
kind = "grid"

[[design.parameter]]
key = "joints.fe.wrist_stiffness_n_m_per_rad"
values = [0.0, 1.0, 3.0]
"#;

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn a_sweep_writes_one_row_per_point_in_csv_and_parquet() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), GRID).unwrap();
    let out = pamexo(&["sweep", "s.toml", "--out", "t.csv"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let rows = csv_rows(&dir.path().join("t.csv"));
    assert_eq!(
        rows[0],
        [
            "run",
            "joints.fe.wrist_stiffness_n_m_per_rad",
            "range:theta_fe_deg",
            "peak_abs:torque_fe_n_m",
            "status",
            "rhs_evaluations"
        ]
    );
    assert_eq!(rows.len(), 4);
    let range: Vec<f64> = rows[1..].iter().map(|r| r[2].parse().unwrap()).collect();
    assert!(range[2] < range[1] && range[1] < range[0], "{range:?}");
    // the same point through simulate --set gives the same range
    let out = pamexo(
        &[
            "simulate",
            "wrist-paper-ta0.3",
            "--set",
            "joints.fe.wrist_stiffness_n_m_per_rad=3.0",
            "--out",
            "one.csv",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let trace = csv_rows(&dir.path().join("one.csv"));
    let theta: Vec<f64> = trace[1..].iter().map(|r| r[1].parse().unwrap()).collect();
    let r = theta.iter().cloned().fold(f64::MIN, f64::max)
        - theta.iter().cloned().fold(f64::MAX, f64::min);
    assert_eq!(r, range[2]);
    let out = pamexo(
        &["sweep", "s.toml", "--out", "t.parquet", "--threads", "1"],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(dir.path().join("t.parquet")).unwrap();
    assert_eq!(&bytes[..4], b"PAR1");
    assert_eq!(&bytes[bytes.len() - 4..], b"PAR1");
}

#[test]
fn bad_sweeps_exit_2_naming_the_line_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, needles) in [
        (
            "kind.toml",
            GRID.replace("\"grid\"", "\"sobol\""),
            vec!["line 7", "design.kind"],
        ),
        (
            "range.toml",
            GRID.replace("[0.0, 1.0, 3.0]", "[0.0, -1.0]"),
            vec![
                "line 9",
                "point 1",
                "joints.fe.wrist_stiffness_n_m_per_rad = -1",
            ],
        ),
        (
            "metric.toml",
            GRID.replace("range:theta_fe_deg", "range:theta_elbow_deg"),
            vec!["line 4", "theta_elbow_deg"],
        ),
    ] {
        std::fs::write(dir.path().join(name), text).unwrap();
        let out = pamexo(&["sweep", name, "--out", "t.csv"], dir.path());
        assert_eq!(out.status.code(), Some(2), "{name}: {}", stderr(&out));
        for n in needles {
            assert!(
                stderr(&out).contains(n),
                "{name}: {n} not in {}",
                stderr(&out)
            );
        }
        assert!(!dir.path().join("t.csv").exists());
    }
    let out = pamexo(&["sweep", "kind.toml", "--out", "t.txt"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let out = pamexo(
        &[
            "simulate",
            "wrist-paper",
            "--no-trace",
            "--set",
            "muscle.colour=1",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("muscle.colour"), "{}", stderr(&out));
}

#[cfg(unix)]
#[test]
fn an_interrupted_sweep_keeps_the_finished_rows_in_a_valid_file() {
    let dir = tempfile::tempdir().unwrap();
    let long = GRID
        .replace("kind = \"grid\"", "kind = \"lhs\"\nsamples = 20000")
        .replace(
            "values = [0.0, 1.0, 3.0]",
            "distribution = \"uniform\"\nlow = 0.0\nhigh = 3.0",
        );
    std::fs::write(dir.path().join("long.toml"), long).unwrap();
    // interrupted after 1.5 s, or later where a loaded machine was still checking the sweep
    // (then nothing ran and nothing was written, as it says) or had finished only one run
    let mut found = None;
    for wait_ms in [1500, 3000, 6000, 12000] {
        let name = format!("t{wait_ms}.csv");
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_pamexo"))
            .args(["sweep", "long.toml", "--out", &name, "--threads", "1"])
            .current_dir(dir.path())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(wait_ms));
        // SAFETY: kill(2) on the child's own pid with a valid signal number
        assert_eq!(
            unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) },
            0
        );
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
        let path = dir.path().join(&name);
        if stderr(&o).contains("nothing ran, nothing was written") {
            assert!(!path.exists(), "nothing was written");
            eprintln!("interrupted after {wait_ms} ms while still checking the sweep; again");
            continue;
        }
        let rows = csv_rows(&path);
        if rows.len() > 2 {
            found = Some((o, rows));
            break;
        }
        eprintln!(
            "interrupted after {wait_ms} ms with {} finished run(s); again",
            rows.len().saturating_sub(1)
        );
    }
    let (out, rows) = found.expect("one of the runs finished at least two rows");
    assert!(rows.len() > 2 && rows.len() < 20_001, "{} rows", rows.len());
    for (i, r) in rows[1..].iter().enumerate() {
        assert_eq!(r.len(), rows[0].len());
        assert_eq!(
            r[0],
            i.to_string(),
            "the finished rows are the first points, in order"
        );
        assert_eq!(r[4], "ok");
    }
    assert!(
        stderr(&out).contains("finished runs are in"),
        "{}",
        stderr(&out)
    );
}

#[cfg(unix)]
#[test]
fn a_signal_stops_the_check_of_a_huge_design_at_once() {
    // checking 10 million points takes minutes; SIGINT during the check ends it within a second
    let dir = tempfile::tempdir().unwrap();
    let huge = GRID
        .replace(
            "kind = \"grid\"",
            "kind = \"lhs\"\nsamples = 10000000\nseed = 1",
        )
        .replace(
            "values = [0.0, 1.0, 3.0]",
            "distribution = \"uniform\"\nlow = 0.1\nhigh = 5.0",
        );
    std::fs::write(dir.path().join("huge.toml"), huge).unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args(["sweep", "huge.toml", "--out", "t.csv"])
        .current_dir(dir.path())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // past the design's generation (a few seconds), into the check
    std::thread::sleep(std::time::Duration::from_secs(8));
    let sent = std::time::Instant::now();
    // SAFETY: kill(2) on the child's own pid with a valid signal number
    assert_eq!(
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) },
        0
    );
    let o = child.wait_with_output().unwrap();
    let took = sent.elapsed();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .contains("interrupted while checking the sweep: nothing ran, nothing was written"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.path().join("t.csv").exists());
    assert!(took.as_secs_f64() < 5.0, "took {took:?} after the signal");
}
