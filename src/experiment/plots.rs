//! The figures, as SVG and PNG (plotters): box-and-whisker plots of z, e_x, e_y per trial and
//! per strategy (the paper's Figs. 6-9 and 11-14), the trials' mean altitude over time
//! (Figs. 10 and 15), x/y positions and velocities (Figs. 16-17), attitude (Fig. 18) and motor
//! speeds per strategy (Figs. 19-21), with the failure instants marked; plus a top view.

use super::campaign::Failure;
use super::stats::{BoxStats, WindowBoxes};
use super::ExperimentError;
use crate::flight::TraceSample;
use crate::ftc::StrategyKind;
use octoftc_hal::MOTORS;
use octoftc_mission::Scenario;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use rayon::prelude::*;
use std::path::Path;

/// A figure written, for the report.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureInfo {
    /// File name without extension (`figures/<stem>.svg`, `.png`).
    pub stem: String,
    pub title: String,
    /// The paper's figure it stands for.
    pub paper: Option<String>,
}

/// What is plotted of one strategy in one scenario.
#[derive(Debug, Clone)]
pub struct GroupPlot {
    pub scenario: Scenario,
    pub strategy: StrategyKind,
    /// Per trial, in trial order: the window statistics of its trace.
    pub trials: Vec<(usize, WindowBoxes)>,
    /// The trials' mean trace.
    pub mean: Vec<TraceSample>,
    pub mean_window: WindowBoxes,
}

/// Everything the figures need.
#[derive(Debug, Clone)]
pub struct PlotInput {
    pub scenarios: Vec<Scenario>,
    pub strategies: Vec<StrategyKind>,
    pub groups: Vec<GroupPlot>,
    pub failures: Vec<Failure>,
    pub window: [f64; 2],
}

/// At most this many trials get a box of their own in the per-trial figures.
pub const MAX_BOX_TRIALS: usize = 40;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    BoxTrials(StrategyKind),
    BoxMeans,
    Altitude,
    Position,
    Velocity,
    Attitude,
    MotorSpeeds(StrategyKind),
    Path,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Figure {
    scenario: Scenario,
    kind: Kind,
}

const FONT: &str = "sans-serif";

fn strategy_color(k: StrategyKind) -> RGBColor {
    match k {
        StrategyKind::Stsmc => RGBColor(31, 119, 180),
        StrategyKind::Multiplexing => RGBColor(44, 160, 44),
        StrategyKind::Adaptive => RGBColor(214, 39, 40),
    }
}

const FAILURE_COLOR: RGBColor = RGBColor(120, 120, 120);
const REFERENCE_COLOR: RGBColor = RGBColor(0, 0, 0);

fn paper_figure(f: &Figure) -> Option<String> {
    use Kind::*;
    use StrategyKind::*;
    let n = match (f.scenario, f.kind) {
        (Scenario::Hover, BoxTrials(Adaptive)) => 6,
        (Scenario::Hover, BoxTrials(Multiplexing)) => 7,
        (Scenario::Hover, BoxTrials(Stsmc)) => 8,
        (Scenario::Hover, BoxMeans) => 9,
        (Scenario::Hover, Altitude) => 10,
        (Scenario::Square, BoxTrials(Adaptive)) => 11,
        (Scenario::Square, BoxTrials(Stsmc)) => 12,
        (Scenario::Square, BoxTrials(Multiplexing)) => 13,
        (Scenario::Square, BoxMeans) => 14,
        (Scenario::Square, Altitude) => 15,
        (Scenario::Square, Position) => 16,
        (Scenario::Square, Velocity) => 17,
        (Scenario::Square, Attitude) => 18,
        (Scenario::Square, MotorSpeeds(Adaptive)) => 19,
        (Scenario::Square, MotorSpeeds(Stsmc)) => 20,
        (Scenario::Square, MotorSpeeds(Multiplexing)) => 21,
        _ => return None,
    };
    Some(format!("Fig. {n}"))
}

