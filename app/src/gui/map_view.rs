//! The map view: roads, the global route, the driven track, the GPS track and the current
//! pose; drag to draw a fake route; offset the real route (dx, dy, yaw) or pick a
//! localization-error level; at a junction, one-click straight / left / right.

use std::sync::Arc;

use deepgoal_core::map::RoadMap;
use deepgoal_core::route::fake::Branch;
use deepgoal_core::route::local::{OffsetLevel, RouteOffset};
use egui::{Color32, Pos2, Sense, Stroke, vec2};
use nalgebra::Point2;
use rand::SeedableRng;

use super::engine::{FrameView, RouteChoice};
use super::state::{Action, LiveAction, State};

/// How far ahead along the vehicle's heading the offset handle sits, metres.
const HANDLE_AHEAD_M: f64 = 15.0;

/// What the map view draws from, fixed for a drive.
pub struct MapData {
    /// The road map, when there is one.
    pub map: Option<Arc<RoadMap>>,
    /// The aligned route, map frame.
    pub route_m: Vec<Point2<f64>>,
    /// The driven track.
    pub track_m: Vec<Point2<f64>>,
    /// The GPS fixes.
    pub gps_m: Vec<Point2<f64>>,
    /// In live drive mode: the vehicle, its route and where it went.
    pub live: Option<LiveMap>,
}

/// What the map shows of a live drive.
pub struct LiveMap {
    /// The vehicle now.
    pub pose: deepgoal_core::geometry::Pose2,
    /// The route it follows.
    pub route_m: Arc<Vec<Point2<f64>>>,
    /// Where it went.
    pub track_m: Vec<Point2<f64>>,
}

/// The view's own state.
pub struct MapView {
    /// Map-frame point at the view's centre.
    centre: Option<Point2<f64>>,
    /// Pixels per metre.
    scale: f32,
    /// Follow the vehicle.
    follow: bool,
    /// Drawing a route.
    drawing: bool,
    drawn: Vec<Point2<f64>>,
    offset: RouteOffset,
    level: OffsetLevel,
    seed: u64,
    /// Where the map was drawn last (screen points), for tests that draw on it.
    pub(super) rect: Option<egui::Rect>,
}

impl Default for MapView {
    fn default() -> Self {
        Self {
            centre: None,
            scale: 2.0,
            follow: true,
            drawing: false,
            drawn: Vec::new(),
            offset: RouteOffset::default(),
            level: OffsetLevel::Minor,
            seed: 0,
            rect: None,
        }
    }
}

/// `points` resampled every `step_m` along the polyline.
pub fn resample(points: &[Point2<f64>], step_m: f64) -> Vec<Point2<f64>> {
    let Some(&first) = points.first() else { return Vec::new() };
    let mut out = vec![first];
    let mut carry = 0.0;
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let length = (b - a).norm();
        let mut s = step_m - carry;
        while s <= length {
            out.push(a + (b - a) * (s / length));
            s += step_m;
        }
        carry = length - (s - step_m);
    }
    if let (Some(&last), Some(&end)) = (out.last(), points.last())
        && (end - last).norm() > 1e-6
    {
        out.push(end);
    }
    out
}

