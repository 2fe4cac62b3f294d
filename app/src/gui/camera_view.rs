//! The camera view: the frame with its overlays (prediction green, demonstration red, their
//! intersection blue, the prediction's spline-fitted boundaries, laser points by range, the
//! route inset, per-frame metrics), zoom and pan, hover read-out, and the annotation tools.

use deepgoal_core::eval::intention::{IntentionScores, score};
use deepgoal_core::label::overlay::boundaries;
use deepgoal_core::label::{Class, LabelMap};
use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2, pos2, vec2};
use image::GrayImage;

use super::annotate::Edit;
use super::commands::UiCommand;
use super::engine::{FrameView, threshold};
use super::state::{Action, Overlay, State, Tool};

/// Pixels drawn in the colours of the paper's figures.
pub const PREDICTION: [u8; 3] = [40, 210, 60];
/// The demonstrated region.
pub const DEMONSTRATION: [u8; 3] = [230, 40, 40];
/// Where both agree.
pub const INTERSECTION: [u8; 3] = [40, 90, 240];

/// Colour of the dropout samples' spread (its opacity grows with the spread).
pub const SPREAD: [u8; 3] = [255, 170, 0];

/// Textures kept between frames, with what they were made from.
struct Cached<K> {
    key: K,
    texture: egui::TextureHandle,
}

/// What the overlay texture was made from.
#[derive(Clone, PartialEq)]
struct OverlayKey {
    view: usize,
    label_revision: u64,
    overlays: Vec<Overlay>,
    opacity_pct: u32,
}

/// The camera view's own state: zoom, pan, the stroke or polygon being drawn, textures.
#[derive(Default)]
pub struct CameraView {
    zoom: f32,
    pan: Vec2,
    stroke: Vec<[f32; 2]>,
    polygon: Vec<[f32; 2]>,
    /// The polygon vertex being dragged.
    dragged_vertex: Option<usize>,
    camera: Option<Cached<usize>>,
    overlay: Option<Cached<OverlayKey>>,
    inset: Option<Cached<usize>>,
    scores: Option<(OverlayKey, Option<IntentionScores>)>,
    /// Where the image was drawn last (screen points), for tests that draw on it.
    pub(super) image_rect: Option<Rect>,
}

/// An identity for a computed frame (each result has its own, whatever it shares with others).
pub fn view_id(view: &FrameView) -> usize {
    view.id as usize
}

fn color_image(image: &image::RgbImage) -> egui::ColorImage {
    egui::ColorImage::from_rgb([image.width() as usize, image.height() as usize], image.as_raw())
}

/// The intention overlay: prediction, demonstration and intersection as translucent colours.
pub fn overlay_image(
    probability: Option<&GrayImage>,
    spread: Option<&GrayImage>,
    label: Option<&LabelMap>,
    overlays: &[Overlay],
    opacity: f32,
    size: [usize; 2],
) -> egui::ColorImage {
    let on = |o| overlays.contains(&o);
    let alpha = (opacity.clamp(0.0, 1.0) * 255.0) as u8;
    let cut = (deepgoal_core::net::input::MASK_THRESHOLD * 255.0) as u8;
    let mut out = egui::ColorImage::filled(size, Color32::TRANSPARENT);
    let n = size[0] * size[1];
    // Raw buffers when their sizes match the view (they always do for a computed frame).
    let probability = probability.map(|p| p.as_raw().as_slice()).filter(|p| p.len() == n);
    let label = label.map(|l| l.ids().as_raw().as_slice()).filter(|l| l.len() == n);
    let spread = spread.map(|s| s.as_raw().as_slice()).filter(|s| s.len() == n && on(Overlay::Spread));
    let colour = |[r, g, b]: [u8; 3]| Color32::from_rgba_unmultiplied(r, g, b, alpha);
    let (intersection, prediction, demonstration) = (colour(INTERSECTION), colour(PREDICTION), colour(DEMONSTRATION));
    let intention = Class::Intention as u8;
    for (k, px) in out.pixels.iter_mut().enumerate() {
        let predicted = probability.is_some_and(|p| p[k] > cut);
        let shown = label.is_some_and(|l| l[k] == intention);
        if predicted && shown && on(Overlay::Intersection) {
            *px = intersection;
        } else if predicted && on(Overlay::Prediction) {
            *px = prediction;
        } else if shown && on(Overlay::Demonstration) {
            *px = demonstration;
        }
        // Where the samples disagree, over the rest: a spread of 0.5 (the most) is opaque.
        if let Some(s) = spread.map(|s| s[k]).filter(|&s| s > 16) {
            let a = (u16::from(s) * u16::from(alpha) / 255) as u8;
            *px = Color32::from_rgba_unmultiplied(SPREAD[0], SPREAD[1], SPREAD[2], a.max(px.a()));
        }
    }
    out
}

