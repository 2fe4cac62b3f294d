//! The desktop GUI. For now a drive player: the camera frames of a drive with play/pause, step
//! and scrub, decoded on a worker thread so the UI never waits for a JPEG, with the demonstrated
//! label, the route inset and the intention the shipped network predicts (streaming, dropout
//! off) as overlays.

use anyhow::Context;
use deepgoal_core::drive::Drive;
use deepgoal_core::label::{LabelConfig, label_frame};
use deepgoal_core::net::input::{generator_input, intention_mask};
use deepgoal_core::net::stream::StreamingGenerator;
use deepgoal_core::net::{Generator, ModelKind};
use deepgoal_core::route::align::{DriveAlignment, Source, Window, align_drive};
use deepgoal_core::route::local::{LocalRouteConfig, RoadLayer, RouteOffset, frame_route_image};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

/// Opens the GUI on `drive` (a folder; roads from `map` when given) or on the embedded demo
/// drive and its map.
pub fn run(drive: Option<PathBuf>, map: Option<String>) -> anyhow::Result<()> {
    let (drive, roads) = match drive {
        Some(path) => {
            let roads = map
                .as_deref()
                .map(crate::cli::load_map)
                .transpose()?
                .map_or_else(RoadLayer::empty, |m| RoadLayer::new(&m));
            (Drive::open(&path)?, roads)
        }
        None => (
            crate::demo::demo_drive().context("the embedded demo drive")?,
            RoadLayer::new(&crate::demo::demo_map().context("the embedded map")?),
        ),
    };
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1000.0, 640.0]).with_title("DeepGoal"),
        ..Default::default()
    };
    eframe::run_native("DeepGoal", options, Box::new(move |cc| Ok(Box::new(Player::new(cc, drive, roads)))))
        .map_err(|e| anyhow::anyhow!("cannot open a window: {e}"))
}

type Decoded = (Job, Result<egui::ColorImage, String>);

/// What the worker draws for one frame: the frame and which overlays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Job {
    frame: usize,
    label: bool,
    route: bool,
    intention: bool,
}

/// What the worker draws with: the drive's alignment to its route, the roads under the route
/// and the network (the shipped cgan_lstm, else cgan_basic).
struct Scene<'a> {
    drive: &'a Drive,
    alignment: Option<DriveAlignment>,
    roads: RoadLayer,
    predictor: Option<StreamingGenerator>,
}

/// The shipped network the GUI runs: cgan_lstm when the binary has it, else cgan_basic.
fn shipped_predictor() -> Option<StreamingGenerator> {
    let weights = ["lstm", "basic"].into_iter().find_map(crate::demo::shipped_weights)?.ok()?;
    Generator::from_weights(&weights).ok().map(StreamingGenerator::new)
}

impl Scene<'_> {
    fn route_image(&self, frame: usize) -> Result<Option<image::RgbImage>, String> {
        let Some(alignment) = &self.alignment else { return Ok(None) };
        let config = LocalRouteConfig::default();
        frame_route_image(&self.roads, alignment, self.drive, frame, &RouteOffset::default(), &config)
            .map(Some)
            .map_err(|e| e.to_string())
    }

    /// The predicted intention mask of `frame` at camera resolution.
    fn intention(&mut self, frame: usize) -> Result<Option<image::GrayImage>, String> {
        let Some(alignment) = &self.alignment else { return Ok(None) };
        let (drive, roads) = (self.drive, &self.roads);
        let Some(predictor) = &mut self.predictor else { return Ok(None) };
        let (kind, config) = (predictor.generator().kind(), predictor.generator().config().clone());
        let probability = predictor.predict(frame, |f| -> Result<_, String> {
            let camera = drive.frame_image(f).map_err(|e| e.to_string())?;
            // pix2pix reads no route: skip drawing one.
            let route = if kind == ModelKind::Pix2pix {
                None
            } else {
                Some(
                    frame_route_image(
                        roads,
                        alignment,
                        drive,
                        f,
                        &RouteOffset::default(),
                        &LocalRouteConfig::default(),
                    )
                    .map_err(|e| e.to_string())?,
                )
            };
            Ok(generator_input(kind, &config, &camera, route.as_ref().unwrap_or(&camera)))
        })?;
        Ok(Some(intention_mask(&probability, drive.camera().width(), drive.camera().height())))
    }
}

/// The frame of `job` with its overlays: the demonstrated intention label (generated from
/// the drive's future poses and laser), the predicted intention and the local route inset.
fn draw(scene: &mut Scene<'_>, job: Job) -> Result<egui::ColorImage, String> {
    let drive = scene.drive;
    let image = drive.frame_image(job.frame).map_err(|e| e.to_string())?;
    let label = if job.label {
        Some(label_frame(drive, job.frame, &LabelConfig::default()).map_err(|e| e.to_string())?.map.ids().clone())
    } else {
        None
    };
    let route = if job.route { scene.route_image(job.frame)? } else { None };
    let intention = if job.intention { scene.intention(job.frame)? } else { None };
    let out = crate::overlay::compose(&image, label.as_ref(), intention.as_ref(), route.as_ref());
    Ok(egui::ColorImage::from_rgb([out.width() as usize, out.height() as usize], out.as_raw()))
}

