//! Where a drive's files live: a folder on disk or a map of names to bytes (the embedded demo
//! and the browser build, which have no file system).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use super::DriveError;

/// A drive's files, addressed by `/`-separated keys relative to the drive folder.
pub(super) enum Store {
    /// A folder on disk.
    Folder(PathBuf),
    /// Files in memory, under a display name.
    Memory { name: String, files: BTreeMap<String, Vec<u8>> },
}

impl Store {
    /// The folder path or memory name.
    pub(super) fn name(&self) -> String {
        match self {
            Self::Folder(dir) => dir.display().to_string(),
            Self::Memory { name, .. } => name.clone(),
        }
    }

    /// The path shown in messages for `key` (the drive itself for an empty key).
    pub(super) fn path(&self, key: &str) -> PathBuf {
        let root = match self {
            Self::Folder(dir) => dir.clone(),
            Self::Memory { name, .. } => PathBuf::from(name),
        };
        if key.is_empty() { root } else { key.split('/').fold(root, |p, part| p.join(part)) }
    }

    /// The bytes of `key`, or `None` when there is no such file.
    pub(super) fn read(&self, key: &str) -> Result<Option<Cow<'_, [u8]>>, DriveError> {
        match self {
            Self::Folder(_) => {
                let path = self.path(key);
                match fs::read(&path) {
                    Ok(bytes) => Ok(Some(Cow::Owned(bytes))),
                    Err(e) if e.kind() == ErrorKind::NotFound => Ok(None),
                    Err(e) => Err(DriveError::io(&path, e)),
                }
            }
            Self::Memory { files, .. } => Ok(files.get(key).map(|b| Cow::Borrowed(b.as_slice()))),
        }
    }

    /// The bytes of `key`; a missing file is an error saying it should hold `what`.
    pub(super) fn read_required(&self, key: &str, what: &str) -> Result<Cow<'_, [u8]>, DriveError> {
        self.read(key)?.ok_or_else(|| DriveError::Missing { path: self.path(key), what: what.to_string() })
    }

    /// Names of the entries directly inside folder `dir` (hidden ones left out), or `None`
    /// when there is no such folder.
    pub(super) fn list(&self, dir: &str) -> Result<Option<Vec<String>>, DriveError> {
        match self {
            Self::Folder(_) => {
                let path = self.path(dir);
                let entries = match fs::read_dir(&path) {
                    Ok(entries) => entries,
                    Err(e) if e.kind() == ErrorKind::NotFound => return Ok(None),
                    Err(e) => return Err(DriveError::io(&path, e)),
                };
                let mut names = Vec::new();
                for entry in entries {
                    let entry = entry.map_err(|e| DriveError::io(&path, e))?;
                    let name = entry.file_name().to_string_lossy().into_owned();
                    if !name.starts_with('.') {
                        names.push(name);
                    }
                }
                Ok(Some(names))
            }
            Self::Memory { files, .. } => {
                let prefix = format!("{dir}/");
                let mut found = false;
                let mut names = Vec::new();
                for key in files.keys() {
                    let Some(rest) = key.strip_prefix(&prefix) else {
                        continue;
                    };
                    found = true;
                    let name = rest.split('/').next().unwrap_or(rest);
                    if !name.is_empty()
                        && !name.starts_with('.')
                        && names.last().is_none_or(|last: &String| last != name)
                    {
                        names.push(name.to_string());
                    }
                }
                Ok(found.then_some(names))
            }
        }
    }
}

/// Errors unless `dir` is an existing folder with at least one entry.
pub(super) fn require_nonempty_dir(dir: &Path) -> Result<(), DriveError> {
    let mut entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == ErrorKind::NotFound => {
            return Err(DriveError::Missing { path: dir.to_path_buf(), what: "drive folder".to_string() });
        }
        Err(e) => return Err(DriveError::io(dir, e)),
    };
    if entries.next().is_none() {
        return Err(DriveError::EmptyFolder { path: dir.to_path_buf() });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_listing_names_each_direct_child_once() {
        let files: BTreeMap<String, Vec<u8>> =
            ["frames/000000.jpg", "frames/000001.jpg", "frames/sub/x", "frames/sub/y", "frames/.hidden", "poses.csv"]
                .into_iter()
                .map(|k| (k.to_string(), Vec::new()))
                .collect();
        let store = Store::Memory { name: "m".into(), files };
        assert_eq!(store.list("frames").unwrap().unwrap(), ["000000.jpg", "000001.jpg", "sub"]);
        assert!(store.list("laser").unwrap().is_none());
        assert_eq!(store.path("frames/000000.jpg"), Path::new("m/frames/000000.jpg"));
    }
}
