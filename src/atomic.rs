//! Files that appear whole or not at all: written to a hidden sibling, flushed to disk, then
//! renamed over the target (atomic on one file system). A failed or interrupted write leaves the
//! previous file, if any, untouched and no partial file behind.
//!
//! A run's outputs as a set ([`Staging`]): every file is written into a hidden directory beside
//! them and renamed into place only once all are written, so a failure leaves the previous run's
//! outputs as they were. Temporaries of a run that was killed (its process gone) are removed by
//! the next run into the same directory ([`remove_stale_temporaries`]); those of a run stopped by
//! SIGINT or SIGTERM are removed on the way out ([`remove_registered_temporaries`], which
//! `mocap`'s signal handler calls).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The temporaries this process is writing right now (partial files, staging directories).
static TEMPORARIES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Notes a temporary to remove if the process is stopped before it is renamed or removed.
pub fn register_temporary(path: &Path) {
    if let Ok(mut list) = TEMPORARIES.lock() {
        list.push(path.to_owned());
    }
}

/// The temporary is gone (renamed into place or removed).
pub fn unregister_temporary(path: &Path) {
    if let Ok(mut list) = TEMPORARIES.lock()
        && let Some(i) = list.iter().rposition(|p| p == path)
    {
        list.remove(i);
    }
}

/// Removes every registered temporary (on SIGINT or SIGTERM, before exiting).
pub fn remove_registered_temporaries() {
    let paths = TEMPORARIES.lock().map(|mut list| std::mem::take(&mut *list)).unwrap_or_default();
    for path in paths {
        let _ = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
    }
}

/// `<dir>/.<name>.<pid>.partial`: beside the target, so the rename stays on one file system.
pub fn partial_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "output".into());
    path.with_file_name(format!(".{name}.{}.partial", std::process::id()))
}

/// Writes what `fill` produces to `path` atomically.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let partial = partial_path(path);
    register_temporary(&partial);
    let result = (|| {
        let mut out = std::io::BufWriter::new(std::fs::File::create(&partial)?);
        fill(&mut out)?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&partial, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    unregister_temporary(&partial);
    result
}

/// Writes `bytes` to `path` atomically.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_with(path, |out| out.write_all(bytes))
}

/// A hidden directory `<out>/.mocap-staging.<pid>` that a run's files are written into before
/// they are published together; removed when dropped.
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
}

impl Staging {
    /// Creates `out` (if missing) and the staging directory in it, first removing what killed
    /// runs left there.
    pub fn new(out: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(out)?;
        remove_stale_temporaries(out);
        let dir = out.join(format!(".mocap-staging.{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir)?;
        register_temporary(&dir);
        Ok(Self { out: out.to_owned(), dir })
    }

    /// The staging directory itself (for a job that writes a tree of outputs into it).
    pub fn root(&self) -> &Path {
        &self.dir
    }

    /// Where a file to publish as `name` is written.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The name a staged path will be published under (for messages: the user asked for
    /// `out/result.json`, not for `out/.mocap-staging.PID/result.json`).
    pub fn published_name(&self, staged: &Path) -> PathBuf {
        staged.strip_prefix(&self.dir).map_or_else(|_| staged.to_owned(), |rest| self.out.join(rest))
    }

    /// Moves the staged `names` into the output directory and returns their final paths. A staged
    /// directory replaces an earlier one of its name (moved aside to `.NAME.old-<pid>` first,
    /// put back if the new one cannot take its place, then removed).
    pub fn publish(self, names: &[String]) -> Result<Vec<PathBuf>, (PathBuf, std::io::Error)> {
        // A file cannot replace a directory nor a directory a file: found before anything moves,
        // so such a set is refused whole instead of published half.
        for name in names {
            let target = self.out.join(name);
            let Ok(existing) = std::fs::symlink_metadata(&target) else { continue };
            let staged_is_dir = self.dir.join(name).is_dir();
            if existing.is_dir() != staged_is_dir {
                let kind = if existing.is_dir() {
                    std::io::ErrorKind::IsADirectory
                } else {
                    std::io::ErrorKind::NotADirectory
                };
                return Err((target, kind.into()));
            }
        }
        names
            .iter()
            .map(|name| {
                let target = self.out.join(name);
                publish_one(&self.dir.join(name), &target).map(|()| target.clone()).map_err(|e| (target, e))
            })
            .collect()
    }
}

fn publish_one(staged: &Path, target: &Path) -> std::io::Result<()> {
    if staged.is_dir() && target.is_dir() {
        replace_dir(staged, target)
    } else {
        std::fs::rename(staged, target)
    }
}

/// Renames the directory `staged` over the directory `target`: the old one is moved aside to
/// `.NAME.old-<pid>` first, put back if the new one cannot take its place, and removed once it
/// has (never while it may be the only copy left).
pub fn replace_dir(staged: &Path, target: &Path) -> std::io::Result<()> {
    if !target.exists() {
        return std::fs::rename(staged, target);
    }
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let old = target.with_file_name(format!(".{name}.old-{}", std::process::id()));
    register_temporary(&old);
    let result = std::fs::rename(target, &old).and_then(|()| {
        std::fs::rename(staged, target).inspect_err(|_| {
            let _ = std::fs::rename(&old, target);
        })
    });
    if result.is_ok() {
        let _ = std::fs::remove_dir_all(&old);
    }
    unregister_temporary(&old);
    result
}

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
        unregister_temporary(&self.dir);
    }
}

