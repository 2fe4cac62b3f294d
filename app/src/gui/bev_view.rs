//! The bird's-eye view: the navigation score map as a heat map (a texture rebuilt only when
//! the plan changes), intention and obstacle cells, every candidate curve coloured by its
//! score with the chosen one highlighted, the demonstrated and end-to-end curves, and the
//! vehicle's previous poses during a vision delay.

use deepgoal_core::motion::{Plan, arc_point};
use egui::{Color32, Pos2, Rect, Sense, Stroke, pos2, vec2};
use nalgebra::Point2;

use super::engine::FrameView;
use super::state::{Action, MAX_DELAY_FRAMES, State};

/// Seconds per frame of the paper's drives (delays are in frames of 0.3 s).
const FRAME_S: f64 = 0.3;

/// The heat map's texture and the plan it shows.
#[derive(Default)]
pub struct BevView {
    texture: Option<(usize, egui::TextureHandle)>,
}

/// The heat map of `plan` as an image: image row 0 is the far end, column 0 the left edge.
/// Score above zero is green (brighter = higher), below zero red (each scaled to its peak); intention cells are tinted
/// white, obstacle cells black.
pub fn heat_map(plan: &Plan) -> egui::ColorImage {
    let spec = plan.score_map.spec();
    let (rows, cols) = (spec.rows(), spec.cols());
    let (w, h) = (cols, rows);
    let scores: Vec<f64> = plan.score_map.grid().values().to_vec();
    // Positive and negative scores scaled apart: obstacles weigh more and would wash out the
    // intention otherwise.
    let high = scores.iter().fold(1e-9_f64, |m, &s| m.max(s));
    let low = scores.iter().fold(1e-9_f64, |m, &s| m.max(-s));
    let mut image = egui::ColorImage::filled([w, h], Color32::BLACK);
    let cell = spec.cell_size_m();
    for i in 0..h {
        for j in 0..w {
            // Image (i, j) → vehicle-frame point: x ahead from the top, y left from the left.
            let x = spec.x_max_m() - (i as f64 + 0.5) * cell;
            let y = spec.y_max_m() - (j as f64 + 0.5) * cell;
            let Some((r, c)) = spec.cell_of(x, y) else { continue };
            let s = plan.score_map.grid().get(r, c).unwrap_or(0.0);
            let s = if s >= 0.0 { s / high } else { s / low };
            let mut colour = if s >= 0.0 {
                Color32::from_rgb(0, (40.0 + 215.0 * s) as u8, (30.0 * s) as u8)
            } else {
                Color32::from_rgb((40.0 + 215.0 * -s) as u8, 0, 0)
            };
            if plan.intention.get(r, c) == Some(true) {
                colour = colour.lerp_to_gamma(Color32::WHITE, 0.35);
            }
            if plan.obstacles.get(r, c) == Some(true) {
                colour = Color32::from_gray(10);
            }
            image.pixels[i * w + j] = colour;
        }
    }
    image
}

/// Red (worst) through yellow to green (best), for a score in [0, 1].
fn score_colour(t: f32) -> Color32 {
    let t = t.clamp(0.0, 1.0);
    if t < 0.5 {
        Color32::from_rgb(230, (460.0 * t) as u8, 30)
    } else {
        Color32::from_rgb((230.0 * (2.0 - 2.0 * t)) as u8, 230, 30)
    }
}

