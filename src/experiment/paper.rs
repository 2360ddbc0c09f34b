//! The paper's figures, read at run time from the copy the project ships
//! (`reference/paper-results.csv`: Tables 7-10; `reference/paper-cpu-time.csv`: Table 11).

use super::record::Axes;
use crate::ftc::StrategyKind;
use octoftc_mission::Scenario;
use serde::Deserialize;
use std::path::{Path, PathBuf};

pub const RESULTS_FILE: &str = "paper-results.csv";
pub const CPU_FILE: &str = "paper-cpu-time.csv";

/// Which of the paper's metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    Rms,
    Max,
}

impl Metric {
    pub fn name(self) -> &'static str {
        match self {
            Metric::Rms => "rms",
            Metric::Max => "max",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct ResultRow {
    table: u32,
    scenario: String,
    metric: String,
    strategy: String,
    ex_m: f64,
    ey_m: f64,
    ez_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct CpuRow {
    strategy: String,
    cpu_seconds_t17_to_t45: f64,
}

/// Tables 7-11 of the paper.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperFigures {
    /// The directory they were read from.
    pub dir: PathBuf,
    results: Vec<ResultRow>,
    cpu: Vec<CpuRow>,
}

fn read_rows<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>, String> {
    let mut r =
        csv::Reader::from_path(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    r.deserialize()
        .collect::<Result<Vec<T>, _>>()
        .map_err(|e| format!("{}: {e}", path.display()))
}

impl PaperFigures {
    /// Reads both files from `dir`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        Ok(Self {
            dir: dir.to_path_buf(),
            results: read_rows(&dir.join(RESULTS_FILE))?,
            cpu: read_rows(&dir.join(CPU_FILE))?,
        })
    }

    /// Where the shipped copy is looked for: `./reference`, a `reference` directory beside or
    /// above the executable (`target/release/octoftc` -> the project's), and the project the
    /// binary was built from.
    pub fn candidates() -> Vec<PathBuf> {
        let mut c = vec![PathBuf::from("reference")];
        if let Ok(exe) = std::env::current_exe() {
            c.extend(exe.ancestors().skip(1).take(4).map(|a| a.join("reference")));
        }
        c.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("reference"));
        c
    }

    /// Reads `dir` if given (an error if it lacks the files), else the first candidate that has
    /// them; `Ok(None)` if none has.
    pub fn locate(dir: Option<&Path>) -> Result<Option<Self>, String> {
        match dir {
            Some(d) => Self::read(d).map(Some),
            None => {
                for d in Self::candidates() {
                    if d.join(RESULTS_FILE).is_file() && d.join(CPU_FILE).is_file() {
                        return Self::read(&d).map(Some);
                    }
                }
                Ok(None)
            }
        }
    }

    /// The paper's value (Tables 7-10), if it has one.
    pub fn errors(
        &self,
        scenario: Scenario,
        strategy: StrategyKind,
        metric: Metric,
    ) -> Option<Axes> {
        self.results
            .iter()
            .find(|r| {
                r.scenario.eq_ignore_ascii_case(scenario.name())
                    && r.metric.eq_ignore_ascii_case(metric.name())
                    && r.strategy.eq_ignore_ascii_case(strategy.paper_name())
            })
            .map(|r| Axes::new(r.ex_m, r.ey_m, r.ez_m))
    }

    /// The paper's table number for a scenario and metric.
    pub fn table(&self, scenario: Scenario, metric: Metric) -> Option<u32> {
        self.results
            .iter()
            .find(|r| {
                r.scenario.eq_ignore_ascii_case(scenario.name())
                    && r.metric.eq_ignore_ascii_case(metric.name())
            })
            .map(|r| r.table)
    }

    /// Table 11: CPU time over 17-45 s, s.
    pub fn cpu_s(&self, strategy: StrategyKind) -> Option<f64> {
        self.cpu
            .iter()
            .find(|r| r.strategy.eq_ignore_ascii_case(strategy.paper_name()))
            .map(|r| r.cpu_seconds_t17_to_t45)
    }
}
