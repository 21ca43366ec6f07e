//! Writing generated files: [`write_files`] updates files in a folder all or nothing,
//! [`replace_dir`] replaces a whole folder all or nothing.
//!
//! A file's name is a relative path with `/` between folders (`c/f64/two_wheel.h`); names that
//! could reach outside the folder or hide a file are refused before anything is written:
//! absolute paths, `..`, empty components, components starting with `.`, backslashes and
//! control characters, the same name twice, and a name that is also another name's folder.

use crate::GeneratedFile;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What [`write_files`] or [`replace_dir`] did, path by path (each `dir` joined with the
/// file's name), in the order of the files given.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriteReport {
    /// The files written (created or replaced).
    pub written: Vec<PathBuf>,
    /// The files whose bytes were already the same, left untouched.
    pub unchanged: Vec<PathBuf>,
}

impl fmt::Display for WriteReport {
    /// `unchanged <path>` lines, then `wrote <path>` lines, each ending in a newline.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for p in &self.unchanged {
            writeln!(f, "unchanged {}", p.display())?;
        }
        for p in &self.written {
            writeln!(f, "wrote {}", p.display())?;
        }
        Ok(())
    }
}

/// Why files could not be written. Every message names the offending path; on any error
/// nothing partial is left behind (see [`write_files`] and [`replace_dir`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// A file name that is not a safe relative path.
    #[error("refusing to write `{name}`: {why}")]
    BadName {
        /// The name as given (escaped for the message).
        name: String,
        /// What is wrong with it.
        why: &'static str,
    },
    /// The target of [`replace_dir`] has no folder name of its own (`.`, `..`, `/`, empty).
    #[error("refusing to replace `{}`: it must name a folder", .path.display())]
    BadDir {
        /// The folder given.
        path: PathBuf,
    },
    /// Something other than a file is where a file goes, or other than a folder where a
    /// folder goes.
    #[error("cannot write {}: {what}", .path.display())]
    InTheWay {
        /// The path.
        path: PathBuf,
        /// What is in the way, e.g. `it is a folder`.
        what: &'static str,
    },
    /// A folder could not be created.
    #[error("cannot create {}: {source}", .path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A file (or its temporary) could not be written or moved into place.
    #[error("cannot write {}: {source}", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// The folder of [`replace_dir`] could not be swapped for the new one.
    #[error("cannot replace {}: {source}", .path.display())]
    Replace {
        /// The folder.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
}

/// Checks one name: `Some(why)` when it is refused.
fn name_problem(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        return Some("the name is empty");
    }
    if name.starts_with('/') || Path::new(name).has_root() || Path::new(name).is_absolute() {
        return Some("it is an absolute path");
    }
    if name.contains('\\') {
        return Some("it contains a backslash (folders are separated by `/`)");
    }
    if name.chars().any(char::is_control) {
        return Some("it contains a control character");
    }
    for c in name.split('/') {
        if c.is_empty() {
            return Some("it has an empty path component");
        }
        if c == ".." {
            return Some("it has a `..` component");
        }
        if c.starts_with('.') {
            return Some("it has a component starting with `.`");
        }
        if c.contains(':') {
            return Some("it contains a `:` (a drive or stream on some systems)");
        }
    }
    None
}

/// Refuses unsafe names, duplicates, and a name that is another name's folder.
fn check_names(files: &[GeneratedFile]) -> Result<(), WriteError> {
    let bad = |name: &str, why| WriteError::BadName {
        name: name.escape_debug().to_string(),
        why,
    };
    for (i, f) in files.iter().enumerate() {
        if let Some(why) = name_problem(&f.name) {
            return Err(bad(&f.name, why));
        }
        for g in &files[..i] {
            if g.name == f.name {
                return Err(bad(&f.name, "the name is given twice"));
            }
            let (long, short) = if g.name.len() > f.name.len() {
                (&g.name, &f.name)
            } else {
                (&f.name, &g.name)
            };
            if long
                .strip_prefix(short.as_str())
                .is_some_and(|r| r.starts_with('/'))
            {
                return Err(bad(short, "the name is also the folder of another file"));
            }
        }
    }
    Ok(())
}

