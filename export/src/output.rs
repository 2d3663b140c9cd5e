//! Atomic output: a directory (or file) appears whole or not at all, and is never half-replaced.
//!
//! Files are written into a temporary sibling and `fsync`ed, then renamed into
//! place. Replacing an existing directory moves it aside first and deletes it
//! only after the new one is in place, so a failure at any point leaves either
//! the old or the new contents.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{ExportError, Result};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Io {
        path: path.to_owned(),
        source,
    }
}

fn sibling(target: &Path, tag: &str) -> Result<PathBuf> {
    let name = target.file_name().ok_or_else(|| ExportError::Io {
        path: target.to_owned(),
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "output path has no final component",
        ),
    })?;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let mut tmp = std::ffi::OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".{tag}-{}-{nanos}", std::process::id()));
    Ok(target.with_file_name(tmp))
}

fn write_synced(mut f: fs::File, path: &Path, bytes: &[u8]) -> Result<()> {
    f.write_all(bytes).map_err(io(path))?;
    f.sync_all().map_err(io(path))
}

fn parent_of(target: &Path) -> &Path {
    match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes `files` (relative path, bytes) as the directory `dir`.
///
/// If `dir` exists it is replaced only when `overwrite` is set; otherwise
/// [`ExportError::OutputExists`] is returned and nothing is touched.
pub fn write_dir(dir: &Path, files: &[(PathBuf, Vec<u8>)], overwrite: bool) -> Result<()> {
    if dir.exists() && !overwrite {
        return Err(ExportError::OutputExists {
            path: dir.to_owned(),
        });
    }
    let parent = parent_of(dir);
    fs::create_dir_all(parent).map_err(io(parent))?;
    let tmp = sibling(dir, "tmp")?;
    let (_, _token) =
        crate::temporaries::create(|| fs::create_dir(&tmp).map(|()| ((), tmp.clone())))
            .map_err(io(&tmp))?;
    let staged = (|| {
        for (rel, bytes) in files {
            let path = tmp.join(rel);
            if let Some(p) = path.parent() {
                fs::create_dir_all(p).map_err(io(p))?;
            }
            write_synced(fs::File::create(&path).map_err(io(&path))?, &path, bytes)?;
        }
        Ok(())
    })();
    if let Err(e) = staged {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if dir.exists() {
        let old = sibling(dir, "old")?;
        let _aside = crate::temporaries::set_aside(&old, dir);
        if let Err(e) = fs::rename(dir, &old).map_err(io(dir)) {
            let _ = fs::remove_dir_all(&tmp);
            return Err(e);
        }
        if let Err(e) = fs::rename(&tmp, dir).map_err(io(dir)) {
            // Put the old directory back; the new one is discarded.
            let _ = fs::rename(&old, dir);
            let _ = fs::remove_dir_all(&tmp);
            return Err(e);
        }
        fs::remove_dir_all(&old).map_err(io(&old))
    } else {
        fs::rename(&tmp, dir).map_err(|e| {
            let _ = fs::remove_dir_all(&tmp);
            io(dir)(e)
        })
    }
}

/// Writes one file atomically (temporary sibling, `fsync`, rename).
pub fn write_file(path: &Path, bytes: &[u8], overwrite: bool) -> Result<()> {
    if path.exists() && !overwrite {
        return Err(ExportError::OutputExists {
            path: path.to_owned(),
        });
    }
    let parent = parent_of(path);
    fs::create_dir_all(parent).map_err(io(parent))?;
    let tmp = sibling(path, "tmp")?;
    let (f, _token) =
        crate::temporaries::create(|| fs::File::create(&tmp).map(|f| (f, tmp.clone())))
            .map_err(io(&tmp))?;
    if let Err(e) = write_synced(f, &tmp, bytes) {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    fs::rename(&tmp, path).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        io(path)(e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn files(text: &str) -> Vec<(PathBuf, Vec<u8>)> {
        vec![
            (PathBuf::from("a.txt"), text.into()),
            (PathBuf::from("src/b.txt"), b"b".to_vec()),
        ]
    }

    #[test]
    fn creates_and_refuses_to_overwrite() {
        let t = tempfile::tempdir().unwrap();
        let d = t.path().join("out");
        write_dir(&d, &files("one"), false).unwrap();
        assert!(matches!(
            write_dir(&d, &files("two"), false),
            Err(ExportError::OutputExists { .. })
        ));
        assert_eq!(fs::read_to_string(d.join("a.txt")).unwrap(), "one");
        write_dir(&d, &files("three"), true).unwrap();
        assert_eq!(fs::read_to_string(d.join("a.txt")).unwrap(), "three");
        // No temporaries left behind.
        assert_eq!(fs::read_dir(t.path()).unwrap().count(), 1);
    }

    #[test]
    fn failed_staging_leaves_nothing() {
        let t = tempfile::tempdir().unwrap();
        let d = t.path().join("out");
        // A file path that escapes into a directory that is a file fails mid-way.
        let bad = vec![
            (PathBuf::from("a.txt"), b"x".to_vec()),
            (PathBuf::from("a.txt/nested"), b"y".to_vec()),
        ];
        assert!(write_dir(&d, &bad, false).is_err());
        assert_eq!(fs::read_dir(t.path()).unwrap().count(), 0);
    }
}