/// Removes from `dir` the temporaries of mocap processes that no longer run: staging
/// directories, `.NAME.<pid>.partial` files, and perception's `.NAME.partial-<pid>` and
/// `.NAME.old-<pid>` directories. Those of running processes (this one included) are kept.
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = temporary_owner(&name) else { continue };
        if Path::new(&format!("/proc/{pid}")).exists() {
            continue;
        }
        let path = entry.path();
        let _ = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
    }
}

/// Refuses to write into `dir` when it holds something that is not one of mocap's outputs: a name
/// `ours` does not claim, or a `result.json` that is not a mocap result. A missing or empty
/// directory, an earlier run's outputs and mocap's temporaries are fine. The error names the first
/// stranger found.
pub fn check_output_dir(dir: &Path, ours: &dyn Fn(&str) -> bool) -> Result<(), String> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    let mut names: Vec<String> =
        entries.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    for name in names {
        if temporary_owner(&name).is_some() || name.starts_with(".mocap-") {
            continue;
        }
        let stranger = !ours(&name) || (name == "result.json" && !is_mocap_result(&dir.join(&name)));
        if stranger {
            return Err(format!(
                "{} holds {name:?}, which mocap did not write: choose another output directory or pass --force",
                dir.display()
            ));
        }
    }
    Ok(())
}

fn is_mocap_result(path: &Path) -> bool {
    std::fs::read(path)
        .ok()
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes).ok())
        .is_some_and(|v| v["format"] == crate::export::RESULT_FORMAT)
}

