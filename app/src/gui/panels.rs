//! The smaller views: the junction probe, the metrics plots with the pipeline profiler, and the
//! timeline.

use std::collections::BTreeMap;

use deepgoal_core::motion::arc_point;
use egui::{Color32, Pos2, Rect, Sense, Stroke, pos2, vec2};
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};

use super::engine::{FrameView, Stage};
use super::state::{Action, State};

/// What the metrics plot keeps of every frame it has seen (recorded route, no delay).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMetrics {
    /// IoU of prediction and demonstration.
    pub iou: Option<f64>,
    /// Δyaw, degrees.
    pub delta_yaw_deg: Option<f64>,
    /// The chosen curvature, 1/m.
    pub chosen_per_m: Option<f64>,
    /// The demonstrated curvature, 1/m.
    pub human_per_m: Option<f64>,
    /// The end-to-end baseline's curvature, 1/m.
    pub e2e_per_m: Option<f64>,
}

impl FrameMetrics {
    /// The metrics of a computed frame.
    pub fn of(view: &FrameView) -> Self {
        Self {
            iou: view.scores.map(|s| s.iou),
            delta_yaw_deg: view.scores.and_then(|s| s.delta_yaw_deg),
            chosen_per_m: view.plan.as_ref().map(|p| p.command.curvature_per_m),
            human_per_m: view.human_curvature_per_m,
            e2e_per_m: view.e2e_curvature_per_m,
        }
    }

    /// Poor: the prediction overlaps the demonstration less than half.
    pub fn is_poor(&self) -> bool {
        self.iou.is_some_and(|iou| iou < 0.5)
    }
}

/// Frame markers on the timeline.
#[derive(Debug, Clone, Default)]
pub struct Markers {
    /// Frames with a junction ahead (two or more branches on the road).
    pub junctions: Vec<usize>,
    /// Frames the demonstration turns at.
    pub turning: Vec<usize>,
}

/// The junction probe: each branch's intention and chosen curve side by side.
#[derive(Default)]
pub struct ProbeView {
    textures: Vec<(usize, egui::TextureHandle)>,
}

impl ProbeView {
    /// The view.
    pub fn ui(&mut self, ui: &mut egui::Ui, view: Option<&FrameView>) {
        let Some(view) = view else {
            working(ui, "computing");
            return;
        };
        if view.junction.is_empty() {
            ui.label("no junction ahead of this frame: step to one (the timeline marks them in yellow)");
            return;
        }
        if matches!(&view.request.route, super::engine::RouteChoice::Fake { name, .. } if name == "live") {
            ui.label("the probe runs on recorded drives, not live");
            return;
        }
        if view.probe.is_empty() {
            working(ui, "following the branches");
            return;
        }
        let id = super::camera_view::view_id(view);
        if self.textures.len() != view.probe.len() || self.textures.first().is_some_and(|(k, _)| *k != id) {
            self.textures = view
                .probe
                .iter()
                .map(|p| {
                    // Thumbnails at half size: they are drawn a third of the camera view's width.
                    let (w, h) = (view.camera.width() / 2, view.camera.height() / 2);
                    let mut image = image::RgbImage::from_fn(w, h, |u, v| *view.camera.get_pixel(2 * u, 2 * v));
                    let tint = super::camera_view::PREDICTION.map(u16::from);
                    for (u, v, px) in image.enumerate_pixels_mut() {
                        if p.mask.get_pixel_checked(2 * u, 2 * v).is_some_and(|m| m.0[0] != 0) {
                            px.0 = [0, 1, 2].map(|k| ((u16::from(px.0[k]) + tint[k]) / 2) as u8);
                        }
                    }
                    // The route shown, inset top-left as in the camera view.
                    let inset_w = (image.width() / 3).max(1);
                    let inset_h = (inset_w * p.route_image.height() / p.route_image.width().max(1)).max(1);
                    let inset = image::imageops::resize(
                        &*p.route_image,
                        inset_w,
                        inset_h,
                        image::imageops::FilterType::Triangle,
                    );
                    image::imageops::replace(&mut image, &inset, 0, 0);
                    let rgb =
                        egui::ColorImage::from_rgb([image.width() as usize, image.height() as usize], image.as_raw());
                    (id, ui.ctx().load_texture(format!("probe {}", p.branch.name()), rgb, egui::TextureOptions::LINEAR))
                })
                .collect();
        }
        let columns = view.probe.len();
        let width = (ui.available_width() / columns as f32 - 8.0).max(60.0);
        ui.horizontal_top(|ui| {
            for (p, (_, texture)) in view.probe.iter().zip(&self.textures) {
                ui.vertical(|ui| {
                    ui.set_width(width);
                    let road = if p.on_road { "" } else { " (no road)" };
                    ui.strong(format!("{}{road}", p.branch.name()));
                    let aspect = view.camera.height() as f32 / view.camera.width() as f32;
                    ui.image((texture.id(), vec2(width, width * aspect)));
                    let (rect, _) = ui.allocate_exact_size(vec2(width, width * 0.6), Sense::hover());
                    let painter = ui.painter_at(rect);
                    painter.rect_filled(rect, 2.0, Color32::from_gray(30));
                    let scale = rect.height() / 12.0;
                    let origin = rect.center_bottom() - vec2(0.0, 4.0);
                    let to_screen =
                        |x: f64, y: f64| -> Pos2 { origin + vec2(-(y as f32) * scale, -(x as f32) * scale) };
                    if let Some(plan) = &p.plan {
                        for c in &plan.candidates {
                            let chosen = c.index == plan.command.index;
                            let pts: Vec<Pos2> = (0..=40)
                                .map(|k| arc_point(c.curvature_per_m, k as f64 * 0.25))
                                .map(|q| to_screen(q.x, q.y))
                                .collect();
                            let stroke =
                                if chosen { Stroke::new(3.0, Color32::WHITE) } else { Stroke::new(1.0, Color32::GRAY) };
                            painter.add(egui::Shape::line(pts, stroke));
                        }
                        ui.label(format!("κ = {:+.3} 1/m", plan.command.curvature_per_m));
                    }
                });
            }
        });
    }
}

