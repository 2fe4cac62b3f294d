//! Live drive mode: the simulated city driven from the GUI. Frames are rendered by
//! `core::sim` on the fly at the vehicle's pose and go through the live pipeline
//! (`core::pipeline::live`: the network on the route near the vehicle, the junction probe, the
//! e2e net, score map and curves), and the vehicle moves on by the chosen curvature
//! (auto-steer) or the arrow keys.
//! A goal clicked on the map plans a new route (A* on the road graph) that the network sees.
//!
//! Runs on its own thread natively: the UI sends [`LiveControl`]s and takes the newest
//! [`LiveFrame`].

use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, PoisonError, Weak};
use web_time::Instant;

use deepgoal_core::geometry::{Pose2, Pose3};
use deepgoal_core::map::RoadMap;
use deepgoal_core::motion::arc_point;
use deepgoal_core::pipeline::live::{LiveInput, LivePipeline, LiveRequest};
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::world::{World, WorldConfig};
use deepgoal_core::sim::{FrameRenderer, SimConfig};
use nalgebra::Point2;

use super::engine::{FrameView, Models, Stage};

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
    /// Whether to run the junction probe (when the probe pane shows).
    pub probe: bool,
}

impl Default for LiveControl {
    fn default() -> Self {
        Self {
            auto_steer: true,
            curvature_per_m: 0.0,
            speed_mps: 5.0,
            goal: None,
            resolution_n: 7,
            time_scale: 1.0,
            probe: false,
        }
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

/// The live drive's state: the simulator, and the pipeline its frames go through.
pub struct LiveSim {
    map: Arc<RoadMap>,
    renderer: FrameRenderer<'static>,
    pipeline: LivePipeline,
    laser: deepgoal_core::geometry::Laser,
    pose: Pose2,
    route_m: Arc<Vec<Point2<f64>>>,
    route_index: usize,
    tick: usize,
    frame_period_s: f64,
}

impl LiveSim {
    /// A live drive on `map` from `pose` along `route_m`, with `models`.
    pub fn new(map: Arc<RoadMap>, models: Models, pose: Pose2, route_m: Vec<Point2<f64>>) -> anyhow::Result<Self> {
        let config = SimConfig::default();
        let (camera, laser) = config.sensors()?;
        let renderer = FrameRenderer::new(world(&map), camera.clone(), laser.clone()).with_ego(config.vehicle);
        Ok(Self {
            pipeline: LivePipeline::new(map.clone(), models, camera),
            map,
            renderer,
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
        self.pipeline.route_changed();
        Ok(())
    }

    /// Moves `route_index` to the route point nearest the vehicle (searched forward from the
    /// last one, so a route crossing itself is followed in order).
    fn follow_route(&mut self) {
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
    }

    /// Renders the frame at the current pose, runs it through the pipeline (the network on
    /// the route near the vehicle, the junction probe when asked, the e2e net, motion
    /// generation), then moves the vehicle on by one frame period.
    pub fn step(&mut self, control: &LiveControl) -> anyhow::Result<LiveFrame> {
        let started = Instant::now();
        let t = self.tick;
        let pose3 = Pose3::planar(self.pose);
        let frame =
            self.renderer.render(&pose3, t as f64 * self.frame_period_s, &Preset::Noon.illumination(), t as u32);
        let points = frame.scan.points_vehicle(&self.laser);
        let render_ms = ms_since(started);
        self.follow_route();
        let input = LiveInput { frame: t, image: frame.image, pose: self.pose, points };
        let request = LiveRequest {
            route_m: self.route_m.clone(),
            route_index: self.route_index,
            resolution_n: control.resolution_n,
            probe: control.probe,
        };
        let mut view = self.pipeline.compute(input, &request);
        // The simulator's frame is this drive's camera stage.
        if let Some((_, ms)) = view.stages.iter_mut().find(|(stage, _)| *stage == Stage::Camera) {
            *ms += render_ms;
        }
        view.latency_ms += render_ms;
        // Move on (what went wrong stays in the view's errors; without a plan the manual
        // curvature steers).
        let curvature = match (&view.plan, control.auto_steer) {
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

    /// The live pipeline streams what the live drive's own loop did (that loop, kept here:
    /// each frame's input of its camera and the route image it was shown, the last k of them
    /// through a streaming generator), and runs the probe and the e2e net at a junction.
    #[test]
    fn the_live_pipeline_predicts_what_the_live_loop_did_and_probes_junctions() {
        use deepgoal_core::net::input::{generator_input, probability_image};
        use deepgoal_core::net::stream::StreamingGenerator;
        use std::collections::VecDeque;

        let map = Arc::new(crate::demo::demo_map().unwrap());
        let drive = Arc::new(crate::demo::demo_drive().unwrap());
        let models = super::super::engine::shipped_models();
        let recorded = super::super::engine::Pipeline::new(drive.clone(), Some(map.clone()), Models::default());
        let t0 = (0..drive.len()).find(|&t| recorded.junction(t).len() >= 2).expect("a junction ahead somewhere");
        let start = drive.poses()[t0].pose.to_pose2();
        let route = super::super::map_view::resample(drive.route(), 1.0);
        let mut sim = LiveSim::new(map, models.clone(), start, route).unwrap();
        // Straight on at a walk, so the poses do not depend on the predictions.
        let control = LiveControl { auto_steer: false, speed_mps: 1.0, probe: true, ..LiveControl::default() };

        let generator = models.generator.unwrap();
        let (kind, config) = (generator.kind(), generator.config().clone());
        let k = generator.window();
        let mut old = StreamingGenerator::new(generator);
        let mut inputs: VecDeque<(usize, _)> = VecDeque::new();
        let mut probed = 0;
        for t in 0..6 {
            let frame = sim.step(&control).unwrap();
            let view = &frame.view;
            let route_image = view.route_image.as_ref().expect("a route image");
            inputs.push_back((t, generator_input(kind, &config, &view.camera, route_image)));
            while inputs.len() > k {
                inputs.pop_front();
            }
            let p = old
                .predict(t, |f| Ok::<_, String>(inputs.iter().find(|(g, _)| *g == f).unwrap_or(&inputs[0]).1.clone()))
                .unwrap();
            let (w, h) = (view.camera.width(), view.camera.height());
            assert!(
                **view.probability.as_ref().unwrap() == probability_image(&p, w, h),
                "frame {t}: another intention"
            );
            assert!(view.e2e_curvature_per_m.is_some(), "frame {t}: the e2e net's command");
            if !view.junction.is_empty() {
                assert_eq!(view.probe.len(), view.junction.len(), "frame {t}: a probe result per branch");
                assert!(view.probe.iter().all(|r| r.mask.pixels().any(|p| p.0[0] != 0)), "frame {t}: masks");
                probed += 1;
            }
        }
        assert!(probed > 0, "a junction ahead of the live drive from frame {t0}'s pose");
    }

    #[test]
    fn auto_steer_follows_the_road_ahead_of_a_demo_pose() {
        let map = Arc::new(crate::demo::demo_map().unwrap());
        let drive = crate::demo::demo_drive().unwrap();
        let models = super::super::engine::shipped_models();
        let start = drive.poses()[90].pose.to_pose2();
        let route = super::super::map_view::resample(drive.route(), 1.0);
        let mut sim = LiveSim::new(map, models, start, route).unwrap();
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
        let first = LiveSim::new(small.clone(), Models::default(), start(&small), Vec::new()).unwrap();
        let second = LiveSim::new(large.clone(), Models::default(), start(&large), Vec::new()).unwrap();
        let expected = World::build(&large, &WorldConfig::default(), 7);
        assert_eq!(second.renderer.world().segments, expected.segments, "the second map's roads");
        assert_ne!(first.renderer.world().segments, second.renderer.world().segments);
        // The same map again reuses its world.
        let again = LiveSim::new(large.clone(), Models::default(), start(&large), Vec::new()).unwrap();
        assert!(std::ptr::eq(again.renderer.world(), second.renderer.world()));
    }
}
