//! The table of everything a user asks for by key or menu (after rerun's `UICommand`): each
//! command's name, shortcut and menu. The keyboard, the menus, the help overlay (`?` or F1)
//! and the README's key table are all read from it, so they cannot drift apart.

use egui::{Key, KeyboardShortcut, Modifiers};

use super::state::{Overlay, Tool};

/// The menus of the menu bar, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Menu {
    /// Drives, weights, labels on disk.
    File,
    /// Label edits and their history.
    Edit,
    /// Overlays, layout, help.
    View,
    /// Frames and speed.
    Playback,
    /// The route shown to the network.
    Route,
    /// Candidate curves, vision delay, the network's sampling.
    Motion,
    /// Annotation tools.
    Tools,
    /// The live drive through the simulated city.
    Live,
}

impl Menu {
    /// Every menu, left to right.
    pub const ALL: [Menu; 8] =
        [Menu::File, Menu::Edit, Menu::View, Menu::Playback, Menu::Route, Menu::Motion, Menu::Tools, Menu::Live];

    /// Its title.
    pub fn title(self) -> &'static str {
        match self {
            Menu::File => "File",
            Menu::Edit => "Edit",
            Menu::View => "View",
            Menu::Playback => "Playback",
            Menu::Route => "Route",
            Menu::Motion => "Motion",
            Menu::Tools => "Tools",
            Menu::Live => "Live",
        }
    }
}

/// A command a user gives by key or menu.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UiCommand {
    /// Open a drive folder (native only).
    OpenFolder,
    /// Open a zip of a drive folder.
    OpenZip,
    /// Open the embedded demo drive (native only).
    OpenDemo,
    /// Load a weight file into the slot of its kind.
    LoadWeights,
    /// Write the corrected labels.
    Save,
    /// Undo the last route change or label edit.
    Undo,
    /// Redo what was undone.
    Redo,
    /// Carry the current frame's label to the next frames.
    Propagate,
    /// Show or hide an overlay of the camera view.
    ToggleOverlay(Overlay),
    /// Back to the default tile layout.
    ResetLayout,
    /// Show or hide the key table.
    ToggleHelp,
    /// Play or pause.
    TogglePlay,
    /// One frame forward (pauses).
    StepForward,
    /// One frame back (pauses).
    StepBack,
    /// The first frame.
    FirstFrame,
    /// The last frame.
    LastFrame,
    /// Half the playback speed.
    Slower,
    /// Twice the playback speed.
    Faster,
    /// The recorded route.
    RecordedRoute,
    /// The branch of the junction ahead.
    Branch(deepgoal_core::route::fake::Branch),
    /// Two candidate curves fewer.
    FewerCurves,
    /// Two candidate curves more.
    MoreCurves,
    /// One frame less vision delay.
    LessDelay,
    /// One frame more vision delay.
    MoreDelay,
    /// Inference dropout on or off (the paper's test-time sampling).
    ToggleDropout,
    /// The annotation tool.
    SetTool(Tool),
    /// Start a live drive from this frame's pose, or stop it.
    ToggleLive,
    /// Live drive: steer by the chosen curve or by hand.
    ToggleAutoSteer,
    /// Live drive: 1 m/s faster.
    LiveFaster,
    /// Live drive: 1 m/s slower.
    LiveSlower,
    /// Live drive: steer left while held (hand steering).
    SteerLeft,
    /// Live drive: steer right while held (hand steering).
    SteerRight,
}

const fn key(key: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::NONE, key)
}

const fn ctrl(key: Key) -> KeyboardShortcut {
    KeyboardShortcut::new(Modifiers::COMMAND, key)
}

impl UiCommand {
    /// Every command, in menu order.
    pub fn all() -> Vec<UiCommand> {
        use UiCommand::*;
        let mut all = vec![OpenFolder, OpenZip, OpenDemo, LoadWeights, Save, Undo, Redo, Propagate];
        all.extend(Overlay::ALL.map(ToggleOverlay));
        all.extend([ResetLayout, ToggleHelp, TogglePlay, StepForward, StepBack, FirstFrame, LastFrame, Slower, Faster]);
        all.push(RecordedRoute);
        all.extend(deepgoal_core::route::fake::Branch::ALL.map(UiCommand::Branch));
        all.extend([FewerCurves, MoreCurves, LessDelay, MoreDelay, ToggleDropout]);
        all.extend(Tool::ALL.map(SetTool));
        all.extend([ToggleLive, ToggleAutoSteer, LiveFaster, LiveSlower, SteerLeft, SteerRight]);
        all
    }

