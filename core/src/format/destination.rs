//! Output paths checked before any work: every subcommand checks each path it will write
//! before it reads an input or runs a step, with one rule, so a typo in `--out` costs a
//! message and not a whole run (or, for `--checkpoint`, the state at the moment it is needed).
//!
//! The rule: the folder that will hold an output must exist and take a new file. A file
//! output (`--out final.txt`, `--trace`, `--checkpoint`, ...) must not be a folder; a folder
//! output (`render --out frames/`, `sweep --out study/`) may be made by the subcommand, but
//! only itself: its parent must exist, as a file output's folder must. Nothing makes a chain
//! of missing folders, which is how a typo in a path's middle becomes a stray tree.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// The folder that holds `path` (`.` for a bare file name).
fn holder(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn refuse(option: &str, path: &Path, why: String) -> Error {
    Error::Unwritable(format!("cannot write {option} {}: {why}", path.display()))
}

/// Whether a new file can be made in the folder `dir`: made and removed at once, since
/// permission bits do not tell the whole story (read-only mounts, ACLs, root).
fn takes_files(dir: &Path) -> std::io::Result<()> {
    let probe = dir.join(format!(".collide-probe.tmp{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)?;
    std::fs::remove_file(&probe)
}

/// `dir` exists, is a folder and takes new files; otherwise the error for `option path`.
fn writable_folder(option: &str, path: &Path, dir: &Path) -> Result<()> {
    match std::fs::metadata(dir) {
        Err(_) => Err(refuse(
            option,
            path,
            format!("the folder {} does not exist", dir.display()),
        )),
        Ok(m) if !m.is_dir() => Err(refuse(
            option,
            path,
            format!("{} is a file, not a folder", dir.display()),
        )),
        Ok(_) => takes_files(dir).map_err(|e| {
            refuse(
                option,
                path,
                format!("the folder {} takes no new file ({e})", dir.display()),
            )
        }),
    }
}

/// The file output of `option` (e.g. `--out`) can be written at `path`: its folder exists
/// and takes a new file, and `path` is not a folder. `-` (standard output) always can, and so
/// can a device or a named pipe (`/dev/null`), which is written in place.
pub fn check_file(option: &str, path: &Path) -> Result<()> {
    if path.as_os_str() == "-" {
        return Ok(());
    }
    if path.is_dir() {
        return Err(refuse(
            option,
            path,
            "it is a folder; name a file in it".into(),
        ));
    }
    if path.file_name().is_none() {
        return Err(refuse(option, path, "it names no file".into()));
    }
    match super::atomic::place(path) {
        // A device or pipe is written in place: no file is made beside it.
        super::atomic::Place::Direct => Ok(()),
        super::atomic::Place::Beside(real) => writable_folder(option, path, &holder(&real)),
    }
}

/// The folder output of `option` can be written at `path`: a folder that takes new files,
/// or a name not yet taken in a folder that exists (the subcommand makes it).
pub fn check_folder(option: &str, path: &Path) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => writable_folder(option, path, path),
        Ok(_) => Err(refuse(option, path, "it is a file, not a folder".into())),
        Err(_) => writable_folder(option, path, &holder(path)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_rule_for_files_and_folders() {
        let dir = std::env::temp_dir().join(format!("collide-dest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("a.txt");
        std::fs::write(&file, "x").unwrap();
        assert!(check_file("--out", &dir.join("new.txt")).is_ok());
        assert!(
            check_file("--out", &file).is_ok(),
            "an existing file is replaced"
        );
        assert!(check_file("--out", Path::new("-")).is_ok());
        let e = check_file("--out", &dir.join("nofolder/final.txt")).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "cannot write --out {0}/nofolder/final.txt: the folder {0}/nofolder does not exist",
                dir.display()
            )
        );
        let e = check_file("--trace", &dir).unwrap_err().to_string();
        assert!(e.contains("it is a folder"), "{e}");
        let e = check_file("--out", &file.join("x"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("is a file, not a folder"), "{e}");
        // A folder output: an existing folder, or a new one in an existing folder.
        assert!(check_folder("--out", &dir).is_ok());
        assert!(check_folder("--out", &dir.join("frames")).is_ok());
        let e = check_folder("--out", &dir.join("a/b"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not exist"), "{e}");
        let e = check_folder("--out", &file).unwrap_err().to_string();
        assert!(e.contains("it is a file"), "{e}");
        // The probe leaves nothing behind.
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
