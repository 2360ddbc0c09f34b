//! `octoftc experiment merge DIR...`: combines the outputs of shards (`--shard K/N`) of one
//! campaign into one output, the same as a single run of the whole campaign would give.

use super::assemble::{assemble, Outcome};
use super::campaign::{CampaignInfo, FLIGHTS_DIR};
use super::output::Staging;
use super::paper::PaperFigures;
use super::record::FlightRecord;
use super::summary::Summary;
use super::timing::{FlightTiming, TimingSummary};
use super::ExperimentError;
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// What a shard's output directory holds.
#[derive(Debug, Clone)]
pub struct ShardOutput {
    pub dir: PathBuf,
    pub campaign: CampaignInfo,
    pub flights: Vec<FlightRecord>,
    pub timings: Vec<FlightTiming>,
    pub config_toml: String,
}

fn read(dir: &Path, name: &str) -> Result<String, ExperimentError> {
    let p = dir.join(name);
    std::fs::read_to_string(&p).map_err(|e| {
        ExperimentError::Merge(format!(
            "cannot read {}: {e} (is {} the output of `octoftc experiment`?)",
            p.display(),
            dir.display()
        ))
    })
}

/// Reads a shard's `summary.json`, `timing.json` and `config.toml`.
pub fn load(dir: &Path) -> Result<ShardOutput, ExperimentError> {
    let summary: Summary = serde_json::from_str(&read(dir, "summary.json")?).map_err(|e| {
        ExperimentError::Merge(format!("{}: {e}", dir.join("summary.json").display()))
    })?;
    let timing: TimingSummary = serde_json::from_str(&read(dir, "timing.json")?).map_err(|e| {
        ExperimentError::Merge(format!("{}: {e}", dir.join("timing.json").display()))
    })?;
    Ok(ShardOutput {
        dir: dir.to_path_buf(),
        campaign: summary.campaign,
        flights: summary.flights,
        timings: timing.flights,
        config_toml: read(dir, "config.toml")?,
    })
}

/// The first field in which two campaigns differ (ignoring the trials covered).
fn difference(a: &CampaignInfo, b: &CampaignInfo) -> Option<String> {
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

/// Merges shard outputs into `out` (written all at once, see [`Staging`]).
pub fn merge(
    dirs: &[PathBuf],
    out: &Path,
    paper: Option<&PaperFigures>,
) -> Result<Outcome, ExperimentError> {
    if dirs.is_empty() {
        return Err(ExperimentError::Merge("no directory to merge".into()));
    }
    if let Some(d) = dirs.iter().find(|d| same_dir(d, out)) {
        return Err(ExperimentError::Merge(format!(
            "the output directory {} is also an input: choose another --out",
            d.display()
        )));
    }
    let shards: Vec<ShardOutput> = dirs.iter().map(|d| load(d)).collect::<Result<_, _>>()?;
    let first = &shards[0];
    for s in &shards[1..] {
        if let Some(d) = difference(&first.campaign, &s.campaign) {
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
            if let Some(other) = owner.insert(r.key(), &s.dir) {
                return Err(ExperimentError::Merge(format!(
                    "flight {} is in both {} and {}: shards must not overlap",
                    r.key(),
                    other.display(),
                    s.dir.display()
                )));
            }
        }
    }
    let staging = Staging::new(out)?;
    let flights_dir = staging.subdir(FLIGHTS_DIR)?;
    let mut covered = BTreeSet::new();
    let mut records = Vec::new();
    let mut timings = Vec::new();
    for s in &shards {
        covered.extend(s.campaign.trials_covered.iter().copied());
        for r in &s.flights {
            let from = s.dir.join(&r.csv);
            let to = flights_dir.join(r.key().csv_name());
            std::fs::copy(&from, &to).map_err(|e| {
                ExperimentError::Merge(format!(
                    "cannot copy {} to {}: {e}",
                    from.display(),
                    to.display()
                ))
            })?;
            let mut r = r.clone();
            r.csv = format!("{FLIGHTS_DIR}/{}", r.key().csv_name());
            records.push(r);
        }
        timings.extend(s.timings.iter().cloned());
    }
    let mut info = first.campaign.clone();
    info.trials_covered = covered.into_iter().collect();
    let config_toml = first.config_toml.clone();
    let (summary, timing, tables, summary_json) =
        assemble(&staging, info, records, timings, &config_toml, paper)?;
    let dir = staging.commit()?;
    Ok(Outcome {
        dir,
        summary,
        timing,
        tables,
        summary_json,
    })
}
