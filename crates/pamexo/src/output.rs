//! Writing result files safely: everything goes to a temporary file in the target's directory
//! and is renamed into place only when complete, so a failure never leaves a partial file; an
//! existing file is replaced only with `--force`.

use crate::Failure;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Files to write together: either all land or none.
#[derive(Default)]
pub struct Outputs {
    staged: Vec<(tempfile::NamedTempFile, PathBuf)>,
}

impl Outputs {
    /// Checks that `path` may be written: refusing to replace an existing file unless `force`,
    /// and anything but a regular file (a directory, a device, a pipe, a symbolic link) even
    /// with it.
    pub fn check_target(path: &Path, force: bool) -> Result<(), Failure> {
        if path.is_dir() {
            return Err(Failure::input(format!(
                "{}: is a directory, expected a file path",
                path.display()
            )));
        }
        if let Ok(meta) = std::fs::symlink_metadata(path) {
            if !meta.file_type().is_file() {
                return Err(Failure::input(format!(
                    "{}: exists and is not a regular file (a link, a device or a pipe); pamexo replaces only regular files",
                    path.display()
                )));
            }
            if !force {
                return Err(Failure::input(format!(
                    "{}: exists; pass --force to replace it",
                    path.display()
                )));
            }
        }
        Ok(())
    }

    /// Checks every output of a command (flag, path) with [`Outputs::check_target`] and that no
    /// two of them resolve to the same file.
    pub fn check_targets(targets: &[(&str, &Path)], force: bool) -> Result<(), Failure> {
        for (i, (flag, path)) in targets.iter().enumerate() {
            Self::check_target(path, force)?;
            if let Some((other, _)) = targets[..i].iter().find(|(_, p)| same_file(p, path)) {
                return Err(Failure::input(format!(
                    "{flag} {} and {other} name the same file; give them different paths",
                    path.display()
                )));
            }
        }
        Ok(())
    }

    /// Stages `path` with the bytes written by `write`.
    pub fn stage(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<(), Failure> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !dir.is_dir() {
            return Err(Failure::input(format!(
                "{}: the directory {} does not exist",
                path.display(),
                dir.display()
            )));
        }
        let mut tmp = tempfile::Builder::new()
            .prefix(".pamexo-")
            .suffix(".tmp")
            .tempfile_in(&dir)
            .map_err(|e| {
                Failure::run(format!(
                    "{}: cannot create a temporary file: {e}",
                    dir.display()
                ))
            })?;
        {
            let mut w = std::io::BufWriter::new(tmp.as_file_mut());
            write(&mut w)
                .and_then(|_| w.flush())
                .map_err(|e| Failure::run(format!("{}: write failed: {e}", path.display())))?;
        }
        readable(tmp.path(), 0o644);
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Renames every staged file into place.
    pub fn commit(self) -> Result<(), Failure> {
        for (tmp, path) in self.staged {
            tmp.persist(&path).map_err(|e| {
                Failure::run(format!(
                    "{}: cannot move the result into place: {e}",
                    path.display()
                ))
            })?;
        }
        Ok(())
    }
}

/// Whether two output paths resolve to the same file (through `.`, `..` and links of their
/// directories).
fn same_file(a: &Path, b: &Path) -> bool {
    let canon = |p: &Path| {
        let dir = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        dir.canonicalize()
            .ok()
            .map(|d| d.join(p.file_name().unwrap_or_default()))
    };
    match (canon(a), canon(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// Checks that `dir` may receive results: absent, empty, or `force`.
pub fn check_dir_target(dir: &Path, force: bool) -> Result<(), Failure> {
    if dir.exists() {
        if !dir.is_dir() {
            return Err(Failure::input(format!(
                "{}: exists and is not a directory",
                dir.display()
            )));
        }
        let non_empty = std::fs::read_dir(dir)
            .map_err(|e| Failure::input(format!("{}: cannot read: {e}", dir.display())))?
            .next()
            .is_some();
        if non_empty && !force {
            return Err(Failure::input(format!(
                "{}: exists and is not empty; pass --force to write into it",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// Builds a directory of results in a temporary sibling and moves it into place only when
/// `fill` succeeded: a failure leaves nothing behind.
pub fn stage_dir(
    dir: &Path,
    force: bool,
    fill: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<(), Failure> {
    check_dir_target(dir, force)?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(Failure::input(format!(
            "{}: the directory {} does not exist",
            dir.display(),
            parent.display()
        )));
    }
    let tmp = tempfile::Builder::new()
        .prefix(".pamexo-")
        .tempdir_in(&parent)
        .map_err(|e| {
            Failure::run(format!(
                "{}: cannot create a temporary directory: {e}",
                parent.display()
            ))
        })?;
    fill(tmp.path()).map_err(|e| Failure::run(format!("{}: {e}", dir.display())))?;
    readable(tmp.path(), 0o755);
    if !dir.exists() {
        let staged = tmp.keep();
        std::fs::rename(&staged, dir).map_err(|e| {
            let _ = std::fs::remove_dir_all(&staged);
            Failure::run(format!(
                "{}: cannot move the results into place: {e}",
                dir.display()
            ))
        })?;
    } else {
        for entry in std::fs::read_dir(tmp.path()).map_err(|e| Failure::run(e.to_string()))? {
            let entry = entry.map_err(|e| Failure::run(e.to_string()))?;
            std::fs::rename(entry.path(), dir.join(entry.file_name())).map_err(|e| {
                Failure::run(format!(
                    "{}: cannot move {:?} into place: {e}",
                    dir.display(),
                    entry.file_name()
                ))
            })?;
        }
    }
    Ok(())
}

/// Temporary files and directories are created private (0600 / 0700); results are ordinary
/// files, so they get the usual permissions before they move into place.
fn readable(path: &Path, mode: u32) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode));
    }
    #[cfg(not(unix))]
    let _ = (path, mode);
}
