//! Where a run's wall time goes: named phases with their start and length, measured from the
//! run's start (docs/pipeline.md). Phases may overlap: `evlap optimise` tightens its bound while
//! the search runs.

use std::sync::Mutex;
use std::time::Instant;

use evlap::opt::objective::RunLog;
use serde::Serialize;

/// One phase of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    /// What ran.
    pub phase: String,
    /// Its start, s after the run's start.
    pub start_s: f64,
    /// Its wall time, s.
    pub wall_s: f64,
}

/// The phases of a run, recorded from any thread.
pub struct Phases {
    t0: Instant,
    list: Mutex<Vec<Phase>>,
}

impl Phases {
    /// No phases yet; the run started at `t0`.
    pub fn new(t0: Instant) -> Self {
        Self {
            t0,
            list: Mutex::new(Vec::new()),
        }
    }

    /// Seconds from the run's start to `t`.
    pub fn at(&self, t: Instant) -> f64 {
        t.saturating_duration_since(self.t0).as_secs_f64()
    }

    /// Records `phase` from `start` until now.
    pub fn since(&self, phase: impl Into<String>, start: Instant) {
        self.push(phase, self.at(start), start.elapsed().as_secs_f64());
    }

    /// Records `phase` from `start_s` for `wall_s` (both s).
    pub fn push(&self, phase: impl Into<String>, start_s: f64, wall_s: f64) {
        self.list.lock().expect("phase lock").push(Phase {
            phase: phase.into(),
            start_s,
            wall_s,
        });
    }

    /// Runs `f` as the phase `phase`.
    pub fn time<R>(&self, phase: &str, f: impl FnOnce() -> R) -> R {
        let t = Instant::now();
        let r = f();
        self.since(phase, t);
        r
    }

    /// The search's phases, read off its log: each phase from the end of the batch before its
    /// first to the end of its last, the first from `search_start` (this session's rows only).
    pub fn search(&self, log: &RunLog, search_start: Instant) {
        let start_s = self.at(search_start);
        // The rows' clock is the problem's, started with the search, plus earlier sessions.
        let rows = log
            .convergence
            .iter()
            .filter(|r| r.elapsed_s >= log.elapsed_before_s);
        let mut current: Option<(String, f64, f64)> = None;
        let mut prev_end = start_s;
        for r in rows {
            let end = start_s + r.elapsed_s - log.elapsed_before_s;
            match &mut current {
                Some((name, _, e)) if *name == r.phase => *e = end,
                _ => {
                    if let Some((name, s, e)) = current.take() {
                        self.push(format!("search: {name}"), s, e - s);
                    }
                    current = Some((r.phase.clone(), prev_end, end));
                }
            }
            prev_end = end;
        }
        if let Some((name, s, e)) = current {
            self.push(format!("search: {name}"), s, e - s);
        }
    }

    /// The phases in order of their start.
    pub fn list(&self) -> Vec<Phase> {
        let mut l = self.list.lock().expect("phase lock").clone();
        l.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        l
    }

    /// The phases as a table for stderr: start, wall time, name.
    pub fn table(&self) -> String {
        let mut s = String::from("phases (wall time, s):\n");
        for p in self.list() {
            s.push_str(&format!(
                "  {:>7.1} … {:>7.1}  {:>7.1}  {}\n",
                p.start_s,
                p.start_s + p.wall_s,
                p.wall_s,
                p.phase
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evlap::opt::objective::ConvergenceRow;

    fn row(phase: &str, elapsed_s: f64) -> ConvergenceRow {
        ConvergenceRow {
            evaluations: 0,
            best_cost_s: 0.0,
            best_feasible: true,
            phase: phase.into(),
            elapsed_s,
        }
    }

    #[test]
    fn search_phases_from_the_log() {
        let t0 = Instant::now();
        let p = Phases::new(t0);
        let log = RunLog {
            convergence: vec![
                row("baseline", 1.0),
                row("baseline", 2.0),
                row("swarm", 5.0),
                row("polish", 6.5),
            ],
            ..RunLog::default()
        };
        p.search(&log, t0);
        let l = p.list();
        let got: Vec<(&str, f64, f64)> = l
            .iter()
            .map(|p| (p.phase.as_str(), p.start_s, p.wall_s))
            .collect();
        assert_eq!(
            got,
            vec![
                ("search: baseline", 0.0, 2.0),
                ("search: swarm", 2.0, 3.0),
                ("search: polish", 5.0, 1.5)
            ]
        );
    }
}
