//! The picture of a planning call: the plan (thesis Figures 4.3 and 4.4) and, below
//! it, the quality of the best plan against planning time (thesis Figure 4.10).

use std::path::Path;

use plotters::prelude::*;

use crate::planner::improve::Improvement;
use crate::planner::model::Model;
use crate::planner::plan::Plan;
use crate::planner::plot::{PlotError, draw_energy, draw_gantt, draw_map, err};

/// Draws `plan` of `model` and the quality of each improvement in `history` to an SVG
/// file at `path`.
pub fn draw_with_quality(
    model: &Model,
    plan: &Plan,
    history: &[Improvement],
    path: &Path,
) -> Result<(), PlotError> {
    let root = SVGBackend::new(path, (1200, 1100)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, rest) = root.split_vertically(480);
    let (middle, bottom) = rest.split_vertically(320);
    let (map, gantt) = top.split_horizontally(480);
    draw_map(model, plan, &map)?;
    draw_gantt(model, plan, &gantt)?;
    draw_energy(model, plan, &middle)?;
    draw_quality(history, &bottom)?;
    root.present().map_err(err)
}

/// Quality against time: the spec's comparison score (value, plus where the makespan
/// lies between the longest and shortest seen at that value) as a step line over a
/// logarithmic time axis, one point per improvement.
fn draw_quality<DB: DrawingBackend>(
    history: &[Improvement],
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let points: Vec<(f64, f64)> = history
        .iter()
        .map(|i| (i.elapsed_ms.max(1e-3), i.quality(history)))
        .collect();
    let t0 = points.first().map_or(1e-3, |p| p.0) * 0.8;
    let t1 = points.last().map_or(1.0, |p| p.0).max(t0 * 10.0) * 1.25;
    let q0 = points.first().map_or(0.0, |p| p.1).floor();
    let q1 = points.iter().map(|p| p.1).fold(q0 + 1.0, f64::max).ceil();
    let mut chart = ChartBuilder::on(area)
        .caption(
            "quality of the best plan against planning time",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d((t0..t1).log_scale(), q0..q1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("planning time (ms)")
        .y_desc("value + makespan fraction")
        .draw()
        .map_err(err)?;
    let mut steps = Vec::with_capacity(points.len() * 2 + 1);
    for (k, &(t, q)) in points.iter().enumerate() {
        if k > 0 {
            steps.push((t, points[k - 1].1));
        }
        steps.push((t, q));
    }
    if let Some(&(_, q)) = points.last() {
        steps.push((t1, q));
    }
    chart
        .draw_series(LineSeries::new(steps, BLUE.stroke_width(2)))
        .map_err(err)?;
    chart
        .draw_series(points.iter().map(|&p| Circle::new(p, 3, BLUE.filled())))
        .map_err(err)?;
    Ok(())
}
