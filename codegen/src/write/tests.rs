//! The writer's tests: names, subfolders, unchanged files, failures that leave nothing behind.

use super::*;

fn file(name: &str, contents: &str) -> GeneratedFile {
    GeneratedFile::new(name, contents)
}

/// Every path under `dir`, relative, sorted, folders with a trailing `/`.
fn tree(dir: &Path) -> Vec<String> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(d).expect("readable") {
            let p = e.expect("entry").path();
            let rel = p
                .strip_prefix(root)
                .expect("under root")
                .display()
                .to_string();
            if p.is_dir() {
                out.push(format!("{rel}/"));
                walk(root, &p, out);
            } else {
                out.push(rel);
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

#[test]
fn refused_names_table() {
    let rows: &[(&[&str], &str)] = &[
        (&[""], "the name is empty"),
        (&["/etc/passwd"], "an absolute path"),
        (&["../x.h"], "a `..` component"),
        (&["c/../../x.h"], "a `..` component"),
        (&["c//x.h"], "an empty path component"),
        (&["c/"], "an empty path component"),
        (&["./x.h"], "a component starting with `.`"),
        (&[".hidden"], "a component starting with `.`"),
        (&["c/.x.h"], "a component starting with `.`"),
        (&["c\\x.h"], "a backslash"),
        (&["x\n.h"], "a control character"),
        (&["c:x.h"], "a `:`"),
        (&["x.h", "x.h"], "the name is given twice"),
        (
            &["c", "c/x.h"],
            "the name is also the folder of another file",
        ),
        (
            &["c/x.h", "c"],
            "the name is also the folder of another file",
        ),
    ];
    for (names, why) in rows {
        let files: Vec<GeneratedFile> = names.iter().map(|n| file(n, "x\n")).collect();
        for replace in [false, true] {
            let root = tempfile::tempdir().expect("temp dir");
            let out = root.path().join("out");
            let e = if replace {
                replace_dir(&out, &files)
            } else {
                write_files(&out, &files)
            }
            .expect_err(&format!("{names:?}"));
            let msg = e.to_string();
            assert!(msg.starts_with("refusing to write `"), "{msg}");
            assert!(msg.contains(why), "{names:?}: {msg}");
            assert!(
                tree(root.path()).is_empty(),
                "{names:?}: {:?}",
                tree(root.path())
            );
        }
    }
    // Allowed: folders, dots inside names, a file beside a folder of similar name.
    let ok = [
        file("c/f64/m.h", "a\n"),
        file("c/f64.txt", "b\n"),
        file("m.tar.gz", ""),
    ];
    assert!(check_names(&ok).is_ok());
}

#[test]
fn subfolders_are_created_and_reported_in_order() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("out");
    let files = [
        file("c/f64/m.h", "h\n"),
        file("c/f64/m.c", "c\n"),
        file("rust/f32/m.rs", "rs\n"),
        file("top.txt", "t\n"),
    ];
    let r = write_files(&out, &files).expect("written");
    let want: Vec<PathBuf> = files.iter().map(|f| out.join(&f.name)).collect();
    assert_eq!(r.written, want);
    assert!(r.unchanged.is_empty());
    assert_eq!(
        tree(&out),
        [
            "c/",
            "c/f64/",
            "c/f64/m.c",
            "c/f64/m.h",
            "rust/",
            "rust/f32/",
            "rust/f32/m.rs",
            "top.txt"
        ]
    );
    for f in &files {
        assert_eq!(
            std::fs::read_to_string(out.join(&f.name)).expect("read"),
            f.contents
        );
    }
    assert_eq!(
        r.to_string(),
        want.iter()
            .map(|p| format!("wrote {}\n", p.display()))
            .collect::<String>()
    );
}

#[cfg(unix)]
#[test]
fn unchanged_files_are_not_rewritten() {
    use std::os::unix::fs::MetadataExt;
    let root = tempfile::tempdir().expect("temp dir");
    let dir = root.path();
    let files = [file("a/same.h", "same\n"), file("changed.c", "old\n")];
    write_files(dir, &files).expect("first");
    let meta = |n: &str| std::fs::metadata(dir.join(n)).expect("exists");
    let (same_ino, same_mtime) = (meta("a/same.h").ino(), meta("a/same.h").mtime_nsec());
    let changed_ino = meta("changed.c").ino();
    let files = [file("a/same.h", "same\n"), file("changed.c", "new\n")];
    let r = write_files(dir, &files).expect("second");
    assert_eq!(r.unchanged, [dir.join("a/same.h")]);
    assert_eq!(r.written, [dir.join("changed.c")]);
    assert_eq!(meta("a/same.h").ino(), same_ino);
    assert_eq!(meta("a/same.h").mtime_nsec(), same_mtime);
    assert_ne!(meta("changed.c").ino(), changed_ino, "replaced by a rename");
    assert_eq!(
        std::fs::read_to_string(dir.join("changed.c")).expect("read"),
        "new\n"
    );
    assert_eq!(
        r.to_string(),
        format!(
            "unchanged {}\nwrote {}\n",
            dir.join("a/same.h").display(),
            dir.join("changed.c").display()
        )
    );
    assert_eq!(tree(dir), ["a/", "a/same.h", "changed.c"]);
}

#[test]
fn failures_leave_nothing_behind() {
    // (files already there, files to write, what the message names)
    let rows: &[(&[&str], &[&str], &str)] = &[
        // The target of the second file is a folder.
        (
            &["b.h/inner.txt"],
            &["new/a.h", "b.h"],
            "b.h: it is a folder",
        ),
        // A file stands where a folder must be created.
        (&["c"], &["a.h", "c/f64/m.h"], "c: it is not a folder"),
    ];
    for (existing, names, why) in rows {
        let root = tempfile::tempdir().expect("temp dir");
        let dir = root.path();
        for e in *existing {
            let p = dir.join(e);
            std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
            std::fs::write(&p, "keep\n").expect("write");
        }
        let before = tree(dir);
        let files: Vec<GeneratedFile> = names.iter().map(|n| file(n, "x\n")).collect();
        let e = write_files(dir, &files).expect_err(why);
        assert!(e.to_string().ends_with(why), "{e}");
        assert!(e.to_string().contains(&dir.display().to_string()), "{e}");
        assert_eq!(tree(dir), before, "{why}");
    }
}

#[test]
fn a_failed_write_leaves_no_temporary_and_no_new_folder() {
    let root = tempfile::tempdir().expect("temp dir");
    let dir = root.path();
    std::fs::write(dir.join("keep.txt"), "keep\n").expect("write");
    // The second file's folder name is too long for the file system: its folder cannot be
    // created after the first file's folders and temporary were.
    let long = format!("{}/b.h", "x".repeat(300));
    let files = [
        file("new/sub/a.h", "a\n"),
        file("keep.txt", "new\n"),
        file(&long, "b\n"),
    ];
    let e = write_files(dir, &files).expect_err("name too long");
    assert!(e.to_string().starts_with("cannot create "), "{e}");
    assert!(e.to_string().contains(&"x".repeat(300)), "{e}");
    assert_eq!(tree(dir), ["keep.txt"]);
    assert_eq!(
        std::fs::read_to_string(dir.join("keep.txt")).expect("read"),
        "keep\n"
    );
}

#[test]
fn replace_dir_swaps_the_whole_folder() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("deep/out");
    let r = replace_dir(&out, &[file("old.txt", "old\n"), file("c/x.h", "x\n")]).expect("first");
    assert_eq!(r.written, [out.join("old.txt"), out.join("c/x.h")]);
    assert_eq!(tree(&out), ["c/", "c/x.h", "old.txt"]);
    let r = replace_dir(&out, &[file("c/f64/m.h", "m\n")]).expect("second");
    assert_eq!(r.written, [out.join("c/f64/m.h")]);
    assert_eq!(tree(&out), ["c/", "c/f64/", "c/f64/m.h"]);
    // Nothing but the folder itself beside it.
    assert_eq!(
        tree(&root.path().join("deep")),
        ["out/", "out/c/", "out/c/f64/", "out/c/f64/m.h"]
    );
}

