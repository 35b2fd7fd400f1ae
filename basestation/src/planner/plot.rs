//! The picture of a plan (thesis Figures 4.3 and 4.4): the map with every traverse,
//! a Gantt chart per agent, and each agent's expected energy over time.

use std::path::Path;

use plotters::prelude::*;

use super::model::{Model, Point};
use super::plan::{Action, Plan, energy_profile};

/// A plan that could not be drawn: what the plotting backend said.
// The backend's error is shown in the message, not chained as a source, so a report
// prints it once.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw the plan: {error}")]
pub struct PlotError {
    error: Box<dyn std::error::Error + Send + Sync>,
}

pub(crate) fn err(e: impl std::error::Error + Send + Sync + 'static) -> PlotError {
    PlotError { error: Box::new(e) }
}

const AGENT_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// The farthest an axis reaches either way. Plotters steps its ticks through an axis's
/// range: an infinite or overflowing range never ends that loop, and neither does one
/// whose ticks are too close to tell apart at its magnitude.
const AXIS_LIMIT: f64 = 1e12;

/// An axis plotters can step through, covering `lo..hi` as far as [`AXIS_LIMIT`]
/// allows: finite ends in order (NaN read as 0), at least `min_span` wide and wide
/// enough that its ticks differ at its magnitude.
fn axis(lo: f64, hi: f64, min_span: f64) -> std::ops::Range<f64> {
    let clamp = |v: f64| {
        if v.is_nan() {
            0.0
        } else {
            v.clamp(-AXIS_LIMIT, AXIS_LIMIT)
        }
    };
    let (lo, hi) = (clamp(lo), clamp(hi));
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let span = (hi - lo)
        .max(min_span)
        .max(lo.abs().max(hi.abs()) * 1e-6)
        .max(f64::MIN_POSITIVE);
    lo..lo + span
}

/// A chart's coordinate ranges. Plotters turns a point into pixels by adding its
/// offset to the area's as `i32`, which overflows for a point far outside the chart,
/// so every point drawn is first brought within one chart width of its edges.
struct Frame {
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
}

impl Frame {
    fn new(x: std::ops::Range<f64>, y: std::ops::Range<f64>) -> Self {
        Frame { x, y }
    }

    /// `(x, y)` as drawn: beyond the chart by at most its own size (NaN at its start).
    fn at(&self, x: f64, y: f64) -> (f64, f64) {
        (clip(x, &self.x), clip(y, &self.y))
    }
}

fn clip(v: f64, r: &std::ops::Range<f64>) -> f64 {
    let span = r.end - r.start;
    if v.is_nan() {
        r.start
    } else {
        v.clamp(r.start - span, r.end + span)
    }
}

fn colour(i: usize) -> RGBColor {
    AGENT_COLOURS[i % AGENT_COLOURS.len()]
}

