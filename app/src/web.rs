//! The web demo: the desktop [`App`] in a canvas, on a clip of the demo drive, the map and the
//! weights fetched from the page's origin (scripts/build-web.sh puts them beside the page).
//!
//! No threads in a browser: the engine computes in slices ([`Compute::Sliced`]), which a pump
//! runs in tasks of their own between UI frames, while the browser draws. The page's `<body>` carries the app's state as `data-*` attributes
//! (`data-state`, `data-frame`, `data-results`, `data-hz`, `data-camera-rect`, `data-probe`, …) for the
//! browser test (app/web/test.mjs) and anyone scripting the demo.

use std::cell::{Cell, RefCell};
use std::rc::{Rc, Weak};
use std::sync::mpsc::{Receiver, channel};

use deepgoal_core::drive::Drive;
use deepgoal_core::map::{MapOptions, read_osm_pbf};
use deepgoal_core::net::Weights;
use deepgoal_core::route::fake::Branch;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

use crate::gui::engine::{Compute, Models, Sliced};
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
        let options = eframe::WebOptions { renderer: eframe::Renderer::Glow, ..Default::default() };
        let started =
            eframe::WebRunner::new().start(canvas, options, Box::new(|cc| Ok(Box::new(WebApp::new(cc))))).await;
        match started {
            Ok(()) => {
                if let Some(loading) = document.get_element_by_id("loading") {
                    loading.remove();
                }
            }
            Err(e) => show_failure(&format!(
                "cannot start the app: {e:?} (it draws with WebGL: turn on hardware acceleration, or try a \
                 recent Chrome, Edge or Firefox)"
            )),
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
    /// UI frames drawn since the demo was ready.
    ui_frames: u64,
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
        Self { phase: Phase::Fetching(receive), start: start_from_url(), first_frame_reported: false, ui_frames: 0 }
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
                        if let Some(sliced) = app.sliced_state() {
                            install_pump(&sliced, &ctx);
                        }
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
                // The time between UI frames, and how many there were.
                set_data("ui-frame-ms", &format!("{:.0}", ctx.input(|i| i.unstable_dt) * 1e3));
                self.ui_frames += 1;
                set_data("ui-frames", &self.ui_frames.to_string());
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

/// Runs the sliced worker between UI frames, in tasks of its slice budget queued one after the
/// other while it has work, and wakes the UI when a result is ready. The browser draws a UI
/// frame on the GPU process (on the CPU with a software WebGL) while the page's thread waits for
/// it; the pieces of work fill that wait instead of running inside the UI frame.
fn install_pump(sliced: &Rc<RefCell<Sliced>>, ctx: &egui::Context) {
    let weak = Rc::downgrade(sliced);
    let ctx = ctx.clone();
    let queued = Rc::new(Cell::new(false));
    sliced.borrow_mut().install_pump(move || queue_pump(weak.clone(), ctx.clone(), queued.clone()));
}

/// Queues a task of the pump, unless one is queued.
fn queue_pump(sliced: Weak<RefCell<Sliced>>, ctx: egui::Context, queued: Rc<Cell<bool>>) {
    if queued.replace(true) {
        return;
    }
    let task = wasm_bindgen::closure::Closure::once_into_js(move || {
        queued.set(false);
        let Some(shared) = sliced.upgrade() else { return };
        // Never taken while a task runs (the page's thread runs one task at a time).
        let Ok(mut state) = shared.try_borrow_mut() else {
            queue_pump(sliced, ctx, queued);
            return;
        };
        if state.pump() {
            crate::gui::wake(&ctx);
        }
        let more = state.has_work();
        drop(state);
        if more {
            queue_pump(sliced, ctx, queued);
        }
    });
    if let Some(window) = web_sys::window() {
        let _ = window.set_timeout_with_callback_and_timeout_and_arguments_0(task.unchecked_ref(), 0);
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