impl Figure {
    fn stem(&self) -> String {
        let s = self.scenario.name();
        match self.kind {
            Kind::BoxTrials(k) => format!("{s}-box-trials-{}", k.name()),
            Kind::BoxMeans => format!("{s}-box-means"),
            Kind::Altitude => format!("{s}-altitude"),
            Kind::Position => format!("{s}-xy-position"),
            Kind::Velocity => format!("{s}-xy-velocity"),
            Kind::Attitude => format!("{s}-attitude"),
            Kind::MotorSpeeds(k) => format!("{s}-motor-speeds-{}", k.name()),
            Kind::Path => format!("{s}-path"),
        }
    }

    fn title(&self, input: &PlotInput, trials: usize) -> String {
        let s = self.scenario.name();
        let [w0, w1] = input.window;
        let shown = if trials > MAX_BOX_TRIALS {
            format!("first {MAX_BOX_TRIALS} of {trials} trials")
        } else {
            format!("{trials} trials")
        };
        match self.kind {
            Kind::BoxTrials(k) => format!(
                "{}, {s}: z, e_x, e_y over {w0}-{w1} s, {shown}",
                k.paper_name()
            ),
            Kind::BoxMeans => {
                format!("{s}: trials' mean z, e_x, e_y over {w0}-{w1} s, per strategy")
            }
            Kind::Altitude => format!("{s}: mean altitude over {trials} trials"),
            Kind::Position => format!("{s}: mean x and y positions over {trials} trials"),
            Kind::Velocity => format!("{s}: mean x and y velocities over {trials} trials"),
            Kind::Attitude => format!("{s}: mean roll, pitch, yaw over {trials} trials"),
            Kind::MotorSpeeds(k) => format!(
                "{}, {s}: mean motor speeds over {trials} trials",
                k.paper_name()
            ),
            Kind::Path => format!("{s}: mean path seen from above, {trials} trials"),
        }
    }
}

fn figures(input: &PlotInput) -> Vec<Figure> {
    let mut v = Vec::new();
    for &scenario in &input.scenarios {
        let mut add = |kind| v.push(Figure { scenario, kind });
        for &k in &input.strategies {
            add(Kind::BoxTrials(k));
        }
        add(Kind::BoxMeans);
        add(Kind::Altitude);
        add(Kind::Position);
        add(Kind::Velocity);
        add(Kind::Attitude);
        for &k in &input.strategies {
            add(Kind::MotorSpeeds(k));
        }
        add(Kind::Path);
    }
    v
}

fn size(kind: Kind) -> (u32, u32) {
    match kind {
        Kind::BoxTrials(_) | Kind::BoxMeans => (1500, 560),
        Kind::Position | Kind::Velocity => (1200, 800),
        Kind::Attitude => (1200, 1000),
        Kind::Altitude => (1200, 800),
        Kind::MotorSpeeds(_) => (1200, 700),
        Kind::Path => (1050, 800),
    }
}

/// Writes every figure as `<dir>/<stem>.svg` and `.png`, in parallel.
pub fn render_all(input: &PlotInput, dir: &Path) -> Result<Vec<FigureInfo>, ExperimentError> {
    let figs = figures(input);
    figs.par_iter()
        .map(|fig| {
            let trials = input
                .groups
                .iter()
                .filter(|g| g.scenario == fig.scenario)
                .map(|g| g.trials.len())
                .max()
                .unwrap_or(0);
            let title = fig.title(input, trials);
            let stem = fig.stem();
            let dims = size(fig.kind);
            let fail = |e: String| ExperimentError::Plot(stem.clone(), e);
            let svg = dir.join(format!("{stem}.svg"));
            let png = dir.join(format!("{stem}.png"));
            {
                let root = SVGBackend::new(&svg, dims).into_drawing_area();
                draw(&root, fig, &title, input).map_err(fail)?;
                root.present().map_err(|e| fail(format!("{e:?}")))?;
            }
            {
                let root = BitMapBackend::new(&png, dims).into_drawing_area();
                draw(&root, fig, &title, input).map_err(fail)?;
                root.present().map_err(|e| fail(format!("{e:?}")))?;
            }
            Ok(FigureInfo {
                stem,
                title,
                paper: paper_figure(fig),
            })
        })
        .collect()
}