/// The pipeline's time per stage over the last results, for the profiler plot.
#[derive(Debug, Default)]
pub struct Profile {
    /// Per result, oldest first: the whole frame's milliseconds and each stage's.
    frames: std::collections::VecDeque<(f64, Vec<(Stage, f64)>)>,
}

impl Profile {
    /// Results kept.
    const KEPT: usize = 120;

    /// Takes in a result's times.
    pub fn add(&mut self, view: &FrameView) {
        self.frames.push_back((view.latency_ms, view.stages.clone()));
        while self.frames.len() > Self::KEPT {
            self.frames.pop_front();
        }
    }

    /// The median of the kept results' times of `stage` (`None`: the whole frame).
    pub fn median_ms(&self, stage: Option<Stage>) -> Option<f64> {
        let mut times: Vec<f64> = self
            .frames
            .iter()
            .filter_map(|(whole, stages)| match stage {
                None => Some(*whole),
                Some(s) => stages.iter().find(|(t, _)| *t == s).map(|(_, ms)| *ms),
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times.get(times.len() / 2).copied()
    }

    fn series(&self, stage: Option<Stage>) -> PlotPoints<'static> {
        let points: Vec<[f64; 2]> = self
            .frames
            .iter()
            .enumerate()
            .filter_map(|(k, (whole, stages))| {
                let ms = match stage {
                    None => Some(*whole),
                    Some(s) => stages.iter().find(|(t, _)| *t == s).map(|(_, ms)| *ms),
                };
                ms.map(|ms| [k as f64, ms])
            })
            .collect();
        points.into()
    }
}

/// Work under way: a spinner natively; in the browser a still label, since a spinner asks for
/// every UI frame and a UI frame there (a software WebGL) costs the CPU the work needs.
pub fn working(ui: &mut egui::Ui, what: &str) {
    if cfg!(target_arch = "wasm32") {
        ui.weak(format!("{what}…"));
    } else {
        ui.spinner();
    }
}

/// The metrics plot: IoU and Δyaw, and chosen vs demonstrated (and end-to-end) curvature over
/// the frames seen so far; then the profiler: the pipeline's time per stage over the last
/// results.
pub fn metrics_ui(ui: &mut egui::Ui, history: &BTreeMap<usize, FrameMetrics>, profile: &Profile, frame: usize) {
    ui.label(format!("{} frames measured (recorded route, no delay)", history.len()));
    let series = |f: &dyn Fn(&FrameMetrics) -> Option<f64>| -> PlotPoints<'static> {
        history.iter().filter_map(|(t, m)| f(m).map(|y| [*t as f64, y])).collect::<Vec<_>>().into()
    };
    let height = (ui.available_height() / 3.0 - 16.0).max(70.0);
    Plot::new("intention metrics").height(height).legend(Legend::default()).show(ui, |plot| {
        plot.line(Line::new("IoU %", series(&|m| m.iou.map(|x| 100.0 * x))));
        plot.line(Line::new("Δyaw °", series(&|m| m.delta_yaw_deg)));
        plot.vline(VLine::new("frame", frame as f64));
    });
    Plot::new("curvature").height(height).legend(Legend::default()).show(ui, |plot| {
        plot.line(Line::new("chosen", series(&|m| m.chosen_per_m)));
        plot.line(Line::new("demonstrated", series(&|m| m.human_per_m)));
        plot.line(Line::new("end-to-end", series(&|m| m.e2e_per_m)));
        plot.vline(VLine::new("frame", frame as f64));
    });
    let medians: Vec<String> = std::iter::once(None)
        .chain(Stage::ALL.into_iter().map(Some))
        .filter_map(|s| profile.median_ms(s).map(|ms| format!("{} {ms:.1}", s.map_or("frame", Stage::name))))
        .collect();
    ui.label(format!("pipeline, median ms of the last results: {}", medians.join(" · ")));
    Plot::new("profiler").height(height).legend(Legend::default()).show(ui, |plot| {
        plot.line(Line::new("whole frame ms", profile.series(None)));
        for stage in Stage::ALL {
            plot.line(Line::new(format!("{} ms", stage.name()), profile.series(Some(stage))));
        }
    });
}

