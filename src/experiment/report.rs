//! `report.md`: the side-by-side tables (ours beside the paper's), survival and detection,
//! ranking, computation time, and the list of figures and files. The same tables are printed.

use super::plots::FigureInfo;
use super::record::Axes;
use super::summary::{GroupSummary, ScenarioSummary, Summary};
use super::timing::{TimingSummary, TIMING_NOTE};
use crate::ftc::StrategyKind;
use std::fmt::Write;

/// A markdown table with padded columns (readable as text too); the first column is
/// left-aligned, the others right-aligned.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let cols = header.len();
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (i, c) in r.iter().enumerate().take(cols) {
            width[i] = width[i].max(c.chars().count());
        }
    }
    let pad = |s: &str, i: usize| {
        let n = width[i].saturating_sub(s.chars().count());
        if i == 0 {
            format!("{s}{}", " ".repeat(n))
        } else {
            format!("{}{s}", " ".repeat(n))
        }
    };
    let line = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    let mut out = line(header.iter().enumerate().map(|(i, h)| pad(h, i)).collect());
    out += &line(
        (0..cols)
            .map(|i| {
                let dashes = "-".repeat(width[i].max(3) - 1);
                if i == 0 {
                    format!("{dashes}-")
                } else {
                    format!("{dashes}:")
                }
            })
            .collect(),
    );
    for r in rows {
        out += &line(
            (0..cols)
                .map(|i| pad(r.get(i).map_or("", String::as_str), i))
                .collect(),
        );
    }
    out
}

fn f(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        format!("{v}")
    }
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or("-".to_string(), |v| f(v, decimals))
}

fn names(v: &[StrategyKind]) -> String {
    v.iter()
        .map(|k| k.paper_name())
        .collect::<Vec<_>>()
        .join(" < ")
}

/// Ours, the paper's, and their ratio, of one metric of a group.
type ErrorPick = fn(&GroupSummary) -> (Axes, Option<Axes>, Option<Axes>);

fn error_table(groups: &[GroupSummary], pick: ErrorPick) -> String {
    let rows: Vec<Vec<String>> = groups
        .iter()
        .map(|g| {
            let (ours, paper, ratio) = pick(g);
            let mut r = vec![g.strategy.paper_name().to_string()];
            for i in 0..3 {
                r.push(f(ours.to_array()[i], 4));
                r.push(opt(paper.map(|p| p.to_array()[i]), 4));
                r.push(opt(ratio.map(|p| p.to_array()[i]), 2));
            }
            r
        })
        .collect();
    table(
        &[
            "strategy",
            "e_x ours",
            "e_x paper",
            "ratio",
            "e_y ours",
            "e_y paper",
            "ratio",
            "e_z ours",
            "e_z paper",
            "ratio",
        ],
        &rows,
    )
}

fn scenario_section(s: &ScenarioSummary, summary: &Summary) -> String {
    let c = &summary.campaign;
    let [w0, w1] = c.metrics_window_s;
    let title = s.scenario.name();
    let mut out = String::new();
    let cap = format!("{}{}", title[..1].to_uppercase(), &title[1..]);
    let _ = writeln!(out, "## {cap}\n");
    let trials = s.strategies.first().map_or(0, |g| g.trials);
    let tab = |n: Option<u32>| n.map_or(String::new(), |n| format!(" (paper Table {n})"));
    let _ = writeln!(
        out,
        "### RMS error over {w0}-{w1} s (m), mean of {}{}\n",
        trials_word(trials),
        tab(s.paper_tables.rms)
    );
    out += &error_table(&s.strategies, |g| (g.rms, g.paper_rms, g.rms_ratio));
    let _ = writeln!(
        out,
        "\n### Max error over {w0}-{w1} s (m), mean of {}{}\n",
        trials_word(trials),
        tab(s.paper_tables.max)
    );
    out += &error_table(&s.strategies, |g| (g.max, g.paper_max, g.max_ratio));
    let _ = writeln!(out, "\n### Survival and fault detection\n");
    let rows: Vec<Vec<String>> = s
        .strategies
        .iter()
        .map(|g| {
            let d = &g.detection;
            vec![
                g.strategy.paper_name().to_string(),
                format!("{}/{}", g.survived, g.trials),
                g.crashed.to_string(),
                format!("{}/{}", d.detected, d.injected),
                d.false_alarms.to_string(),
                opt(d.latency_mean_s, 3),
                opt(d.latency_max_s, 3),
                format!("{:.1}", 100.0 * g.saturated_fraction),
                f(g.lowest_altitude_m, 3),
                f(g.max_tilt_deg, 1),
            ]
        })
        .collect();
    out += &table(
        &[
            "strategy",
            "survived",
            "crashed",
            "failures detected",
            "false alarms",
            "FDI latency mean (s)",
            "FDI latency max (s)",
            "steps saturated (%)",
            "lowest z after climb (m)",
            "max tilt (deg)",
        ],
        &rows,
    );
    let _ = writeln!(
        out,
        "\n### Ranking (best first, by the sum over e_x, e_y, e_z)\n"
    );
    let rows: Vec<Vec<String>> = s
        .rankings
        .iter()
        .map(|r| {
            vec![
                r.metric.to_uppercase(),
                names(&r.ours),
                r.paper.as_deref().map_or("-".into(), names),
                match r.agrees_with_paper {
                    Some(true) => "yes".into(),
                    Some(false) => "no".into(),
                    None => "-".into(),
                },
            ]
        })
        .collect();
    out += &table(&["metric", "ours", "paper", "same order"], &rows);
    out
}

