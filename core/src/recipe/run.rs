//! A recipe's run folder: `lock` (the running process's id: one run at a time), a completion
//! record per stage (`stages/STAGE.toml`: the hash of the stage's recipe section, the hashes of
//! its inputs' records, the commit), and `run.log`, a line per finished stage. A stage whose
//! record matches is skipped; one whose section or inputs changed runs again, and so does
//! everything downstream, whose inputs' hashes then change.
//!
//! While a stage runs, `stages/STAGE.pending.toml` holds the record it will write: a run
//! killed and restarted with the same recipe finds it matching and resumes the stage's work
//! (the next drive, the last epoch checkpoint); with another recipe the stage starts afresh.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::RecipeError;
use crate::fsio::write_atomic;

/// The commit of the working directory's repository (`git rev-parse --short HEAD`), or
/// `unknown` outside one.
pub fn commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map_or_else(|| "unknown".into(), |o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// FNV-1a, 64 bits, as 16 hex digits: a stable hash of a stage's settings (not a secure one;
/// it only has to notice a change).
pub fn text_hash(text: &str) -> String {
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
    format!("{hash:016x}")
}

/// Holds `RUN/lock` while a run works in the folder; removes it when dropped.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

/// Whether process `pid` is alive (Linux: its `/proc` entry; elsewhere every lock counts as held).
fn alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") { Path::new(&format!("/proc/{pid}")).exists() } else { true }
}

impl RunLock {
    /// Takes the lock of the run folder `dir` (created if missing). A lock held by a live
    /// process is refused naming its id; one left by a dead process is taken over.
    pub fn take(dir: &Path) -> Result<RunLock, RecipeError> {
        std::fs::create_dir_all(dir).map_err(|e| RecipeError::new(dir, e))?;
        let path = dir.join("lock");
        let own = std::process::id();
        loop {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut file) => {
                    file.write_all(own.to_string().as_bytes()).map_err(|e| RecipeError::new(&path, e))?;
                    return Ok(RunLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&path).unwrap_or_default();
                    match text.trim().parse::<u32>() {
                        Ok(pid) if pid != own && alive(pid) => {
                            return Err(RecipeError::new(
                                &path,
                                format!("the run folder is in use by process {pid} (a reproduce still running)"),
                            ));
                        }
                        // Stale (or half-written by a process killed at that moment): take it over.
                        _ => std::fs::remove_file(&path).map_err(|e| RecipeError::new(&path, e))?,
                    }
                }
                Err(e) => return Err(RecipeError::new(&path, e)),
            }
        }
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Nothing to do when it is gone already; a stale lock is taken over by the next run.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A stage's completion record (`stages/STAGE.toml`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageRecord {
    /// Hash of the stage's recipe section (and what else it reads, e.g. the split).
    pub section: String,
    /// Each input stage's record hash.
    pub inputs: BTreeMap<String, String>,
    /// The commit that ran it.
    pub commit: String,
}

impl StageRecord {
    /// What downstream stages hold of this one: its section and inputs (not the commit, so a
    /// new commit alone re-runs nothing).
    pub fn hash(&self) -> String {
        let inputs: String = self.inputs.iter().map(|(k, v)| format!("{k}={v};")).collect();
        text_hash(&format!("{}|{inputs}", self.section))
    }

    fn matches(&self, other: &StageRecord) -> bool {
        self.section == other.section && self.inputs == other.inputs
    }
}

/// What a stage should do about its earlier work.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Its record matches: nothing to do.
    Done,
    /// A run of the same stage was interrupted: continue from what it left.
    Resume,
    /// Nothing usable: remove the stage's outputs and start afresh.
    Fresh,
}

/// The run folder's stage records and log.
#[derive(Debug)]
pub struct RunFolder {
    /// The run folder.
    pub dir: PathBuf,
    commit: String,
}

impl RunFolder {
    /// The run folder `dir` (already locked by the caller), for stages run at `commit`.
    pub fn new(dir: &Path, commit: String) -> Self {
        Self { dir: dir.to_path_buf(), commit }
    }

    fn record_path(&self, stage: &str) -> PathBuf {
        self.dir.join("stages").join(format!("{stage}.toml"))
    }

    fn pending_path(&self, stage: &str) -> PathBuf {
        self.dir.join("stages").join(format!("{stage}.pending.toml"))
    }

    fn read(path: &Path) -> Result<Option<StageRecord>, RecipeError> {
        let Ok(text) = std::fs::read_to_string(path) else { return Ok(None) };
        toml::from_str(&text).map(Some).map_err(|e| RecipeError::new(path, e.to_string().trim_end()))
    }

    /// The record of a finished stage.
    pub fn record(&self, stage: &str) -> Result<Option<StageRecord>, RecipeError> {
        Self::read(&self.record_path(stage))
    }

    /// The record `stage` would write now: its section's hash and its inputs' record hashes
    /// (each input must have finished).
    pub fn expected(&self, stage: &str, section: &str, inputs: &[String]) -> Result<StageRecord, RecipeError> {
        let mut hashes = BTreeMap::new();
        for input in inputs {
            let record = self.record(input)?.ok_or_else(|| {
                RecipeError::new(&self.record_path(input), format!("stage {stage} needs stage {input}, not finished"))
            })?;
            hashes.insert(input.clone(), record.hash());
        }
        Ok(StageRecord { section: text_hash(section), inputs: hashes, commit: self.commit.clone() })
    }