/// A colour for a laser range: near red through yellow and green to far blue.
pub fn range_colour(range_m: f32) -> Color32 {
    let t = (range_m / 40.0).clamp(0.0, 1.0);
    let hue = 0.66 * t;
    egui::ecolor::Hsva::new(hue, 0.9, 1.0, 1.0).into()
}

impl CameraView {
    fn image_rect(&self, outer: Rect, size: Vec2) -> Rect {
        let scale = (outer.width() / size.x).min(outer.height() / size.y);
        let zoom = if self.zoom > 0.0 { self.zoom } else { 1.0 };
        Rect::from_center_size(outer.center() + self.pan, size * scale * zoom)
    }

    /// The view; `commands` receives what the user did.
    pub fn ui(&mut self, ui: &mut egui::Ui, state: &State, view: Option<&FrameView>, commands: &mut Vec<Action>) {
        self.toolbar_ui(ui, state, commands);
        if let Some(view) = view.filter(|v| v.label.is_some()) {
            let frame = view.request.frame;
            let source = if state.session.edited(frame).is_some() {
                "edited (unsaved edits are kept until saved)"
            } else if view.label_corrected {
                "corrected"
            } else {
                "generated from the demonstration"
            };
            ui.small(format!("label of frame {frame}: {source}"));
        }
        let Some(view) = view else {
            ui.centered_and_justified(|ui| super::panels::working(ui, "computing the first frame"));
            return;
        };
        let id = view_id(view);
        let (w, h) = view.camera.dimensions();
        let size = vec2(w as f32, h as f32);
        let ctx = ui.ctx().clone();
        if self.camera.as_ref().is_none_or(|c| c.key != id) {
            let texture = ctx.load_texture("camera", color_image(&view.camera), egui::TextureOptions::LINEAR);
            self.camera = Some(Cached { key: id, texture });
        }
        let overlays: Vec<Overlay> = state.settings.overlays.iter().copied().collect();
        let edited = state.session.edited(view.request.frame).filter(|_| view.request.frame == state.session.frame);
        let label = edited.or(view.label.as_deref());
        let key = OverlayKey {
            view: id,
            label_revision: state.session.label_revision,
            overlays: overlays.clone(),
            opacity_pct: (state.settings.opacity * 100.0) as u32,
        };
        if self.overlay.as_ref().is_none_or(|c| c.key != key) {
            let image = overlay_image(
                view.probability.as_deref(),
                view.spread.as_deref(),
                label,
                &overlays,
                state.settings.opacity,
                [w as usize, h as usize],
            );
            let texture = ctx.load_texture("overlay", image, egui::TextureOptions::NEAREST);
            self.overlay = Some(Cached { key: key.clone(), texture });
        }
        if self.scores.as_ref().is_none_or(|(k, _)| k.view != id || k.label_revision != key.label_revision) {
            let scores = match (edited, &view.probability) {
                (Some(l), Some(p)) => Some(score(&threshold(p), &l.mask(Class::Intention))),
                _ => view.scores,
            };
            self.scores = Some((key.clone(), scores));
        }

        let (outer, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        let painter = ui.painter_at(outer);
        painter.rect_filled(outer, 0.0, Color32::from_gray(20));
        let rect = self.image_rect(outer, size);
        self.image_rect = Some(rect);
        let to_screen =
            |p: [f32; 2]| pos2(rect.min.x + p[0] / size.x * rect.width(), rect.min.y + p[1] / size.y * rect.height());
        let to_image =
            |p: Pos2| [(p.x - rect.min.x) / rect.width() * size.x, (p.y - rect.min.y) / rect.height() * size.y];
        let uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
        if let Some(c) = &self.camera {
            painter.image(c.texture.id(), rect, uv, Color32::WHITE);
        }
        if let Some(c) = &self.overlay {
            painter.image(c.texture.id(), rect, uv, Color32::WHITE);
        }
        let on = |o| state.settings.overlays.contains(&o);
        if on(Overlay::Boundaries)
            && let Some(p) = &view.probability
        {
            for line in boundaries(&threshold(p)) {
                let points: Vec<Pos2> = line.iter().map(|&q| to_screen(q)).collect();
                painter.add(egui::Shape::line(points, Stroke::new(2.0, Color32::from_rgb(255, 230, 0))));
            }
        }
        if on(Overlay::Laser) {
            for p in &view.laser_uv {
                painter.circle_filled(to_screen([p[0], p[1]]), 1.6, range_colour(p[2]));
            }
        }
        if on(Overlay::RouteInset)
            && let Some(route) = &view.route_image
        {
            if self.inset.as_ref().is_none_or(|c| c.key != id) {
                let texture = ctx.load_texture("route inset", color_image(route), egui::TextureOptions::LINEAR);
                self.inset = Some(Cached { key: id, texture });
            }
            if let Some(c) = &self.inset {
                let inset_w = rect.width() / 3.0;
                let inset = Rect::from_min_size(
                    rect.min + vec2(2.0, 2.0),
                    vec2(inset_w, inset_w * route.height() as f32 / route.width() as f32),
                );
                painter.rect_filled(inset.expand(2.0), 0.0, Color32::WHITE);
                painter.image(c.texture.id(), inset, uv, Color32::WHITE);
            }
        }
        if on(Overlay::Metrics)
            && let Some((_, Some(s))) = &self.scores
        {
            let text = format!(
                "IoU {:.1} %\ncover {}\nΔyaw {}",
                100.0 * s.iou,
                s.cover_rate.map_or("–".into(), |c| format!("{:.1} %", 100.0 * c)),
                s.delta_yaw_deg.map_or("–".into(), |d| format!("{d:.1}°")),
            );
            let at = pos2(rect.max.x.min(outer.max.x) - 6.0, rect.min.y.max(outer.min.y) + 6.0);
            let galley = painter.layout_no_wrap(text, egui::FontId::monospace(13.0), Color32::WHITE);
            let r = egui::Align2::RIGHT_TOP.anchor_size(at, galley.size());
            painter.rect_filled(r.expand(4.0), 3.0, Color32::from_black_alpha(160));
            painter.galley(r.min, galley, Color32::WHITE);
        }

        self.interact(ui, &response, outer, size, state, view, label, commands, &to_image);
        // What is being drawn, on top.
        let tool = state.settings.tool;
        let radius_screen = state.settings.brush_radius_px * rect.width() / size.x;
        for p in &self.stroke {
            painter.circle_filled(to_screen(*p), radius_screen, Color32::from_rgba_unmultiplied(255, 255, 255, 60));
        }
        if !self.polygon.is_empty() {
            let mut points: Vec<Pos2> = self.polygon.iter().map(|&p| to_screen(p)).collect();
            if let Some(hover) = response.hover_pos() {
                points.push(hover);
            }
            painter.add(egui::Shape::line(points.clone(), Stroke::new(1.5, Color32::WHITE)));
            for p in &points[..self.polygon.len()] {
                painter.circle_stroke(*p, 4.0, Stroke::new(1.5, Color32::WHITE));
            }
        }
        if matches!(tool, Tool::Brush | Tool::Eraser)
            && let Some(hover) = response.hover_pos()
        {
            painter.circle_stroke(hover, radius_screen, Stroke::new(1.0, Color32::WHITE));
        }
    }

    fn toolbar_ui(&mut self, ui: &mut egui::Ui, state: &State, commands: &mut Vec<Action>) {
        ui.horizontal_wrapped(|ui| {
            for o in Overlay::ALL {
                let mut on = state.settings.overlays.contains(&o);
                if ui
                    .toggle_value(&mut on, o.name())
                    .on_hover_text(format!("key {}", UiCommand::ToggleOverlay(o).key_text()))
                    .changed()
                {
                    commands.push(Action::ToggleOverlay(o));
                }
            }
            ui.separator();
            for t in Tool::ALL {
                if ui
                    .selectable_label(state.settings.tool == t, t.name())
                    .on_hover_text(format!("key {}", UiCommand::SetTool(t).key_text()))
                    .clicked()
                {
                    commands.push(Action::SetTool(t));
                }
            }
            let mut radius = state.settings.brush_radius_px;
            if ui.add(egui::DragValue::new(&mut radius).range(1.0..=60.0).prefix("brush ").suffix(" px")).changed() {
                commands.push(Action::SetBrush(radius));
            }
            let mut opacity = state.settings.opacity;
            if ui.add(egui::Slider::new(&mut opacity, 0.05..=1.0).text("opacity")).changed() {
                commands.push(Action::SetOpacity(opacity));
            }
            if ui.button("propagate (T)").on_hover_text("carry this frame's label to the next frames").clicked() {
                commands.push(Action::Propagate);
            }
            if ui.button("reset view").clicked() {
                self.zoom = 1.0;
                self.pan = Vec2::ZERO;
            }
        });
    }

    #[allow(clippy::too_many_arguments)]
    fn interact(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        outer: Rect,
        size: Vec2,
        state: &State,
        view: &FrameView,
        label: Option<&LabelMap>,
        commands: &mut Vec<Action>,
        to_image: &dyn Fn(Pos2) -> [f32; 2],
    ) {
        let tool = state.settings.tool;
        if self.zoom <= 0.0 {
            self.zoom = 1.0;
        }
        // Zoom about the pointer with the wheel; pan with the secondary or middle button, or
        // the primary one when navigating.
        if let Some(hover) = response.hover_pos() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                let factor = (scroll / 200.0).exp();
                let zoom = (self.zoom * factor).clamp(1.0, 16.0);
                let c0 = outer.center();
                self.pan = (hover - c0) - (hover - c0 - self.pan) * (zoom / self.zoom);
                self.zoom = zoom;
            }
        }
        let panning = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (tool == Tool::Navigate && response.dragged_by(egui::PointerButton::Primary));
        if panning {
            self.pan += response.drag_delta();
        }
        if response.double_clicked() && tool == Tool::Navigate {
            self.zoom = 1.0;
            self.pan = Vec2::ZERO;
        }
        let inside = |p: [f32; 2]| p[0] >= 0.0 && p[1] >= 0.0 && p[0] < size.x && p[1] < size.y;
        match tool {
            Tool::Navigate => {}
            Tool::Brush | Tool::Eraser => {
                if response.dragged_by(egui::PointerButton::Primary)
                    && let Some(p) = response.interact_pointer_pos()
                {
                    self.stroke.push(to_image(p));
                }
                if response.clicked()
                    && let Some(p) = response.interact_pointer_pos()
                {
                    self.stroke.push(to_image(p));
                }
                let released = response.drag_stopped() || response.clicked();
                if released && !self.stroke.is_empty() {
                    commands.push(Action::Edit(Edit::Stroke {
                        points: std::mem::take(&mut self.stroke),
                        radius_px: state.settings.brush_radius_px,
                        erase: tool == Tool::Eraser,
                    }));
                }
            }
            Tool::Polygon => {
                // Vertices placed so far can be dragged into place before the polygon closes.
                let grab_px = {
                    let (a, b) = (to_image(outer.center()), to_image(outer.center() + Vec2::new(8.0, 0.0)));
                    (b[0] - a[0]).abs()
                };
                if response.drag_started_by(egui::PointerButton::Primary)
                    && let Some(p) = response.interact_pointer_pos()
                {
                    let q = to_image(p);
                    self.dragged_vertex = self.polygon.iter().position(|v| (v[0] - q[0]).hypot(v[1] - q[1]) < grab_px);
                }
                if let (Some(k), Some(p)) = (self.dragged_vertex, response.interact_pointer_pos())
                    && response.dragged_by(egui::PointerButton::Primary)
                    && let Some(v) = self.polygon.get_mut(k)
                {
                    *v = to_image(p);
                }
                if response.drag_stopped() {
                    self.dragged_vertex = None;
                }
                if response.clicked()
                    && let Some(p) = response.interact_pointer_pos()
                {
                    let q = to_image(p);
                    let closes = self.polygon.len() >= 3 && {
                        let first = self.polygon[0];
                        (first[0] - q[0]).hypot(first[1] - q[1]) < 6.0
                    };
                    if closes {
                        commands.push(Action::Edit(Edit::Polygon { vertices: std::mem::take(&mut self.polygon) }));
                    } else if inside(q) {
                        self.polygon.push(q);
                    }
                }
                if ui.input(|i| i.key_pressed(egui::Key::Enter)) && self.polygon.len() >= 3 {
                    commands.push(Action::Edit(Edit::Polygon { vertices: std::mem::take(&mut self.polygon) }));
                }
                if ui.input(|i| i.key_pressed(egui::Key::Escape)) {
                    self.polygon.clear();
                }
            }
            Tool::Fill => {
                if response.clicked()
                    && let Some(p) = response.interact_pointer_pos()
                {
                    let q = to_image(p);
                    if inside(q) {
                        commands
                            .push(Action::Edit(Edit::Fill { at: [q[0] as u32, q[1] as u32], class: Class::Intention }));
                    }
                }
            }
        }
        if tool != Tool::Polygon {
            self.polygon.clear();
        }
        // Hover: pixel, class and probability.
        if let Some(p) = response.hover_pos() {
            let q = to_image(p);
            if inside(q) {
                let (u, v) = (q[0] as u32, q[1] as u32);
                let class = label.and_then(|l| l.class_at(u, v)).map_or("–", |c| c.name());
                let probability = view
                    .probability
                    .as_ref()
                    .map_or("–".into(), |pr| format!("{:.2}", f32::from(pr.get_pixel(u, v).0[0]) / 255.0));
                response
                    .clone()
                    .on_hover_text_at_pointer(format!("pixel ({u}, {v})\nlabel {class}\nintention p = {probability}"));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlay_colours_follow_the_paper_and_the_toggles() {
        let mut probability = GrayImage::new(4, 1);
        probability.put_pixel(0, 0, image::Luma([255]));
        probability.put_pixel(1, 0, image::Luma([255]));
        let mut label = LabelMap::filled(4, 1, Class::Free);
        label.set(1, 0, Class::Intention);
        label.set(2, 0, Class::Intention);
        let all = [Overlay::Prediction, Overlay::Demonstration, Overlay::Intersection];
        let image = overlay_image(Some(&probability), None, Some(&label), &all, 1.0, [4, 1]);
        let rgb = |k: usize| [image.pixels[k].r(), image.pixels[k].g(), image.pixels[k].b()];
        assert_eq!([rgb(0), rgb(1), rgb(2)], [PREDICTION, INTERSECTION, DEMONSTRATION]);
        assert_eq!(image.pixels[3], Color32::TRANSPARENT);
        let only_prediction =
            overlay_image(Some(&probability), None, Some(&label), &[Overlay::Prediction], 1.0, [4, 1]);
        assert_eq!(only_prediction.pixels[2], Color32::TRANSPARENT, "demonstration hidden");
        assert_eq!(only_prediction.pixels[1].g(), PREDICTION[1], "no intersection colour when it is off");
    }
}