fn e<T: std::fmt::Debug>(err: T) -> String {
    format!("{err:?}")
}

fn group(input: &PlotInput, s: Scenario, k: StrategyKind) -> Option<&GroupPlot> {
    input
        .groups
        .iter()
        .find(|g| g.scenario == s && g.strategy == k)
}

/// Which statistics of the window a box panel shows.
type BoxPick = fn(&WindowBoxes) -> BoxStats;

/// Width of the legend strip at the right of each figure, px.
const LEGEND_W: u32 = 250;
const MEAN_COLOR: RGBColor = RGBColor(230, 120, 0);

/// A legend sample.
#[derive(Debug, Clone, Copy)]
enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor),
    Rect(RGBColor),
    Whisker,
    Diamond,
    Cross,
}

/// Draws a legend (sample and text per entry) at the top of `area`.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Mark, String)],
) -> Result<(), String> {
    let x = 10;
    let mut y = 40;
    let style = TextStyle::from((FONT, 15).into_font()).color(&BLACK);
    for (mark, text) in entries {
        match *mark {
            Mark::Line(c, w) => area.draw(&PathElement::new(
                vec![(x, y), (x + 28, y)],
                c.stroke_width(w),
            )),
            Mark::Dashed(c) => area.draw(&DashedPathElement::new(
                vec![(x, y), (x + 28, y)],
                5,
                3,
                c.stroke_width(2),
            )),
            Mark::Rect(c) => area
                .draw(&Rectangle::new(
                    [(x, y - 7), (x + 28, y + 7)],
                    c.mix(0.25).filled(),
                ))
                .and_then(|_| {
                    area.draw(&Rectangle::new(
                        [(x, y - 7), (x + 28, y + 7)],
                        c.stroke_width(2),
                    ))
                }),
            Mark::Whisker => area
                .draw(&PathElement::new(
                    vec![(x + 14, y - 9), (x + 14, y + 9)],
                    BLACK.stroke_width(1),
                ))
                .and_then(|_| {
                    area.draw(&PathElement::new(
                        vec![(x + 9, y - 9), (x + 19, y - 9)],
                        BLACK.stroke_width(1),
                    ))
                })
                .and_then(|_| {
                    area.draw(&PathElement::new(
                        vec![(x + 9, y + 9), (x + 19, y + 9)],
                        BLACK.stroke_width(1),
                    ))
                }),
            Mark::Diamond => area.draw(&(EmptyElement::at((x + 14, y)) + diamond_shape())),
            Mark::Cross => area.draw(&Cross::new((x + 14, y), 6, BLACK.stroke_width(2))),
        }
        .map_err(e)?;
        area.draw(&Text::new(text.clone(), (x + 38, y - 8), style.clone()))
            .map_err(e)?;
        y += 26;
    }
    Ok(())
}

fn diamond_shape() -> Polygon<(i32, i32)> {
    Polygon::new(vec![(0, -6), (6, 0), (0, 6), (-6, 0)], MEAN_COLOR.filled())
}

fn failure_entry(input: &PlotInput) -> Vec<(Mark, String)> {
    if input.failures.is_empty() {
        Vec::new()
    } else {
        vec![
            (
                Mark::Dashed(FAILURE_COLOR),
                "motor failure instant".to_string(),
            ),
            (
                Mark::Line(WHITE, 1),
                "(\"M6 off\": motor 6 stopped)".to_string(),
            ),
        ]
    }
}

fn strategy_entries(input: &PlotInput, s: Scenario) -> Vec<(Mark, String)> {
    input
        .strategies
        .iter()
        .filter(|&&k| group(input, s, k).is_some())
        .map(|&k| {
            (
                Mark::Line(strategy_color(k), line_width(k)),
                format!("{} (mean of trials)", k.paper_name()),
            )
        })
        .collect()
}

/// STSMC is drawn first and widest, so that it shows where Multiplexing lies on it.
fn line_width(k: StrategyKind) -> u32 {
    match k {
        StrategyKind::Stsmc => 4,
        _ => 2,
    }
}

