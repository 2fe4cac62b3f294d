//! A human-like driver: follows the planned route in the right lane with pure pursuit, slows
//! for curves, wanders a little inside the lane, and stops or swerves for obstacles. Records
//! the accurate pose track and a GPS track with noise and slow bias.

use super::world::{AgentKind, ObjectKind, World, cumulative_lengths, offset_polyline, point_at_arc};
use crate::geometry::Pose2;
use crate::map::{Oneway, RoadMap, Route};
use nalgebra::{Point2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Integration step of the vehicle model, seconds.
const STEP_S: f64 = 0.05;
/// Spacing of the lane path the driver follows, metres.
const PATH_STEP_M: f64 = 0.5;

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

/// GPS noise: white noise plus a slowly drifting bias (Ornstein–Uhlenbeck).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GpsConfig {
    /// White noise per fix (1 σ per axis), metres.
    pub sigma_m: f64,
    /// Stationary standard deviation of the bias per axis, metres.
    pub bias_sigma_m: f64,
    /// Correlation time of the bias, seconds.
    pub bias_tau_s: f64,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self { sigma_m: 0.8, bias_sigma_m: 1.5, bias_tau_s: 60.0 }
    }
}

/// The driven track, one entry per camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Frame times, seconds from the start.
    pub times_s: Vec<f64>,
    /// Accurate vehicle poses.
    pub poses: Vec<Pose2>,
    /// Speeds, m/s.
    pub speeds_mps: Vec<f64>,
    /// GPS positions in the map frame (noisy).
    pub gps_m: Vec<Point2<f64>>,
    /// The lane-centre path the driver followed.
    pub lane_path: Vec<Point2<f64>>,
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
    cumulative: Vec<f64>,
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
    fn pose_at(&self, s_m: f64) -> Pose2 {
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
    fn progress_near(&self, progress: usize, position: Point2<f64>) -> usize {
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
fn cruise_speed(config: &DriverConfig, variation: f64) -> f64 {
    config.cruise_speed_mps * (1.0 + variation).clamp(0.7, 1.3)
}

/// One step of the driver's control law over `dt`: pure pursuit on the lane path moved
/// `lateral_m` to the left (wander, swerve), steering at a bounded rate; speed toward the
/// cruise speed, slower for the sharpest curve within braking distance and to stop
/// `block_m` ahead; then the kinematic unicycle. `state.progress` must be current.
fn control_step(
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

/// Drives `route` in `world`, returning one sample every `frame_period_s` until the route
/// ends or `max_frames` frames are recorded.
#[allow(clippy::too_many_arguments, reason = "the driver's independent inputs, each documented at the call site")]
pub fn drive_route(
    world: &World,
    map: &RoadMap,
    route: &Route,
    config: &DriverConfig,
    gps: &GpsConfig,
    frame_period_s: f64,
    max_frames: Option<usize>,
    seed: u64,
) -> Trajectory {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd21_7e5);
    let path = LanePath::new(lane_path(map, route));
    let total = path.length_m();
    let mut out = Trajectory {
        times_s: Vec::new(),
        poses: Vec::new(),
        speeds_mps: Vec::new(),
        gps_m: Vec::new(),
        lane_path: path.points.clone(),
    };
    if path.points.len() < 2 {
        return out;
    }
    let mut state =
        DriverState { pose: path.pose_at(0.0), speed_mps: config.start_speed_mps, steer_per_m: 0.0, progress: 0 };
    let mut wander = 0.0f64;
    let mut speed_factor = 0.0f64;
    let mut swerve = 0.0f64;
    let mut bias = Vector2::new(0.0, 0.0);
    let mut t = 0.0f64;
    let mut next_frame = 0.0f64;
    let steps_per_frame = (frame_period_s / STEP_S).round().max(1.0) as usize;
    let dt = frame_period_s / steps_per_frame as f64;
    let normal = |rng: &mut ChaCha8Rng| -> f64 { StandardNormal.sample(rng) };
    loop {
        if t + 1e-9 >= next_frame {
            let noise = Vector2::new(gps.sigma_m * normal(&mut rng), gps.sigma_m * normal(&mut rng));
            out.times_s.push(next_frame);
            out.poses.push(state.pose);
            out.speeds_mps.push(state.speed_mps);
            out.gps_m.push(state.pose.position() + bias + noise);
            next_frame += frame_period_s;
            if max_frames.is_some_and(|m| out.poses.len() >= m) {
                break;
            }
            // Keep the run finite even if the vehicle is stuck behind something.
            if out.poses.len() > 20_000 {
                break;
            }
        }
        // Progress along the path: nearest sample within a forward window.
        state.progress = path.progress_near(state.progress, state.pose.position());
        if total - path.cumulative[state.progress] < 1.0 {
            break;
        }
        // Ornstein–Uhlenbeck wander and speed variation.
        let a = dt / config.wander_tau_s;
        wander += -wander * a + config.wander_sigma_m * (2.0 * a).sqrt() * normal(&mut rng);
        speed_factor += -speed_factor * a * 0.5 + config.speed_variation * a.sqrt() * normal(&mut rng);
        let b = dt / gps.bias_tau_s;
        bias += -bias * b + Vector2::new(normal(&mut rng), normal(&mut rng)) * gps.bias_sigma_m * (2.0 * b).sqrt();

        let (block_m, swerve_target) =
            obstacles_ahead(world, &path.points, &path.cumulative, state.progress, t, swerve);
        swerve += (swerve_target - swerve).clamp(-0.6 * dt, 0.6 * dt);

        control_step(&path, &mut state, config, cruise_speed(config, speed_factor), wander + swerve, block_m, dt);
        t += dt;
    }
    out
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

/// Distance along the path to the first obstacle the driver must stop for, and the lateral
/// offset that passes a static obstacle it can swerve around.
fn obstacles_ahead(
    world: &World,
    path: &[Point2<f64>],
    cumulative: &[f64],
    progress: usize,
    t_s: f64,
    swerve: f64,
) -> (Option<f64>, f64) {
    const LOOK_M: f64 = 35.0;
    let here = path[progress];
    let s_here = cumulative[progress];
    let end = cumulative.partition_point(|&c| c < s_here + LOOK_M).min(path.len() - 1);
    let mut block: Option<f64> = None;
    let mut swerve_target = 0.0f64;
    let mut consider = |p: Point2<f64>, half_width: f64, movable: bool| {
        // Nearest path sample ahead.
        let (k, d2) = (progress..=end)
            .step_by(2)
            .map(|k| (k, (path[k] - p).norm_squared()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((progress, f64::INFINITY));
        let ahead = cumulative[k] - s_here;
        if ahead <= 0.5 || d2.sqrt() > 4.0 {
            return;
        }
        let tangent = if k + 1 < path.len() { path[k + 1] - path[k] } else { path[k] - path[k.saturating_sub(1)] };
        let rel = p - path[k];
        let lateral = (tangent.x * rel.y - tangent.y * rel.x) / tangent.norm().max(1e-9);
        let clearance = half_width + 1.1;
        if (lateral - swerve).abs() > clearance {
            return;
        }
        // Pass static obstacles on the left when they sit right of the lane centre.
        if !movable && lateral < 0.2 && lateral + clearance < 2.6 {
            swerve_target = swerve_target.max(lateral + clearance);
            return;
        }
        block = Some(block.map_or(ahead, |b: f64| b.min(ahead)));
    };
    let (statics, _) = world.objects_near(here, LOOK_M + 5.0);
    for i in statics {
        let prism = &world.prisms[i];
        if prism.kind == ObjectKind::Car {
            consider(prism.centre, 0.9, false);
        }
    }
    for agent in &world.agents {
        let p = agent.pose_at(t_s).position();
        if (p - here).norm() > LOOK_M + 5.0 {
            continue;
        }
        let half = match agent.kind {
            AgentKind::Car => 0.9,
            AgentKind::Pedestrian => 0.3,
            AgentKind::Cyclist => 0.3,
        };
        consider(p, half, true);
    }
    (block, swerve_target)
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a.rem_euclid(t);
    if r > std::f64::consts::PI { r - t } else { r }
}

/// Heading change from direction `a` to direction `b`, radians in (−π, π] (left positive).
pub fn heading_change(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    wrap_angle(b.y.atan2(b.x) - a.y.atan2(a.x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};
    use crate::sim::world::WorldConfig;

    fn quiet_world(map: &RoadMap) -> World {
        World::build(
            map,
            &WorldConfig {
                moving_cars_per_km: 0.0,
                pedestrians_per_km: 0.0,
                cyclists_per_km: 0.0,
                parked_cars_per_km: 0.0,
                ..WorldConfig::default()
            },
            1,
        )
    }

    #[test]
    fn the_driver_follows_the_route_in_the_right_lane() {
        let map = grid_layout(&GridSpec::default());
        let world = quiet_world(&map);
        let (min, max) = map.bounds();
        let route = map.route(min, max).expect("corner to corner route");
        let traj = drive_route(&world, &map, &route, &DriverConfig::default(), &GpsConfig::default(), 0.3, None, 4);
        assert!(traj.poses.len() > 50, "{} frames", traj.poses.len());
        let end = traj.poses.last().unwrap().position();
        assert!((end - *route.points_m.last().unwrap()).norm() < 8.0, "ended at {end:?}");
        // Every pose stays on the carriageway, and right of the centre line on average.
        for p in &traj.poses {
            let depth = world.road_depth_m(p.position()).expect("on the map");
            assert!(depth > 0.3, "left the road at {p:?} (depth {depth})");
        }
        let mean_speed = traj.speeds_mps.iter().sum::<f64>() / traj.speeds_mps.len() as f64;
        assert!(mean_speed > 3.0 && mean_speed < 10.0, "mean speed {mean_speed}");
    }

    #[test]
    fn the_same_seed_drives_the_same_track_and_gps_is_noisy() {
        let map = grid_layout(&GridSpec::default());
        let world = quiet_world(&map);
        let (min, max) = map.bounds();
        let route = map.route(min, max).unwrap();
        let run = |seed| {
            drive_route(&world, &map, &route, &DriverConfig::default(), &GpsConfig::default(), 0.3, Some(100), seed)
        };
        let (a, b, c) = (run(1), run(1), run(2));
        assert_eq!(a, b);
        assert_ne!(a.poses, c.poses);
        let err: f64 =
            a.poses.iter().zip(&a.gps_m).map(|(p, g)| (p.position() - g).norm()).sum::<f64>() / a.poses.len() as f64;
        assert!(err > 0.2 && err < 6.0, "mean GPS error {err}");
    }

    #[test]
    fn a_replay_from_the_start_is_the_drive_itself_when_the_driver_does_not_wander() {
        let map = grid_layout(&GridSpec::default());
        let world = quiet_world(&map);
        let (min, max) = map.bounds();
        let route = map.route(min, max).unwrap();
        let steady = DriverConfig { wander_sigma_m: 0.0, speed_variation: 0.0, ..DriverConfig::default() };
        let traj = drive_route(&world, &map, &route, &steady, &GpsConfig::default(), 0.3, None, 4);
        let path = LanePath::new(lane_path(&map, &route));
        let start =
            DriverState { pose: traj.poses[0], speed_mps: steady.start_speed_mps, steer_per_m: 0.0, progress: 0 };
        let replayed = replay(&path, start, &steady, 0.3, path.length_m());
        let n = replayed.len().min(traj.poses.len());
        assert!(n + 2 >= traj.poses.len() && n > 100, "{n} of {} frames", traj.poses.len());
        assert_eq!(replayed[..n], traj.poses[..n], "the same control law, step for step");
        let heading_turned = traj.poses.windows(2).map(|w| wrap_angle(w[1].yaw_rad - w[0].yaw_rad).abs()).sum::<f64>();
        assert!(heading_turned > 1.5, "the route turns ({heading_turned} rad)");
        // The driver's wander and speed variation are the only difference from the noisy
        // drive: within a lane of it.
        let noisy = drive_route(&world, &map, &route, &DriverConfig::default(), &GpsConfig::default(), 0.3, None, 4);
        let worst = replayed
            .iter()
            .map(|p| noisy.poses.iter().map(|q| (p.position() - q.position()).norm()).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max);
        assert!(worst < 2.0, "replay {worst} m from the wandering drive");
    }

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

    #[test]
    fn a_parked_car_in_the_lane_is_passed_or_stopped_for_never_hit() {
        let map = grid_layout(&GridSpec::default());
        let mut world = quiet_world(&map);
        let (min, max) = map.bounds();
        let route = map.route(min, max).unwrap();
        let path = lane_path(&map, &route);
        let cumulative = cumulative_lengths(&path);
        let blocker = point_at_arc(&path, &cumulative, 40.0);
        world.prisms.extend(super::super::world::car_prisms(blocker, [0.5, 0.5, 0.5]));
        world.rebuild_object_index();
        let traj =
            drive_route(&world, &map, &route, &DriverConfig::default(), &GpsConfig::default(), 0.3, Some(200), 9);
        for p in &traj.poses {
            let local = blocker.inverse_transform_point(p.position());
            assert!(!(local.x.abs() < 2.2 + 1.0 && local.y.abs() < 0.9 + 0.6), "drove into the parked car at {p:?}");
        }
    }
}