/// Draws `plan` of `model` to an SVG file at `path`.
pub fn draw(model: &Model, plan: &Plan, path: &Path) -> Result<(), PlotError> {
    let root = SVGBackend::new(path, (1200, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(480);
    let (map, gantt) = top.split_horizontally(480);
    draw_map(model, plan, &map)?;
    draw_gantt(model, plan, &gantt)?;
    draw_energy(model, plan, &bottom)?;
    root.present().map_err(err)
}

pub(crate) fn draw_map<DB: DrawingBackend>(
    model: &Model,
    plan: &Plan,
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let points: Vec<Point> = model
        .agents
        .iter()
        .map(|a| a.start)
        .chain(model.tasks.iter().map(|t| t.position))
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = points.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), p| (a.min(p.x), b.max(p.x), c.min(p.y), d.max(p.y)),
    );
    if points.is_empty() {
        (x0, x1, y0, y1) = (0.0, 0.0, 0.0, 0.0);
    }
    let (xs, ys) = (axis(x0, x1, 0.0), axis(y0, y1, 0.0));
    let pad = ((xs.end - xs.start).max(ys.end - ys.start) * 0.05).max(1.0);
    (x0, x1, y0, y1) = (xs.start - pad, xs.end + pad, ys.start - pad, ys.end + pad);
    let frame = Frame::new(x0..x1, y0..y1);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{}: map and traverses", plan.scenario),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(err)?;
    for (i, agent) in model.agents.iter().enumerate() {
        let mut route = vec![frame.at(agent.start.x, agent.start.y)];
        for a in plan
            .actions
            .iter()
            .filter(|a| a.agents().contains(&agent.id))
        {
            match a {
                Action::Goto { to, .. } => route.push(frame.at(to[0], to[1])),
                Action::Rescue { target, .. } => {
                    if let Some(t) = model.agent_index(target) {
                        let at = model.agents[t].start;
                        route.push(frame.at(at.x, at.y));
                    }
                }
                _ => {}
            }
        }
        chart
            .draw_series(LineSeries::new(route, colour(i).stroke_width(2)))
            .map_err(err)?
            .label(agent.id.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour(i)));
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                frame.at(agent.start.x, agent.start.y),
                7,
                colour(i).filled(),
            )))
            .map_err(err)?;
    }
    let done: Vec<&str> = plan.actions.iter().filter_map(Action::task).collect();
    chart
        .draw_series(model.tasks.iter().map(|t| {
            let style = if done.contains(&t.id.as_str()) {
                BLACK.filled()
            } else {
                RGBColor(170, 170, 170).filled()
            };
            Circle::new(frame.at(t.position.x, t.position.y), 4, style)
        }))
        .map_err(err)?;
    chart
        .draw_series(model.tasks.iter().map(|t| {
            Text::new(
                t.id.clone(),
                frame.at(t.position.x, t.position.y),
                ("sans-serif", 11),
            )
        }))
        .map_err(err)?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}

pub(crate) fn draw_gantt<DB: DrawingBackend>(
    model: &Model,
    plan: &Plan,
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let n = model.agents.len() as f64;
    let horizon = axis(0.0, plan.makespan_s * 1.02, 1.0).end;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "schedule (grey: traverse, colour: task, red: rescue)",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..horizon, 0.0..n)
        .map_err(err)?;
    let frame = Frame::new(0.0..horizon, 0.0..n);
    let names: Vec<String> = model.agents.iter().map(|a| a.id.clone()).collect();
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_labels(model.agents.len() * 2 + 1)
        .y_label_formatter(&|y| {
            let i = y.floor() as usize;
            if (y - y.floor() - 0.5).abs() < 0.26 {
                names.get(i).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .draw()
        .map_err(err)?;
    for a in &plan.actions {
        for id in a.agents() {
            let Some(i) = model.agent_index(id) else {
                continue;
            };
            let style = match a {
                Action::Goto { .. } => RGBColor(190, 190, 190).filled(),
                Action::Rescue { .. } => RED.filled(),
                _ => colour(i).filled(),
            };
            let y = i as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [frame.at(a.start_s(), y + 0.2), frame.at(a.end_s(), y + 0.8)],
                    style,
                )))
                .map_err(err)?;
            if let Some(task) = a.task() {
                chart
                    .draw_series(std::iter::once(Text::new(
                        task.to_string(),
                        frame.at(a.start_s(), y + 0.9),
                        ("sans-serif", 10),
                    )))
                    .map_err(err)?;
            }
        }
    }
    Ok(())
}

pub(crate) fn draw_energy<DB: DrawingBackend>(
    model: &Model,
    plan: &Plan,
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let series = energy_profile(model, plan);
    let top = axis(
        0.0,
        model.agents.iter().map(|a| a.energy).fold(1.0, f64::max) * 1.05,
        1.0,
    )
    .end;
    let horizon = axis(0.0, plan.makespan_s * 1.02, 1.0).end;
    let mut chart = ChartBuilder::on(area)
        .caption("expected energy per agent", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..horizon, 0.0..top)
        .map_err(err)?;
    let frame = Frame::new(0.0..horizon, 0.0..top);
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("energy")
        .draw()
        .map_err(err)?;
    for (i, points) in series.into_iter().enumerate() {
        let mut line: Vec<(f64, f64)> = points.into_iter().map(|(t, e)| frame.at(t, e)).collect();
        if let Some(&(_, e)) = line.last() {
            line.push((horizon, e));
        }
        chart
            .draw_series(LineSeries::new(line, colour(i).stroke_width(2)))
            .map_err(err)?
            .label(model.agents[i].id.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour(i)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)
}