fn motor_color(m: usize) -> RGBColor {
    // Pairs (1,2) (3,4) (5,6) (7,8) share a hue: bottom light, top dark.
    const C: [RGBColor; MOTORS] = [
        RGBColor(120, 170, 220),
        RGBColor(31, 90, 160),
        RGBColor(255, 170, 90),
        RGBColor(220, 100, 0),
        RGBColor(140, 210, 125),
        RGBColor(30, 130, 30),
        RGBColor(200, 170, 225),
        RGBColor(120, 70, 170),
    ];
    C[m % MOTORS]
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    title: &str,
    input: &PlotInput,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(e)?;
    let titled = root.titled(title, (FONT, 24)).map_err(e)?;
    let (w, _) = titled.dim_in_pixel();
    let (area, strip) = titled.split_horizontally(w.saturating_sub(LEGEND_W));
    let s = fig.scenario;
    let box_legend = |c: RGBColor| {
        vec![
            (Mark::Rect(c), "box: middle quartiles (25-75 %)".to_string()),
            (Mark::Whisker, "whiskers: extremes (min, max)".to_string()),
            (Mark::Line(BLACK, 3), "median".to_string()),
            (Mark::Diamond, "mean".to_string()),
        ]
    };
    let mut series = strategy_entries(input, s);
    let with_reference = |mut v: Vec<(Mark, String)>| {
        v.insert(
            0,
            (
                Mark::Dashed(REFERENCE_COLOR),
                "reference (mean of trials)".to_string(),
            ),
        );
        v
    };
    series.extend(failure_entry(input));
    let picks: [(&str, BoxPick); 3] = [
        ("altitude z (m)", |w| w.z),
        ("e_x (m)", |w| w.ex),
        ("e_y (m)", |w| w.ey),
    ];
    match fig.kind {
        Kind::BoxTrials(k) => {
            let g = group(input, s, k).ok_or("no flights")?;
            let shown: Vec<&(usize, WindowBoxes)> = g.trials.iter().take(MAX_BOX_TRIALS).collect();
            let labels: Vec<String> = shown.iter().map(|(t, _)| t.to_string()).collect();
            for (p, (name, pick)) in area.split_evenly((1, 3)).iter().zip(picks) {
                let boxes: Vec<BoxStats> = shown.iter().map(|(_, w)| pick(w)).collect();
                box_panel(
                    p,
                    name,
                    "trial (seed = campaign seed + trial)",
                    &labels,
                    &boxes,
                    &[strategy_color(k)],
                )?;
            }
            legend(&strip, &box_legend(strategy_color(k)))?;
        }
        Kind::BoxMeans => {
            let groups: Vec<&GroupPlot> = input
                .strategies
                .iter()
                .filter_map(|&k| group(input, s, k))
                .collect();
            let labels: Vec<String> = groups
                .iter()
                .map(|g| g.strategy.paper_name().to_string())
                .collect();
            let colors: Vec<RGBColor> = groups.iter().map(|g| strategy_color(g.strategy)).collect();
            for (p, (name, pick)) in area.split_evenly((1, 3)).iter().zip(picks) {
                let boxes: Vec<BoxStats> = groups.iter().map(|g| pick(&g.mean_window)).collect();
                box_panel(
                    p,
                    name,
                    "strategy (trials' mean trace)",
                    &labels,
                    &boxes,
                    &colors,
                )?;
            }
            legend(&strip, &box_legend(RGBColor(90, 90, 90)))?;
        }
        Kind::Altitude => {
            let panels = area.split_evenly((2, 1));
            let end = duration(input, s);
            let zoom = ((input.window[0] - 2.0).max(0.0), end);
            time_panel(
                &panels[0],
                input,
                s,
                "whole flight",
                "altitude z (m)",
                (0.0, end),
                &|t| t.position[2],
                Some(&|t| t.reference[2]),
            )?;
            time_panel(
                &panels[1],
                input,
                s,
                "around the failures",
                "altitude z (m)",
                zoom,
                &|t| t.position[2],
                Some(&|t| t.reference[2]),
            )?;
            legend(&strip, &with_reference(series))?;
        }
        Kind::Position => {
            let panels = area.split_evenly((2, 1));
            let r = (0.0, duration(input, s));
            time_panel(
                &panels[0],
                input,
                s,
                "x",
                "x (m)",
                r,
                &|t| t.position[0],
                Some(&|t| t.reference[0]),
            )?;
            time_panel(
                &panels[1],
                input,
                s,
                "y",
                "y (m)",
                r,
                &|t| t.position[1],
                Some(&|t| t.reference[1]),
            )?;
            legend(&strip, &with_reference(series))?;
        }
        Kind::Velocity => {
            let panels = area.split_evenly((2, 1));
            let r = (0.0, duration(input, s));
            time_panel(
                &panels[0],
                input,
                s,
                "x velocity",
                "v_x (m/s)",
                r,
                &|t| t.velocity[0],
                None,
            )?;
            time_panel(
                &panels[1],
                input,
                s,
                "y velocity",
                "v_y (m/s)",
                r,
                &|t| t.velocity[1],
                None,
            )?;
            legend(&strip, &series)?;
        }
        Kind::Attitude => {
            let panels = area.split_evenly((3, 1));
            let r = (0.0, duration(input, s));
            let names = [
                ("roll", "roll phi (deg)"),
                ("pitch", "pitch theta (deg)"),
                ("yaw", "yaw psi (deg)"),
            ];
            for (i, (p, (n, y))) in panels.iter().zip(names).enumerate() {
                time_panel(
                    p,
                    input,
                    s,
                    n,
                    y,
                    r,
                    &move |t: &TraceSample| t.attitude[i].to_degrees(),
                    None,
                )?;
            }
            legend(&strip, &series)?;
        }
        Kind::MotorSpeeds(k) => {
            let g = group(input, s, k).ok_or("no flights")?;
            motor_panel(&area, input, g, (0.0, duration(input, s)))?;
            let mut entries: Vec<(Mark, String)> = (0..MOTORS)
                .map(|m| {
                    let top = m % 2 == 1;
                    (
                        Mark::Line(motor_color(m), if top { 2 } else { 1 }),
                        format!("motor {} ({})", m + 1, if top { "top" } else { "bottom" }),
                    )
                })
                .collect();
            entries.extend(failure_entry(input));
            legend(&strip, &entries)?;
        }
        Kind::Path => {
            path_panel(&area, input, s)?;
            let mut entries = with_reference(strategy_entries(input, s));
            if !input.failures.is_empty() {
                entries.push((Mark::Cross, "where a motor failed".to_string()));
            }
            legend(&strip, &entries)?;
        }
    }
    Ok(())
}

