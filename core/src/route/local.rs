//! Heading-up local route images, as a navigation app shows them: the nearby roads of the map
//! in grey, the planned route as a thick red line, the vehicle at the bottom centre (paper
//! §Data preparation, "Local planned route"). Rendered with tiny-skia (anti-aliased, no native
//! dependency, builds for wasm).
//!
//! The window is in the vehicle frame: `ahead_m` forward of the vehicle and `side_m` to each
//! side, mapped onto the network's H × W input. Localization error is modelled as a
//! [`RouteOffset`] of the route relative to the vehicle, drawn from the paper's three levels.

use crate::geometry::Pose2;
use crate::map::RoadMap;
use image::RgbImage;
use nalgebra::{Point2, Vector2};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use thiserror::Error;
use tiny_skia::{FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Why a route image could not be made.
#[derive(Debug, Error, PartialEq)]
pub enum LocalRouteError {
    /// A configuration value is out of range.
    #[error("local route config: {field} {problem}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// A route or pose holds NaN or infinity.
    #[error("local route: {0} is not finite")]
    NotFinite(&'static str),
    /// The recorded route was asked for where there is no aligned drive (a pose alone).
    #[error("local route: the recorded route is drawn only at a frame of an aligned drive")]
    NoRecordedRoute,
}

/// How the local route image looks and what it covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalRouteConfig {
    /// Image height, pixels (the network input's H).
    pub height: u32,
    /// Image width, pixels (the network input's W).
    pub width: u32,
    /// Distance covered ahead of the vehicle, metres (the vehicle sits on the bottom edge).
    pub ahead_m: f64,
    /// Distance covered to each side, metres.
    pub side_m: f64,
    /// Route drawn behind the vehicle's aligned route point, metres of route.
    pub route_behind_m: f64,
    /// Route drawn ahead of the vehicle's aligned route point, metres of route.
    pub route_ahead_m: f64,
    /// Width of the planned route line, metres.
    pub route_width_m: f64,
    /// Width of roads whose map width is unknown, metres (roads use their map width).
    pub default_road_width_m: f64,
    /// Background colour (RGB).
    pub background_rgb: [u8; 3],
    /// Road colour.
    pub road_rgb: [u8; 3],
    /// Route colour.
    pub route_rgb: [u8; 3],
    /// Vehicle marker colour.
    pub vehicle_rgb: [u8; 3],
    /// Length of the vehicle marker (a triangle pointing ahead), metres.
    pub vehicle_marker_m: f64,
}

impl Default for LocalRouteConfig {
    fn default() -> Self {
        Self {
            height: 128,
            width: 256,
            ahead_m: 30.0,
            side_m: 30.0,
            route_behind_m: 10.0,
            route_ahead_m: 80.0,
            route_width_m: 2.5,
            default_road_width_m: 6.0,
            background_rgb: [236, 234, 228],
            road_rgb: [186, 186, 186],
            route_rgb: [220, 40, 40],
            vehicle_rgb: [30, 80, 200],
            vehicle_marker_m: 4.0,
        }
    }
}

impl LocalRouteConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), LocalRouteError> {
        let bad = |field: &'static str, problem: String| Err(LocalRouteError::Config { field, problem });
        if self.height == 0 || self.width == 0 || self.height > 4096 || self.width > 4096 {
            return bad("height/width", format!("must be 1…4096 pixels, got {}×{}", self.height, self.width));
        }
        for (field, v) in [
            ("ahead_m", self.ahead_m),
            ("side_m", self.side_m),
            ("route_width_m", self.route_width_m),
            ("default_road_width_m", self.default_road_width_m),
            ("vehicle_marker_m", self.vehicle_marker_m),
            ("route_ahead_m", self.route_ahead_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be a positive number of metres, got {v}"));
            }
        }
        if !(self.route_behind_m.is_finite() && self.route_behind_m >= 0.0) {
            return bad("route_behind_m", format!("must be ≥ 0 metres, got {}", self.route_behind_m));
        }
        Ok(())
    }

    /// Pixels per metre (forward, sideways).
    pub fn scale_px_per_m(&self) -> (f64, f64) {
        (f64::from(self.height) / self.ahead_m, f64::from(self.width) / (2.0 * self.side_m))
    }

    /// Image position (u right, v down) of a vehicle-frame ground point (x forward, y left).
    pub fn to_pixel(&self, p: Point2<f64>) -> (f32, f32) {
        let (sx, sy) = self.scale_px_per_m();
        let u = f64::from(self.width) / 2.0 - p.y * sy;
        let v = f64::from(self.height) - p.x * sx;
        (u as f32, v as f32)
    }
}

