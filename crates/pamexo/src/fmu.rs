//! `pamexo fmu`: a scenario (with `--set` keys) -> an FMI 2.0 co-simulation FMU.

use crate::output::Outputs;
use crate::Failure;
use std::path::{Path, PathBuf};

/// Arguments of `pamexo fmu`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A scenario file (TOML), or the name of a built-in preset (see `pamexo presets`).
    pub scenario: String,
    /// Where to write the FMU (`.fmu`).
    #[arg(long)]
    pub out: PathBuf,
    /// Set a scenario key first, `key=value` (as `pamexo simulate --set`). Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// The FMU's linux64 binary, `libpamexo_fmu.so` (default: beside this program, or
    /// $PAMEXO_FMU_BINARY).
    #[arg(long)]
    pub binary: Option<PathBuf>,
    /// Replace an existing --out file.
    #[arg(long)]
    pub force: bool,
}

/// Where the FMU's binary is: --binary, $PAMEXO_FMU_BINARY, or beside this executable (cargo
/// builds `libpamexo_fmu.so` into the same target directory).
fn binary_path(arg: Option<&Path>) -> Result<PathBuf, Failure> {
    if let Some(p) = arg {
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("PAMEXO_FMU_BINARY") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe()
        .map_err(|e| Failure::run(format!("cannot find this program's own path: {e}")))?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    // integration tests run the program from target/<profile>/, the library is built there too
    let candidates = [
        dir.join("libpamexo_fmu.so"),
        dir.join("../libpamexo_fmu.so"),
    ];
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
        Failure::input(format!(
            "the FMU's binary libpamexo_fmu.so is not beside {} (build it with `cargo build --release -p pamexo-fmu`, then pass --binary PATH or set PAMEXO_FMU_BINARY)",
            exe.display()
        ))
    })
}

/// Runs the command.
pub fn run(args: &Args) -> Result<(), Failure> {
    if args.out.extension().and_then(|e| e.to_str()) != Some("fmu") {
        return Err(Failure::input(format!(
            "--out {}: an FMU's name ends in .fmu",
            args.out.display()
        )));
    }
    Outputs::check_targets(&[("--out", args.out.as_path())], args.force)?;
    let (scenario, text) = crate::simulate::load_text_with_sets(&args.scenario, &args.sets)?;
    let path = binary_path(args.binary.as_deref())?;
    let binary = std::fs::read(&path).map_err(|e| {
        Failure::input(format!(
            "{}: cannot read the FMU's binary: {e}",
            path.display()
        ))
    })?;
    if !binary.starts_with(b"\x7fELF") {
        return Err(Failure::input(format!(
            "{}: not an ELF shared library (the FMU needs the linux64 libpamexo_fmu.so)",
            path.display()
        )));
    }
    let mut zip = std::io::Cursor::new(Vec::new());
    pamexo_fmu::write_fmu(&scenario, &text, &binary, &mut zip).map_err(Failure::run)?;
    let bytes = zip.into_inner();
    crate::output::write_whole(&args.out, &bytes)?;
    let n = pamexo_fmu::vars::variables(&scenario).map_err(Failure::run)?;
    let count = |f: fn(&pamexo_fmu::vars::Kind) -> bool| n.iter().filter(|v| f(&v.kind)).count();
    crate::console::note!(
        "{}: FMI 2.0 co-simulation FMU of {} written: {} inputs (valve states), {} outputs, {} parameters; linux64 binary {}",
        args.out.display(),
        scenario.name,
        count(|k| matches!(k, pamexo_fmu::vars::Kind::Input(_))),
        count(|k| matches!(k, pamexo_fmu::vars::Kind::Output(_))),
        count(|k| matches!(k, pamexo_fmu::vars::Kind::Real(_) | pamexo_fmu::vars::Kind::Integer(_))),
        path.display()
    );
    Ok(())
}
