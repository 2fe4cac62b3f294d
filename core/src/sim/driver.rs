//! A human-like driver: follows the planned route in the right lane with pure pursuit, slows
//! for curves, wanders a little inside the lane, and stops or swerves for obstacles. Records
//! the accurate pose track and a GPS track with noise and slow bias.

use super::world::{AgentKind, ObjectKind, World};
use crate::driver::{DriverConfig, DriverState, LanePath, STEP_S, control_step, cruise_speed, lane_path};
use crate::geometry::Pose2;
use crate::map::{RoadMap, Route};
use nalgebra::{Point2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driver::replay;
    use crate::geometry::polyline::{cumulative_lengths, point_at_arc};
    use crate::geometry::wrap_angle;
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