#[test]
fn replace_dir_keeps_the_old_folder_on_failure() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("out");
    replace_dir(&out, &[file("keep.txt", "keep\n")]).expect("first");
    let rows: &[(&[&str], &str)] = &[
        (&["a.h", "../b.h"], "refusing to write `../b.h`"),
        (&["a", "a/b.h"], "refusing to write `a`"),
    ];
    for (names, want) in rows {
        let files: Vec<GeneratedFile> = names.iter().map(|n| file(n, "x\n")).collect();
        let e = replace_dir(&out, &files).expect_err(want);
        assert!(e.to_string().starts_with(want), "{e}");
        assert_eq!(tree(root.path()), ["out/", "out/keep.txt"]);
    }
    // A file where the folder should be, and folder names that are not folders.
    std::fs::write(root.path().join("plain"), "p\n").expect("write");
    let e = replace_dir(&root.path().join("plain"), &[file("a", "")]).expect_err("file");
    assert!(e.to_string().ends_with("plain: it is not a folder"), "{e}");
    for bad in ["..", "/", ""] {
        let e = replace_dir(Path::new(bad), &[]).expect_err(bad);
        assert!(e.to_string().starts_with("refusing to replace `"), "{e}");
    }
    assert_eq!(tree(root.path()), ["out/", "out/keep.txt", "plain"]);
}

