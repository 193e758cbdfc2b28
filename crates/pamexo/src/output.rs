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
        // registered before it is written: a signal while it is written removes it too
        crate::cleanup::register(tmp.path());
        let written = {
            let mut w = std::io::BufWriter::new(tmp.as_file_mut());
            write(&mut w).and_then(|_| w.flush())
        };
        if let Err(e) = written {
            crate::cleanup::unregister(tmp.path());
            return Err(Failure::run(format!(
                "{}: write failed: {}",
                path.display(),
                io_message(path, &e)
            )));
        }
        readable(tmp.path(), 0o644);
        self.staged.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Renames every staged file into place.
    pub fn commit(self) -> Result<(), Failure> {
        for (tmp, path) in self.staged {
            crate::cleanup::unregister(tmp.path());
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

/// Writes `bytes` to `path` through a temporary file beside it, renamed into place: a failed
/// write (a full disk) leaves no partial file, and whatever was at `path` before stays.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    let mut o = Outputs::default();
    o.stage(path, |w| w.write_all(bytes))?;
    o.commit()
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

/// Builds a directory of results in a temporary sibling and swaps it into place only when
/// `fill` succeeded: a failure leaves nothing behind, and the old folder is replaced as a whole
/// (renamed aside, the new one renamed in, the old one removed). With `force` an existing
/// folder is replaced only when everything in it is a regular file that the new results also
/// hold (what pamexo wrote there before); anything else in it is refused, never deleted. A
/// target that is a symbolic link to a folder is resolved, so the swap happens beside the real
/// folder (on its own disk) and the link stays.
pub fn stage_dir(
    dir: &Path,
    force: bool,
    fill: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<(), Failure> {
    check_dir_target(dir, force)?;
    let target = if dir.is_dir() {
        dir.canonicalize()
            .map_err(|e| Failure::input(format!("{}: cannot resolve: {e}", dir.display())))?
    } else {
        dir.to_path_buf()
    };
    let parent = match target.parent() {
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
    crate::cleanup::register(tmp.path());
    let filled = fill(tmp.path()).map_err(|e| Failure::run(io_message(dir, &e)));
    let result = filled.and_then(|()| {
        readable(tmp.path(), 0o755);
        if target.exists() {
            holds_only(&target, &entry_names(tmp.path())?, "these results")?;
            swap_in(tmp.path(), &target)
        } else {
            std::fs::rename(tmp.path(), &target).map_err(|e| {
                Failure::run(format!(
                    "{}: cannot move the results into place: {}",
                    dir.display(),
                    io_message(dir, &e)
                ))
            })
        }
    });
    crate::cleanup::unregister(tmp.path());
    result
}

/// The names of the entries of folder `d`.
fn entry_names(d: &Path) -> Result<Vec<std::ffi::OsString>, Failure> {
    std::fs::read_dir(d)
        .and_then(|it| it.map(|e| e.map(|e| e.file_name())).collect())
        .map_err(|e| Failure::run(format!("{}: cannot read: {e}", d.display())))
}

/// Refuses `dir` unless every entry in it is a regular file named in `ours` (what `writer`, the
/// command, writes there): `--force` never replaces what pamexo did not write. A missing folder
/// passes.
pub fn holds_only(dir: &Path, ours: &[std::ffi::OsString], writer: &str) -> Result<(), Failure> {
    if !dir.is_dir() {
        return Ok(());
    }
    for name in entry_names(dir)? {
        let regular = std::fs::symlink_metadata(dir.join(&name))
            .map(|m| m.file_type().is_file())
            .unwrap_or(false);
        if !regular || !ours.contains(&name) {
            return Err(Failure::input(format!(
                "{}: holds {name:?}, which {writer} would not write; --force replaces only a folder that holds nothing but pamexo's results of this kind: move it or choose another folder",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// Swaps `staged` in for `target`: the old folder is renamed aside, the new one renamed in,
/// the old one removed; if the second rename fails the old folder is put back.
fn swap_in(staged: &Path, target: &Path) -> Result<(), Failure> {
    let aside = tempfile::Builder::new()
        .prefix(".pamexo-old-")
        .tempdir_in(target.parent().unwrap_or(Path::new(".")))
        .map_err(|e| Failure::run(format!("{}: {e}", target.display())))?
        .keep();
    let _ = std::fs::remove_dir(&aside);
    std::fs::rename(target, &aside).map_err(|e| {
        Failure::run(format!(
            "{}: cannot move the old results aside: {}",
            target.display(),
            io_message(target, &e)
        ))
    })?;
    if let Err(e) = std::fs::rename(staged, target) {
        let _ = std::fs::rename(&aside, target);
        return Err(Failure::run(format!(
            "{}: cannot move the results into place (the old ones are back): {}",
            target.display(),
            io_message(target, &e)
        )));
    }
    let _ = std::fs::remove_dir_all(&aside);
    Ok(())
}

/// An I/O error in words a user can act on: a full disk and a move across disks get their own.
pub fn io_message(path: &Path, e: &std::io::Error) -> String {
    match e.raw_os_error() {
        Some(28) => format!(
            "the disk holding {} is full; nothing was replaced",
            path.display()
        ),
        Some(18) => format!(
            "{} is on another disk than its temporary copy; nothing was replaced",
            path.display()
        ),
        _ => e.to_string(),
    }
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