    /// What the menu and the help call it.
    pub fn name(self) -> String {
        use UiCommand::*;
        match self {
            OpenFolder => "open drive folder…".into(),
            OpenZip => "open drive zip…".into(),
            OpenDemo => "open the demo drive".into(),
            LoadWeights => "load weights…".into(),
            Save => "save labels".into(),
            Undo => "undo".into(),
            Redo => "redo".into(),
            Propagate => "propagate the label to the next frames".into(),
            ToggleOverlay(o) => format!("overlay: {}", o.name()),
            ResetLayout => "reset layout".into(),
            ToggleHelp => "keys (this table)".into(),
            TogglePlay => "play / pause".into(),
            StepForward => "step a frame forward".into(),
            StepBack => "step a frame back".into(),
            FirstFrame => "first frame".into(),
            LastFrame => "last frame".into(),
            Slower => "speed ÷2".into(),
            Faster => "speed ×2".into(),
            RecordedRoute => "recorded route".into(),
            Branch(b) => format!("junction preset: {}", b.name()),
            FewerCurves => "fewer curves N".into(),
            MoreCurves => "more curves N".into(),
            LessDelay => "vision delay −1 frame".into(),
            MoreDelay => "vision delay +1 frame".into(),
            ToggleDropout => "dropout sampling on / off".into(),
            SetTool(t) => format!("tool: {}", t.name()),
            ToggleLive => "live drive from this frame's pose / stop".into(),
            ToggleAutoSteer => "live: auto-steer on / off".into(),
            LiveFaster => "live: faster".into(),
            LiveSlower => "live: slower".into(),
            SteerLeft => "live: steer left (held)".into(),
            SteerRight => "live: steer right (held)".into(),
        }
    }

    /// The shortcuts, the one shown first; none for commands only in a menu.
    pub fn shortcuts(self) -> Vec<KeyboardShortcut> {
        use UiCommand::*;
        match self {
            OpenFolder | OpenZip | OpenDemo | LoadWeights | ResetLayout => vec![],
            Save => vec![ctrl(Key::S)],
            Undo => vec![ctrl(Key::Z)],
            Redo => vec![KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z), ctrl(Key::Y)],
            Propagate => vec![key(Key::T)],
            ToggleOverlay(o) => vec![key(match o {
                Overlay::Prediction => Key::I,
                Overlay::Demonstration => Key::D,
                Overlay::Intersection => Key::X,
                Overlay::Boundaries => Key::B,
                Overlay::Laser => Key::Z,
                Overlay::RouteInset => Key::R,
                Overlay::Metrics => Key::M,
                Overlay::Spread => Key::V,
            })],
            ToggleHelp => vec![key(Key::Questionmark), key(Key::F1)],
            TogglePlay => vec![key(Key::Space)],
            StepForward | SteerRight => vec![key(Key::ArrowRight)],
            StepBack | SteerLeft => vec![key(Key::ArrowLeft)],
            FirstFrame => vec![key(Key::Home)],
            LastFrame => vec![key(Key::End)],
            Slower => vec![key(Key::Minus)],
            Faster => vec![key(Key::Plus), key(Key::Equals)],
            RecordedRoute => vec![key(Key::Num0)],
            Branch(b) => vec![key(match b {
                deepgoal_core::route::fake::Branch::Left => Key::Num1,
                deepgoal_core::route::fake::Branch::Straight => Key::Num2,
                deepgoal_core::route::fake::Branch::Right => Key::Num3,
            })],
            FewerCurves => vec![key(Key::Comma)],
            MoreCurves => vec![key(Key::Period)],
            LessDelay => vec![key(Key::OpenBracket)],
            MoreDelay => vec![key(Key::CloseBracket)],
            ToggleDropout => vec![key(Key::U)],
            SetTool(t) => vec![key(match t {
                Tool::Navigate => Key::N,
                Tool::Brush => Key::P,
                Tool::Eraser => Key::E,
                Tool::Polygon => Key::G,
                Tool::Fill => Key::F,
            })],
            ToggleLive => vec![key(Key::L)],
            ToggleAutoSteer => vec![key(Key::A)],
            LiveFaster => vec![key(Key::ArrowUp)],
            LiveSlower => vec![key(Key::ArrowDown)],
        }
    }

    /// The menu it is in.
    pub fn menu(self) -> Menu {
        use UiCommand::*;
        match self {
            OpenFolder | OpenZip | OpenDemo | LoadWeights | Save => Menu::File,
            Undo | Redo | Propagate => Menu::Edit,
            ToggleOverlay(_) | ResetLayout | ToggleHelp => Menu::View,
            TogglePlay | StepForward | StepBack | FirstFrame | LastFrame | Slower | Faster => Menu::Playback,
            RecordedRoute | Branch(_) => Menu::Route,
            FewerCurves | MoreCurves | LessDelay | MoreDelay | ToggleDropout => Menu::Motion,
            SetTool(_) => Menu::Tools,
            ToggleLive | ToggleAutoSteer | LiveFaster | LiveSlower | SteerLeft | SteerRight => Menu::Live,
        }
    }

    /// When its key acts: the live drive's keys only during a live drive, the frame steps only
    /// outside one (the arrows steer there); the rest always.
    pub fn in_live(self) -> Option<bool> {
        use UiCommand::*;
        match self {
            ToggleAutoSteer | LiveFaster | LiveSlower | SteerLeft | SteerRight => Some(true),
            StepForward | StepBack => Some(false),
            _ => None,
        }
    }

    /// Whether it acts while held (steering) rather than once per press.
    pub fn held(self) -> bool {
        matches!(self, UiCommand::SteerLeft | UiCommand::SteerRight)
    }

    /// Whether this build offers it: a browser opens no folders and has no embedded drive.
    pub fn available(self) -> bool {
        !(cfg!(target_arch = "wasm32") && matches!(self, UiCommand::OpenFolder | UiCommand::OpenDemo))
    }

    /// The shortcut as the README and the help write it ("Ctrl+Shift+Z", "←", "Space"); empty
    /// without one. Alternatives after the first are left out.
    pub fn key_text(self) -> String {
        self.shortcuts().first().map_or(String::new(), shortcut_text)
    }
}