/// The route's displacement relative to the vehicle: localization error, in the vehicle
/// frame (metres forward, metres left, radians counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RouteOffset {
    /// Forward shift, metres.
    pub dx_m: f64,
    /// Leftward shift, metres.
    pub dy_m: f64,
    /// Rotation about the vehicle origin, radians.
    pub dyaw_rad: f64,
}

impl RouteOffset {
    /// Applies the offset to a vehicle-frame point: rotate about the vehicle, then shift.
    pub fn apply(&self, p: Point2<f64>) -> Point2<f64> {
        let (s, c) = self.dyaw_rad.sin_cos();
        Point2::new(c * p.x - s * p.y + self.dx_m, s * p.x + c * p.y + self.dy_m)
    }

    /// Length of the translation, metres.
    pub fn shift_m(&self) -> f64 {
        self.dx_m.hypot(self.dy_m)
    }
}

/// The paper's localization levels: random route translations of 0–1 m, 1–2.5 m, 2.5–5 m.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OffsetLevel {
    /// No offset.
    None,
    /// 0–1 m.
    Minor,
    /// 1–2.5 m.
    Moderate,
    /// 2.5–5 m.
    Hard,
}

impl OffsetLevel {
    /// All levels, mildest first.
    pub const ALL: [OffsetLevel; 4] = [OffsetLevel::None, OffsetLevel::Minor, OffsetLevel::Moderate, OffsetLevel::Hard];

    /// The range of the translation's length, metres.
    pub fn range_m(self) -> (f64, f64) {
        match self {
            OffsetLevel::None => (0.0, 0.0),
            OffsetLevel::Minor => (0.0, 1.0),
            OffsetLevel::Moderate => (1.0, 2.5),
            OffsetLevel::Hard => (2.5, 5.0),
        }
    }

    /// The name used on the command line and in manifests.
    pub fn name(self) -> &'static str {
        match self {
            OffsetLevel::None => "none",
            OffsetLevel::Minor => "minor",
            OffsetLevel::Moderate => "moderate",
            OffsetLevel::Hard => "hard",
        }
    }

    /// A random offset of this level: uniform direction, length uniform in the level's range,
    /// and a yaw error normal with σ = `yaw_sigma_rad` (0 for none).
    pub fn sample(self, rng: &mut impl Rng, yaw_sigma_rad: f64) -> RouteOffset {
        if self == OffsetLevel::None {
            return RouteOffset::default();
        }
        let (lo, hi) = self.range_m();
        let r = rng.random_range(lo..hi);
        let theta = rng.random_range(0.0..std::f64::consts::TAU);
        let dyaw = if yaw_sigma_rad > 0.0 {
            // Box–Muller; rand_distr's Normal would do as well but one sample needs no table.
            let (u1, u2): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random_range(0.0..1.0));
            yaw_sigma_rad * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        } else {
            0.0
        };
        RouteOffset { dx_m: r * theta.cos(), dy_m: r * theta.sin(), dyaw_rad: dyaw }
    }
}

impl fmt::Display for OffsetLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for OffsetLevel {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        OffsetLevel::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| format!("unknown offset level {s:?}; expected none, minor, moderate or hard"))
    }
}

/// Road segments of a map with their widths, for drawing many frames of one map quickly.
#[derive(Debug, Clone)]
pub struct RoadLayer {
    segments: Vec<(Point2<f64>, Point2<f64>, f64)>,
}

impl RoadLayer {
    /// Every drivable way of `map` as straight pieces (each undirected piece once).
    pub fn new(map: &RoadMap) -> Self {
        let mut segments = Vec::new();
        for way in &map.ways {
            for pair in way.nodes.windows(2) {
                if let (Some(&a), Some(&b)) = (map.nodes.get(pair[0]), map.nodes.get(pair[1])) {
                    segments.push((a, b, way.width_m));
                }
            }
        }
        Self { segments }
    }

