//! Atomic file output: every writer in facecap goes through [`write_atomic`], so a crash or an
//! error midway never leaves a half-written model, table or `.pts` under the final name.
//!
//! A process killed between creating and renaming its temporary file leaves it behind; the next
//! write of the same path removes such leftovers of dead processes ([`remove_stale_temporaries`]).

use crate::{Error, Result};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary name in the same folder as `path` (so the rename stays on one file system),
/// unique per process and call.
fn temp_name(path: &Path) -> PathBuf {
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_string());
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{file}.tmp.{}.{n}", std::process::id()))
}

/// Writes `path` atomically: `write` fills a buffered temporary file in the same folder, which is
/// flushed, synced and renamed over `path`. On any error the temporary file is removed and
/// `path` is left untouched. The parent folder must exist.
pub fn write_atomic<F>(path: impl AsRef<Path>, write: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let path = path.as_ref();
    remove_listed_stale_temporaries(path);
    let tmp = temp_name(path);
    let result = (|| -> std::io::Result<()> {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// The writing process of a temporary name beside `path`, if `name` is one: the current
/// `.{file}.tmp.{pid}.{n}` form and the older `.{file}.tmp{pid}` form of the model and mesh writers.
fn temporary_owner(file: &str, name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?.strip_prefix(file)?.strip_prefix(".tmp")?;
    match rest.strip_prefix('.') {
        Some(r) => {
            let (pid, n) = r.split_once('.')?;
            n.parse::<u64>().ok()?;
            pid.parse().ok()
        }
        None => rest.parse().ok(),
    }
}

/// Whether process `pid` may still be writing: alive per `/proc` where there is one; elsewhere
/// a temporary file counts as live for an hour.
fn may_be_live(pid: u32, tmp: &Path) -> bool {
    if pid == std::process::id() {
        return true;
    }
    let proc = Path::new("/proc");
    if proc.is_dir() {
        return proc.join(pid.to_string()).exists();
    }
    let age = std::fs::metadata(tmp)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok());
    match age {
        Some(age) => age.as_secs() < 3600,
        None => true,
    }
}

/// Removes temporary files of earlier, interrupted writes of `path` (their process is gone).
/// Best effort: a folder that cannot be listed is left as it is. Returns how many were removed.
pub fn remove_stale_temporaries(path: &Path) -> usize {
    let (Some(dir), Some(file)) = (path.parent(), path.file_name()) else {
        return 0;
    };
    let stale = stale_temporaries_in(dir).remove(file.to_string_lossy().as_ref());
    remove_all(stale.into_iter().flatten())
}

fn remove_all(files: impl Iterator<Item = PathBuf>) -> usize {
    files.filter(|f| std::fs::remove_file(f).is_ok()).count()
}

/// The stale temporaries of each folder this process writes into, by target file name: the
/// folder is listed once, at its first write. Listing it on every write made filling a folder
/// quadratic (a 61k-image dataset slowed from 76 to 23 images/s by a third of the way).
static LISTED: Mutex<Option<HashMap<PathBuf, StaleByFile>>> = Mutex::new(None);

/// Stale temporaries of one folder, by the file they were to become.
type StaleByFile = HashMap<String, Vec<PathBuf>>;

/// [`remove_stale_temporaries`] through the per-folder listing: temporaries left by processes
/// that died before this one first wrote into the folder.
fn remove_listed_stale_temporaries(path: &Path) {
    let (Some(dir), Some(file)) = (path.parent(), path.file_name()) else {
        return;
    };
    let file = file.to_string_lossy().into_owned();
    let stale = {
        let mut guard = LISTED.lock().unwrap_or_else(|e| e.into_inner());
        let listed = guard.get_or_insert_with(HashMap::new);
        let by_file = listed
            .entry(dir.to_path_buf())
            .or_insert_with(|| stale_temporaries_in(dir));
        by_file.remove(&file)
    };
    remove_all(stale.into_iter().flatten());
}

/// The temporaries of dead processes directly in `dir`, by the file they were to become.
fn stale_temporaries_in(dir: &Path) -> StaleByFile {
    let mut out = StaleByFile::new();
    let listing = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let Ok(entries) = std::fs::read_dir(listing) else {
        return out;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(at) = name.strip_prefix('.').and_then(|s| s.rfind(".tmp")) else {
            continue;
        };
        let file = &name[1..1 + at];
        if let Some(pid) = temporary_owner(file, &name) {
            let tmp = entry.path();
            if !may_be_live(pid, &tmp) {
                out.entry(file.to_string()).or_default().push(tmp);
            }
        }
    }
    out
}

/// Removes every stale temporary file (of any target) directly in `dir`; for a folder that an
/// interrupted batch job (`facesynth dataset`) filled. Returns how many were removed.
pub fn remove_stale_temporaries_in(dir: &Path) -> usize {
    remove_all(stale_temporaries_in(dir).into_values().flatten())
}

/// [`write_atomic`] for content already in memory.
pub fn write_atomic_bytes(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// A file written piece by piece (a video, say) under a temporary name in the same folder as
/// its final path; [`AtomicFile::commit`] flushes, syncs and renames it, and dropping it
/// uncommitted removes the temporary, so the final name only ever holds a complete file.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (its parent folder must exist).
    pub fn create(path: impl AsRef<Path>) -> Result<AtomicFile> {
        let path = path.as_ref().to_path_buf();
        let tmp = temp_name(&path);
        let file = File::create(&tmp).map_err(|e| Error::io(&path, e))?;
        Ok(AtomicFile {
            path,
            tmp,
            writer: Some(BufWriter::new(file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs and renames the temporary over the final path.
    pub fn commit(mut self) -> Result<()> {
        let path = self.path.clone();
        let result = (|| -> std::io::Result<()> {
            let w = self.writer.take().expect("writer present until commit");
            let file = w.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            std::fs::rename(&self.tmp, &self.path)
        })();
        result.map_err(|e| Error::io(path, e))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer
            .as_mut()
            .expect("writer present until commit")
            .write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.writer.as_mut().expect("writer present until commit").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.take().is_some() || self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Creates `dir` and its parents, with an error naming the folder.
pub fn create_dir_all(dir: impl AsRef<Path>) -> Result<()> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, |w| w.write_all(b"hello")).unwrap();
        write_atomic_bytes(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn failed_write_keeps_old_content_and_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic_bytes(&p, b"old").unwrap();
        let err = write_atomic(&p, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("boom"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("a.txt"), "{err}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    /// A pid that is not running: above the kernel's pid limit.
    const DEAD_PID: u32 = 4_194_305;

    #[test]
    fn stale_temporaries_of_a_killed_write_are_removed_on_the_next_write() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.bin");
        // As left by a killed facesynth (current form) and a killed model write (older form).
        let stale = [
            dir.path().join(format!(".big.bin.tmp.{DEAD_PID}.82")),
            dir.path().join(format!(".big.bin.tmp{DEAD_PID}")),
        ];
        // A live process's temporary and another file's leftover stay.
        let live = dir
            .path()
            .join(format!(".big.bin.tmp.{}.999", std::process::id()));
        let other = dir.path().join(format!(".other.bin.tmp.{DEAD_PID}.1"));
        for f in stale.iter().chain([&live, &other]) {
            std::fs::write(f, b"partial").unwrap();
        }
        write_atomic_bytes(&p, b"whole").unwrap();
        assert!(stale.iter().all(|f| !f.exists()));
        assert!(live.exists() && other.exists());
        assert_eq!(std::fs::read(&p).unwrap(), b"whole");
        assert_eq!(remove_stale_temporaries_in(dir.path()), 1);
        assert!(!other.exists() && live.exists());
    }

    #[test]
    fn temporary_names_are_recognised_only_for_their_file() {
        assert_eq!(temporary_owner("a.pts", ".a.pts.tmp.12.3"), Some(12));
        assert_eq!(temporary_owner("a.pts", ".a.pts.tmp12"), Some(12));
        assert_eq!(temporary_owner("a.pts", ".a.pts.tmp.12"), None);
        assert_eq!(temporary_owner("a.pts", ".b.pts.tmp.12.3"), None);
        assert_eq!(temporary_owner("a.pts", "a.pts.tmp.12.3"), None);
        assert_eq!(temporary_owner("a.pts", ".a.pts.tmpx"), None);
    }

    #[test]
    fn atomic_file_appears_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.y4m");
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"part one ").unwrap();
        assert!(!p.exists());
        f.write_all(b"part two").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"part one part two");
        let mut g = AtomicFile::create(dir.path().join("w.y4m")).unwrap();
        g.write_all(b"abandoned").unwrap();
        drop(g);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn missing_folder_is_an_error_naming_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("no/such/dir/a.txt");
        let err = write_atomic_bytes(&p, b"x").unwrap_err();
        assert!(err.to_string().contains("a.txt"));
    }
}