fn duration(input: &PlotInput, s: Scenario) -> f64 {
    input
        .groups
        .iter()
        .filter(|g| g.scenario == s)
        .filter_map(|g| g.mean.last().map(|t| t.t))
        .fold(0.0, f64::max)
        .max(1.0)
}

/// An axis label, without the sign of a value that rounds to zero.
fn tick(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// Decimals for axis labels over a span (about 10 ticks).
fn decimals_for(span: f64) -> usize {
    match span {
        s if s >= 50.0 => 0,
        s if s >= 5.0 => 1,
        s if s >= 0.5 => 2,
        s if s >= 0.05 => 3,
        _ => 4,
    }
}

/// Lower and upper bounds of finite values, padded by 6 % (and at least `min_span`).
fn padded(values: impl Iterator<Item = f64>, min_span: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(min_span);
    let mid = 0.5 * (hi + lo);
    (mid - 0.53 * span, mid + 0.53 * span)
}

fn box_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    y_desc: &str,
    x_desc: &str,
    labels: &[String],
    boxes: &[BoxStats],
    colors: &[RGBColor],
) -> Result<(), String> {
    let color = |i: usize| colors.get(i).or(colors.last()).copied().unwrap_or(BLACK);
    let n = boxes.len().max(1);
    let (y0, y1) = padded(boxes.iter().flat_map(|b| [b.min, b.max]), 0.01);
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(75)
        .build_cartesian_2d(-0.6..(n as f64 - 0.4), y0..y1)
        .map_err(e)?;
    let label_of = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 {
            labels.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n + 1)
        .x_label_formatter(&label_of)
        .y_label_formatter(&|v| tick(*v, decimals_for(y1 - y0)))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    let hw = 0.3;
    let at = |i: usize| i as f64;
    chart
        .draw_series(boxes.iter().enumerate().map(|(i, b)| {
            Rectangle::new(
                [(at(i) - hw, b.q1), (at(i) + hw, b.q3)],
                color(i).mix(0.25).filled(),
            )
        }))
        .map_err(e)?;
    chart
        .draw_series(boxes.iter().enumerate().map(|(i, b)| {
            Rectangle::new(
                [(at(i) - hw, b.q1), (at(i) + hw, b.q3)],
                color(i).stroke_width(2),
            )
        }))
        .map_err(e)?;
    chart
        .draw_series(boxes.iter().enumerate().flat_map(|(i, b)| {
            let x = at(i);
            [
                PathElement::new(vec![(x, b.min), (x, b.q1)], BLACK.stroke_width(1)),
                PathElement::new(vec![(x, b.q3), (x, b.max)], BLACK.stroke_width(1)),
                PathElement::new(
                    vec![(x - hw / 2.0, b.min), (x + hw / 2.0, b.min)],
                    BLACK.stroke_width(1),
                ),
                PathElement::new(
                    vec![(x - hw / 2.0, b.max), (x + hw / 2.0, b.max)],
                    BLACK.stroke_width(1),
                ),
            ]
        }))
        .map_err(e)?;
    chart
        .draw_series(boxes.iter().enumerate().map(|(i, b)| {
            PathElement::new(
                vec![(at(i) - hw, b.median), (at(i) + hw, b.median)],
                BLACK.stroke_width(3),
            )
        }))
        .map_err(e)?;
    chart
        .draw_series(
            boxes
                .iter()
                .enumerate()
                .map(|(i, b)| EmptyElement::at((at(i), b.mean)) + diamond_shape()),
        )
        .map_err(e)?;
    Ok(())
}

