//! A result folder's guards: one run at a time (an exclusive lock), and checkpoints that say what
//! they belong to (`checkpoint/manifest.json`).
//!
//! The lock is an OS file lock (`flock` on unix, std's `File::try_lock`) on `D/.evlap.lock`,
//! taken before anything else is written into the folder; the OS releases it when the process
//! ends, however it ends, so a killed run leaves no stale lock.
//!
//! The manifest holds evlap's version, the content hash of the scenario and of the tables it
//! names, the hash of the search settings (`run.json`), and a CRC-32 of every checkpoint file.
//! It is separate from the payloads, so that their encoding (bincode, postcard …) can change
//! without touching it. `--resume` checks it all first and refuses, with one line, a checkpoint
//! of another scenario, other settings, another evlap or a damaged file.

use std::fs::File;
use std::path::{Path, PathBuf};

use super::error::InputError;
pub use crate::files::{MANIFEST_FILE, Manifest, checksum, write_checkpoint};

/// The lock file's name inside a result folder.
pub const LOCK_FILE: &str = ".evlap.lock";

/// An exclusive hold on a result folder, released when dropped (or when the process ends).
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
    path: PathBuf,
}

impl FolderLock {
    /// The lock file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Creates `dir` if need be and takes its lock; another process holding it is bad input
/// (exit 2) with a message that names the lock file.
pub fn lock_folder(dir: &Path) -> Result<FolderLock, InputError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| InputError::file(dir, format!("cannot create the folder: {e}")))?;
    let path = dir.join(LOCK_FILE);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| InputError::file(&path, format!("cannot open the lock: {e}")))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(InputError::file(
                &path,
                "another evlap run holds this result folder's lock: wait for it, or choose another --out",
            ));
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(InputError::file(&path, format!("cannot lock: {e}")));
        }
    }
    Ok(FolderLock { _file: file, path })
}

/// The content hash of a scenario: its text and the bytes of every table it names, in order.
pub fn content_hash(text: &str, tables: &[PathBuf]) -> String {
    let mut h = crc32fast::Hasher::new();
    h.update(text.as_bytes());
    for t in tables {
        h.update(t.to_string_lossy().as_bytes());
        h.update(&std::fs::read(t).unwrap_or_default());
    }
    format!("{:08x}", h.finalize())
}

impl Manifest {
    /// Reads `dir/manifest.json`.
    pub fn read(dir: &Path) -> Result<Self, InputError> {
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            InputError::file(
                &path,
                format!("cannot read ({e}): not a checkpoint of this evlap, cannot resume"),
            )
        })?;
        serde_json::from_str(&text)
            .map_err(|e| InputError::file(&path, format!("damaged ({e}): cannot resume from it")))
    }

    /// Checks that the checkpoints in `dir` belong to this evlap, this scenario and these
    /// settings, and that every file listed is intact; the error says, on one line, why not.
    pub fn verify(
        &self,
        dir: &Path,
        scenario_hash: &str,
        settings_hash: &str,
    ) -> Result<(), InputError> {
        let path = dir.join(MANIFEST_FILE);
        let refuse = |why: String| InputError::file(&path, format!("{why}: cannot resume"));
        let version = env!("CARGO_PKG_VERSION");
        if self.evlap_version != version {
            return Err(refuse(format!(
                "written by evlap {}, this is evlap {version}",
                self.evlap_version
            )));
        }
        if self.scenario_hash != scenario_hash {
            return Err(refuse(
                "the checkpoints belong to another scenario (or its file or tables changed since)"
                    .into(),
            ));
        }
        if self.settings_hash != settings_hash {
            return Err(refuse(
                "the checkpoints belong to other search settings (run.json changed since)".into(),
            ));
        }
        for (name, sum) in &self.files {
            let file = dir.join(name);
            match std::fs::read(&file) {
                Ok(bytes) if checksum(&bytes) == *sum => {}
                Ok(_) => {
                    return Err(InputError::file(
                        &file,
                        "damaged or replaced (its checksum differs from checkpoint/manifest.json): cannot resume",
                    ));
                }
                Err(e) => {
                    return Err(InputError::file(
                        &file,
                        format!(
                            "listed in checkpoint/manifest.json but cannot be read ({e}): cannot resume"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_one_folder_is_refused_until_the_first_is_released() {
        let dir = tempfile::tempdir().unwrap();
        let first = lock_folder(dir.path()).unwrap();
        let second = lock_folder(dir.path()).unwrap_err();
        assert!(second.to_string().contains(LOCK_FILE), "{second}");
        drop(first);
        lock_folder(dir.path()).unwrap();
    }

    #[test]
    fn the_manifest_refuses_foreign_and_damaged_checkpoints() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        Manifest::new("aaaa".into(), "bbbb".into())
            .write(d)
            .unwrap();
        write_checkpoint(&d.join("bound.bin"), b"the bound").unwrap();
        let m = Manifest::read(d).unwrap();
        m.verify(d, "aaaa", "bbbb").unwrap();
        let other = m.verify(d, "cccc", "bbbb").unwrap_err().to_string();
        assert!(other.contains("another scenario"), "{other}");
        let settings = m.verify(d, "aaaa", "dddd").unwrap_err().to_string();
        assert!(settings.contains("other search settings"), "{settings}");
        std::fs::write(d.join("bound.bin"), b"the bounD").unwrap();
        let bad = m.verify(d, "aaaa", "bbbb").unwrap_err().to_string();
        assert!(
            bad.contains("bound.bin") && bad.contains("checksum"),
            "{bad}"
        );
        let old = Manifest {
            evlap_version: "0.0.1".into(),
            ..m
        };
        let v = old.verify(d, "aaaa", "bbbb").unwrap_err().to_string();
        assert!(v.contains("evlap 0.0.1"), "{v}");
    }
}
