//! Writing generated files (to be replaced by the library's writer).

use gearforge::codegen::GeneratedFile;
use std::path::{Path, PathBuf};

/// Writes `files` into `dir`, each through a temporary then renamed; unchanged files are not
/// rewritten. Returns the report lines.
pub fn write_files(dir: &Path, files: &[GeneratedFile]) -> Result<String, String> {
    for f in files {
        let plain = Path::new(&f.name)
            .file_name()
            .is_some_and(|n| n == f.name.as_str());
        if !plain || f.name.starts_with('.') {
            return Err(format!(
                "refusing to write `{}`: not a plain file name",
                f.name
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut pending: Vec<(PathBuf, PathBuf)> = Vec::new();
    let cleanup = |pending: &[(PathBuf, PathBuf)]| {
        for (tmp, _) in pending {
            let _ = std::fs::remove_file(tmp);
        }
    };
    let mut report = String::new();
    for f in files {
        let target = dir.join(&f.name);
        if std::fs::read(&target).is_ok_and(|b| b == f.contents.as_bytes()) {
            report.push_str(&format!("unchanged {}\n", target.display()));
            continue;
        }
        let tmp = dir.join(format!(".{}.gearforge-tmp", f.name));
        if let Err(e) = std::fs::write(&tmp, &f.contents) {
            let _ = std::fs::remove_file(&tmp);
            cleanup(&pending);
            return Err(format!("cannot write {}: {e}", tmp.display()));
        }
        pending.push((tmp, target));
    }
    for (i, (tmp, target)) in pending.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, target) {
            cleanup(&pending[i..]);
            return Err(format!("cannot write {}: {e}", target.display()));
        }
        report.push_str(&format!("wrote {}\n", target.display()));
    }
    Ok(report)
}

/// Replaces folder `out` with one holding exactly `files`; returns the paths written.
pub fn replace_dir(out: &Path, files: &[GeneratedFile]) -> Result<Vec<String>, String> {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| !n.is_empty() && n != "." && n != "..")
        .ok_or_else(|| format!("--out {} must name a folder", out.display()))?;
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent)
        .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
    let stage = parent.join(format!(".{name}.gearforge-stage"));
    let _ = std::fs::remove_dir_all(&stage);
    let res = (|| -> Result<(), String> {
        for f in files {
            let path = stage.join(&f.name);
            if let Some(p) = path.parent() {
                std::fs::create_dir_all(p)
                    .map_err(|e| format!("cannot create {}: {e}", p.display()))?;
            }
            std::fs::write(&path, &f.contents)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        let old = parent.join(format!(".{name}.gearforge-old"));
        let _ = std::fs::remove_dir_all(&old);
        if out.exists() {
            std::fs::rename(out, &old)
                .map_err(|e| format!("cannot replace {}: {e}", out.display()))?;
        }
        if let Err(e) = std::fs::rename(&stage, out) {
            let _ = std::fs::rename(&old, out);
            return Err(format!("cannot write {}: {e}", out.display()));
        }
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_dir_all(&stage);
        return Err(e);
    }
    Ok(files.iter().map(|f| f.name.clone()).collect())
}