/// Plays a drive's frames.
struct Player {
    drive: Arc<Drive>,
    frame: usize,
    playing: bool,
    speed: f32,
    elapsed_s: f64,
    texture: Option<(Job, egui::TextureHandle)>,
    requested: Option<Job>,
    show_label: bool,
    show_route: bool,
    show_intention: bool,
    has_network: bool,
    error: Option<String>,
    to_worker: Sender<Job>,
    from_worker: Receiver<Decoded>,
}

impl Player {
    fn new(cc: &eframe::CreationContext<'_>, drive: Drive, roads: RoadLayer) -> Self {
        let drive = Arc::new(drive);
        let (to_worker, jobs) = channel::<Job>();
        let (results, from_worker) = channel::<Decoded>();
        let worker_drive = drive.clone();
        let ctx = cc.egui_ctx.clone();
        let has_network =
            crate::demo::shipped_weights("lstm").or_else(|| crate::demo::shipped_weights("basic")).is_some();
        std::thread::spawn(move || {
            // A drive without a usable route shows no inset and no prediction.
            let alignment = align_drive(&worker_drive, Source::Poses, Window::Full, 1.0).ok();
            let mut scene = Scene { drive: &worker_drive, alignment, roads, predictor: shipped_predictor() };
            while let Ok(mut job) = jobs.recv() {
                // Only the newest request matters when scrubbing fast.
                while let Ok(newer) = jobs.try_recv() {
                    job = newer;
                }
                let decoded = draw(&mut scene, job);
                if results.send((job, decoded)).is_err() {
                    break;
                }
                ctx.request_repaint();
            }
        });
        Self {
            drive,
            frame: 0,
            playing: true,
            speed: 1.0,
            elapsed_s: 0.0,
            texture: None,
            requested: None,
            show_label: true,
            show_route: true,
            show_intention: has_network,
            has_network,
            error: None,
            to_worker,
            from_worker,
        }
    }

    fn step(&mut self, delta: i64) {
        let last = self.drive.len().saturating_sub(1) as i64;
        self.frame = (self.frame as i64 + delta).clamp(0, last) as usize;
    }

    fn handle_keys(&mut self, ctx: &egui::Context) {
        ctx.input(|i| {
            if i.key_pressed(egui::Key::Space) {
                self.playing = !self.playing;
            }
            if i.key_pressed(egui::Key::ArrowRight) {
                self.playing = false;
                self.step(1);
            }
            if i.key_pressed(egui::Key::ArrowLeft) {
                self.playing = false;
                self.step(-1);
            }
            if i.key_pressed(egui::Key::Home) {
                self.frame = 0;
            }
            if i.key_pressed(egui::Key::L) {
                self.show_label = !self.show_label;
            }
            if i.key_pressed(egui::Key::R) {
                self.show_route = !self.show_route;
            }
            if i.key_pressed(egui::Key::I) && self.has_network {
                self.show_intention = !self.show_intention;
            }
            if i.key_pressed(egui::Key::End) {
                self.frame = self.drive.len().saturating_sub(1);
            }
        });
    }

    fn advance(&mut self, ctx: &egui::Context) {
        if !self.playing {
            return;
        }
        let dt = ctx.input(|i| f64::from(i.stable_dt)).min(0.1);
        self.elapsed_s += dt * f64::from(self.speed);
        let period = self.drive.meta().frame_period_s.max(1e-3);
        while self.elapsed_s >= period {
            self.elapsed_s -= period;
            if self.frame + 1 < self.drive.len() {
                self.frame += 1;
            } else {
                self.playing = false;
            }
        }
        ctx.request_repaint();
    }

    fn sync_texture(&mut self, ctx: &egui::Context) {
        while let Ok((i, decoded)) = self.from_worker.try_recv() {
            match decoded {
                Ok(image) => {
                    let handle = ctx.load_texture("frame", image, egui::TextureOptions::LINEAR);
                    self.texture = Some((i, handle));
                    self.error = None;
                }
                Err(e) => self.error = Some(e),
            }
            self.requested = None;
        }
        let want =
            Job { frame: self.frame, label: self.show_label, route: self.show_route, intention: self.show_intention };
        let shown = self.texture.as_ref().map(|(j, _)| *j);
        if shown != Some(want) && self.requested != Some(want) && self.to_worker.send(want).is_ok() {
            self.requested = Some(want);
        }
    }
}

