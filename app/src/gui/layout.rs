//! The tile layout (egui_tiles): the panes, the default arrangement, and how each pane is
//! drawn from the state and the newest frame.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::engine::FrameView;
use super::map_view::MapData;
use super::panels::{self, FrameMetrics};
use super::state::{Action, State};
use super::{bev_view, camera_view, map_view};

/// The panes of the tile layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Pane {
    /// The camera view.
    Camera,
    /// The map view.
    Map,
    /// The bird's-eye view.
    Bev,
    /// The junction probe.
    Probe,
    /// The metrics plots.
    Metrics,
}

impl Pane {
    fn title(self) -> &'static str {
        match self {
            Pane::Camera => "Camera",
            Pane::Map => "Map",
            Pane::Bev => "Score map & curves",
            Pane::Probe => "Junction probe",
            Pane::Metrics => "Metrics",
        }
    }
}

/// The default layout: camera over the probe and metrics on the left, map over BEV on the right.
pub fn default_layout() -> egui_tiles::Tree<Pane> {
    let mut tiles = egui_tiles::Tiles::default();
    let camera = tiles.insert_pane(Pane::Camera);
    let probe = tiles.insert_pane(Pane::Probe);
    let metrics = tiles.insert_pane(Pane::Metrics);
    let lower = tiles.insert_tab_tile(vec![probe, metrics]);
    let left = tiles.insert_vertical_tile(vec![camera, lower]);
    let map = tiles.insert_pane(Pane::Map);
    let bev = tiles.insert_pane(Pane::Bev);
    let right = tiles.insert_vertical_tile(vec![bev, map]);
    let root = tiles.insert_horizontal_tile(vec![left, right]);
    egui_tiles::Tree::new(egui::Id::unique("deepgoal layout"), root, tiles)
}

/// The views' own state (zoom, pan, drafts) between frames.
pub(super) struct Views {
    pub(super) camera: camera_view::CameraView,
    pub(super) map: map_view::MapView,
    pub(super) bev: bev_view::BevView,
    pub(super) probe: panels::ProbeView,
}

/// What the panes draw from this frame.
pub(super) struct Behavior<'a> {
    pub(super) views: &'a mut Views,
    pub(super) state: &'a State,
    pub(super) view: Option<&'a FrameView>,
    pub(super) data: &'a MapData,
    pub(super) history: &'a BTreeMap<usize, FrameMetrics>,
    pub(super) profile: &'a panels::Profile,
    pub(super) commands: &'a mut Vec<Action>,
}

impl egui_tiles::Behavior<Pane> for Behavior<'_> {
    fn pane_ui(&mut self, ui: &mut egui::Ui, _tile: egui_tiles::TileId, pane: &mut Pane) -> egui_tiles::UiResponse {
        match pane {
            Pane::Camera => self.views.camera.ui(ui, self.state, self.view, self.commands),
            Pane::Map => self.views.map.ui(ui, self.state, self.view, self.data, self.commands),
            Pane::Bev => self.views.bev.ui(ui, self.state, self.view, self.commands),
            Pane::Probe => self.views.probe.ui(ui, self.view),
            Pane::Metrics => panels::metrics_ui(ui, self.history, self.profile, self.state.session.frame),
        }
        egui_tiles::UiResponse::None
    }

    fn tab_title_for_pane(&mut self, pane: &Pane) -> egui::WidgetText {
        pane.title().into()
    }

    fn simplification_options(&self) -> egui_tiles::SimplificationOptions {
        egui_tiles::SimplificationOptions { all_panes_must_have_tabs: true, ..Default::default() }
    }
}
