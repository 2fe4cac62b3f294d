//! The report's text: every section of a [`Report`] as Markdown tables, with links to the
//! figures named by [`ACCURACY_FIGURE`], [`ERROR_DENSITY_FIGURE`] and [`TIME_DELAY_FIGURE`]
//! (PNG, and SVG beside it) and to the sample panels.

use std::fmt::Write as _;

use super::{DelaySection, JunctionSection, MotionSection, Report, paper_name};
use crate::eval::motion::RESOLUTIONS;

/// The accuracy figure's file name without extension.
pub const ACCURACY_FIGURE: &str = "accuracy";

/// The first drive's error-density figure's file name without extension (the others add
/// `_N`, N the drive's index).
pub const ERROR_DENSITY_FIGURE: &str = "error_density";

/// The time-delay figure's file name without extension.
pub const TIME_DELAY_FIGURE: &str = "time_delay";

/// The error-density figure of drive `drive`, without extension.
pub fn error_density_figure(drive: usize) -> String {
    if drive == 0 { ERROR_DENSITY_FIGURE.to_string() } else { format!("{ERROR_DENSITY_FIGURE}_{drive}") }
}

/// Seconds as the report prints them: at most two decimals, no trailing zeros (0.3, 0.1, 0.25).
pub fn seconds(s: f64) -> String {
    let text = format!("{s:.2}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn on_off(dropout: bool) -> &'static str {
    if dropout { "on" } else { "off" }
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".to_string(), |v| format!("{:.1}", 100.0 * v))
}

/// The report as Markdown: `command` is the command line's arguments after `deepgoal eval`,
/// `elapsed_s` how long the run took.
pub fn markdown(report: &Report, command: &str, elapsed_s: f64) -> String {
    let mut md = String::new();
    // Writing to a String cannot fail.
    let _ = write_all(&mut md, report, command, elapsed_s);
    md
}

fn write_all(md: &mut String, report: &Report, command: &str, elapsed_s: f64) -> std::fmt::Result {
    writeln!(md, "# DeepGoal evaluation report\n")?;
    let models: Vec<String> = report.models.iter().map(|(k, p)| format!("{} ({p})", paper_name(*k))).collect();
    writeln!(
        md,
        "Drives: {} ({} frames evaluated). Models: {}. Command: `deepgoal eval{command}`.\n",
        report.drives.join(", "),
        report.frames,
        models.join(", "),
    )?;
    table_one(md, report)?;
    table_two(md, report)?;
    motion(md, &report.motion)?;
    for density in &report.densities {
        let figure = error_density_figure(density.drive);
        let drive = &report.drives[density.drive];
        // One heading per drive: with several, each names its drive.
        let heading = if report.drives.len() > 1 { format!(": {drive}") } else { String::new() };
        writeln!(
            md,
            "## Error-rate density along the route{heading}\n\nEach moving frame's position coloured by the error share (N = 7, Δg = 0) of the frames within 15 m: green none, red all ({drive}).\n\n![Error density]({figure}.png)\n"
        )?;
    }
    if let Some(delay) = &report.delay {
        time_delay(md, delay, &report.drives[delay.drive])?;
    }
    if let Some(junctions) = &report.junctions {
        junction_table(md, junctions)?;
    }
    writeln!(
        md,
        "## Sample panels\n\nPrediction green, demonstration red, both blue, the prediction's spline-fitted boundaries yellow, the route inset top-left (dropout on).\n"
    )?;
    for panel in &report.samples {
        let models: Vec<&str> = panel.models.iter().map(|k| paper_name(*k)).collect();
        writeln!(
            md,
            "{}, frame {} ({}):\n\n![{}]({})\n",
            panel.title,
            panel.frame,
            models.join(" | "),
            panel.title,
            panel.file_name()
        )?;
    }
    writeln!(md, "---\nMade in {elapsed_s:.0} s.")
}

fn table_one(md: &mut String, report: &Report) -> std::fmt::Result {
    writeln!(md, "## Table I: intention metrics\n")?;
    writeln!(
        md,
        "IoU against the demonstrated region, cover_rate of the predicted centre line, Δyaw between centre lines (docs/design.md §7); recorded route, no offset.\n"
    )?;
    writeln!(md, "| model | dropout | IoU % (all) | cover % | Δyaw ° | IoU % straight | IoU % turning | frames |")?;
    writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|")?;
    for r in &report.intention {
        writeln!(
            md,
            "| {} | {} | {:.2} | {:.1} | {:.2} | {:.2} | {:.2} | {} |",
            paper_name(r.model),
            on_off(r.dropout),
            100.0 * r.iou,
            100.0 * r.cover,
            r.dyaw_deg,
            100.0 * r.iou_straight,
            100.0 * r.iou_turning,
            r.frames
        )?;
    }
    writeln!(
        md,
        "\nThe paper (its own data, dropout on): cgan_basic 62.06 / 95.9 / 13.71°, cgan_lstm 78.01 / 98.9 / 9.05°.\n"
    )
}

fn table_two(md: &mut String, report: &Report) -> std::fmt::Result {
    writeln!(md, "## Table II: intention metrics per localization-error level\n")?;
    writeln!(md, "The route image displaced by a random offset of each level per frame (seed {}).\n", report.seed)?;
    writeln!(md, "| model | dropout | level | IoU % | cover % | Δyaw ° |")?;
    writeln!(md, "|---|---|---|---:|---:|---:|")?;
    for r in &report.levels {
        writeln!(
            md,
            "| {} | {} | {} | {:.2} | {:.1} | {:.2} |",
            paper_name(r.model),
            on_off(r.dropout),
            r.level.name(),
            100.0 * r.iou,
            100.0 * r.cover,
            r.dyaw_deg
        )?;
    }
    Ok(())
}

fn motion(md: &mut String, m: &MotionSection) -> std::fmt::Result {
    writeln!(md, "## Motion accuracy against control resolution\n")?;
    writeln!(
        md,
        "Share of moving frames (v ≥ 0.5 m/s) whose chosen curve is within Δg sections of the demonstrated curvature (heading change over the next {} m), N = 3 … 23. DeepGoal = {} masks (dropout on; the last three columns with it off) → score map → curves; end-to-end = its curvature ω/v mapped to the same sections. The figure is with dropout on. {} DeepGoal trials, {} end-to-end trials.\n",
        m.human_lookahead_m,
        m.deepgoal.map_or("none", paper_name),
        m.deepgoal_trials.len(),
        m.e2e_trials.len()
    )?;
    writeln!(
        md,
        "| N | DeepGoal Δg=0 | Δg=1 | Δg=2 | end-to-end Δg=0 | Δg=1 | Δg=2 | DeepGoal dropout off Δg=0 | Δg=1 | Δg=2 |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
    for (k, n) in RESOLUTIONS.iter().enumerate() {
        let [dg0, e0, off0] = m.accuracies(None, k, 0);
        let [dg1, e1, off1] = m.accuracies(None, k, 1);
        let [dg2, e2, off2] = m.accuracies(None, k, 2);
        let cells = [dg0, dg1, dg2, e0, e1, e2, off0, off1, off2].map(pct);
        writeln!(md, "| {n} | {} |", cells.join(" | "))?;
    }
    writeln!(
        md,
        "\n![Accuracy against resolution: DeepGoal solid, end-to-end dashed; Δg = 0 red, 1 blue, 2 green]({ACCURACY_FIGURE}.png) ([SVG]({ACCURACY_FIGURE}.svg))\n"
    )
}

fn time_delay(md: &mut String, delay: &DelaySection, drive: &str) -> std::fmt::Result {
    writeln!(
        md,
        "## Time delay\n\nVision delivers every d + 1 frames ({} s each); in between DeepGoal moves its last intention by odometry and re-plans with the new laser scan, end-to-end holds its last command. Mean |κ − κ_human| over the moving frames of {drive}, 1/m:\n",
        seconds(delay.frame_period_s)
    )?;
    writeln!(md, "| delay | DeepGoal (kept intention) | DeepGoal (held command) | end-to-end (held) |")?;
    writeln!(md, "|---|---:|---:|---:|")?;
    for run in &delay.runs {
        let (kept, held, e2e) = run.errors();
        writeln!(
            md,
            "| {} frames ({:.1} s) | {kept:.4} | {held:.4} | {} |",
            run.delay_frames,
            run.delay_frames as f64 * delay.frame_period_s,
            if delay.e2e { format!("{e2e:.4}") } else { "–".into() }
        )?;
    }
    writeln!(
        md,
        "\n![Curvature along the drive under delay]({TIME_DELAY_FIGURE}.png) ([SVG]({TIME_DELAY_FIGURE}.svg))\n"
    )
}

fn junction_table(md: &mut String, j: &JunctionSection) -> std::fmt::Result {
    writeln!(
        md,
        "## Multi-modality at junctions\n\nAt every junction 8–20 m ahead with two or more branches on the road, each branch's fake route is shown in turn; the model follows it when that branch's exclusive region is the one its prediction covers most (docs/design.md §7). pix2pix sees no route: its share is the chance baseline. Dropout on.\n"
    )?;
    writeln!(md, "| model | branch-following % | chance % | trials | junction frames | followed by branch shown |")?;
    writeln!(md, "|---|---:|---:|---:|---:|---|")?;
    for row in &j.rows {
        let (share, chance) = row.summary();
        writeln!(
            md,
            "| {} | {:.1} | {:.1} | {} | {} | {} |",
            row.model.map_or("the demonstration's labels (ceiling)", paper_name),
            100.0 * share,
            100.0 * chance,
            row.trials.len(),
            row.frames,
            row.shown()
        )?;
    }
    writeln!(
        md,
        "\nFake routes the road does not allow (a straight line where no road goes): share of the predicted region (its ground points, flat-ground back-projection) that lies on the carriageway.\n"
    )?;
    writeln!(md, "| model | on-road share % | trials |")?;
    writeln!(md, "|---|---:|---:|")?;
    for (kind, mean, n) in &j.on_road {
        writeln!(md, "| {} | {:.1} | {n} |", paper_name(*kind), 100.0 * mean)?;
    }
    writeln!(md)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::report::DelayRun;

    #[test]
    fn seconds_drop_trailing_zeros() {
        assert_eq!(seconds(0.3), "0.3");
        assert_eq!(seconds(0.1), "0.1");
        assert_eq!(seconds(0.25), "0.25");
        assert_eq!(seconds(1.0), "1");
    }

    #[test]
    fn the_time_delay_is_in_the_drives_own_frame_period() {
        let section = |frame_period_s| DelaySection {
            drive: 0,
            frame_period_s,
            e2e: false,
            runs: [0, 3, 7]
                .map(|delay_frames| DelayRun { delay_frames, frames: Vec::new(), e2e_held: Vec::new() })
                .to_vec(),
        };
        let mut kitti = String::new();
        time_delay(&mut kitti, &section(0.1), "kitti").unwrap();
        assert!(kitti.contains("(0.1 s each)"), "{kitti}");
        assert!(kitti.contains("| 3 frames (0.3 s) |") && kitti.contains("| 7 frames (0.7 s) |"), "{kitti}");
        let mut sim = String::new();
        time_delay(&mut sim, &section(0.3), "sim").unwrap();
        assert!(sim.contains("(0.3 s each)") && sim.contains("| 3 frames (0.9 s) |"), "{sim}");
    }
}
