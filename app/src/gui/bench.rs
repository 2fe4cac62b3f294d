//! `deepgoal bench-gui`: the UI's own frame time with every view open on the demo drive, the
//! inference worker excluded (each frame's results are computed first, untimed; the timed part
//! is the egui pass that lays out and paints every view, texture uploads included, and the
//! tessellation of its shapes; the GPU's drawing is not in it).

use std::time::Instant;

use super::{App, Pane, Setup};

/// Every pane at once, in a grid.
fn all_panes() -> egui_tiles::Tree<Pane> {
    let mut tiles = egui_tiles::Tiles::default();
    let panes = [Pane::Camera, Pane::Bev, Pane::Map, Pane::Probe, Pane::Metrics].map(|p| tiles.insert_pane(p)).to_vec();
    let root = tiles.insert_grid_tile(panes);
    egui_tiles::Tree::new(egui::Id::unique("bench layout"), root, tiles)
}

/// Runs the benchmark over `frames` frames of the demo drive, from frame `start`, and prints
/// the frame-time distribution.
pub fn run(frames: usize, start: usize) -> anyhow::Result<()> {
    let ctx = egui::Context::default();
    let mut app = App::new(&ctx, None, Setup::demo(None)?, super::engine::Compute::Inline);
    app.tree = all_panes();
    let input = || egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, egui::vec2(1400.0, 860.0))),
        ..Default::default()
    };
    let pass = |app: &mut App| {
        let output = ctx.run_ui(input(), |ui| app.frame_ui(ui));
        let primitives = ctx.tessellate(output.shapes, output.pixels_per_point);
        std::hint::black_box(primitives.len());
    };
    // Warm-up: fonts, first textures.
    pass(&mut app);
    pass(&mut app);
    let last = app.state.session.drive.len().saturating_sub(1);
    let mut times_ms = Vec::with_capacity(frames * 2);
    let mut inference_ms = Vec::with_capacity(frames);
    for k in 0..frames {
        app.state.session.frame = (start + k).min(last);
        let t = Instant::now();
        app.sync();
        inference_ms.push(t.elapsed().as_secs_f64() * 1e3);
        // The frame the new results arrive in (textures rebuilt), then a steady one.
        for _ in 0..2 {
            let t = Instant::now();
            pass(&mut app);
            times_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    let quantile = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    };
    let n = times_ms.len();
    println!(
        "UI frame time, all five views on the demo drive ({n} passes over {frames} frames from {start}): \
         median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        quantile(&mut times_ms, 0.5),
        quantile(&mut times_ms, 0.95),
        quantile(&mut times_ms, 1.0)
    );
    println!(
        "(excluded) inference + score map + probe, inline: median {:.1} ms per frame",
        quantile(&mut inference_ms, 0.5)
    );
    Ok(())
}
