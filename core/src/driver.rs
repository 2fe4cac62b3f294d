//! The driver model: the lane a simulated human drives in and the control law it drives by
//! (pure pursuit with a speed-dependent lookahead, bounded steering rate, slowing for curves).
//! The simulator drives whole routes with it ([`crate::sim::driver`], adding wander, obstacles
//! and GPS noise); evaluation and branch samples replay a branch with it from a recorded state
//! ([`replay`]), so a branch's region is what a demonstration of it would label.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::geometry::polyline::{cumulative_lengths, offset_polyline, point_at_arc};
use crate::geometry::{Pose2, heading_change, wrap_angle};
use crate::map::{Oneway, RoadMap, Route};

/// Integration step of the vehicle model, seconds.
pub(crate) const STEP_S: f64 = 0.05;
/// Spacing of the lane path the driver follows, metres.
pub const PATH_STEP_M: f64 = 0.5;

/// How the simulated human drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DriverConfig {
    /// Cruise speed on straight roads, m/s.
    pub cruise_speed_mps: f64,
    /// Speed at the start of the drive, m/s.
    pub start_speed_mps: f64,
    /// Lateral acceleration the driver accepts in curves, m/s².
    pub max_lateral_accel_mps2: f64,
    /// Acceleration, m/s².
    pub accel_mps2: f64,
    /// Comfortable braking, m/s².
    pub brake_mps2: f64,
    /// Standard deviation of the lateral wander inside the lane, metres.
    pub wander_sigma_m: f64,
    /// Time constant of the wander, seconds.
    pub wander_tau_s: f64,
    /// Relative standard deviation of the cruise speed's slow variation.
    pub speed_variation: f64,
    /// Largest curvature the vehicle can drive, 1/m.
    pub max_curvature_per_m: f64,
}

impl Default for DriverConfig {
    fn default() -> Self {
        Self {
            cruise_speed_mps: 8.0,
            start_speed_mps: 6.0,
            max_lateral_accel_mps2: 1.6,
            accel_mps2: 1.2,
            brake_mps2: 3.0,
            wander_sigma_m: 0.15,
            wander_tau_s: 4.0,
            speed_variation: 0.08,
            max_curvature_per_m: 0.2,
        }
    }
}

/// The lane-centre path for a route: the route offset to the right-hand lane.
pub fn lane_path(map: &RoadMap, route: &Route) -> Vec<Point2<f64>> {
    lane_path_through(map, &route.nodes)
}

/// The lane-centre path through `nodes` (consecutive nodes joined by a map edge), offset to the
/// right-hand lane of each edge's way as the driver drives it.
pub fn lane_path_through(map: &RoadMap, nodes: &[usize]) -> Vec<Point2<f64>> {
    let mut offsets = vec![0.0; nodes.len()];
    for (i, pair) in nodes.windows(2).enumerate() {
        let edge = map.out_edges[pair[0]].iter().map(|&e| &map.edges[e]).find(|e| e.to == pair[1]);
        if let Some(edge) = edge {
            let way = &map.ways[edge.way];
            let hw = way.width_m / 2.0;
            let lanes = f64::from(way.lanes.max(1));
            // The centre of the rightmost lane (lanes are 2·hw/lanes wide); a two-way road
            // tagged with one lane is still driven on its right half.
            let offset = match way.oneway {
                Oneway::No if lanes < 2.0 => -hw / 2.0,
                _ => -(hw - hw / lanes),
            };
            offsets[i] = offset;
            offsets[i + 1] = offset;
        }
    }
    let points: Vec<Point2<f64>> = nodes.iter().map(|&n| map.nodes[n]).collect();
    offset_polyline(&points, &offsets, PATH_STEP_M)
}

/// A lane path with what the driver's control law reads of it.
#[derive(Debug, Clone, PartialEq)]
pub struct LanePath {
    /// Samples [`PATH_STEP_M`] apart, map frame.
    pub points: Vec<Point2<f64>>,
    pub(crate) cumulative: Vec<f64>,
    curvature: Vec<f64>,
}