/// A shortcut as text, the same on every platform.
pub fn shortcut_text(shortcut: &KeyboardShortcut) -> String {
    let mut text = String::new();
    if shortcut.modifiers.command || shortcut.modifiers.ctrl {
        text.push_str("Ctrl+");
    }
    if shortcut.modifiers.shift {
        text.push_str("Shift+");
    }
    text.push_str(match shortcut.logical_key {
        Key::ArrowLeft => "←",
        Key::ArrowRight => "→",
        Key::ArrowUp => "↑",
        Key::ArrowDown => "↓",
        Key::Minus => "−",
        Key::Plus => "+",
        Key::Comma => ",",
        Key::Period => ".",
        Key::OpenBracket => "[",
        Key::CloseBracket => "]",
        Key::Questionmark => "?",
        Key::Num0 => "0",
        Key::Num1 => "1",
        Key::Num2 => "2",
        Key::Num3 => "3",
        other => other.name(),
    });
    text
}

/// The README's key table: every command with a key, two to a row (`deepgoal keys`).
#[cfg(not(target_arch = "wasm32"))]
pub fn key_table() -> String {
    let rows: Vec<(String, String)> =
        UiCommand::all().into_iter().filter(|c| !c.shortcuts().is_empty()).map(|c| (c.key_text(), c.name())).collect();
    let mut table = String::from("| key | command | key | command |\n|---|---|---|---|\n");
    for pair in rows.chunks(2) {
        let cell =
            |k: usize| pair.get(k).map_or((String::new(), String::new()), |(key, name)| (key.clone(), name.clone()));
        let ((k0, n0), (k1, n1)) = (cell(0), cell(1));
        table.push_str(&format!("| {k0} | {n0} | {k1} | {n1} |\n"));
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_two_commands_that_act_together_share_a_key() {
        let all = UiCommand::all();
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                // The arrows step outside a live drive and steer in one: never both at once.
                let together = a.in_live().zip(b.in_live()).is_none_or(|(x, y)| x == y);
                let shared = a.shortcuts().iter().any(|s| b.shortcuts().contains(s));
                assert!(!(together && shared), "{a:?} and {b:?} share a key");
            }
        }
    }

    #[test]
    fn the_readme_key_table_is_the_command_table() {
        let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
        let (begin, end) = ("<!-- ui-commands:begin -->\n", "<!-- ui-commands:end -->");
        let start = readme.find(begin).expect("the README marks its key table") + begin.len();
        let stop = readme[start..].find(end).expect("the README ends its key table") + start;
        assert_eq!(
            readme[start..stop],
            key_table(),
            "the README's key table differs from the code's; `cargo run -p deepgoal-app -- keys` prints the code's"
        );
    }

    #[test]
    fn every_menu_has_a_command_and_the_table_lists_every_key() {
        for menu in Menu::ALL {
            assert!(UiCommand::all().iter().any(|c| c.menu() == menu), "{menu:?} is empty");
        }
        let table = key_table();
        for c in UiCommand::all().into_iter().filter(|c| !c.shortcuts().is_empty()) {
            assert!(table.contains(&format!("| {} | {} |", c.key_text(), c.name())), "{c:?} missing:\n{table}");
        }
        assert_eq!(shortcut_text(&UiCommand::Redo.shortcuts()[0]), "Ctrl+Shift+Z");
    }
}
