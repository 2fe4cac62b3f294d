//! Live drive mode: the simulated city driven from the GUI. Frames are rendered by
//! `core::sim` on the fly at the vehicle's pose, the network, score map and curves run on
//! them, and the vehicle moves on by the chosen curvature (auto-steer) or the arrow keys.
//! A goal clicked on the map plans a new route (A* on the road graph) that the network sees.
//!
//! Runs on its own thread natively: the UI sends [`LiveControl`]s and takes the newest
//! [`LiveFrame`].

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, PoisonError, Weak};
use web_time::Instant;

use deepgoal_core::geometry::{Pose2, Pose3};
use deepgoal_core::map::RoadMap;
use deepgoal_core::motion::{MotionConfig, arc_point};
use deepgoal_core::net::Generator;
use deepgoal_core::net::input::{planes, probability_image};
use deepgoal_core::net::ops::Tensor;
use deepgoal_core::net::stream::StreamingGenerator;
use deepgoal_core::pipeline::frame::{self, Planners, Viewpoint};
use deepgoal_core::route::fake::JunctionSet;
use deepgoal_core::route::local::{LocalRouteConfig, RoadLayer};
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::world::{World, WorldConfig};
use deepgoal_core::sim::{FrameRenderer, SimConfig};
use nalgebra::Point2;

use super::engine::{FrameView, Request, RouteChoice, Stage, threshold};

/// Milliseconds since `start`.
fn ms_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// What the UI tells the live drive.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveControl {
    /// Steer by the chosen curvature.
    pub auto_steer: bool,
    /// Manual curvature (when not auto-steering), 1/m.
    pub curvature_per_m: f64,
    /// Speed, m/s (0 stops).
    pub speed_mps: f64,
    /// A new goal to route to (map frame).
    pub goal: Option<Point2<f64>>,
    /// Number of candidate curves.
    pub resolution_n: usize,
    /// Steps per second of simulated time (1 = real time at 0.3 s a frame).
    pub time_scale: f64,
}

impl Default for LiveControl {
    fn default() -> Self {
        Self { auto_steer: true, curvature_per_m: 0.0, speed_mps: 5.0, goal: None, resolution_n: 7, time_scale: 1.0 }
    }
}

/// One live frame: what the views draw and where the vehicle is.
pub struct LiveFrame {
    /// The computed frame, as for a recorded drive (no label: nothing is demonstrated).
    pub view: FrameView,
    /// The vehicle's pose when the frame was rendered.
    pub pose: Pose2,
    /// The route being followed (map frame).
    pub route_m: Arc<Vec<Point2<f64>>>,
    /// Why the drive stopped, if it did.
    pub message: Option<String>,
}

/// The simulated world of `map`: built once per map (seconds for a city extract) and kept
/// for the next live drive on the same map; a live drive on another map builds that map's.
fn world(map: &Arc<RoadMap>) -> Arc<World> {
    static LAST: Mutex<Option<(Weak<RoadMap>, Arc<World>)>> = Mutex::new(None);
    let mut last = LAST.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((built_for, world)) = last.as_ref()
        && built_for.upgrade().is_some_and(|m| Arc::ptr_eq(&m, map))
    {
        return world.clone();
    }
    let world = Arc::new(World::build(map, &WorldConfig::default(), 7));
    *last = Some((Arc::downgrade(map), world.clone()));
    world
}

/// The live drive's state.
pub struct LiveSim {
    map: Arc<RoadMap>,
    junctions: JunctionSet,
    roads: RoadLayer,
    renderer: FrameRenderer<'static>,
    generator: Option<StreamingGenerator>,
    inputs: VecDeque<(usize, Tensor)>,
    planners: Planners,
    camera: deepgoal_core::geometry::Camera,
    laser: deepgoal_core::geometry::Laser,
    pose: Pose2,
    route_m: Arc<Vec<Point2<f64>>>,
    route_index: usize,
    tick: usize,
    frame_period_s: f64,
}

impl LiveSim {
    /// A live drive on `map` from `pose` along `route_m`, with `generator`.
    pub fn new(
        map: Arc<RoadMap>,
        generator: Option<Generator>,
        pose: Pose2,
        route_m: Vec<Point2<f64>>,
    ) -> anyhow::Result<Self> {
        let config = SimConfig::default();
        let (camera, laser) = config.sensors()?;
        let renderer = FrameRenderer::new(world(&map), camera.clone(), laser.clone()).with_ego(config.vehicle);
        Ok(Self {
            junctions: JunctionSet::new(&map),
            roads: RoadLayer::new(&map),
            map,
            renderer,
            generator: generator.map(StreamingGenerator::new),
            inputs: VecDeque::new(),
            planners: Planners::new(camera.clone(), MotionConfig::default()),
            camera,
            laser,
            pose,
            route_m: Arc::new(route_m),
            route_index: 0,
            tick: 0,
            frame_period_s: config.frame_period_s,
        })
    }

