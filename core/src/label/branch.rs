//! Labels of the routes not taken: at a junction ahead, the branches on the road, each
//! branch's lane path and the region a demonstration of it would label, and which branch the
//! drive took. Branch samples in datasets and branch-following in evaluation both read them.
//!
//! A branch's intention region is the track the simulator's driver ([`crate::driver::replay`])
//! drives along the branch's lane path from the vehicle's recorded state, swept to the
//! vehicle's width. Any other turn model (a pursuit with another lookahead, the lane at the
//! vehicle's current offset) disagrees with the demonstrations at some junctions, so even the
//! drive's own labels would not follow the branch it took there.

use image::GrayImage;
use nalgebra::Point2;

use super::{IntentionStrip, LabelConfig, LabelError, intention_mask};
use crate::drive::Drive;
use crate::driver::{DriverConfig, DriverState, LanePath, lane_path_through, replay};
use crate::geometry::{Camera, Pose2, wrap_angle};
use crate::map::RoadMap;
use crate::route::align::DriveAlignment;
use crate::route::fake::{FakeRoute, FakeRouteConfig, JunctionSet, junction_choice};
use crate::route::local::{LocalRouteConfig, route_window};

/// The driver's state at frame `t` of a recorded track (poses with their times, seconds):
/// speed and steered curvature over the step before it (at the first frame, the step after
/// it), joining `path` at its nearest sample.
pub fn recorded_state(poses: &[Pose2], times_s: &[f64], t: usize, path: &LanePath) -> DriverState {
    let pose = poses[t];
    let (a, b) = if t > 0 { (t - 1, t) } else { (t, (t + 1).min(poses.len() - 1)) };
    let moved = (poses[b].position() - poses[a].position()).norm();
    let dt = times_s[b] - times_s[a];
    let speed_mps = if dt > 0.0 { moved / dt } else { 0.0 };
    // Below a few centimetres the yaw change says nothing about the steering.
    let steer_per_m = if moved > 0.05 { wrap_angle(poses[b].yaw_rad - poses[a].yaw_rad) / moved } else { 0.0 };
    DriverState { pose, speed_mps, steer_per_m, progress: path.nearest(pose.position()) }
}

/// The intention region of a driven `track` (the vehicle's pose first): the strip a vehicle of
/// `width_m` sweeps along it for `horizon_m` (the labels' geometry).
pub fn branch_region(
    camera: &Camera,
    track: &[Pose2],
    horizon_m: f64,
    width_m: f64,
    step_m: f64,
) -> Result<GrayImage, LabelError> {
    let strip = IntentionStrip::from_track(track, horizon_m, width_m, step_m)?;
    Ok(intention_mask(camera, &strip))
}

/// Share of each region's exclusive pixels (in no other region) that `prediction` covers;
/// `None` for a region with no exclusive pixel. Masks are 0 / non-zero, all the same size.
pub fn exclusive_cover(prediction: &GrayImage, regions: &[GrayImage]) -> Vec<Option<f64>> {
    (0..regions.len())
        .map(|b| {
            let (mut exclusive, mut covered) = (0usize, 0usize);
            for (i, p) in prediction.as_raw().iter().enumerate() {
                let mine = regions[b].as_raw()[i] != 0;
                let others = regions.iter().enumerate().any(|(o, r)| o != b && r.as_raw()[i] != 0);
                if mine && !others {
                    exclusive += 1;
                    covered += usize::from(*p != 0);
                }
            }
            (exclusive > 0).then(|| covered as f64 / exclusive as f64)
        })
        .collect()
}

/// One junction frame: the branches on the road and their intention regions.
pub struct Junction {
    /// The frame.
    pub frame: usize,
    /// Map node of the junction.
    pub node: usize,
    /// The branches on the road.
    pub routes: Vec<FakeRoute>,
    /// Each branch's centre line from the vehicle (map frame).
    pub centre_lines: Vec<Vec<Point2<f64>>>,
    /// Each branch's lane path (the driver's, from the map's lanes).
    pub lanes: Vec<LanePath>,
    /// Each branch's intention region in the camera image.
    pub regions: Vec<GrayImage>,
    /// The branch the drive itself took (its centre line passes nearest the aligned route
    /// [`TAKEN_PAST_M`] past the junction), when one is within [`NODE_TOLERANCE_M`] of it.
    pub taken: Option<usize>,
    /// The demonstration's own intention region at this frame (what training labels show);
    /// `None` where the drive ends within the labels' horizon.
    pub demonstrated: Option<GrayImage>,
}

