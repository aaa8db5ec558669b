//! Writing files atomically: to a temporary name in the same folder, then renamed, so that a
//! killed run never leaves a half-written file; and the checkpoint manifest's record of each
//! checkpoint file's checksum (`io::run_folder` reads and verifies it). A leaf module: every
//! layer may use it (the searches' checkpoints, the pictures, the results).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
/// temporary name carries the process id, so that two processes never share one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let tmp = path.with_extension(format!(
        "{}.{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id()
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
        write_json(&dir.join(MANIFEST_FILE), self)
    }
}

/// Writes a checkpoint file atomically and records its checksum in the folder's manifest (when
/// the folder has one: a run without a manifest is not resumable anyway).
pub fn write_checkpoint(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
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
        m.write(dir)?;
    }
    Ok(())
}