type Pick<'a> = &'a dyn Fn(&TraceSample) -> f64;
type TimeChart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Failure instants as dashed vertical lines labelled with the motor.
fn mark_failures<DB: DrawingBackend>(
    chart: &mut TimeChart<'_, DB>,
    failures: &[Failure],
    x: (f64, f64),
    y: (f64, f64),
) -> Result<(), String> {
    let inside: Vec<&Failure> = failures
        .iter()
        .filter(|f| f.time_s >= x.0 && f.time_s <= x.1)
        .collect();
    chart
        .draw_series(inside.iter().map(|f| {
            DashedPathElement::new(
                vec![(f.time_s, y.0), (f.time_s, y.1)],
                6,
                4,
                FAILURE_COLOR.stroke_width(2),
            )
        }))
        .map_err(e)?;
    let top = y.1 - 0.015 * (y.1 - y.0);
    chart
        .draw_series(inside.iter().map(|f| {
            let label = if f.failure.effectiveness() > 0.0 {
                format!(" M{} {:.0}%", f.motor, 100.0 * f.failure.effectiveness())
            } else {
                format!(" M{} off", f.motor)
            };
            Text::new(
                label,
                (f.time_s, top),
                (FONT, 14).into_font().color(&FAILURE_COLOR),
            )
        }))
        .map_err(e)?;
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    input: &PlotInput,
    s: Scenario,
    caption: &str,
    y_desc: &str,
    x: (f64, f64),
    pick: Pick<'_>,
    reference: Option<Pick<'_>>,
) -> Result<(), String> {
    let groups: Vec<&GroupPlot> = input
        .strategies
        .iter()
        .filter_map(|&k| group(input, s, k))
        .collect();
    let visible = |t: &&TraceSample| t.t >= x.0 && t.t <= x.1;
    let y = padded(
        groups.iter().flat_map(|g| {
            g.mean.iter().filter(visible).flat_map(|t| {
                [Some(pick(t)), reference.map(|r| r(t))]
                    .into_iter()
                    .flatten()
            })
        }),
        0.01,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(75)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc(y_desc)
        .y_label_formatter(&|v| tick(*v, decimals_for(y.1 - y.0)))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    for g in &groups {
        let c = strategy_color(g.strategy);
        chart
            .draw_series(LineSeries::new(
                g.mean.iter().filter(visible).map(|t| (t.t, pick(t))),
                c.stroke_width(line_width(g.strategy)),
            ))
            .map_err(e)?;
    }
    if let (Some(r), Some(g)) = (reference, groups.first()) {
        chart
            .draw_series(std::iter::once(DashedPathElement::new(
                g.mean
                    .iter()
                    .filter(visible)
                    .map(|t| (t.t, r(t)))
                    .collect::<Vec<_>>(),
                8,
                4,
                REFERENCE_COLOR.stroke_width(1),
            )))
            .map_err(e)?;
    }
    mark_failures(&mut chart, &input.failures, x, y)
}

fn motor_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    input: &PlotInput,
    g: &GroupPlot,
    x: (f64, f64),
) -> Result<(), String> {
    let y = padded(g.mean.iter().flat_map(|t| t.speed_rad_s), 10.0);
    let y = (y.0.min(0.0), y.1);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(75)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("motor speed (rad/s)")
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    for m in 0..MOTORS {
        let width = if m % 2 == 1 { 2 } else { 1 };
        chart
            .draw_series(LineSeries::new(
                g.mean.iter().map(|t| (t.t, t.speed_rad_s[m])),
                motor_color(m).stroke_width(width),
            ))
            .map_err(e)?;
    }
    mark_failures(&mut chart, &input.failures, x, y)
}