/// How far past the junction the aligned route tells which branch the drive took, metres.
pub const TAKEN_PAST_M: f64 = 10.0;

/// Farthest the aligned route may pass from the junction node for a frame to be judged, metres.
pub const NODE_TOLERANCE_M: f64 = 3.0;

/// Branch `route`'s centre line from the vehicle: the aligned route up to the junction, then the
/// fake route after it; `None` when the aligned route does not reach the junction node.
fn centre_line(
    alignment: &DriveAlignment,
    t: usize,
    node: Point2<f64>,
    distance_m: f64,
    route: &FakeRoute,
) -> Option<Vec<Point2<f64>>> {
    let approach = route_window(&alignment.route_m, alignment.frame_route_index[t], 0.0, distance_m);
    if (approach.last()? - node).norm() > NODE_TOLERANCE_M {
        return None;
    }
    let mut line = approach.to_vec();
    // Fake route points lie 1 m apart from the vehicle: those past the junction.
    line.extend(route.points_m.iter().skip(distance_m.ceil() as usize + 1).copied());
    Some(line)
}

/// What finding junction frames along one drive needs: the drive's poses and frame period,
/// the map, its junctions, and the driver that drives the branches.
pub struct JunctionFinder<'a> {
    drive: &'a Drive,
    alignment: &'a DriveAlignment,
    map: &'a RoadMap,
    junctions: JunctionSet,
    fake: FakeRouteConfig,
    /// Planar poses of the drive.
    poses: Vec<Pose2>,
    /// Their times, seconds.
    times_s: Vec<f64>,
    /// Seconds between frames: the replays are sampled like the drive.
    frame_period_s: f64,
    /// The branches' driver: the simulator's.
    driver: DriverConfig,
    label: LabelConfig,
}

impl<'a> JunctionFinder<'a> {
    /// Prepares to look for junctions along `drive`.
    pub fn new(drive: &'a Drive, alignment: &'a DriveAlignment, map: &'a RoadMap, fake: &FakeRouteConfig) -> Self {
        let poses: Vec<Pose2> = drive.poses().iter().map(|p| p.pose.to_pose2()).collect();
        let times_s: Vec<f64> = drive.poses().iter().map(|p| p.t_s).collect();
        let frame_period_s = match times_s[..] {
            [a, b, ..] if b > a => b - a,
            _ => 0.1,
        };
        Self {
            drive,
            alignment,
            map,
            junctions: JunctionSet::new(map),
            fake: fake.clone(),
            poses,
            times_s,
            frame_period_s,
            driver: DriverConfig::default(),
            label: LabelConfig::default(),
        }
    }

    /// The track the driver would drive from frame `t`'s recorded state along `lane`.
    pub fn replay_from(&self, t: usize, lane: &LanePath) -> Vec<Pose2> {
        let start = recorded_state(&self.poses, &self.times_s, t, lane);
        replay(lane, start, &self.driver, self.frame_period_s, self.label.horizon_m + 5.0)
    }

    /// Frame `t` when a junction 8–20 m ahead has two or more branches on the road that the
    /// camera can tell apart, with each branch's intention region.
    pub fn junction_at(&self, t: usize) -> Option<Junction> {
        let (label, width_m) = (&self.label, self.drive.meta().vehicle.width_m);
        let alignment = self.alignment;
        let choice = junction_choice(self.map, &self.junctions, &self.poses[t], &self.fake)?;
        let routes: Vec<FakeRoute> = choice.routes.into_iter().filter(|r| r.on_road).collect();
        if routes.len() < 2 {
            return None;
        }
        let node = self.map.nodes[choice.node];
        let centre_lines: Vec<Vec<Point2<f64>>> =
            routes.iter().map(|r| centre_line(alignment, t, node, choice.distance_m, r)).collect::<Option<_>>()?;
        let lanes: Vec<LanePath> =
            routes.iter().map(|r| LanePath::new(lane_path_through(self.map, &r.nodes))).collect();
        let regions: Vec<GrayImage> = lanes
            .iter()
            .map(|lane| {
                let track = self.replay_from(t, lane);
                branch_region(self.drive.camera(), &track, label.horizon_m, width_m, label.sample_step_m)
            })
            .collect::<Result<_, _>>()
            .ok()?;
        // A branch the camera cannot tell apart from the others cannot be judged.
        let blank = GrayImage::new(1, 1);
        let judged = exclusive_cover(regions.first().unwrap_or(&blank), &regions).iter().all(Option::is_some);
        if !judged {
            return None;
        }
        let past =
            *route_window(&alignment.route_m, alignment.frame_route_index[t], 0.0, choice.distance_m + TAKEN_PAST_M)
                .last()?;
        let taken = centre_lines
            .iter()
            .map(|c| c.iter().map(|p| (p - past).norm()).fold(f64::INFINITY, f64::min))
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|(_, d)| *d <= NODE_TOLERANCE_M)
            .map(|(b, _)| b);
        // Near the drive's end the demonstration is shorter than the labels' horizon.
        let demonstrated = IntentionStrip::from_track(&self.poses[t..], label.horizon_m, width_m, label.sample_step_m)
            .ok()
            .filter(IntentionStrip::reaches_horizon)
            .map(|strip| intention_mask(self.drive.camera(), &strip));
        Some(Junction { frame: t, node: choice.node, routes, centre_lines, lanes, regions, taken, demonstrated })
    }
}