impl eframe::App for Player {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.handle_keys(&ctx);
        self.advance(&ctx);
        self.sync_texture(&ctx);
        egui::Panel::bottom("timeline").show(ui, |ui| {
            ui.horizontal(|ui| {
                if ui.button(if self.playing { "Pause" } else { "▶ Play" }).clicked() {
                    self.playing = !self.playing;
                }
                let last = self.drive.len().saturating_sub(1);
                ui.add(egui::Slider::new(&mut self.frame, 0..=last).text("frame"));
                ui.add(egui::Slider::new(&mut self.speed, 0.25..=4.0).logarithmic(true).text("speed"));
                ui.checkbox(&mut self.show_label, "label (L)");
                ui.checkbox(&mut self.show_route, "route (R)");
                ui.add_enabled_ui(self.has_network, |ui| {
                    ui.checkbox(&mut self.show_intention, "predicted intention (I)")
                });
                let t = self.drive.poses().get(self.frame).map_or(0.0, |p| p.t_s);
                ui.label(format!("t = {t:.1} s  ·  {}", self.drive.source_name()));
            });
        });
        egui::CentralPanel::default().show(ui, |ui| {
            if let Some(error) = &self.error {
                ui.colored_label(egui::Color32::RED, error);
            }
            if let Some((_, texture)) = &self.texture {
                let size = texture.size_vec2();
                let scale = (ui.available_width() / size.x).min(ui.available_height() / size.y);
                ui.image((texture.id(), size * scale));
            } else {
                ui.spinner();
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_tint_the_road_and_inset_the_route() {
        let drive = crate::demo::demo_drive().unwrap();
        let alignment = align_drive(&drive, Source::Poses, Window::Full, 1.0).ok();
        let mut scene = Scene { drive: &drive, alignment, roads: RoadLayer::empty(), predictor: None };
        let off = Job { frame: 40, label: false, route: false, intention: false };
        let plain = draw(&mut scene, off).unwrap();
        let both = draw(&mut scene, Job { label: true, route: true, ..off }).unwrap();
        assert_eq!(plain.size, both.size);
        let [w, h] = plain.size;
        // Bottom centre: on the demonstrated path, tinted green.
        let (p, q) = (plain.pixels[(h - 10) * w + w / 2], both.pixels[(h - 10) * w + w / 2]);
        assert!(q.g() > p.g() && q.r() < p.r(), "intention tint: {p:?} -> {q:?}");
        // Top-left corner: the white frame of the route inset.
        assert_eq!(both.pixels[0], egui::Color32::WHITE);
        assert_ne!(plain.pixels[0], egui::Color32::WHITE);
    }

    #[test]
    fn the_predicted_intention_is_tinted_exactly_where_the_network_puts_it() {
        use deepgoal_core::net::{NetConfig, Weights};
        let drive = crate::demo::demo_drive().unwrap();
        let alignment = align_drive(&drive, Source::Poses, Window::Full, 1.0).ok();
        let generator = Generator::from_weights(&Weights::random(ModelKind::Basic, &NetConfig::demo(), 3)).unwrap();
        let predictor = Some(StreamingGenerator::new(generator.clone()));
        let mut scene = Scene { drive: &drive, alignment, roads: RoadLayer::empty(), predictor };
        let off = Job { frame: 40, label: false, route: false, intention: false };
        let plain = draw(&mut scene, off).unwrap();
        let shown = draw(&mut scene, Job { intention: true, ..off }).unwrap();
        let route = scene.route_image(40).unwrap().unwrap();
        let input = generator_input(ModelKind::Basic, generator.config(), &drive.frame_image(40).unwrap(), &route);
        let mask = intention_mask(&generator.predict(&[input], None), drive.camera().width(), drive.camera().height());
        let tinted = mask.pixels().filter(|p| p.0[0] != 0).count();
        assert!(tinted > 0 && tinted < mask.len(), "random weights predict some pixels: {tinted}");
        for (i, m) in mask.pixels().enumerate() {
            assert_eq!(plain.pixels[i] != shown.pixels[i], m.0[0] != 0, "pixel {i}");
        }
    }

    #[test]
    fn the_shipped_network_sees_the_road_ahead_on_a_straight_demo_frame() {
        let Some(predictor) = shipped_predictor() else {
            eprintln!("this binary embeds no weights");
            return;
        };
        let drive = crate::demo::demo_drive().unwrap();
        let roads = RoadLayer::new(&crate::demo::demo_map().unwrap());
        let alignment = align_drive(&drive, Source::Poses, Window::Full, 1.0).ok();
        let mut scene = Scene { drive: &drive, alignment, roads, predictor: Some(predictor) };
        let mask = scene.intention(90).unwrap().unwrap();
        let (w, h) = mask.dimensions();
        assert_eq!(mask.get_pixel(w / 2, h - 20).0[0], 255, "the lane ahead of the vehicle");
        assert_eq!(mask.get_pixel(20, h / 2 - 60).0[0], 0, "the sky at the top left");
    }
}
