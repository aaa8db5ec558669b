//! Writing files atomically: to a temporary name in the same folder, then renamed, so that a
//! killed run never leaves a half-written file; and the checkpoint manifest's record of each
//! checkpoint file's checksum (`io::run_folder` reads and verifies it). A leaf module: every
//! layer may use it (the searches' checkpoints, the pictures, the results).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Held over every read-modify-write of a checkpoint manifest in this process: the search and
/// the bound's thread checkpoint at once, and neither may drop the other's entry.
static MANIFEST_LOCK: Mutex<()> = Mutex::new(());

fn manifest_lock() -> std::sync::MutexGuard<'static, ()> {
    // The guarded data is `()`: a panic while holding it leaves nothing half-updated in memory.
    MANIFEST_LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Errors while writing results.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file or folder could not be written.
    #[error("{path}: cannot write")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Serialisation failed.
    #[error("{path}: cannot serialise: {message}")]
    Serialise {
        /// The path.
        path: PathBuf,
        /// The cause.
        message: String,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> WriteError + '_ {
    move |source| WriteError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, then rename). The
/// temporary name carries the process id and a count of this process's writes, so that no two
/// writes share one: two threads writing one file (the search's checkpoints and the bound's,
/// both updating the manifest) each rename their own, where a shared name let the second rename
/// find the first one's file gone ("manifest.json: cannot write: No such file or directory").
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let tmp = path.with_extension(format!(
        "{}.{}.{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id(),
        WRITES.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&tmp, bytes).map_err(io_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_err(path))
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), WriteError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| WriteError::Serialise {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Creates a folder (and its parents).
pub fn create_dir(path: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(path).map_err(io_err(path))
}

/// The manifest's name inside a checkpoint folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// What a run's checkpoints belong to, and the checksum of each file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The evlap that wrote them.
    pub evlap_version: String,
    /// CRC-32 of the scenario file and the tables it names, hex.
    pub scenario_hash: String,
    /// CRC-32 of the search settings (`run.json`), hex.
    pub settings_hash: String,
    /// CRC-32 of each checkpoint file by name, hex.
    pub files: BTreeMap<String, String>,
}

/// CRC-32 of some bytes, as 8 hex digits.
pub fn checksum(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

impl Manifest {
    /// A manifest for a new run, without files yet.
    pub fn new(scenario_hash: String, settings_hash: String) -> Self {
        Self {
            evlap_version: env!("CARGO_PKG_VERSION").to_string(),
            scenario_hash,
            settings_hash,
            files: BTreeMap::new(),
        }
    }

    /// Writes it to `dir/manifest.json` (atomically).
    pub fn write(&self, dir: &Path) -> Result<(), WriteError> {
        let _held = manifest_lock();
        write_json(&dir.join(MANIFEST_FILE), self)
    }
}

/// Writes a checkpoint file atomically and records its checksum in the folder's manifest (when
/// the folder has one: a run without a manifest is not resumable anyway). Safe from several
/// threads at once: the file and its entry are written under one lock, so that the manifest
/// ends with every file's latest checksum.
pub fn write_checkpoint(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let _held = manifest_lock();
    write_atomic(path, bytes)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let manifest = std::fs::read_to_string(dir.join(MANIFEST_FILE))
        .ok()
        .and_then(|text| serde_json::from_str::<Manifest>(&text).ok());
    if let Some(mut m) = manifest {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        m.files.insert(name, checksum(bytes));
        // `m.write` would take the lock again.
        write_json(&dir.join(MANIFEST_FILE), &m)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The search and the bound's thread checkpoint into one folder at once (`evlap optimise`):
    /// every write succeeds and the manifest ends with each file's latest checksum.
    #[test]
    fn threads_checkpointing_into_one_folder_keep_the_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        Manifest::new("aaaa".into(), "bbbb".into())
            .write(d)
            .unwrap();
        let last: Vec<Vec<u8>> = std::thread::scope(|scope| {
            let writers: Vec<_> = ["swarm.checkpoint", "bound.bin", "cmaes.checkpoint"]
                .into_iter()
                .map(|name| {
                    scope.spawn(move || {
                        let mut bytes = Vec::new();
                        for i in 0..300 {
                            bytes = format!("{name} {i}").into_bytes();
                            write_checkpoint(&d.join(name), &bytes).unwrap_or_else(|e| {
                                panic!("{e}: {:?}", std::error::Error::source(&e))
                            });
                        }
                        bytes
                    })
                })
                .collect();
            writers.into_iter().map(|w| w.join().unwrap()).collect()
        });
        let m: Manifest =
            serde_json::from_str(&std::fs::read_to_string(d.join(MANIFEST_FILE)).unwrap()).unwrap();
        assert_eq!(m.files.len(), 3, "{m:?}");
        for (name, bytes) in ["swarm.checkpoint", "bound.bin", "cmaes.checkpoint"]
            .iter()
            .zip(&last)
        {
            assert_eq!(std::fs::read(d.join(name)).unwrap(), *bytes);
            assert_eq!(m.files[*name], checksum(bytes), "{name}");
        }
        // No temporary file is left behind.
        let left: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
    }
}