#[test]
fn replace_dir_failure_while_staging_keeps_the_old_folder() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("out");
    replace_dir(&out, &[file("keep.txt", "keep\n")]).expect("first");
    // A name too long for the file system fails in the staging folder.
    let long = "x".repeat(300);
    let e = replace_dir(&out, &[file("a.h", "a\n"), file(&long, "b\n")]).expect_err("long");
    assert!(
        e.to_string()
            .starts_with(&format!("cannot write {}", out.display())),
        "{e}"
    );
    assert_eq!(tree(root.path()), ["out/", "out/keep.txt"]);
    // And into a folder that did not exist: it still does not.
    let fresh = root.path().join("fresh");
    assert!(replace_dir(&fresh, &[file(&long, "b\n")]).is_err());
    assert_eq!(tree(root.path()), ["out/", "out/keep.txt"]);
}

/// A FIFO among the targets is refused without being opened (opening it to compare would block
/// until a writer came); nothing is written.
#[cfg(unix)]
#[test]
fn a_fifo_in_the_way_is_refused_without_blocking() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fifo = dir.path().join("m.c");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if !made.is_ok_and(|s| s.success()) {
        return; // no mkfifo on this system
    }
    let e = write_files(dir.path(), &[file("a.h", "a\n"), file("m.c", "m\n")]).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
    assert_eq!(tree(dir.path()), ["m.c"]);
}

/// A symbolic link among the targets is replaced by the new file; the file it pointed to, here
/// outside the folder, is neither read as the old contents nor written.
#[cfg(unix)]
#[test]
fn a_symbolic_link_is_replaced_not_written_through() {
    let outside = tempfile::tempdir().expect("tempdir");
    let victim = outside.path().join("victim.txt");
    std::fs::write(&victim, "m\n").expect("write");
    let dir = tempfile::tempdir().expect("tempdir");
    std::os::unix::fs::symlink(&victim, dir.path().join("m.c")).expect("symlink");
    let r = write_files(dir.path(), &[file("m.c", "m\n")]).expect("written");
    // Same bytes behind the link, yet written: a link is never taken as the file.
    assert_eq!(r.written, [dir.path().join("m.c")]);
    let meta = std::fs::symlink_metadata(dir.path().join("m.c")).expect("meta");
    assert!(meta.is_file());
    assert_eq!(std::fs::read_to_string(&victim).expect("read"), "m\n");
}

/// New files get the mode an ordinary `create` gives (0666 less the umask), not a temporary's
/// 0600; a replaced file keeps its own mode.
#[cfg(unix)]
#[test]
fn written_files_get_ordinary_permissions() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().expect("tempdir");
    let reference = dir.path().join("reference");
    std::fs::File::create(&reference).expect("create");
    let mode = |p: &Path| std::fs::metadata(p).expect("meta").permissions().mode() & 0o777;
    write_files(dir.path(), &[file("new.h", "n\n")]).expect("written");
    assert_eq!(mode(&dir.path().join("new.h")), mode(&reference));
    let kept = dir.path().join("kept.h");
    std::fs::write(&kept, "old\n").expect("write");
    std::fs::set_permissions(&kept, std::fs::Permissions::from_mode(0o640)).expect("chmod");
    write_files(dir.path(), &[file("kept.h", "new\n")]).expect("written");
    assert_eq!(mode(&kept), 0o640);
    assert_eq!(std::fs::read_to_string(&kept).expect("read"), "new\n");
}

/// Two writers replacing the same folder at once (two `run --out` started together) each stage
/// in a folder of their own: the folder ends up holding exactly one writer's files, complete,
/// and no staging folder is left.
#[test]
fn concurrent_replacements_leave_one_complete_folder() {
    let root = tempfile::tempdir().expect("tempdir");
    let out = root.path().join("out");
    let set = |tag: &str| -> Vec<GeneratedFile> {
        (0..40)
            .map(|i| file(&format!("d{}/f{i}.txt", i % 4), &format!("{tag} {i}\n")))
            .collect()
    };
    for _ in 0..5 {
        std::thread::scope(|s| {
            for tag in ["a", "b"] {
                let (out, files) = (&out, set(tag));
                s.spawn(move || replace_dir(out, &files));
            }
        });
        let names = tree(&out);
        let files: Vec<&String> = names.iter().filter(|n| !n.ends_with('/')).collect();
        assert_eq!(files.len(), 40, "{names:?}");
        let first = std::fs::read_to_string(out.join("d0/f0.txt")).expect("read");
        let tag = first.split(' ').next().expect("tag").to_owned();
        for i in 0..40 {
            let text = std::fs::read_to_string(out.join(format!("d{}/f{i}.txt", i % 4)));
            assert_eq!(text.expect("read"), format!("{tag} {i}\n"));
        }
        assert_eq!(
            tree(root.path())
                .iter()
                .filter(|n| !n.starts_with("out"))
                .count(),
            0
        );
    }
}