impl LanePath {
    /// Wraps the samples of a lane path.
    pub fn new(points: Vec<Point2<f64>>) -> Self {
        let cumulative = cumulative_lengths(&points);
        let curvature = path_curvature(&points);
        Self { points, cumulative, curvature }
    }

    /// Path length, metres.
    pub fn length_m(&self) -> f64 {
        *self.cumulative.last().unwrap_or(&0.0)
    }

    /// The pose on the path `s_m` along it.
    pub(crate) fn pose_at(&self, s_m: f64) -> Pose2 {
        point_at_arc(&self.points, &self.cumulative, s_m)
    }

    /// The sample nearest `position` anywhere on the path (where a vehicle joins it).
    pub fn nearest(&self, position: Point2<f64>) -> usize {
        (0..self.points.len())
            .min_by(|&a, &b| {
                (self.points[a] - position).norm_squared().total_cmp(&(self.points[b] - position).norm_squared())
            })
            .unwrap_or(0)
    }

    /// The sample nearest `position` in the forward window from `progress`.
    pub(crate) fn progress_near(&self, progress: usize, position: Point2<f64>) -> usize {
        (progress..(progress + 60).min(self.points.len()))
            .min_by(|&a, &b| {
                let da = (self.points[a] - position).norm_squared();
                let db = (self.points[b] - position).norm_squared();
                da.total_cmp(&db)
            })
            .unwrap_or(progress)
    }
}

/// What the driver's control law carries from one step to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverState {
    /// The vehicle's pose, map frame.
    pub pose: Pose2,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// The curvature being steered, 1/m.
    pub steer_per_m: f64,
    /// Index of the lane-path sample the vehicle is at.
    pub progress: usize,
}

/// The cruise speed varied by the relative `variation` (bounded as drivers vary it), m/s.
pub(crate) fn cruise_speed(config: &DriverConfig, variation: f64) -> f64 {
    config.cruise_speed_mps * (1.0 + variation).clamp(0.7, 1.3)
}

/// One step of the driver's control law over `dt`: pure pursuit on the lane path moved
/// `lateral_m` to the left (wander, swerve), steering at a bounded rate; speed toward the
/// cruise speed, slower for the sharpest curve within braking distance and to stop
/// `block_m` ahead; then the kinematic unicycle. `state.progress` must be current.
pub(crate) fn control_step(
    path: &LanePath,
    state: &mut DriverState,
    config: &DriverConfig,
    cruise_mps: f64,
    lateral_m: f64,
    block_m: Option<f64>,
    dt: f64,
) {
    let (speed, total) = (state.speed_mps, path.length_m());
    let s_here = path.cumulative[state.progress];
    // Pure pursuit on the (wandered, swerved) lane path.
    let lookahead = (2.5 + 0.6 * speed).clamp(4.0, 12.0);
    let target_pose = path.pose_at((s_here + lookahead).min(total));
    let target = target_pose.transform_point(Point2::new(0.0, lateral_m));
    let local = state.pose.inverse_transform_point(target);
    let dist = local.coords.norm().max(1e-3);
    let desired = (2.0 * local.y / (dist * dist)).clamp(-config.max_curvature_per_m, config.max_curvature_per_m);
    let max_rate = 0.25 * dt;
    state.steer_per_m += (desired - state.steer_per_m).clamp(-max_rate, max_rate);

    // Speed: cruise, slower for the sharpest curvature in the braking distance, stop for
    // blocking obstacles.
    let horizon = (speed * speed / (2.0 * config.brake_mps2) + 15.0) / PATH_STEP_M;
    let k_ahead = path.curvature[state.progress..(state.progress + horizon as usize).min(path.points.len())]
        .iter()
        .fold(0.0f64, |m, &k| m.max(k.abs()));
    let curve_limit = (config.max_lateral_accel_mps2 / k_ahead.max(1e-4)).sqrt();
    let stop_limit = block_m.map_or(f64::INFINITY, |d| (2.0 * config.brake_mps2 * (d - 7.0).max(0.0)).sqrt());
    let target_speed = cruise_mps.min(curve_limit).min(stop_limit);
    let dv = (target_speed - speed).clamp(-config.brake_mps2 * 1.5 * dt, config.accel_mps2 * dt);
    let speed = (speed + dv).max(0.0);
    state.speed_mps = speed;

    // Kinematic unicycle with curvature input.
    let pose = &mut state.pose;
    let steer = state.steer_per_m;
    let yaw_mid = pose.yaw_rad + 0.5 * speed * steer * dt;
    pose.x_m += speed * dt * yaw_mid.cos();
    pose.y_m += speed * dt * yaw_mid.sin();
    pose.yaw_rad = wrap_angle(pose.yaw_rad + speed * steer * dt);
}