    /// Whether `stage` is done, to be resumed or to start afresh; for the last two its
    /// pending record is written (and an outdated completion record removed) first.
    pub fn begin(&self, stage: &str, expected: &StageRecord) -> Result<Start, RecipeError> {
        if self.record(stage)?.is_some_and(|r| r.matches(expected)) {
            return Ok(Start::Done);
        }
        let record = self.record_path(stage);
        if record.exists() {
            std::fs::remove_file(&record).map_err(|e| RecipeError::new(&record, e))?;
        }
        let pending = self.pending_path(stage);
        let start = match Self::read(&pending) {
            Ok(Some(r)) if r.matches(expected) => Start::Resume,
            _ => Start::Fresh,
        };
        self.write(&pending, expected)?;
        Ok(start)
    }

    /// Marks `stage` finished: its record written, its pending one removed, a line in
    /// `run.log`.
    pub fn finish(&self, stage: &str, record: &StageRecord, seconds: f64) -> Result<(), RecipeError> {
        self.write(&self.record_path(stage), record)?;
        let pending = self.pending_path(stage);
        std::fs::remove_file(&pending).map_err(|e| RecipeError::new(&pending, e))?;
        let log = self.dir.join("run.log");
        let line = format!("{stage}: done in {seconds:.1} s (commit {})\n", record.commit);
        let mut file =
            std::fs::OpenOptions::new().create(true).append(true).open(&log).map_err(|e| RecipeError::new(&log, e))?;
        file.write_all(line.as_bytes()).map_err(|e| RecipeError::new(&log, e))
    }

    fn write(&self, path: &Path, record: &StageRecord) -> Result<(), RecipeError> {
        let text = toml::to_string(record).map_err(|e| RecipeError::new(path, e))?;
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| RecipeError::new(parent, e))?;
        }
        write_atomic(path, text.as_bytes()).map_err(|e| RecipeError::new(path, e))
    }
}

/// Removes `path` (a file or folder) if it is there.
pub fn remove(path: &Path) -> Result<(), RecipeError> {
    let result = if path.is_dir() { std::fs::remove_dir_all(path) } else { std::fs::remove_file(path) };
    match result {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(RecipeError::new(path, e)),
        _ => Ok(()),
    }
}

/// Removes the hidden `.NAME.partial-PID` folders a killed writer (of a drive or a dataset)
/// left in `dir`, so a resumed stage neither lists nor keeps them.
pub fn remove_partials(dir: &Path) -> Result<(), RecipeError> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for entry in entries.filter_map(Result::ok) {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".partial-") {
            remove(&entry.path())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_lock_is_refused_naming_its_process_and_a_dead_ones_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let lock = RunLock::take(dir.path()).unwrap();
        drop(lock);
        assert!(!dir.path().join("lock").exists(), "released on drop");
        // pid 1 is always alive on Linux.
        std::fs::write(dir.path().join("lock"), "1").unwrap();
        if cfg!(target_os = "linux") {
            let err = RunLock::take(dir.path()).unwrap_err().to_string();
            assert!(err.contains("process 1") && err.contains("lock"), "{err}");
        }
        // A pid beyond Linux's pid_max is no live process.
        std::fs::write(dir.path().join("lock"), "4294967295").unwrap();
        let _lock = RunLock::take(dir.path()).unwrap();
        assert_eq!(std::fs::read_to_string(dir.path().join("lock")).unwrap(), std::process::id().to_string());
    }

    #[test]
    fn a_finished_stage_is_done_until_its_section_or_an_input_changes() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunFolder::new(dir.path(), "abc".into());
        let a = run.expected("a", "x = 1", &[]).unwrap();
        assert_eq!(run.begin("a", &a).unwrap(), Start::Fresh);
        run.finish("a", &a, 1.0).unwrap();
        assert_eq!(run.begin("a", &a).unwrap(), Start::Done);
        let b = run.expected("b", "y = 1", &["a".into()]).unwrap();
        assert_eq!(run.begin("b", &b).unwrap(), Start::Fresh);
        // Interrupted: the same stage again resumes.
        assert_eq!(run.begin("b", &b).unwrap(), Start::Resume);
        run.finish("b", &b, 1.0).unwrap();
        assert_eq!(run.begin("b", &b).unwrap(), Start::Done);
        // a's section changes: a runs again, and b, whose input's hash moved, too.
        let a2 = run.expected("a", "x = 2", &[]).unwrap();
        assert_eq!(run.begin("a", &a2).unwrap(), Start::Fresh);
        run.finish("a", &a2, 1.0).unwrap();
        let b2 = run.expected("b", "y = 1", &["a".into()]).unwrap();
        assert_ne!(b2, b);
        assert_eq!(run.begin("b", &b2).unwrap(), Start::Fresh);
        let log = std::fs::read_to_string(dir.path().join("run.log")).unwrap();
        assert_eq!(log.lines().count(), 3, "{log}");
        assert!(log.contains("commit abc"), "{log}");
        let err = run.expected("c", "", &["none".into()]).unwrap_err().to_string();
        assert!(err.contains("needs stage none"), "{err}");
    }
}