/// The timeline: play/pause, step, speed, a scrub bar with markers for junctions (yellow),
/// turning frames (orange), corrected labels (cyan) and poor frames (red).
pub fn timeline_ui(
    ui: &mut egui::Ui,
    state: &State,
    markers: &Markers,
    history: &BTreeMap<usize, FrameMetrics>,
    status: &str,
    commands: &mut Vec<Action>,
) {
    let s = &state.session;
    let last = s.drive.len().saturating_sub(1);
    ui.horizontal(|ui| {
        if ui.button("|<").on_hover_text("first frame (Home)").clicked() {
            commands.push(Action::JumpStart);
        }
        if ui.button("<").on_hover_text("step back (←)").clicked() {
            commands.push(Action::Step(-1));
        }
        if ui.button(if s.playing { "pause" } else { "play" }).on_hover_text("Space").clicked() {
            commands.push(Action::TogglePlay);
        }
        if ui.button(">").on_hover_text("step (→)").clicked() {
            commands.push(Action::Step(1));
        }
        if ui.button(">|").on_hover_text("last frame (End)").clicked() {
            commands.push(Action::JumpEnd);
        }
        let mut speed = state.settings.speed;
        if ui.add(egui::Slider::new(&mut speed, 0.25..=4.0).logarithmic(true).text("× speed (− +)")).changed() {
            commands.push(Action::SetSpeed(speed));
        }
        let t = s.drive.poses().get(s.frame).map_or(0.0, |p| p.t_s);
        ui.label(format!("frame {} / {last} · t = {t:.1} s · {}", s.frame, s.drive.source_name()));
    });
    // The scrub bar.
    let (rect, response) = ui.allocate_exact_size(vec2(ui.available_width(), 22.0), Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 3.0, Color32::from_gray(50));
    let x_of = |f: usize| rect.min.x + (f as f32 + 0.5) / (last + 1) as f32 * rect.width();
    let tick = |f: usize, colour: Color32, band: (f32, f32)| {
        let x = x_of(f);
        painter.line_segment(
            [pos2(x, rect.min.y + band.0 * rect.height()), pos2(x, rect.min.y + band.1 * rect.height())],
            Stroke::new(1.5, colour),
        );
    };
    for &f in &markers.turning {
        tick(f, Color32::from_rgb(255, 140, 0), (0.0, 0.25));
    }
    for &f in &markers.junctions {
        tick(f, Color32::YELLOW, (0.25, 0.5));
    }
    for f in s.corrected_frames() {
        tick(f, Color32::from_rgb(0, 220, 255), (0.5, 0.75));
    }
    for (&f, m) in history {
        if m.is_poor() {
            tick(f, Color32::from_rgb(255, 40, 40), (0.75, 1.0));
        }
    }
    let x = x_of(s.frame);
    painter.rect_filled(
        Rect::from_center_size(pos2(x, rect.center().y), vec2(4.0, rect.height())),
        1.0,
        Color32::WHITE,
    );
    if (response.dragged() || response.clicked())
        && let Some(p) = response.interact_pointer_pos()
    {
        let f = ((p.x - rect.min.x) / rect.width() * (last + 1) as f32).floor().clamp(0.0, last as f32) as usize;
        commands.push(Action::Seek(f));
    }
    ui.horizontal(|ui| {
        ui.small("markers: turning orange · junction yellow · corrected cyan · poor IoU red");
        ui.separator();
        ui.small(status);
    });
}
