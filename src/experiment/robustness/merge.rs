//! `octoftc experiment merge DIR...` for robustness campaigns: shards (`--shard K/N`) of one
//! campaign combined into the output a single run would give (the same `summary.json` bytes).

use super::output::{self, CONFIG_TOML, FLIGHTS_JSONL, SUMMARY_JSON};
use super::record::RobustRecord;
use super::summary::{RobustInfo, RobustSummary};
use super::RobustOutcome;
use crate::experiment::campaign::FLIGHTS_DIR;
use crate::experiment::output::Staging;
use crate::experiment::ExperimentError;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// Whether `dir` holds a robustness campaign's output (its `summary.json` says so).
pub fn is_robustness_output(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join(SUMMARY_JSON))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| {
            v.get("campaign")
                .and_then(|c| c.get("campaign"))
                .and_then(|c| c.as_str().map(|s| s == "robustness"))
        })
        .unwrap_or(false)
}

fn read(dir: &Path, name: &str) -> Result<String, ExperimentError> {
    let p = dir.join(name);
    std::fs::read_to_string(&p).map_err(|e| {
        ExperimentError::Merge(format!(
            "cannot read {}: {e} (is {} the output of `octoftc experiment --faults`?)",
            p.display(),
            dir.display()
        ))
    })
}

struct Shard {
    dir: PathBuf,
    info: RobustInfo,
    flights: Vec<RobustRecord>,
    config_toml: String,
}

fn load(dir: &Path) -> Result<Shard, ExperimentError> {
    let summary: RobustSummary = serde_json::from_str(&read(dir, SUMMARY_JSON)?).map_err(|e| {
        ExperimentError::Merge(format!("{}: {e}", dir.join(SUMMARY_JSON).display()))
    })?;
    let flights = output::read_flights_jsonl(&read(dir, FLIGHTS_JSONL)?).map_err(|e| {
        ExperimentError::Merge(format!("{}: {e}", dir.join(FLIGHTS_JSONL).display()))
    })?;
    Ok(Shard {
        dir: dir.to_path_buf(),
        info: summary.campaign,
        flights,
        config_toml: read(dir, CONFIG_TOML)?,
    })
}

/// The first field in which two campaigns differ (ignoring the trials covered).
fn difference(a: &RobustInfo, b: &RobustInfo) -> Option<String> {
    let va = serde_json::to_value(a).ok()?;
    let vb = serde_json::to_value(b).ok()?;
    let (serde_json::Value::Object(ma), serde_json::Value::Object(mb)) = (va, vb) else {
        return None;
    };
    ma.iter()
        .filter(|(k, _)| k.as_str() != "trials_covered")
        .find(|(k, v)| mb.get(*k) != Some(v))
        .map(|(k, v)| {
            format!(
                "{k}: {v} against {}",
                mb.get(k).map_or("nothing".to_string(), |x| x.to_string())
            )
        })
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Merges robustness shard outputs into `out` (written all at once).
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<RobustOutcome, ExperimentError> {
    if dirs.is_empty() {
        return Err(ExperimentError::Merge("no directory to merge".into()));
    }
    if let Some(d) = dirs.iter().find(|d| same_dir(d, out)) {
        return Err(ExperimentError::Merge(format!(
            "the output directory {} is also an input: choose another --out",
            d.display()
        )));
    }
    if let Some(d) = dirs.iter().find(|d| !is_robustness_output(d)) {
        return Err(ExperimentError::Merge(format!(
            "{} is not the output of a robustness campaign (`octoftc experiment --faults`): \
             a paper campaign and a robustness campaign do not merge",
            d.display()
        )));
    }
    let shards: Vec<Shard> = dirs.iter().map(|d| load(d)).collect::<Result<_, _>>()?;
    let first = &shards[0];
    for s in &shards[1..] {
        if let Some(d) = difference(&first.info, &s.info) {
            return Err(ExperimentError::Merge(format!(
                "{} and {} are not shards of one campaign ({d})",
                first.dir.display(),
                s.dir.display()
            )));
        }
    }
    let mut owner: HashMap<_, &Path> = HashMap::new();
    for s in &shards {
        for r in &s.flights {
            if let Some(other) = owner.insert(r.key, &s.dir) {
                return Err(ExperimentError::Merge(format!(
                    "flight {} is in both {} and {}: shards must not overlap",
                    r.key,
                    other.display(),
                    s.dir.display()
                )));
            }
        }
    }
    let staging = Staging::new(out)?;
    let flights_dir = if first.info.traces {
        Some(staging.subdir(FLIGHTS_DIR)?)
    } else {
        None
    };
    let mut covered = BTreeSet::new();
    let mut records = Vec::new();
    for s in &shards {
        covered.extend(s.info.trials_covered.iter().copied());
        for r in &s.flights {
            let mut r = r.clone();
            if let (Some(dir), Some(csv)) = (&flights_dir, &r.csv) {
                let from = s.dir.join(csv);
                let name = r.key.csv_name();
                std::fs::copy(&from, dir.join(&name)).map_err(|e| {
                    ExperimentError::Merge(format!("cannot copy {}: {e}", from.display()))
                })?;
                r.csv = Some(format!("{FLIGHTS_DIR}/{name}"));
            }
            records.push(r);
        }
    }
    let mut info = first.info.clone();
    info.trials_covered = covered.into_iter().collect();
    let config_toml = first.config_toml.clone();
    output::assemble(staging, info, records, &config_toml)
}