    /// A layer with no roads (route only).
    pub fn empty() -> Self {
        Self { segments: Vec::new() }
    }

    /// Number of road pieces.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// Whether there are no roads.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }
}

/// The part of a discretized route to draw for a vehicle matched to route point `index`:
/// `behind_m` of route before it and `ahead_m` after it (1 m spacing assumed only for speed;
/// lengths are measured along the points).
pub fn route_window(route: &[Point2<f64>], index: usize, behind_m: f64, ahead_m: f64) -> &[Point2<f64>] {
    if route.is_empty() {
        return route;
    }
    let index = index.min(route.len() - 1);
    let mut start = index;
    let mut travelled = 0.0;
    while start > 0 && travelled < behind_m {
        travelled += (route[start] - route[start - 1]).norm();
        start -= 1;
    }
    let mut end = index;
    travelled = 0.0;
    while end + 1 < route.len() && travelled < ahead_m {
        travelled += (route[end + 1] - route[end]).norm();
        end += 1;
    }
    &route[start..=end]
}

/// Renders the local route image for a vehicle at `pose` (map frame) with the route piece
/// `route_m` (map frame, e.g. from [`route_window`] or a fake route) displaced by `offset`.
#[allow(clippy::expect_used, reason = "just pushed; validated non-zero size")]
pub fn render_local_route(
    roads: &RoadLayer,
    route_m: &[Point2<f64>],
    pose: &Pose2,
    offset: &RouteOffset,
    config: &LocalRouteConfig,
) -> Result<RgbImage, LocalRouteError> {
    config.validate()?;
    if !(pose.x_m.is_finite() && pose.y_m.is_finite() && pose.yaw_rad.is_finite()) {
        return Err(LocalRouteError::NotFinite("the vehicle pose"));
    }
    if route_m.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(LocalRouteError::NotFinite("a route point"));
    }
    if !(offset.dx_m.is_finite() && offset.dy_m.is_finite() && offset.dyaw_rad.is_finite()) {
        return Err(LocalRouteError::NotFinite("the route offset"));
    }
    let mut pixmap = Pixmap::new(config.width, config.height).expect("validated non-zero size");
    let [r, g, b] = config.background_rgb;
    pixmap.fill(tiny_skia::Color::from_rgba8(r, g, b, 255));
    let (sx, sy) = config.scale_px_per_m();
    let px_per_m = (sx * sy).sqrt() as f32;
    let centre = pose.position();
    // Anything within this radius of the vehicle can reach the window.
    let reach = config.ahead_m.hypot(config.side_m) + 30.0;

    // Roads: each piece stroked with its own width, grouped by width into one path.
    let mut by_width: Vec<(f64, PathBuilder)> = Vec::new();
    for &(a, b, width) in &roads.segments {
        if distance_to_segment(centre, a, b) > reach {
            continue;
        }
        let w = if width.is_finite() && width > 0.0 { width } else { config.default_road_width_m };
        let (ua, va) = config.to_pixel(pose.inverse_transform_point(a));
        let (ub, vb) = config.to_pixel(pose.inverse_transform_point(b));
        let builder = match by_width.iter_mut().find(|(bw, _)| (*bw - w).abs() < 1e-6) {
            Some((_, builder)) => builder,
            None => {
                by_width.push((w, PathBuilder::new()));
                &mut by_width.last_mut().expect("just pushed").1
            }
        };
        builder.move_to(ua, va);
        builder.line_to(ub, vb);
    }
    for (w, builder) in by_width {
        stroke(&mut pixmap, builder, config.road_rgb, w as f32 * px_per_m);
    }

    // The planned route, displaced by the localization error.
    if route_m.len() >= 2 {
        let mut builder = PathBuilder::new();
        for (k, &p) in route_m.iter().enumerate() {
            let (u, v) = config.to_pixel(offset.apply(pose.inverse_transform_point(p)));
            if k == 0 {
                builder.move_to(u, v);
            } else {
                builder.line_to(u, v);
            }
        }
        stroke(&mut pixmap, builder, config.route_rgb, config.route_width_m as f32 * px_per_m);
    }

    // The vehicle: a triangle pointing ahead, its base on the bottom edge.
    let half = (config.vehicle_marker_m * 0.35) as f32;
    let (tip_u, tip_v) = config.to_pixel(Point2::new(config.vehicle_marker_m, 0.0));
    let (base_u, base_v) = config.to_pixel(Point2::new(0.0, 0.0));
    let mut builder = PathBuilder::new();
    builder.move_to(tip_u, tip_v);
    builder.line_to(base_u - half * sy as f32, base_v);
    builder.line_to(base_u + half * sy as f32, base_v);
    builder.close();
    if let Some(path) = builder.finish() {
        let mut paint = Paint::default();
        let [r, g, b] = config.vehicle_rgb;
        paint.set_color_rgba8(r, g, b, 255);
        paint.anti_alias = true;
        pixmap.fill_path(&path, &paint, FillRule::Winding, Transform::identity(), None);
    }

    Ok(to_rgb(&pixmap))
}