fn timing_section(t: &TimingSummary, window: [f64; 2]) -> String {
    let [w0, w1] = window;
    let mut out = "## Computation time (the analogue of paper Table 11)\n\n".to_string();
    let rows: Vec<Vec<String>> = t
        .per_strategy
        .iter()
        .map(|s| {
            vec![
                s.strategy.paper_name().to_string(),
                s.flights.to_string(),
                f(1e3 * s.window_s_mean, 2),
                opt(s.step_median_s.map(|v| v * 1e6), 2),
                opt(s.step_p99_s.map(|v| v * 1e6), 2),
                opt(s.ratio_to_multiplexing, 2),
                opt(s.median_ratio_to_multiplexing, 2),
                opt(s.paper_s, 4),
                opt(s.paper_ratio_to_multiplexing, 2),
            ]
        })
        .collect();
    out += &table(
        &[
            "strategy",
            "flights",
            &format!("controller time {w0}-{w1} s per flight (ms)"),
            "per step median (us)",
            "per step p99 (us)",
            "ratio to Multiplexing",
            "median ratio",
            "paper (s)",
            "paper ratio",
        ],
        &rows,
    );
    let _ = writeln!(
        out,
        "\n{TIMING_NOTE} The paper's figures are CPU seconds on the vehicle's onboard computer with its flight \
software around the controller: compare the ratios between strategies, not the absolute values. \
\"ratio to Multiplexing\" compares the totals (which include the rare long steps, e.g. re-planning after a detection, \
and any preemption by other processes); \"median ratio\" compares typical steps. \
This section is the only part of the report that changes from one run to the next (see timing.json)."
    );
    out
}

fn header_section(s: &Summary) -> String {
    let c = &s.campaign;
    let strategies = c
        .strategies
        .iter()
        .map(|k| k.paper_name())
        .collect::<Vec<_>>()
        .join(", ");
    let scenarios = c
        .scenarios
        .iter()
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join(", ");
    let failures = if c.failures.is_empty() {
        "none".to_string()
    } else {
        c.failures
            .iter()
            .map(|f| {
                if f.failure.effectiveness() > 0.0 {
                    format!(
                        "motor {} to {:.0} % at {} s",
                        f.motor,
                        100.0 * f.failure.effectiveness(),
                        f.time_s
                    )
                } else {
                    format!("motor {} at {} s", f.motor, f.time_s)
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = String::from("# Successive motor failures: FTC strategy comparison\n\n");
    let _ = writeln!(
        out,
        "octoftc {} in lockstep simulation. Scenarios: {scenarios}. Strategies: {strategies}. {} per scenario and \
strategy (trial k flies with seed {} + k), FDI: {}. Failures: {failures}. Errors e = position - reference over {}-{} s; \
\"mean of N trials\" is the mean of the N flights' RMS (or max), as the paper's Tables 7-10.",
        c.octoftc_version,
        trials_word(c.trials),
        c.seed,
        serde_json::to_value(c.fdi).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default(),
        c.metrics_window_s[0],
        c.metrics_window_s[1],
    );
    if c.trials_covered.len() < c.trials {
        let _ = writeln!(
            out,
            "\n**Partial campaign**: these results cover {} of the {} trials ({}).",
            c.trials_covered.len(),
            c.trials,
            ranges(&c.trials_covered)
        );
    }
    match &s.paper_reference {
        Some(r) => {
            let _ = writeln!(
                out,
                "\nThe paper's columns are Hamadi et al. (2020), real flights of their octorotor, read from {r}; ratio = ours / paper."
            );
        }
        None => {
            let _ = writeln!(out, "\nThe paper's figures were not found (reference/paper-results.csv): no comparison.");
        }
    }
    out
}

/// `1 trial`, `10 trials`.
fn trials_word(n: usize) -> String {
    if n == 1 {
        "1 trial".to_string()
    } else {
        format!("{n} trials")
    }
}

/// `0-4, 7, 9-10`.
pub fn ranges(v: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            v[i].to_string()
        } else {
            format!("{}-{}", v[i], v[j])
        });
        i = j + 1;
    }
    out.join(", ")
}

/// The tables (what is printed).
pub fn tables(s: &Summary, t: &TimingSummary) -> String {
    let mut out = header_section(s);
    for sc in &s.scenarios {
        out.push('\n');
        out += &scenario_section(sc, s);
    }
    out.push('\n');
    out += &timing_section(t, s.campaign.metrics_window_s);
    out
}

/// The whole of `report.md`.
pub fn report(s: &Summary, t: &TimingSummary, figures: &[FigureInfo]) -> String {
    let mut out = tables(s, t);
    out += "\n## Figures\n\nEach as SVG and PNG in `figures/`. Box plots: box = middle quartiles, whiskers = extremes, line = median, diamond = mean, over the metrics window; time series are means over the trials, failure instants marked.\n\n";
    for fig in figures {
        let paper = fig
            .paper
            .as_ref()
            .map_or(String::new(), |p| format!(" (paper {p})"));
        let _ = writeln!(
            out,
            "- [{}](figures/{}.png){paper}: `figures/{}.svg`",
            fig.title, fig.stem, fig.stem
        );
    }
    out += "\n## Files\n\n\
- `summary.json`: every figure of this report but the computation time, and a record per flight. Deterministic: the same configuration and seed give the same file, byte for byte.\n\
- `timing.json`: the computation times (not deterministic).\n\
- `flights/<scenario>-<strategy>-trial<k>.csv`: one trace per flight: time, position, reference, velocity, attitude, motor commands and speeds, currents, FDI effectiveness per motor.\n\
- `config.toml`: the configuration flown.\n";
    out
}
