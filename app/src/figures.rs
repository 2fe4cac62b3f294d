//! The report's figures (`deepgoal eval`), drawn from a `core::eval::report::Report` with
//! plotters as SVG and rasterised to PNG with resvg and the bundled Hack font: accuracy
//! against resolution, the error-rate density along each drive, curvature under vision delay.

use std::path::Path;

use anyhow::Context;
use deepgoal_core::dataset::FrameClass;
use deepgoal_core::eval::motion::{MotionTrial, RESOLUTIONS, accuracy};
use deepgoal_core::eval::report::markdown::{ACCURACY_FIGURE, TIME_DELAY_FIGURE, error_density_figure};
use deepgoal_core::eval::report::{DelaySection, ErrorDensity, MotionSection, Report};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::map::RoadMap;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Draws every figure `report` has into `out`.
pub fn report_figures(out: &Path, report: &Report, map: Option<&RoadMap>) -> anyhow::Result<()> {
    accuracy_figure(out, &report.motion)?;
    for density in &report.densities {
        error_density(out, density, &report.drives[density.drive], map)?;
    }
    if let Some(delay) = &report.delay {
        time_delay(out, delay)?;
    }
    Ok(())
}

/// SVG of a chart drawn by `draw` as `out/name.svg`, and its PNG as `out/name.png`.
fn save_figure(
    out: &Path,
    name: &str,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(root.clone())?;
        root.present().map_err(plot_err)?;
    }
    let svg_path = out.join(format!("{name}.svg"));
    write_atomic(&svg_path, svg.as_bytes()).with_context(|| format!("writing {}", svg_path.display()))?;
    let mut options = resvg::usvg::Options::default();
    options.fontdb_mut().load_font_data(epaint_default_fonts::HACK_REGULAR.to_vec());
    options.fontdb_mut().set_sans_serif_family("Hack");
    options.font_family = "Hack".into();
    let tree =
        resvg::usvg::Tree::from_str(&svg, &options).with_context(|| format!("parsing {}", svg_path.display()))?;
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.0, size.1).context("an empty figure")?;
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    let png = pixmap.encode_png().context("encoding the figure")?;
    let png_path = out.join(format!("{name}.png"));
    write_atomic(&png_path, &png).with_context(|| format!("writing {}", png_path.display()))
}

fn plot_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plotting: {e}")
}

/// The series legend of a report chart, boxed at `position`.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)
}

/// Accuracy against resolution, overall / straight / turning: DeepGoal solid, end-to-end
/// dashed; Δg = 0 red, 1 blue, 2 green.
fn accuracy_figure(out: &Path, motion: &MotionSection) -> anyhow::Result<()> {
    save_figure(out, ACCURACY_FIGURE, (1500, 450), |root| {
        let panels = root.split_evenly((1, 3));
        let classes =
            [("overall", None), ("straight", Some(FrameClass::Straight)), ("turning", Some(FrameClass::Turning))];
        for (area, (title, class)) in panels.iter().zip(classes) {
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(44)
                .build_cartesian_2d(2.0..24.0, 0.0..100.0)
                .map_err(plot_err)?;
            chart.configure_mesh().x_desc("resolution N").y_desc("accuracy %").draw().map_err(plot_err)?;
            for (dg, colour) in [(0usize, RED), (1, BLUE), (2, GREEN)] {
                let series = |trials: &[MotionTrial]| -> Vec<(f64, f64)> {
                    RESOLUTIONS
                        .iter()
                        .enumerate()
                        .filter_map(|(k, n)| accuracy(trials, class, k, dg).map(|a| (*n as f64, 100.0 * a)))
                        .collect()
                };
                chart
                    .draw_series(LineSeries::new(series(&motion.deepgoal_trials), colour.stroke_width(2)))
                    .map_err(plot_err)?
                    .label(format!("DeepGoal Δg={dg}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
                chart
                    .draw_series(DashedLineSeries::new(series(&motion.e2e_trials), 6, 4, colour.stroke_width(1)))
                    .map_err(plot_err)?
                    .label(format!("end-to-end Δg={dg}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(1)));
            }
            legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        Ok(())
    })
}

/// Each judged frame's position coloured by its error rate (green none, red all), over the
/// map's roads.
fn error_density(out: &Path, density: &ErrorDensity, name: &str, map: Option<&RoadMap>) -> anyhow::Result<()> {
    let positions = &density.positions;
    let (x0, x1) = positions.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.x), b.max(p.x)));
    let (y0, y1) = positions.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)));
    let span = (x1 - x0).max(y1 - y0) + 40.0;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    save_figure(out, &error_density_figure(density.drive), (700, 700), |root| {
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("local error rate, N = 7, Δg = 0 ({name})"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(44)
            .build_cartesian_2d(cx - span / 2.0..cx + span / 2.0, cy - span / 2.0..cy + span / 2.0)
            .map_err(plot_err)?;
        chart.configure_mesh().x_desc("east m").y_desc("north m").draw().map_err(plot_err)?;
        if let Some(map) = map {
            chart
                .draw_series(map.edges.iter().map(|e| {
                    let (a, b) = (map.nodes[e.from], map.nodes[e.to]);
                    PathElement::new(vec![(a.x, a.y), (b.x, b.y)], RGBColor(200, 200, 200).stroke_width(3))
                }))
                .map_err(plot_err)?;
        }
        chart
            .draw_series(positions.iter().zip(&density.rates).map(|(p, r)| {
                let c = RGBColor((255.0 * r) as u8, (200.0 * (1.0 - r)) as u8, 40);
                Circle::new((p.x, p.y), 4, c.filled())
            }))
            .map_err(plot_err)?;
        Ok(())
    })
}

/// Curvature along the drive under each vision delay: demonstrated, DeepGoal's kept
/// intention, end-to-end's held command.
fn time_delay(out: &Path, delay: &DelaySection) -> anyhow::Result<()> {
    save_figure(out, TIME_DELAY_FIGURE, (1400, 900), |root| {
        let rows = root.split_evenly((3, 1));
        for (area, run) in rows.iter().zip(&delay.runs) {
            let (frames, e2e_held) = (&run.frames, &run.e2e_held);
            let n = frames.len() as f64;
            let seconds = run.delay_frames as f64 * delay.frame_period_s;
            let mut chart = ChartBuilder::on(area)
                .caption(format!("vision delay {} frames ({seconds:.1} s)", run.delay_frames), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..n, -0.22..0.22)
                .map_err(plot_err)?;
            chart.configure_mesh().x_desc("frame").y_desc("κ 1/m").draw().map_err(plot_err)?;
            let line = |pick: &dyn Fn(usize) -> Option<f64>| -> Vec<(f64, f64)> {
                (0..frames.len()).filter_map(|i| pick(i).map(|k| (i as f64, k))).collect()
            };
            chart
                .draw_series(LineSeries::new(line(&|i| frames[i].human_curvature_per_m), BLACK.stroke_width(2)))
                .map_err(plot_err)?
                .label("demonstrated")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
            chart
                .draw_series(LineSeries::new(line(&|i| Some(frames[i].command.curvature_per_m)), BLUE.stroke_width(2)))
                .map_err(plot_err)?
                .label("DeepGoal, kept intention")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
            chart
                .draw_series(LineSeries::new(line(&|i| e2e_held[i]), MAGENTA.stroke_width(1)))
                .map_err(plot_err)?
                .label("end-to-end, held")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], MAGENTA.stroke_width(1)));
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    })
}