/// Creates `dir` and its missing ancestors, recording the folders it created (outermost
/// first) so that they can be removed again.
fn create_dirs(dir: &Path, created: &mut Vec<PathBuf>) -> Result<(), WriteError> {
    let mut missing = Vec::new();
    let mut p = Some(dir);
    while let Some(d) = p.filter(|d| !d.as_os_str().is_empty()) {
        match std::fs::symlink_metadata(d) {
            Ok(m) if m.is_dir() => break,
            // A symbolic link to a folder is followed, as the system does.
            Ok(_) if d.is_dir() => break,
            Ok(_) => {
                return Err(WriteError::InTheWay {
                    path: d.to_owned(),
                    what: "it is not a folder",
                });
            }
            Err(_) => missing.push(d.to_owned()),
        }
        p = d.parent();
    }
    for d in missing.into_iter().rev() {
        std::fs::create_dir(&d).map_err(|source| WriteError::CreateDir {
            path: d.clone(),
            source,
        })?;
        created.push(d);
    }
    Ok(())
}

/// Removes the folders `create_dirs` created (innermost first) if they are empty.
fn remove_created(created: &[PathBuf]) {
    for d in created.iter().rev() {
        let _ = std::fs::remove_dir(d);
    }
}

/// Whether the regular file at `path` holds exactly `contents` (read no further than one byte
/// past their length, so a large file costs no more than the comparison).
fn same_bytes(path: &Path, contents: &[u8]) -> bool {
    use std::io::Read;
    let mut held = Vec::with_capacity(contents.len() + 1);
    std::fs::File::open(path)
        .and_then(|f| f.take(contents.len() as u64 + 1).read_to_end(&mut held))
        .is_ok_and(|_| held == contents)
}

/// A new, empty temporary file in `folder` that will replace `target`: an unpredictable name
/// created exclusively (a planted link is never followed), deleted again when dropped. It gets
/// the mode an ordinary new file gets (0666 less the umask), not a temporary's 0600, or the
/// mode of `target` when that is a regular file already.
pub fn staging_file(folder: &Path, target: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    builder.prefix(".gearforge-").suffix(".tmp");
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let file = builder.tempfile_in(folder)?;
    if let Ok(m) = std::fs::symlink_metadata(target)
        && m.is_file()
    {
        file.as_file().set_permissions(m.permissions())?;
    }
    Ok(file)
}

/// `contents` in a new temporary file in `folder` (deleted again when dropped).
fn temporary(
    folder: &Path,
    target: &Path,
    contents: &str,
) -> Result<tempfile::TempPath, WriteError> {
    let fail = |source| WriteError::Write {
        path: target.to_owned(),
        source,
    };
    let mut file = staging_file(folder, target).map_err(fail)?;
    file.write_all(contents.as_bytes()).map_err(fail)?;
    file.as_file().sync_all().map_err(fail)?;
    Ok(file.into_temp_path())
}

/// Writes `files` into `dir` (created if missing) all or nothing: every changed file goes to
/// a temporary in its target folder first, then all are renamed into place. A file whose
/// bytes are unchanged is not rewritten (its modification time stays). Names are relative
/// paths that may contain folders (`c/f64/two_wheel.h`); names that could reach outside
/// `dir` are refused ([`WriteError::BadName`]).
///
/// On an error before the renames, nothing is changed: no temporary is left and the folders
/// created for the files are removed again. A rename can fail only if the system fails
/// (targets that are folders are refused beforehand); the files renamed before it are then
/// complete new files, the others untouched.
///
/// ```
/// use gearforge_codegen::{GeneratedFile, write_files};
/// let dir = tempfile::tempdir()?;
/// let files = [GeneratedFile::new("c/f64/m.h", "/* m */\n")];
/// let first = write_files(dir.path(), &files)?;
/// assert_eq!(first.written, [dir.path().join("c/f64/m.h")]);
/// let again = write_files(dir.path(), &files)?;
/// assert!(again.written.is_empty() && again.unchanged.len() == 1);
/// assert!(write_files(dir.path(), &[GeneratedFile::new("../m.h", "")]).is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn write_files(dir: &Path, files: &[GeneratedFile]) -> Result<WriteReport, WriteError> {
    check_names(files)?;
    let mut report = WriteReport::default();
    let mut changed = Vec::new();
    for f in files {
        let target = dir.join(&f.name);
        match std::fs::symlink_metadata(&target) {
            Ok(m) if m.is_dir() => {
                return Err(WriteError::InTheWay {
                    path: target,
                    what: "it is a folder",
                });
            }
            // A FIFO, device or socket is neither read (a FIFO would block) nor replaced.
            Ok(m) if !m.is_file() && !m.file_type().is_symlink() => {
                return Err(WriteError::InTheWay {
                    path: target,
                    what: "it is not a regular file (a device, FIFO or socket)",
                });
            }
            // Only a regular file is compared; a symbolic link is replaced by the file itself
            // (the rename never writes through it to a file elsewhere).
            Ok(m) if m.is_file() && same_bytes(&target, f.contents.as_bytes()) => {
                report.unchanged.push(target);
            }
            _ => changed.push((f, target)),
        }
    }
    let mut created = Vec::new();
    let mut pending = Vec::new();
    for (f, target) in changed {
        let folder = target.parent().unwrap_or(dir);
        let staged = create_dirs(folder, &mut created)
            .and_then(|()| temporary(folder, &target, &f.contents));
        match staged {
            Ok(tmp) => pending.push((tmp, target)),
            Err(e) => {
                drop(pending);
                remove_created(&created);
                return Err(e);
            }
        }
    }
    for (tmp, target) in pending {
        // On failure the remaining temporaries are deleted as they are dropped.
        tmp.persist(&target).map_err(|e| WriteError::Write {
            path: target.clone(),
            source: e.error,
        })?;
        report.written.push(target);
    }
    Ok(report)
}