impl MapView {
    /// The view.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        state: &State,
        view: Option<&FrameView>,
        data: &MapData,
        commands: &mut Vec<Action>,
    ) {
        let pose = match &data.live {
            Some(live) => Some(live.pose),
            None => state.session.drive.poses().get(state.session.frame).map(|p| p.pose.to_pose2()),
        };
        self.controls_ui(ui, state, view, commands);
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        self.rect = Some(rect);
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(235));
        if self.follow
            && let Some(p) = pose
        {
            self.centre = Some(p.position());
        }
        let centre = *self.centre.get_or_insert_with(|| data.track_m.first().copied().unwrap_or_else(Point2::origin));
        let scale = self.scale;
        let to_screen = |p: Point2<f64>| -> Pos2 {
            rect.center() + vec2(((p.x - centre.x) as f32) * scale, -((p.y - centre.y) as f32) * scale)
        };
        let to_map = |s: Pos2| -> Point2<f64> {
            let d = s - rect.center();
            Point2::new(centre.x + f64::from(d.x / scale), centre.y - f64::from(d.y / scale))
        };
        // Zoom with the wheel, pan with a drag (or draw when drawing).
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.scale = (self.scale * (scroll / 200.0).exp()).clamp(0.05, 40.0);
            }
        }
        if self.drawing {
            if response.drag_started() {
                self.drawn.clear();
            }
            if response.dragged_by(egui::PointerButton::Primary)
                && let Some(p) = response.interact_pointer_pos()
            {
                let q = to_map(p);
                if self.drawn.last().is_none_or(|l| (l - q).norm() > 0.5) {
                    self.drawn.push(q);
                }
            }
            if response.drag_stopped() && self.drawn.len() >= 2 {
                let points = resample(&std::mem::take(&mut self.drawn), 1.0);
                commands.push(Action::SetRoute(RouteChoice::Fake { name: "drawn".into(), points_m: Arc::new(points) }));
                self.drawing = false;
            }
        } else if data.live.is_some() && response.clicked() {
            if let Some(p) = response.interact_pointer_pos() {
                commands.push(Action::Live(LiveAction::Goal(to_map(p))));
            }
        } else if response.dragged() {
            let d = response.drag_delta();
            self.follow = false;
            self.centre = Some(Point2::new(centre.x - f64::from(d.x / scale), centre.y + f64::from(d.y / scale)));
        }

        let visible = rect.expand(50.0);
        if let Some(map) = &data.map {
            let road = Stroke::new((4.0 * scale).clamp(1.0, 30.0), Color32::WHITE);
            for e in &map.edges {
                let (a, b) = (to_screen(map.nodes[e.from]), to_screen(map.nodes[e.to]));
                if visible.intersects(egui::Rect::from_two_pos(a, b)) {
                    painter.line_segment([a, b], road);
                }
            }
        }
        let polyline = |points: &[Point2<f64>], stroke: Stroke| {
            let screen: Vec<Pos2> = points.iter().map(|&p| to_screen(p)).collect();
            painter.add(egui::Shape::line(screen, stroke));
        };
        if let Some(live) = &data.live {
            polyline(&live.route_m, Stroke::new(3.0, Color32::from_rgb(220, 40, 40)));
            polyline(&live.track_m, Stroke::new(1.5, Color32::from_rgb(40, 90, 240)));
        } else {
            polyline(&data.route_m, Stroke::new(3.0, Color32::from_rgb(220, 40, 40)));
            polyline(&data.track_m, Stroke::new(1.5, Color32::from_rgb(40, 90, 240)));
        }
        for p in data.gps_m.iter().filter(|_| data.live.is_none()) {
            painter.circle_filled(to_screen(*p), 1.5, Color32::from_rgb(250, 150, 0));
        }
        if let RouteChoice::Fake { points_m, .. } = &state.session.route {
            polyline(points_m, Stroke::new(3.0, Color32::from_rgb(170, 0, 200)));
        }
        if let Some(view) = view {
            for b in &view.junction {
                let colour = if b.on_road {
                    Color32::from_rgba_unmultiplied(0, 150, 0, 120)
                } else {
                    Color32::from_rgba_unmultiplied(120, 120, 120, 120)
                };
                polyline(&b.points_m, Stroke::new(1.5, colour));
            }
        }
        polyline(&self.drawn, Stroke::new(2.0, Color32::from_rgb(170, 0, 200)));
        // The offset handle: where the route point 15 m ahead goes under the current offset.
        // Drag to shift the recorded route, Shift+drag to turn it about the vehicle.
        if let (Some(p), None, false) = (pose, &data.live, self.drawing) {
            let offset = match &state.session.route {
                RouteChoice::Offset(o) => Some(*o),
                RouteChoice::Recorded => Some(RouteOffset::default()),
                RouteChoice::Fake { .. } => None,
            };
            if let Some(offset) = offset {
                let ahead = Point2::new(HANDLE_AHEAD_M, 0.0);
                let at = to_screen(p.transform_point(offset.apply(ahead)));
                let handle = ui.interact(
                    egui::Rect::from_center_size(at, vec2(18.0, 18.0)),
                    ui.scope_id().with("offset handle"),
                    Sense::drag(),
                );
                painter.circle(
                    at,
                    7.0,
                    Color32::from_rgba_unmultiplied(220, 40, 40, 90),
                    Stroke::new(2.0, Color32::from_rgb(220, 40, 40)),
                );
                if let Some(pointer) = handle.interact_pointer_pos()
                    && handle.dragged()
                {
                    let q = p.inverse_transform_point(to_map(pointer));
                    let mut next = offset;
                    if ui.input(|i| i.modifiers.shift) {
                        next.dyaw_rad = (q.y - offset.dy_m).atan2(q.x - offset.dx_m);
                    } else {
                        let (sin, cos) = offset.dyaw_rad.sin_cos();
                        next.dx_m = q.x - HANDLE_AHEAD_M * cos;
                        next.dy_m = q.y - HANDLE_AHEAD_M * sin;
                    }
                    self.offset = next;
                    commands.push(Action::SetRoute(RouteChoice::Offset(next)));
                }
                handle.on_hover_text("drag: shift the route · Shift+drag: turn it");
            }
        }
        if let Some(p) = pose {
            let o = to_screen(p.position());
            let dir = vec2(p.yaw_rad.cos() as f32, -(p.yaw_rad.sin() as f32));
            let side = vec2(-dir.y, dir.x);
            painter.add(egui::Shape::convex_polygon(
                vec![o + dir * 10.0, o - dir * 5.0 + side * 6.0, o - dir * 5.0 - side * 6.0],
                Color32::from_rgb(20, 20, 20),
                Stroke::NONE,
            ));
        }
        let legend = if data.live.is_some() {
            "live drive: click a goal to route there · route red · driven blue · branches green"
        } else {
            "route red · driven blue · GPS orange · fake route purple · branches green"
        };
        painter.text(
            rect.left_bottom() + vec2(6.0, -6.0),
            egui::Align2::LEFT_BOTTOM,
            legend,
            egui::FontId::proportional(11.0),
            Color32::DARK_GRAY,
        );
    }

    fn controls_ui(&mut self, ui: &mut egui::Ui, state: &State, view: Option<&FrameView>, commands: &mut Vec<Action>) {
        ui.horizontal_wrapped(|ui| {
            ui.label(state.session.route.describe());
            if ui.button("recorded (0)").clicked() {
                commands.push(Action::SetRoute(RouteChoice::Recorded));
            }
            for (k, branch) in [Branch::Left, Branch::Straight, Branch::Right].into_iter().enumerate() {
                let route = view.and_then(|v| v.junction.iter().find(|b| b.branch == branch));
                let label = format!("{} ({})", branch.name(), k + 1);
                let button = egui::Button::new(label);
                let response = ui.add_enabled(route.is_some(), button).on_disabled_hover_text("no junction ahead");
                if response.clicked()
                    && let Some(r) = route
                {
                    commands.push(Action::SetRoute(RouteChoice::Fake {
                        name: branch.name().into(),
                        points_m: r.points_m.clone(),
                    }));
                }
            }
            ui.toggle_value(&mut self.drawing, "draw route")
                .on_hover_text("drag on the map to draw the route the network sees");
            ui.checkbox(&mut self.follow, "follow");
        });
        ui.horizontal_wrapped(|ui| {
            let mut changed = false;
            changed |=
                ui.add(egui::DragValue::new(&mut self.offset.dx_m).speed(0.1).prefix("dx ").suffix(" m")).changed();
            changed |=
                ui.add(egui::DragValue::new(&mut self.offset.dy_m).speed(0.1).prefix("dy ").suffix(" m")).changed();
            let mut yaw_deg = self.offset.dyaw_rad.to_degrees();
            if ui.add(egui::DragValue::new(&mut yaw_deg).speed(0.5).prefix("yaw ").suffix("°")).changed() {
                self.offset.dyaw_rad = yaw_deg.to_radians();
                changed = true;
            }
            egui::ComboBox::from_label("error level").selected_text(self.level.name()).show_ui(ui, |ui| {
                for level in OffsetLevel::ALL {
                    ui.selectable_value(&mut self.level, level, level.name());
                }
            });
            if ui
                .button("sample level")
                .on_hover_text("a random offset of the chosen localization-error level")
                .clicked()
            {
                self.seed += 1;
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
                self.offset = self.level.sample(&mut rng, 3f64.to_radians());
                changed = true;
            }
            if changed {
                commands.push(Action::SetRoute(RouteChoice::Offset(self.offset)));
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_keeps_the_ends_and_spaces_points_evenly() {
        let line = [Point2::new(0.0, 0.0), Point2::new(3.5, 0.0), Point2::new(3.5, 2.0)];
        let out = resample(&line, 1.0);
        assert_eq!(out.first(), Some(&line[0]));
        assert_eq!(out.last(), Some(&line[2]));
        for w in out.windows(2).take(out.len() - 2) {
            let d = (w[1] - w[0]).norm();
            assert!(d <= 1.0 + 1e-9 && d > 0.7, "{d}");
        }
        assert_eq!(out.len(), 7, "{out:?}");
    }
}