/// The track the driver would drive along `path` from `start` on an empty road with no wander
/// and its mean cruise speed: one pose every `frame_period_s` until it has travelled
/// `length_m` or the path ends (at most 120 s). What a demonstration of that path would show,
/// as far as the driver's own state decides it.
pub fn replay(
    path: &LanePath,
    start: DriverState,
    config: &DriverConfig,
    frame_period_s: f64,
    length_m: f64,
) -> Vec<Pose2> {
    let mut state = start;
    let mut track = vec![state.pose];
    if path.points.len() < 2 {
        return track;
    }
    let steps_per_frame = (frame_period_s / STEP_S).round().max(1.0) as usize;
    let dt = frame_period_s / steps_per_frame as f64;
    let mut travelled = 0.0;
    let frames = (120.0 / frame_period_s).ceil() as usize;
    'frames: for _ in 0..frames {
        for _ in 0..steps_per_frame {
            state.progress = path.progress_near(state.progress, state.pose.position());
            if path.length_m() - path.cumulative[state.progress] < 1.0 {
                break 'frames;
            }
            let before = state.pose.position();
            control_step(path, &mut state, config, cruise_speed(config, 0.0), 0.0, None, dt);
            travelled += (state.pose.position() - before).norm();
        }
        track.push(state.pose);
        if travelled >= length_m {
            break;
        }
    }
    track
}

/// Absolute curvature of a polyline at each vertex (turn angle over spacing).
fn path_curvature(path: &[Point2<f64>]) -> Vec<f64> {
    let n = path.len();
    (0..n)
        .map(|i| {
            if i < 2 || i + 2 >= n {
                return 0.0;
            }
            let a = path[i] - path[i - 2];
            let b = path[i + 2] - path[i];
            heading_change(a, b).abs() / ((a.norm() + b.norm()) / 2.0).max(1e-6)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};

    #[test]
    fn a_replay_stops_after_its_length_or_at_the_path_end() {
        let map = grid_layout(&GridSpec::default());
        let (min, max) = map.bounds();
        let route = map.route(min, max).unwrap();
        let path = LanePath::new(lane_path(&map, &route));
        let start = DriverState { pose: path.pose_at(0.0), speed_mps: 0.0, steer_per_m: 0.0, progress: 0 };
        let short = replay(&path, start, &DriverConfig::default(), 0.1, 30.0);
        let travelled: f64 = short.windows(2).map(|w| (w[1].position() - w[0].position()).norm()).sum();
        assert!((30.0..31.0).contains(&travelled), "travelled {travelled} m");
        // The first 150 m, driven within the 120 s a replay may take.
        let part = LanePath::new(path.points[..300].to_vec());
        let whole = replay(&part, start, &DriverConfig::default(), 0.1, 1e9);
        let end = whole.last().unwrap().position();
        assert!((end - part.points.last().unwrap()).norm() < 3.0, "ends at the path's end: {end:?}");
        assert_eq!(replay(&LanePath::new(Vec::new()), start, &DriverConfig::default(), 0.1, 30.0), [start.pose]);
    }
}