/// Whether `dir` exists as a folder that [`replace_dir`] can replace (`false`: it is absent);
/// an error when something else is in its place. A caller can ask before doing the work whose
/// results would go there.
pub fn replaceable_dir(dir: &Path) -> Result<bool, WriteError> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => Ok(true),
        Ok(_) => Err(WriteError::InTheWay {
            path: dir.to_owned(),
            what: "it is not a folder",
        }),
        Err(_) => Ok(false),
    }
}

/// Replaces the folder `dir` by one holding exactly `files`, all or nothing: the new folder
/// is built in a staging folder beside `dir` (a hidden `.<name>.*` sibling), then swapped into
/// place; the old folder is deleted only after the swap. On any error `dir` is as it was
/// (absent if it was absent) and no staging folder is left. Its parent is created if missing.
/// Every file is reported as written.
///
/// ```
/// use gearforge_codegen::{GeneratedFile, replace_dir};
/// let root = tempfile::tempdir()?;
/// let out = root.path().join("out");
/// replace_dir(&out, &[GeneratedFile::new("old.txt", "old\n")])?;
/// let r = replace_dir(&out, &[GeneratedFile::new("c/m.h", "/* m */\n")])?;
/// assert_eq!(r.written, [out.join("c/m.h")]);
/// assert!(!out.join("old.txt").exists());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn replace_dir(dir: &Path, files: &[GeneratedFile]) -> Result<WriteReport, WriteError> {
    check_names(files)?;
    let name = match dir.file_name() {
        Some(n) => n.to_string_lossy().into_owned(),
        _ => {
            return Err(WriteError::BadDir {
                path: dir.to_owned(),
            });
        }
    };
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let exists = replaceable_dir(dir)?;
    let mut created = Vec::new();
    create_dirs(parent, &mut created)?;
    let hidden = |what: &str| {
        tempfile::Builder::new()
            .prefix(&format!(".{name}.gearforge-{what}-"))
            .tempdir_in(parent)
            .map_err(|source| WriteError::CreateDir {
                path: parent.join(format!(".{name}.gearforge-{what}-*")),
                source,
            })
    };
    let built = hidden("stage").and_then(|stage| {
        let mut report = WriteReport::default();
        for f in files {
            let path = stage.path().join(&f.name);
            if let Some(folder) = path.parent() {
                std::fs::create_dir_all(folder).map_err(|source| WriteError::CreateDir {
                    path: dir.join(&f.name).parent().unwrap_or(dir).to_owned(),
                    source,
                })?;
            }
            std::fs::write(&path, &f.contents).map_err(|source| WriteError::Write {
                path: dir.join(&f.name),
                source,
            })?;
            report.written.push(dir.join(&f.name));
        }
        Ok((stage, report))
    });
    let (stage, report) = match built {
        Ok(b) => b,
        Err(e) => {
            remove_created(&created);
            return Err(e);
        }
    };
    let replace = |source| WriteError::Replace {
        path: dir.to_owned(),
        source,
    };
    if !exists {
        std::fs::rename(stage.path(), dir).map_err(replace)?;
        let _ = stage.keep();
        return Ok(report);
    }
    // The old folder moves into a hidden holder (deleted with it at the end) so that it can
    // be moved back if the new one cannot take its place.
    let holder = hidden("old")?;
    let old = holder.path().join(&name);
    std::fs::rename(dir, &old).map_err(replace)?;
    if let Err(e) = std::fs::rename(stage.path(), dir) {
        let _ = std::fs::rename(&old, dir);
        return Err(replace(e));
    }
    let _ = stage.keep();
    drop(holder);
    Ok(report)
}

#[cfg(test)]
mod tests;