fn stroke(pixmap: &mut Pixmap, builder: PathBuilder, rgb: [u8; 3], width_px: f32) {
    let Some(path) = builder.finish() else { return };
    let mut paint = Paint::default();
    paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
    paint.anti_alias = true;
    let stroke =
        Stroke { width: width_px.max(0.5), line_cap: LineCap::Round, line_join: LineJoin::Round, ..Stroke::default() };
    pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
}

/// The opaque pixmap's pixels as RGB.
#[allow(clippy::expect_used, reason = "pixmap size matches")]
fn to_rgb(pixmap: &Pixmap) -> RgbImage {
    let data: Vec<u8> = pixmap.data().chunks_exact(4).flat_map(|px| [px[0], px[1], px[2]]).collect();
    RgbImage::from_raw(pixmap.width(), pixmap.height(), data).expect("pixmap size matches")
}

fn distance_to_segment(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab: Vector2<f64> = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// The route image of frame `frame` of an aligned drive: the window of the aligned route
/// around the frame's route index, drawn around the frame's pose (what `prepare`, `predict` and
/// the GUI all show the network).
pub fn frame_route_image(
    roads: &RoadLayer,
    alignment: &super::align::DriveAlignment,
    drive: &crate::drive::Drive,
    frame: usize,
    offset: &RouteOffset,
    config: &LocalRouteConfig,
) -> Result<RgbImage, LocalRouteError> {
    let piece = route_window(
        &alignment.route_m,
        alignment.frame_route_index[frame],
        config.route_behind_m,
        config.route_ahead_m,
    );
    render_local_route(roads, piece, &drive.poses()[frame].pose.to_pose2(), offset, config)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn is_red(p: [u8; 3]) -> bool {
        p[0] > 150 && p[1] < 110 && p[2] < 110
    }

    #[test]
    fn a_straight_route_ahead_is_a_vertical_red_line_from_the_vehicle() {
        let config = LocalRouteConfig::default();
        let pose = Pose2::new(100.0, 50.0, 0.7);
        // A route along the vehicle's heading, from 10 m behind to 60 m ahead.
        let route: Vec<Point2<f64>> =
            (-10..=60).map(|k| pose.transform_point(Point2::new(f64::from(k), 0.0))).collect();
        let img = render_local_route(&RoadLayer::empty(), &route, &pose, &RouteOffset::default(), &config).unwrap();
        assert_eq!(img.dimensions(), (256, 128));
        let (cu, _) = config.to_pixel(Point2::new(10.0, 0.0));
        for v in [10, 60, 100] {
            assert!(is_red(img.get_pixel(cu as u32, v).0), "row {v} centre is red");
            assert!(!is_red(img.get_pixel(cu as u32 + 20, v).0), "row {v} off-centre is not");
        }
    }

    #[test]
    fn a_left_turn_ahead_goes_to_the_left_of_the_image() {
        let config = LocalRouteConfig::default();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let mut route: Vec<Point2<f64>> = (0..=15).map(|k| Point2::new(f64::from(k), 0.0)).collect();
        route.extend((1..=30).map(|k| Point2::new(15.0, f64::from(k))));
        let img = render_local_route(&RoadLayer::empty(), &route, &pose, &RouteOffset::default(), &config).unwrap();
        // Along the row of x = 15 m, red lies left of the centre (y > 0 is left).
        let (_, v) = config.to_pixel(Point2::new(15.0, 0.0));
        let reds: Vec<u32> = (0..256).filter(|&u| is_red(img.get_pixel(u, v as u32).0)).collect();
        let mean = reds.iter().sum::<u32>() as f64 / reds.len() as f64;
        assert!(mean < 100.0, "red at mean column {mean:.0} of 256");
    }

    #[test]
    fn an_offset_shifts_the_route_by_its_metres() {
        let config = LocalRouteConfig::default();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let route: Vec<Point2<f64>> = (0..=60).map(|k| Point2::new(f64::from(k), 0.0)).collect();
        let centroid = |offset: RouteOffset| {
            let img = render_local_route(&RoadLayer::empty(), &route, &pose, &offset, &config).unwrap();
            let reds: Vec<u32> = (0..256).filter(|&u| is_red(img.get_pixel(u, 64).0)).collect();
            reds.iter().sum::<u32>() as f64 / reds.len() as f64
        };
        let shift = centroid(RouteOffset::default()) - centroid(RouteOffset { dy_m: 3.0, ..RouteOffset::default() });
        let (_, sy) = config.scale_px_per_m();
        assert!((shift - 3.0 * sy).abs() < 1.0, "3 m left moved the line {shift:.2} px, expected {:.2}", 3.0 * sy);
    }

    #[test]
    fn offset_levels_draw_lengths_in_their_range_reproducibly() {
        for level in OffsetLevel::ALL {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let (lo, hi) = level.range_m();
            for _ in 0..200 {
                let o = level.sample(&mut rng, 0.0);
                assert!(o.shift_m() >= lo - 1e-9 && o.shift_m() <= hi + 1e-9, "{level}: {}", o.shift_m());
            }
            let a = level.sample(&mut ChaCha8Rng::seed_from_u64(9), 0.03);
            assert_eq!(a, level.sample(&mut ChaCha8Rng::seed_from_u64(9), 0.03));
        }
        assert_eq!("hard".parse::<OffsetLevel>(), Ok(OffsetLevel::Hard));
        assert!("severe".parse::<OffsetLevel>().unwrap_err().contains("severe"));
    }

    #[test]
    fn roads_of_the_map_are_grey_under_the_route() {
        let map = grid_layout(&GridSpec::default());
        let roads = RoadLayer::new(&map);
        assert!(!roads.is_empty());
        let way = &map.ways[0];
        let (a, b) = (map.nodes[way.nodes[0]], map.nodes[way.nodes[1]]);
        let heading = (b - a).y.atan2((b - a).x);
        let pose = Pose2::new(a.x, a.y, heading);
        let config = LocalRouteConfig::default();
        let img = render_local_route(&roads, &[], &pose, &RouteOffset::default(), &config).unwrap();
        let (u, v) = config.to_pixel(Point2::new(10.0, 0.0));
        assert_eq!(img.get_pixel(u as u32, v as u32).0, config.road_rgb, "the road ahead is grey");
        assert_eq!(img.get_pixel(0, 0).0.len(), 3);
    }

    #[test]
    fn bad_config_and_non_finite_input_are_refused_by_name() {
        let config = LocalRouteConfig { ahead_m: -1.0, ..LocalRouteConfig::default() };
        let err =
            render_local_route(&RoadLayer::empty(), &[], &Pose2::new(0.0, 0.0, 0.0), &RouteOffset::default(), &config)
                .unwrap_err();
        assert!(err.to_string().contains("ahead_m"), "{err}");
        let config = LocalRouteConfig::default();
        let nan = [Point2::new(0.0, 0.0), Point2::new(f64::NAN, 1.0)];
        let err =
            render_local_route(&RoadLayer::empty(), &nan, &Pose2::new(0.0, 0.0, 0.0), &RouteOffset::default(), &config)
                .unwrap_err();
        assert_eq!(err, LocalRouteError::NotFinite("a route point"));
    }

    #[test]
    fn the_route_window_spans_the_requested_metres() {
        let route: Vec<Point2<f64>> = (0..100).map(|k| Point2::new(f64::from(k), 0.0)).collect();
        let w = route_window(&route, 50, 10.0, 20.0);
        assert_eq!((w[0].x, w[w.len() - 1].x), (40.0, 70.0));
        assert_eq!(route_window(&route, 500, 5.0, 5.0).last(), route.last());
        assert!(route_window(&[], 3, 1.0, 1.0).is_empty());
    }
}
