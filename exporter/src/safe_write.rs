//! Writing a command's output files without harming the user's files.
//!
//! Every file the exporter writes goes through an [`OutputSet`]: each file
//! is first written to a temporary file in its own folder
//! (`.<name>.tmp-<pid>-<n>[.<ext>]`), and only [`OutputSet::commit`] renames
//! them into place, after every file of the set was written. A failure on
//! the way (an encoder error, a full disk, a folder that cannot be made)
//! drops the set, which removes its temporary files and the folders it
//! created: a command leaves all of its outputs or none, never a partial
//! file, and an existing file at an output path is untouched until the
//! rename replaces it whole.
//!
//! [`check_paths`] runs before a command reads or writes anything: it
//! refuses an output that is one of the command's inputs, two outputs that
//! are the same file, and an output that is an existing folder. Paths are
//! compared canonicalized; an output that does not exist yet compares by
//! its deepest existing folder, canonicalized, and the rest of its path.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{Error, Result};

/// An error for a file that could not be written.
pub(crate) fn write_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Write {
        path: path.to_owned(),
        detail: e.to_string(),
    }
}

/// Counts the temporary files of this process, so that names never repeat.
static TEMPORARIES: AtomicUsize = AtomicUsize::new(0);

/// One staged file: its temporary and where it goes.
#[derive(Debug)]
struct Staged {
    temp: PathBuf,
    dest: PathBuf,
}

/// The output files of one command, written to temporaries and renamed
/// into place together ([module docs](self)).
#[derive(Debug, Default)]
pub struct OutputSet {
    /// Written, not yet renamed.
    staged: Vec<Staged>,
    /// Folders this set created, parents first; removed again (when empty)
    /// if the set is dropped without a commit.
    created: Vec<PathBuf>,
    /// Set by a successful commit: keep the folders.
    committed: bool,
}

impl OutputSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// The files staged so far, in order (their final paths).
    pub fn staged(&self) -> impl Iterator<Item = &Path> {
        self.staged.iter().map(|s| s.dest.as_path())
    }

    /// Creates `dir` and its missing parents. The folders it creates are
    /// removed again if the set is dropped without [`commit`](Self::commit)
    /// (and they are empty then).
    pub fn create_dir(&mut self, dir: &Path) -> Result<()> {
        self.make_dir(dir)
            .map_err(|e| write_error(dir, format!("cannot create the folder: {e}")))
    }

    /// [`create_dir`](Self::create_dir), with the OS's error.
    fn make_dir(&mut self, dir: &Path) -> std::io::Result<()> {
        create_dir_recorded(dir, &mut self.created)
    }

    /// Reserves a fresh temporary file beside `dest` (its folder created)
    /// and stages it: [`commit`](Self::commit) renames it to `dest`. The
    /// temporary keeps `dest`'s extension, for writers that pick a format
    /// by it.
    fn temp_for(&mut self, dest: &Path) -> Result<PathBuf> {
        let name = dest
            .file_name()
            .ok_or_else(|| write_error(dest, "not a file name"))?;
        if dest.is_dir() {
            return Err(write_error(dest, "is a folder"));
        }
        let dir = dest.parent().unwrap_or(Path::new(""));
        self.make_dir(dir).map_err(|e| {
            write_error(
                dest,
                format!("cannot create its folder {}: {e}", dir.display()),
            )
        })?;
        let n = TEMPORARIES.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!(".tmp-{}-{n}", std::process::id()));
        if let Some(ext) = dest.extension() {
            temp_name.push(".");
            temp_name.push(ext);
        }
        let temp = dir.join(temp_name);
        // create_new: never take over a file that is already there.
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp)
            .map_err(|e| temporary_error(dest, &temp, e))?;
        self.staged.push(Staged {
            temp: temp.clone(),
            dest: dest.to_owned(),
        });
        Ok(temp)
    }

    /// Stages `bytes` for `dest`.
    pub fn stage(&mut self, dest: &Path, bytes: &[u8]) -> Result<()> {
        self.stage_with(dest, |temp| {
            std::fs::write(temp, bytes).map_err(|e| temporary_error(dest, temp, e))
        })
    }

    /// Stages `dest` by letting `write` write its temporary file (a path
    /// with `dest`'s extension; the file exists, empty, and `write` may
    /// replace it). If `write` fails, the temporary is removed and not
    /// staged.
    pub fn stage_with(
        &mut self,
        dest: &Path,
        write: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<()> {
        let temp = self.temp_for(dest)?;
        let written = write(&temp).and_then(|()| {
            std::fs::File::open(&temp)
                .and_then(|f| f.sync_all())
                .map_err(|e| temporary_error(dest, &temp, e))
        });
        if written.is_err() {
            let _ = std::fs::remove_file(&temp);
            self.staged.pop();
        }
        written
    }

    /// Renames every staged file into place, in the order staged, and
    /// returns their paths. The renames are within one folder each and so
    /// atomic one by one, not as a set: if one fails (the folder vanished
    /// meanwhile), the files renamed before it stay, the error names them,
    /// and the remaining temporaries are removed.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        let mut done: Vec<PathBuf> = Vec::with_capacity(self.staged.len());
        let staged = std::mem::take(&mut self.staged);
        let mut rest = staged.into_iter();
        while let Some(s) = rest.next() {
            if let Err(e) = std::fs::rename(&s.temp, &s.dest) {
                let _ = std::fs::remove_file(&s.temp);
                // The rest goes back to the set, whose drop removes it.
                self.staged.extend(rest);
                self.committed = !done.is_empty();
                let placed: Vec<String> = done.iter().map(|p| p.display().to_string()).collect();
                return Err(write_error(
                    &s.dest,
                    format!(
                        "cannot rename {} into place: {e}; already in place: {}",
                        s.temp.display(),
                        if placed.is_empty() {
                            "none".to_owned()
                        } else {
                            placed.join(", ")
                        }
                    ),
                ));
            }
            done.push(s.dest);
        }
        self.committed = true;
        Ok(done)
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        for s in self.staged.drain(..) {
            let _ = std::fs::remove_file(&s.temp);
        }
        if !self.committed {
            // Children first; remove_dir leaves a folder that is not empty.
            for d in self.created.drain(..).rev() {
                let _ = std::fs::remove_dir(&d);
            }
        }
    }
}

