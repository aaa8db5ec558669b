//! The checkpoint folder of an `evlap optimise` run (`DIR/checkpoint`): its manifest, set up
//! with the run and verified on `--resume`, and the bound the run solved (`bound.bin`), which a
//! resumed run reads back. The searches' own checkpoints are `opt::search`'s.

use std::path::Path;

use evlap::io::results::create_dir;
use evlap::io::{Scenario, run_folder};
use evlap::opt::bound::BoundResult;
use evlap::opt::bound::tighten::TightenedBound;
use serde::{Deserialize, Serialize};

use super::common;

/// Sets up the checkpoint folder of the run in `out` (whose `run.json` is written): what the
/// checkpoints belong to, written with the run (a new run's manifest, or a resumed run's that has
/// none yet) and checked when it resumes. `robust_added`: a finished deterministic run gains a
/// robust search, so `run.json` is rewritten with `settings` (and, on resume, the manifest's hash
/// of it) once the lock is held and the checkpoints are verified.
pub(super) fn open(
    out: &Path,
    sc: &Scenario,
    resuming: bool,
    settings: &impl Serialize,
    robust_added: bool,
) -> anyhow::Result<()> {
    let checkpoint_dir = out.join("checkpoint");
    let scenario_hash = run_folder::content_hash(&sc.text, &sc.table_paths());
    let settings_hash = run_folder::checksum(&std::fs::read(out.join("run.json"))?);
    if resuming && checkpoint_dir.exists() {
        let mut manifest = run_folder::Manifest::read(&checkpoint_dir)?;
        manifest.verify(&checkpoint_dir, &scenario_hash, &settings_hash)?;
        if robust_added {
            // The deterministic checkpoints stay valid: the robust search comes after them.
            common::json(out, "run.json", settings)?;
            manifest.settings_hash = run_folder::checksum(&std::fs::read(out.join("run.json"))?);
            manifest.write(&checkpoint_dir)?;
        }
    } else {
        if robust_added {
            common::json(out, "run.json", settings)?;
        }
        let settings_hash = run_folder::checksum(&std::fs::read(out.join("run.json"))?);
        create_dir(&checkpoint_dir)?;
        run_folder::Manifest::new(scenario_hash, settings_hash).write(&checkpoint_dir)?;
    }
    Ok(())
}

/// The bound a run solved, kept in its checkpoint folder for `--resume` (bincode: it keeps
/// every float, infinities included).
#[derive(Serialize, Deserialize)]
pub(super) struct BoundCache {
    pub plain: BoundResult,
    /// The bounds solved beside the search (`None`: the run stopped before they were).
    pub rest: Option<BoundRest>,
    /// Wall time of the run's sessions before their searches, s.
    pub wall_s: f64,
}

/// The bounds that only raise the reported bound: solved beside the search.
#[derive(Clone, Serialize, Deserialize)]
pub(super) struct BoundRest {
    pub tightened: Option<TightenedBound>,
    /// The battery-aware bound (`evlap::opt::dp::bound`), s.
    pub battery_s: Option<f64>,
}

/// The reported bound, s: the best of the plain convex bound `plain_s` and, once solved, the
/// tightened and the battery-aware ones.
pub(super) fn best_bound_s(plain_s: Option<f64>, rest: Option<&BoundRest>) -> Option<f64> {
    [
        plain_s,
        rest.and_then(|r| r.tightened.as_ref().map(|t| t.time_s)),
        rest.and_then(|r| r.battery_s),
    ]
    .into_iter()
    .flatten()
    .reduce(f64::max)
}

/// Writes the bound of a run to its checkpoint folder.
pub(super) fn write_bound(
    path: &Path,
    plain: &BoundResult,
    rest: Option<&BoundRest>,
    wall_s: f64,
) -> anyhow::Result<()> {
    #[derive(Serialize)]
    struct Ref<'a> {
        plain: &'a BoundResult,
        rest: Option<&'a BoundRest>,
        wall_s: f64,
    }
    if let Some(dir) = path.parent() {
        create_dir(dir)?;
    }
    let bytes = bincode::serialize(&Ref {
        plain,
        rest,
        wall_s,
    })?;
    Ok(run_folder::write_checkpoint(path, &bytes)?)
}

/// The bound's file in a run's checkpoint folder.
pub(super) const BOUND_FILE: &str = "bound.bin";

/// The bound of a run folder, if it holds a readable one (a run checkpointed by an evlap
/// without it, or of another format, solves the bound again).
pub(super) fn read_bound(path: &Path) -> Option<BoundCache> {
    let bytes = std::fs::read(path).ok()?;
    match bincode::deserialize(&bytes) {
        Ok(c) => Some(c),
        Err(e) => {
            eprintln!(
                "{}: not read ({e}); solving the bound again",
                path.display()
            );
            None
        }
    }
}