fn path_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    input: &PlotInput,
    s: Scenario,
) -> Result<(), String> {
    let groups: Vec<&GroupPlot> = input
        .strategies
        .iter()
        .filter_map(|&k| group(input, s, k))
        .collect();
    let after_climb = |t: &&TraceSample| t.t >= 8.0;
    let xs = padded(
        groups.iter().flat_map(|g| {
            g.mean
                .iter()
                .filter(after_climb)
                .flat_map(|t| [t.position[0], t.reference[0]])
        }),
        0.05,
    );
    let ys = padded(
        groups.iter().flat_map(|g| {
            g.mean
                .iter()
                .filter(after_climb)
                .flat_map(|t| [t.position[1], t.reference[1]])
        }),
        0.05,
    );
    // The same scale on both axes, in a square plot.
    let (w, h) = area.dim_in_pixel();
    let side = w.min(h);
    let area = area.margin(0, h - side, 0, w - side);
    let half = 0.5 * (xs.1 - xs.0).max(ys.1 - ys.0);
    let (cx, cy) = (0.5 * (xs.0 + xs.1), 0.5 * (ys.0 + ys.1));
    let mut chart = ChartBuilder::on(&area)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(75)
        .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_label_formatter(&|v| tick(*v, 2))
        .y_label_formatter(&|v| tick(*v, 2))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()
        .map_err(e)?;
    for g in &groups {
        let c = strategy_color(g.strategy);
        chart
            .draw_series(LineSeries::new(
                g.mean
                    .iter()
                    .filter(after_climb)
                    .map(|t| (t.position[0], t.position[1])),
                c.stroke_width(line_width(g.strategy)),
            ))
            .map_err(e)?;
        // Where each failure happened on the mean path.
        let marks: Vec<(f64, f64)> = input
            .failures
            .iter()
            .filter_map(|f| {
                g.mean
                    .iter()
                    .find(|t| t.t >= f.time_s)
                    .map(|t| (t.position[0], t.position[1]))
            })
            .collect();
        chart
            .draw_series(
                marks
                    .into_iter()
                    .map(move |p| Cross::new(p, 6, c.stroke_width(2))),
            )
            .map_err(e)?;
    }
    if let Some(g) = groups.first() {
        chart
            .draw_series(std::iter::once(DashedPathElement::new(
                g.mean
                    .iter()
                    .filter(after_climb)
                    .map(|t| (t.reference[0], t.reference[1]))
                    .collect::<Vec<_>>(),
                8,
                4,
                REFERENCE_COLOR.stroke_width(1),
            )))
            .map_err(e)?;
    }
    Ok(())
}