/// Creates `dir` and its missing parents, appending to `created` the
/// folders this call made, parents first (also after a failure part of the
/// way: those that exist then), so that an owner can remove them again,
/// children first, when it gives up (`OutputSet`, `augment`'s folder lock).
pub(crate) fn create_dir_recorded(dir: &Path, created: &mut Vec<PathBuf>) -> std::io::Result<()> {
    if dir.as_os_str().is_empty() || dir.is_dir() {
        return Ok(());
    }
    let mut missing = Vec::new();
    let mut cur = Some(dir);
    while let Some(d) = cur.filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        missing.push(d.to_owned());
        cur = d.parent();
    }
    missing.reverse();
    let made = std::fs::create_dir_all(dir);
    created.extend(missing.into_iter().take_while(|d| d.is_dir()));
    made
}

fn temporary_error(dest: &Path, temp: &Path, e: impl std::fmt::Display) -> Error {
    write_error(dest, format!("temporary file {}: {e}", temp.display()))
}

/// `path` made absolute and canonicalized as far as it exists: the deepest
/// existing ancestor canonicalized, the rest appended with `.` and `..`
/// applied (a folder that does not exist is no link).
pub fn resolve(path: &Path) -> PathBuf {
    use std::path::Component;
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_owned());
    let mut out = PathBuf::new();
    let mut exists = true;
    for c in abs.components() {
        match c {
            Component::CurDir => continue,
            Component::ParentDir if !exists => {
                out.pop();
                continue;
            }
            _ => out.push(c),
        }
        if exists {
            match std::fs::canonicalize(&out) {
                Ok(canonical) => out = canonical,
                Err(_) => exists = false,
            }
        }
    }
    out
}

