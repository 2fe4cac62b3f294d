//! The web demo: the desktop [`App`] in a canvas, on a clip of the demo drive, the map and the
//! weights fetched from the page's origin (scripts/build-web.sh puts them beside the page).
//!
//! No threads in a browser: the engine computes in slices, one per UI frame
//! ([`Compute::Sliced`]). The page's `<body>` carries the app's state as `data-*` attributes
//! (`data-state`, `data-frame`, `data-results`, `data-hz`, `data-camera-rect`, `data-probe`, …) for the
//! browser test (app/web/test.mjs) and anyone scripting the demo.

use std::sync::mpsc::{Receiver, channel};

use deepgoal_core::drive::Drive;
use deepgoal_core::map::{MapOptions, read_osm_pbf};
use deepgoal_core::net::Weights;
use deepgoal_core::route::fake::Branch;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

use crate::gui::engine::{Compute, Models};
use crate::gui::{App, Setup, Start};

/// The files the demo fetches, relative to the page.
const DRIVE_URL: &str = "assets/demo.zip";
const MAP_URL: &str = "assets/helsinki.osm.pbf";
const GENERATOR_URL: &str = "assets/lstm.f16.safetensors";
const E2E_URL: &str = "assets/e2e.f16.safetensors";

/// Starts the app in the page's canvas `#deepgoal_canvas`.
pub fn start() {
    wasm_bindgen_futures::spawn_local(async {
        let Some(document) = web_sys::window().and_then(|w| w.document()) else { return };
        let canvas =
            document.get_element_by_id("deepgoal_canvas").and_then(|c| c.dyn_into::<web_sys::HtmlCanvasElement>().ok());
        let Some(canvas) = canvas else {
            show_failure("the page has no <canvas id=\"deepgoal_canvas\">");
            return;
        };
        let started = eframe::WebRunner::new()
            .start(canvas, eframe::WebOptions::default(), Box::new(|cc| Ok(Box::new(WebApp::new(cc)))))
            .await;
        match started {
            Ok(()) => {
                if let Some(loading) = document.get_element_by_id("loading") {
                    loading.remove();
                }
            }
            Err(e) => show_failure(&format!("cannot start the app: {e:?}")),
        }
    });
}

/// Shows `message` in the page's `#loading` element (the canvas may have no context).
fn show_failure(message: &str) {
    let document = web_sys::window().and_then(|w| w.document());
    if let Some(element) = document.as_ref().and_then(|d| d.get_element_by_id("loading")) {
        element.set_text_content(Some(message));
        let _ = element.set_attribute("class", "failed");
    }
    set_data("state", "failed");
    set_data("error", message);
}

/// Sets `data-<key>` on the page's `<body>`.
fn set_data(key: &str, value: &str) {
    if let Some(body) = web_sys::window().and_then(|w| w.document()).and_then(|d| d.body()) {
        let _ = body.set_attribute(&format!("data-{key}"), value);
    }
}

/// Milliseconds since the page started loading.
fn now_ms() -> f64 {
    web_sys::window().and_then(|w| w.performance()).map_or(0.0, |p| p.now())
}

/// The fetched files.
struct Fetched {
    drive: Vec<u8>,
    map: Vec<u8>,
    generator: Vec<u8>,
    e2e: Option<Vec<u8>>,
}

/// Where the demo is.
enum Phase {
    /// Fetching.
    Fetching(Receiver<Result<Fetched, String>>),
    /// Fetched; parsed and set up on the next frame (after "preparing" was drawn).
    Preparing(Box<Fetched>),
    /// Running.
    Ready(Box<App>),
    /// Something failed.
    Failed(String),
}

/// The web demo: a loading screen, then the [`App`].
struct WebApp {
    phase: Phase,
    start: Start,
    first_frame_reported: bool,
}

impl WebApp {
    fn new(cc: &eframe::CreationContext<'_>) -> Self {
        let (send, receive) = channel();
        let ctx = cc.egui_ctx.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let result = fetch_all().await;
            let _ = send.send(result);
            ctx.request_repaint();
        });
        set_data("state", "fetching");
        set_data("started-ms", &format!("{:.0}", now_ms()));
        Self { phase: Phase::Fetching(receive), start: start_from_url(), first_frame_reported: false }
    }

    /// The drive, map and models from the fetched bytes.
    fn setup(fetched: &Fetched) -> Result<Setup, String> {
        let drive = Drive::from_zip(DRIVE_URL, &fetched.drive).map_err(|e| e.to_string())?;
        let map = read_osm_pbf(&fetched.map, std::path::Path::new(MAP_URL), &MapOptions::default())
            .map_err(|e| e.to_string())?;
        let mut models = Models { generator: None, e2e: None };
        let generator = Weights::from_bytes(&fetched.generator, GENERATOR_URL).map_err(|e| e.to_string())?;
        models.load(&generator).map_err(|e| format!("{e:#}"))?;
        if let Some(bytes) = &fetched.e2e {
            let e2e = Weights::from_bytes(bytes, E2E_URL).map_err(|e| e.to_string())?;
            models.load(&e2e).map_err(|e| format!("{e:#}"))?;
        }
        Ok(Setup::in_memory(drive, Some(map), models))
    }
}