/// The junction frames of `drive` (every `every`-th frame) with two or more branches on the
/// road that the camera can tell apart, with each branch's intention region.
pub fn find_junctions(
    drive: &Drive,
    alignment: &DriveAlignment,
    map: &RoadMap,
    fake: &FakeRouteConfig,
    every: usize,
) -> Vec<Junction> {
    let finder = JunctionFinder::new(drive, alignment, map, fake);
    let frames: Vec<usize> = (0..drive.len()).step_by(every.max(1)).collect();
    crate::parallel::map(&frames, |&t| finder.junction_at(t)).into_iter().flatten().collect()
}

/// The route a branch sample shows at every frame of its window: the aligned route's last
/// metres behind the junction frame `at`, then the branch's centre line (as training's route
/// images, which run from behind the vehicle to ahead of it).
pub fn branch_route_points(
    alignment: &DriveAlignment,
    at: usize,
    centre_line: &[Point2<f64>],
    config: &LocalRouteConfig,
) -> Vec<Point2<f64>> {
    let behind = route_window(&alignment.route_m, alignment.frame_route_index[at], config.route_behind_m, 0.0);
    crate::route::fake::route_through(behind, centre_line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replay_from_a_recorded_state_follows_the_recorded_drive() {
        use crate::driver::lane_path;
        use crate::map::layout::{GridSpec, grid_layout};
        use crate::sim::driver::{GpsConfig, drive_route};
        use crate::sim::world::{World, WorldConfig};
        let map = grid_layout(&GridSpec::default());
        let quiet = WorldConfig {
            moving_cars_per_km: 0.0,
            pedestrians_per_km: 0.0,
            cyclists_per_km: 0.0,
            parked_cars_per_km: 0.0,
            ..WorldConfig::default()
        };
        let world = World::build(&map, &quiet, 1);
        let (min, max) = map.bounds();
        let route = map.route(min, max).unwrap();
        let steady = DriverConfig { wander_sigma_m: 0.0, speed_variation: 0.0, ..DriverConfig::default() };
        let drive = drive_route(&world, &map, &route, &steady, &GpsConfig::default(), 0.1, None, 4);
        let path = LanePath::new(lane_path(&map, &route));
        // Every 20th frame, mid-turn ones included: 30 m replayed from what the poses say.
        let mut worst = 0.0f64;
        for t in (1..drive.poses.len().saturating_sub(400)).step_by(20) {
            let start = recorded_state(&drive.poses, &drive.times_s, t, &path);
            assert!((start.speed_mps - drive.speeds_mps[t]).abs() < 0.2, "frame {t}: {start:?}");
            let track = replay(&path, start, &steady, 0.1, 30.0);
            for (k, p) in track.iter().enumerate() {
                worst = worst.max((p.position() - drive.poses[t + k].position()).norm());
            }
        }
        assert!(worst < 0.3, "a replay strays {worst} m from the drive");
        // A state that is not the driver's (standing, steering hard left) drives elsewhere.
        let t = 200;
        let wrong =
            DriverState { speed_mps: 0.0, steer_per_m: 0.2, ..recorded_state(&drive.poses, &drive.times_s, t, &path) };
        let track = replay(&path, wrong, &steady, 0.1, 30.0);
        let off =
            track.iter().zip(&drive.poses[t..]).map(|(p, q)| (p.position() - q.position()).norm()).fold(0.0, f64::max);
        assert!(off > 1.0, "a wrong state replays the drive too ({off} m)");
    }
}