/// The device and inode of an existing file (a hard link to an input is
/// the input too).
#[cfg(unix)]
fn file_id(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt as _;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn file_id(_path: &Path) -> Option<(u64, u64)> {
    None
}

/// One path of a command, resolved.
struct Named<'a> {
    what: &'a str,
    path: PathBuf,
    id: Option<(u64, u64)>,
}

impl<'a> Named<'a> {
    fn new(what: &'a str, path: &Path) -> Self {
        Self {
            what,
            path: resolve(path),
            id: file_id(path),
        }
    }

    fn same(&self, other: &Named<'_>) -> bool {
        self.path == other.path || (self.id.is_some() && self.id == other.id)
    }
}

/// Refuses, before anything is read or written, an output that is one of
/// the inputs, two outputs that are the same file, and an output that is
/// an existing folder. `inputs` and `outputs` pair a label (`--out`, `the
/// blob`) with a path.
pub fn check_paths<S: AsRef<str>, P: AsRef<Path>>(
    inputs: &[(S, P)],
    outputs: &[(S, P)],
) -> Result<()> {
    let ins: Vec<Named<'_>> = inputs
        .iter()
        .map(|(w, p)| Named::new(w.as_ref(), p.as_ref()))
        .collect();
    let mut outs: Vec<Named<'_>> = Vec::with_capacity(outputs.len());
    for (what, path) in outputs {
        let (what, path) = (what.as_ref(), path.as_ref());
        if path.is_dir() {
            return Err(Error::Write {
                path: path.to_owned(),
                detail: format!("{what} is a folder, not a file; nothing was written"),
            });
        }
        let out = Named::new(what, path);
        if let Some(i) = ins.iter().find(|i| i.same(&out)) {
            return Err(Error::SamePath {
                output: what.to_owned(),
                other: format!("{} (an input)", i.what),
                path: out.path,
            });
        }
        if let Some(o) = outs.iter().find(|o| o.same(&out)) {
            return Err(Error::SamePath {
                output: what.to_owned(),
                other: format!("{} (another output)", o.what),
                path: out.path,
            });
        }
        outs.push(out);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("interaug-safe-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn commit_renames_all_and_drop_removes_all() {
        let d = tmp("commit");
        let (a, b) = (d.join("a.txt"), d.join("sub/b.png"));
        let mut set = OutputSet::new();
        set.stage(&a, b"a").unwrap();
        let t = set.temp_for(&b).unwrap();
        assert_eq!(t.extension().unwrap(), "png");
        assert!(t
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(".b.png.tmp-"));
        assert!(!a.exists());
        assert_eq!(set.commit().unwrap(), [a.clone(), b.clone()]);
        assert_eq!(std::fs::read(&a).unwrap(), b"a");
        assert_eq!(names(&d), ["a.txt", "sub"]);
        assert_eq!(names(&d.join("sub")), ["b.png"]);

        // Dropped: the old file stays, no temporary, no new folder.
        let mut set = OutputSet::new();
        set.stage(&a, b"new").unwrap();
        set.stage(&d.join("new/deeper/c"), b"c").unwrap();
        drop(set);
        assert_eq!(std::fs::read(&a).unwrap(), b"a");
        assert_eq!(names(&d), ["a.txt", "sub"]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn same_paths_are_refused() {
        let d = tmp("paths");
        let input = d.join("in.bin");
        std::fs::write(&input, b"x").unwrap();
        let dotted = d.join("sub/../in.bin");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        let e = check_paths(&[("the blob", &*input)], &[("--out", &*dotted)]).unwrap_err();
        assert!(e.to_string().contains("the blob (an input)"), "{e}");
        let (x, y) = (d.join("new.csv"), d.join("missing/../new.csv"));
        let none: [(&str, &Path); 0] = [];
        let e = check_paths(&none, &[("--out", &*x), ("--csv", &*y)]).unwrap_err();
        assert!(e.to_string().contains("--out (another output)"), "{e}");
        assert!(check_paths(&none, &[("--out", &*d)]).is_err());
        let y = d.join("y");
        assert!(check_paths(&[("in", &*input)], &[("--out", &*x), ("--csv", &*y)]).is_ok());
        let _ = std::fs::remove_dir_all(&d);
    }
}