/// Writes the app's state onto the page; the first computed frame's time once.
fn report(app: &App, first_frame_reported: &mut bool) {
    let session = &app.state.session;
    set_data("frame", &session.frame.to_string());
    set_data("results", &app.results.to_string());
    set_data("hz", &format!("{:.2}", app.rate_hz()));
    set_data("playing", if session.playing { "1" } else { "0" });
    set_data("route", &session.route.describe());
    if let Some(view) = &app.view {
        set_data("shown-frame", &view.request.frame.to_string());
        set_data("inference-ms", &format!("{:.0}", view.latency_ms));
        set_data("shown-route", &view.request.route.describe());
        set_data("probe", &view.probe.len().to_string());
        set_data(
            "intention-pixels",
            &view.probability.as_ref().map_or(0, |p| p.pixels().filter(|q| q.0[0] > 127).count()).to_string(),
        );
        if !*first_frame_reported {
            *first_frame_reported = true;
            set_data("first-frame-ms", &format!("{:.0}", now_ms()));
        }
    }
    if let Some(r) = app.camera_rect() {
        set_data("camera-rect", &format!("{:.0},{:.0},{:.0},{:.0}", r.min.x, r.min.y, r.width(), r.height()));
    }
}

impl eframe::App for WebApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        let mut next = None;
        match &mut self.phase {
            Phase::Fetching(receive) => {
                match receive.try_recv() {
                    Ok(Ok(fetched)) => {
                        set_data("fetched-ms", &format!("{:.0}", now_ms()));
                        next = Some(Phase::Preparing(Box::new(fetched)));
                    }
                    Ok(Err(e)) => next = Some(Phase::Failed(e)),
                    Err(_) => {}
                }
                centered_ui(ui, |ui| {
                    ui.spinner();
                    ui.label("Loading the demo drive, its map and the network…");
                });
            }
            Phase::Preparing(fetched) => {
                let fetched = std::mem::replace(
                    fetched.as_mut(),
                    Fetched { drive: vec![], map: vec![], generator: vec![], e2e: None },
                );
                next = Some(match Self::setup(&fetched) {
                    Ok(setup) => {
                        let mut app = App::new(&ctx, frame.storage(), setup, Compute::Sliced);
                        app.start(&ctx, &self.start);
                        set_data("state", "ready");
                        set_data("ready-ms", &format!("{:.0}", now_ms()));
                        Phase::Ready(Box::new(app))
                    }
                    Err(e) => Phase::Failed(e),
                });
                centered_ui(ui, |ui| {
                    ui.spinner();
                    ui.label("Preparing the drive…");
                });
                ctx.request_repaint();
            }
            Phase::Ready(app) => {
                app.frame_ui(ui);
                report(app, &mut self.first_frame_reported);
                // The time between UI frames: the page's drawing and the pieces of work.
                set_data("ui-frame-ms", &format!("{:.0}", ctx.input(|i| i.unstable_dt) * 1e3));
            }
            Phase::Failed(message) => {
                let message = message.clone();
                centered_ui(ui, |ui| {
                    ui.colored_label(egui::Color32::RED, format!("The demo cannot start: {message}"));
                });
            }
        }
        if let Some(phase) = next {
            if let Phase::Failed(message) = &phase {
                set_data("state", "failed");
                set_data("error", message);
            }
            self.phase = phase;
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if let Phase::Ready(app) = &mut self.phase {
            eframe::App::save(app.as_mut(), storage);
        }
    }
}

fn centered_ui(ui: &mut egui::Ui, add: impl FnOnce(&mut egui::Ui)) {
    egui::CentralPanel::default().show(ui, |ui| {
        ui.centered_and_justified(|ui| {
            ui.vertical_centered(add);
        });
    });
}

/// Start options from the page's query: `?frame=N` (paused there) and `&branch=left|straight|right`.
fn start_from_url() -> Start {
    let search = web_sys::window().and_then(|w| w.location().search().ok()).unwrap_or_default();
    let mut start = Start::default();
    for pair in search.trim_start_matches('?').split('&') {
        match pair.split_once('=') {
            Some(("frame", v)) => start.frame = v.parse().ok(),
            Some(("speed", v)) => start.speed = v.parse().ok(),
            Some(("branch", v)) => {
                start.branch = [Branch::Left, Branch::Straight, Branch::Right].into_iter().find(|b| b.name() == v)
            }
            _ => {}
        }
    }
    start
}

async fn fetch_all() -> Result<Fetched, String> {
    Ok(Fetched {
        drive: fetch(DRIVE_URL).await?,
        map: fetch(MAP_URL).await?,
        generator: fetch(GENERATOR_URL).await?,
        e2e: fetch(E2E_URL).await.ok(),
    })
}

/// The bytes at `url` (same origin).
async fn fetch(url: &str) -> Result<Vec<u8>, String> {
    let fail = |e: wasm_bindgen::JsValue| format!("cannot fetch {url}: {e:?}");
    let window = web_sys::window().ok_or("no window")?;
    let response = JsFuture::from(window.fetch_with_str(url)).await.map_err(fail)?;
    let response: web_sys::Response = response.dyn_into().map_err(fail)?;
    if !response.ok() {
        return Err(format!("cannot fetch {url}: HTTP {}", response.status()));
    }
    let buffer = JsFuture::from(response.array_buffer().map_err(fail)?).await.map_err(fail)?;
    Ok(js_sys::Uint8Array::new(&buffer).to_vec())
}