/// The process id in the name of one of mocap's temporaries, if it is one.
fn temporary_owner(name: &str) -> Option<u32> {
    if !name.starts_with('.') {
        return None;
    }
    let digits = |s: &str| s.parse::<u32>().ok();
    if let Some(pid) = name.strip_prefix(".mocap-staging.").and_then(digits) {
        return Some(pid);
    }
    if let Some(rest) = name.strip_suffix(".partial") {
        return rest.rsplit_once('.').and_then(|(_, pid)| digits(pid));
    }
    ["partial-", "old-"].iter().find_map(|tag| {
        name.rsplit_once(tag).filter(|(head, _)| head.ends_with('.')).and_then(|(_, pid)| digits(pid))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_staged_set_is_published_together_and_leaves_no_staging_behind() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.txt"), b"old").unwrap();
        let staging = Staging::new(dir.path()).unwrap();
        std::fs::write(staging.path("a.txt"), b"new").unwrap();
        std::fs::write(staging.path("b.txt"), b"new").unwrap();
        let published = staging.publish(&["a.txt".into(), "b.txt".into()]).unwrap();
        assert_eq!(published, vec![dir.path().join("a.txt"), dir.path().join("b.txt")]);
        assert_eq!(std::fs::read(dir.path().join("a.txt")).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2, "no staging directory left");
        // A set abandoned half-way (dropped) leaves the old files.
        let staging = Staging::new(dir.path()).unwrap();
        std::fs::write(staging.path("a.txt"), b"newer").unwrap();
        drop(staging);
        assert_eq!(std::fs::read(dir.path().join("a.txt")).unwrap(), b"new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn a_staged_directory_replaces_the_earlier_one_whole() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("obs")).unwrap();
        std::fs::write(dir.path().join("obs/old-only.txt"), b"old").unwrap();
        std::fs::write(dir.path().join("obs/meta.json"), b"old").unwrap();
        let staging = Staging::new(dir.path()).unwrap();
        std::fs::create_dir(staging.path("obs")).unwrap();
        std::fs::write(staging.path("obs/meta.json"), b"new").unwrap();
        assert_eq!(staging.published_name(&staging.path("obs/meta.json")), dir.path().join("obs/meta.json"));
        staging.publish(&["obs".into()]).unwrap();
        assert_eq!(std::fs::read(dir.path().join("obs/meta.json")).unwrap(), b"new");
        assert!(!dir.path().join("obs/old-only.txt").exists(), "nothing of the old directory is kept");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no staging or old directory left");

        // A file where a directory is to go (or the reverse) refuses the whole set, before any
        // of it moves.
        std::fs::create_dir(dir.path().join("gt.json")).unwrap();
        let staging = Staging::new(dir.path()).unwrap();
        std::fs::create_dir(staging.path("obs")).unwrap();
        std::fs::write(staging.path("obs/meta.json"), b"newer").unwrap();
        std::fs::write(staging.path("gt.json"), b"{}").unwrap();
        let (path, error) = staging.publish(&["obs".into(), "gt.json".into()]).unwrap_err();
        assert_eq!((path, error.kind()), (dir.path().join("gt.json"), std::io::ErrorKind::IsADirectory));
        assert_eq!(std::fs::read(dir.path().join("obs/meta.json")).unwrap(), b"new", "obs/ did not move");
    }

    #[test]
    fn a_directory_with_other_files_is_refused_and_one_with_ours_accepted() {
        let dir = tempfile::tempdir().unwrap();
        let ours = |name: &str| ["result.json", "scene.ply"].contains(&name);
        assert!(check_output_dir(&dir.path().join("missing"), &ours).is_ok());
        assert!(check_output_dir(dir.path(), &ours).is_ok());
        std::fs::write(dir.path().join("scene.ply"), b"ply").unwrap();
        std::fs::create_dir(dir.path().join(".mocap-staging.4194304")).unwrap();
        assert!(check_output_dir(dir.path(), &ours).is_ok());
        std::fs::write(dir.path().join("result.json"), br#"{"format": "mocap-result"}"#).unwrap();
        assert!(check_output_dir(dir.path(), &ours).is_ok());
        std::fs::write(dir.path().join("result.json"), br#"{"my": "thesis results"}"#).unwrap();
        let error = check_output_dir(dir.path(), &ours).unwrap_err();
        assert!(error.contains("\"result.json\", which mocap did not write"), "{error}");
        std::fs::remove_file(dir.path().join("result.json")).unwrap();
        std::fs::write(dir.path().join("notes.txt"), b"mine").unwrap();
        assert!(check_output_dir(dir.path(), &ours).unwrap_err().contains("notes.txt"));
    }

    #[test]
    fn temporaries_of_dead_processes_are_removed_and_live_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        // pid 4194304 is past Linux's largest (2^22): never a running process.
        let dead = 4_194_304u32;
        let live = std::process::id();
        for name in [
            format!(".mocap-staging.{dead}"),
            format!(".obs.partial-{dead}"),
            format!(".obs.old-{dead}"),
            format!(".mocap-staging.{live}"),
        ] {
            std::fs::create_dir(dir.path().join(name)).unwrap();
        }
        std::fs::write(dir.path().join(format!(".scene.ply.{dead}.partial")), b"x").unwrap();
        std::fs::write(dir.path().join("result.json"), b"{}").unwrap();
        std::fs::write(dir.path().join(".hidden-but-not-ours"), b"x").unwrap();
        remove_stale_temporaries(dir.path());
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            vec![".hidden-but-not-ours".to_string(), format!(".mocap-staging.{live}"), "result.json".into()]
        );
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write(&path, b"first").unwrap();
        let error = write_with(&path, |out| {
            out.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(error.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"first");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
    }
}