    /// Routes from the vehicle to `goal` on the road graph.
    pub fn set_goal(&mut self, goal: Point2<f64>) -> anyhow::Result<()> {
        let route = self.map.route(self.pose.position(), goal)?;
        let mut points = vec![self.pose.position()];
        points.extend(route.points_m);
        self.route_m = Arc::new(super::map_view::resample(&points, 1.0));
        self.route_index = 0;
        self.inputs.clear();
        if let Some(g) = &mut self.generator {
            g.clear();
        }
        Ok(())
    }

    /// The route near the vehicle: from 10 m behind to 60 m ahead of the nearest route point
    /// (searched forward from the last one, so a route crossing itself is followed in order).
    fn route_piece(&mut self) -> Vec<Point2<f64>> {
        let here = self.pose.position();
        let route = &self.route_m;
        let end = (self.route_index + 80).min(route.len());
        if let Some((k, _)) = route[self.route_index.min(end)..end]
            .iter()
            .enumerate()
            .map(|(k, p)| (k, (p - here).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        {
            self.route_index += k;
        }
        let config = LocalRouteConfig::default();
        deepgoal_core::route::local::route_window(route, self.route_index, config.route_behind_m, config.route_ahead_m)
            .to_vec()
    }

    /// Renders the frame at the current pose, runs the network and motion generation, then
    /// moves the vehicle on by one frame period.
    pub fn step(&mut self, control: &LiveControl) -> anyhow::Result<LiveFrame> {
        let started = Instant::now();
        let t = self.tick;
        let pose3 = Pose3::planar(self.pose);
        let frame =
            self.renderer.render(&pose3, t as f64 * self.frame_period_s, &Preset::Noon.illumination(), t as u32);
        let mut stages = vec![(Stage::Camera, ms_since(started))];
        // The route near the vehicle, drawn as the pipeline draws a route fixed in the map.
        let piece = RouteChoice::Fake { name: "live".into(), points_m: Arc::new(self.route_piece()) };
        let at = Viewpoint::Pose(self.pose);
        let route_image = frame::route_image(&self.roads, &piece, &at, &LocalRouteConfig::default())?;
        stages.push((Stage::RouteImages, ms_since(started) - stages[0].1));
        let mut probability = None;
        if let Some(generator) = &mut self.generator {
            let (kind, config) = (generator.generator().kind(), generator.generator().config().clone());
            let camera_planes = planes(&frame.image, config.input_height, config.input_width);
            self.inputs.push_back((t, frame::generator_input(kind, &config, &camera_planes, &route_image)));
            while self.inputs.len() > generator.generator().window() {
                self.inputs.pop_front();
            }
            let inputs = &self.inputs;
            let p = generator.predict(t, |f| -> Result<Tensor, String> {
                // Frames before the first live one repeat it.
                Ok(inputs.iter().find(|(g, _)| *g == f).unwrap_or(&inputs[0]).1.clone())
            });
            probability =
                Some(probability_image(&p.map_err(anyhow::Error::msg)?, self.camera.width(), self.camera.height()));
        }
        let lap = |stages: &Vec<(Stage, f64)>| ms_since(started) - stages.iter().map(|(_, ms)| ms).sum::<f64>();
        stages.push((Stage::Networks, lap(&stages)));
        let points = frame.scan.points_vehicle(&self.laser);
        let plan = match &probability {
            Some(p) => Some(self.planners.get(control.resolution_n)?.plan(&threshold(p), &points)?),
            None => None,
        };
        let laser_uv = frame::laser_in_image(&self.camera, &points);
        let junction = frame::branches_at(&self.map, &self.junctions, &self.pose, &[]);
        stages.push((Stage::Motion, lap(&stages)));
        // Move on.
        let curvature = match (&plan, control.auto_steer) {
            (Some(plan), true) => plan.command.curvature_per_m,
            _ => control.curvature_per_m,
        };
        let step = arc_point(curvature, control.speed_mps.max(0.0) * self.frame_period_s);
        let rendered_at = self.pose;
        let heading = (curvature * control.speed_mps.max(0.0) * self.frame_period_s).clamp(-1.0, 1.0);
        let moved = self.pose.transform_point(step);
        self.pose = Pose2::new(moved.x, moved.y, self.pose.yaw_rad + heading);
        self.tick += 1;
        let at_end = self.route_index + 2 >= self.route_m.len();
        let view = FrameView {
            request: Request {
                frame: t,
                route: RouteChoice::Fake { name: "live".into(), points_m: self.route_m.clone() },
                resolution_n: control.resolution_n,
                delay_frames: 0,
                probe: false,
                dropout_samples: None,
            },
            camera: Arc::new(frame.image),
            label: None,
            label_corrected: false,
            probability: probability.map(Arc::new),
            spread: None,
            route_image: Some(Arc::new(route_image)),
            plan,
            delay_track_m: Vec::new(),
            human_curvature_per_m: None,
            e2e_curvature_per_m: None,
            laser_uv,
            junction,
            probe: Vec::new(),
            scores: None,
            latency_ms: ms_since(started),
            stages,
            id: deepgoal_core::pipeline::next_view_id(),
            errors: Vec::new(),
            model: self.generator.as_ref().map(|g| g.generator().kind()),
        };
        let message = at_end.then(|| "the route's end: click a goal on the map".to_string());
        Ok(LiveFrame { view, pose: rendered_at, route_m: self.route_m.clone(), message })
    }
}

/// The live drive on its thread.
pub struct LiveHandle {
    to: Sender<LiveControl>,
    from: Receiver<Result<LiveFrame, String>>,
}

impl LiveHandle {
    /// Starts `sim` on a thread; `wake` is called after each frame.
    pub fn spawn(mut sim: LiveSim, mut control: LiveControl, wake: impl Fn() + Send + 'static) -> Self {
        let (to, controls) = channel::<LiveControl>();
        let (results, from) = channel();
        std::thread::spawn(move || {
            loop {
                let started = Instant::now();
                // The newest control wins; a closed channel ends the drive.
                loop {
                    match controls.try_recv() {
                        Ok(c) => control = c,
                        Err(std::sync::mpsc::TryRecvError::Empty) => break,
                        Err(std::sync::mpsc::TryRecvError::Disconnected) => return,
                    }
                }
                if let Some(goal) = control.goal.take()
                    && let Err(e) = sim.set_goal(goal)
                {
                    let _ = results.send(Err(format!("no route to the goal: {e}")));
                }
                let frame = sim.step(&control).map_err(|e| format!("{e:#}"));
                if results.send(frame).is_err() {
                    return;
                }
                wake();
                let period = std::time::Duration::from_secs_f64(sim.frame_period_s / control.time_scale.max(0.05));
                if let Some(rest) = period.checked_sub(started.elapsed()) {
                    std::thread::sleep(rest);
                }
            }
        });
        Self { to, from }
    }

    /// Sends a control.
    pub fn send(&self, control: LiveControl) {
        // The thread only ends when this handle is dropped.
        let _ = self.to.send(control);
    }

    /// The newest frame, if any arrived.
    pub fn receive(&self) -> Option<Result<LiveFrame, String>> {
        self.from.try_iter().last()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_steer_follows_the_road_ahead_of_a_demo_pose() {
        let map = Arc::new(crate::demo::demo_map().unwrap());
        let drive = crate::demo::demo_drive().unwrap();
        let generator = super::super::engine::shipped_models().generator;
        let start = drive.poses()[90].pose.to_pose2();
        let route = super::super::map_view::resample(drive.route(), 1.0);
        let mut sim = LiveSim::new(map, generator, start, route).unwrap();
        let control = LiveControl::default();
        let mut last = None;
        for _ in 0..8 {
            let frame = sim.step(&control).unwrap();
            assert!(frame.view.plan.is_some(), "a plan every frame");
            last = Some(frame.pose);
        }
        // Eight frames at 5 m/s, 0.3 s: ~12 m along, still near the recorded track (the road).
        let end = last.unwrap();
        let travelled = (end.position() - start.position()).norm();
        assert!((9.0..=12.5).contains(&travelled), "{travelled:.1} m");
        let near_track = drive
            .poses()
            .iter()
            .map(|p| (p.pose.to_pose2().position() - end.position()).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(near_track < 3.0, "{near_track:.1} m from the demonstrated track");
    }

    #[test]
    fn a_live_drive_on_another_map_renders_that_maps_city() {
        use deepgoal_core::map::{GridSpec, grid_layout};
        let small = Arc::new(grid_layout(&GridSpec { blocks_x: 2, blocks_y: 2, ..GridSpec::default() }));
        let large = Arc::new(grid_layout(&GridSpec::default()));
        let start = |map: &RoadMap| Pose2::new(map.nodes[0].x, map.nodes[0].y, 0.0);
        let first = LiveSim::new(small.clone(), None, start(&small), Vec::new()).unwrap();
        let second = LiveSim::new(large.clone(), None, start(&large), Vec::new()).unwrap();
        let expected = World::build(&large, &WorldConfig::default(), 7);
        assert_eq!(second.renderer.world().segments, expected.segments, "the second map's roads");
        assert_ne!(first.renderer.world().segments, second.renderer.world().segments);
        // The same map again reuses its world.
        let again = LiveSim::new(large.clone(), None, start(&large), Vec::new()).unwrap();
        assert!(std::ptr::eq(again.renderer.world(), second.renderer.world()));
    }
}