impl BevView {
    /// The view.
    pub fn ui(&mut self, ui: &mut egui::Ui, state: &State, view: Option<&FrameView>, commands: &mut Vec<Action>) {
        ui.horizontal_wrapped(|ui| {
            let mut n = state.settings.resolution_n;
            if ui.add(egui::Slider::new(&mut n, 3..=23).step_by(2.0).text("curves N (, .)")).changed() {
                commands.push(Action::SetResolution(n));
            }
            let mut delay_s = state.settings.delay_frames as f64 * FRAME_S;
            if ui
                .add(
                    egui::Slider::new(&mut delay_s, 0.0..=MAX_DELAY_FRAMES as f64 * FRAME_S)
                        .step_by(FRAME_S)
                        .text("vision delay s ([ ])"),
                )
                .changed()
            {
                commands.push(Action::SetDelay((delay_s / FRAME_S).round() as usize));
            }
        });
        let Some(view) = view else {
            super::panels::working(ui, "computing");
            return;
        };
        let Some(plan) = &view.plan else {
            ui.label("no intention to plan from (no network or no route)");
            return;
        };
        let id = super::camera_view::view_id(view);
        if self.texture.as_ref().is_none_or(|(k, _)| *k != id) {
            let texture = ui.ctx().load_texture("score map", heat_map(plan), egui::TextureOptions::NEAREST);
            self.texture = Some((id, texture));
        }
        let spec = plan.score_map.spec();
        let (width_m, depth_m) = (spec.y_max_m() - spec.y_min_m(), spec.x_max_m() - spec.x_min_m());
        let (outer, _) = ui.allocate_exact_size(ui.available_size() - vec2(0.0, 40.0), Sense::hover());
        let scale = (outer.width() / width_m as f32).min(outer.height() / depth_m as f32);
        let rect = Rect::from_center_size(outer.center(), vec2(width_m as f32 * scale, depth_m as f32 * scale));
        let to_screen = |p: Point2<f64>| -> Pos2 {
            pos2(
                rect.min.x + ((spec.y_max_m() - p.y) as f32) * scale,
                rect.min.y + ((spec.x_max_m() - p.x) as f32) * scale,
            )
        };
        let painter = ui.painter_at(outer);
        if let Some((_, t)) = &self.texture {
            painter.image(t.id(), rect, Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)), Color32::WHITE);
        }
        let (lo, hi) = plan
            .candidates
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c.score), b.max(c.score)));
        for c in &plan.candidates {
            let t = if hi > lo { ((c.score - lo) / (hi - lo)) as f32 } else { 1.0 };
            let chosen = c.index == plan.command.index;
            let points: Vec<Pos2> =
                std::iter::once(Point2::origin()).chain(c.points_m.iter().copied()).map(to_screen).collect();
            let stroke = if chosen { Stroke::new(4.0, Color32::WHITE) } else { Stroke::new(1.5, score_colour(t)) };
            painter.add(egui::Shape::line(points, stroke));
        }
        let arc = |curvature: f64| -> Vec<Pos2> {
            (0..=40).map(|k| to_screen(arc_point(curvature, k as f64 * 0.25))).collect()
        };
        if let Some(k) = view.human_curvature_per_m {
            painter.add(egui::Shape::dashed_line(&arc(k), Stroke::new(2.0, Color32::from_rgb(255, 80, 80)), 6.0, 4.0));
        }
        if let Some(k) = view.e2e_curvature_per_m {
            painter.add(egui::Shape::dashed_line(&arc(k), Stroke::new(2.0, Color32::from_rgb(230, 60, 230)), 3.0, 3.0));
        }
        for p in &view.delay_track_m {
            painter.circle_filled(to_screen(*p), 3.0, Color32::from_rgb(80, 160, 255));
        }
        // The vehicle.
        let o = to_screen(Point2::origin());
        painter.add(egui::Shape::convex_polygon(
            vec![o + vec2(0.0, -8.0), o + vec2(-5.0, 4.0), o + vec2(5.0, 4.0)],
            Color32::from_rgb(80, 160, 255),
            Stroke::NONE,
        ));
        ui.horizontal_wrapped(|ui| {
            let c = plan.command;
            ui.label(format!("chosen κ = {:+.3} 1/m (index {} of {})", c.curvature_per_m, c.index, c.n));
            if let Some(k) = view.human_curvature_per_m {
                ui.colored_label(Color32::from_rgb(255, 80, 80), format!("demonstrated {k:+.3}"));
            }
            if let Some(k) = view.e2e_curvature_per_m {
                ui.colored_label(Color32::from_rgb(230, 60, 230), format!("end-to-end {k:+.3}"));
            }
            if view.request.delay_frames > 0 {
                ui.colored_label(
                    Color32::from_rgb(80, 160, 255),
                    format!("intention kept for {} frames", view.request.delay_frames),
                );
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use deepgoal_core::geometry::Camera;
    use deepgoal_core::motion::{MotionConfig, MotionPlanner};
    use image::GrayImage;

    #[test]
    fn the_heat_map_is_bright_where_the_intention_is() {
        let camera = Camera::default_front();
        let planner = MotionPlanner::new(&camera, MotionConfig::default()).unwrap();
        // Intention: the bottom-centre of the image (the road just ahead).
        let (w, h) = (camera.width(), camera.height());
        let mask = GrayImage::from_fn(w, h, |u, v| {
            image::Luma([if v > h * 3 / 4 && u.abs_diff(w / 2) < w / 10 { 255 } else { 0 }])
        });
        let plan = planner.plan(&mask, &[]).unwrap();
        let image = heat_map(&plan);
        let [iw, ih] = image.size;
        let spec = plan.score_map.spec();
        // The cell a few metres straight ahead, and one far to the left.
        let pixel = |x: f64, y: f64| {
            let i = ((spec.x_max_m() - x) / spec.cell_size_m()) as usize;
            let j = ((spec.y_max_m() - y) / spec.cell_size_m()) as usize;
            image.pixels[i.min(ih - 1) * iw + j.min(iw - 1)]
        };
        assert!(pixel(5.0, 0.0).g() > 150, "{:?}", pixel(5.0, 0.0));
        assert!(pixel(5.0, 12.0).g() < 60, "{:?}", pixel(5.0, 12.0));
    }
}
