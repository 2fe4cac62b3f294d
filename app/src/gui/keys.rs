//! The keyboard: every key of the [`UiCommand`] table pressed this frame becomes its command;
//! during a live drive the held arrows steer by hand.

use egui::{Key, KeyboardShortcut};

use super::App;
use super::commands::UiCommand;

/// Hand-steering curvature while a steering arrow is held, 1/m.
const HAND_STEER_PER_M: f64 = 0.1;

impl App {
    /// The commands the keys pressed this frame give (none while a text field has the keyboard).
    pub(super) fn keys(&self, ctx: &egui::Context) -> Vec<UiCommand> {
        if ctx.egui_wants_keyboard_input() {
            return Vec::new();
        }
        let live = self.live.is_some();
        // Shortcuts with more modifiers first: Ctrl+Shift+Z is redo, not undo.
        let mut shortcuts: Vec<(KeyboardShortcut, UiCommand)> = UiCommand::all()
            .into_iter()
            .filter(|c| !c.held() && c.in_live().is_none_or(|l| l == live))
            .flat_map(|c| c.shortcuts().into_iter().map(move |s| (s, c)))
            .collect();
        shortcuts.sort_by_key(|(s, _)| std::cmp::Reverse(u8::from(s.modifiers.command) + u8::from(s.modifiers.shift)));
        ctx.input_mut(|i| {
            let mut out = Vec::new();
            for (shortcut, command) in shortcuts {
                let pressed = if shortcut.modifiers.is_none() {
                    // A plain key does not act under Ctrl (Ctrl+Z is undo, not the laser).
                    !i.modifiers.command && i.key_pressed(shortcut.logical_key)
                } else {
                    i.consume_shortcut(&shortcut)
                };
                if pressed && !out.contains(&command) {
                    out.push(command);
                }
            }
            if live {
                // The views do not get the steering arrows.
                for command in [UiCommand::SteerLeft, UiCommand::SteerRight] {
                    for s in command.shortcuts() {
                        i.consume_key(s.modifiers, s.logical_key);
                    }
                }
            }
            out
        })
    }

    /// During a live drive, the hand-steering curvature the held arrows ask for when it is not
    /// the one steered now (0 when neither is held).
    pub(super) fn held_steering(&self, ctx: &egui::Context) -> Option<f64> {
        let live = self.live.as_ref()?;
        if ctx.egui_wants_keyboard_input() {
            // The arrows move a text cursor, not the car.
            return None;
        }
        let held = |command: UiCommand| {
            let keys: Vec<Key> = command.shortcuts().iter().map(|s| s.logical_key).collect();
            ctx.input(|i| keys.iter().any(|&k| i.key_down(k)))
        };
        let wanted = if held(UiCommand::SteerLeft) {
            HAND_STEER_PER_M
        } else if held(UiCommand::SteerRight) {
            -HAND_STEER_PER_M
        } else {
            0.0
        };
        (live.control.curvature_per_m != wanted).then_some(wanted)
    }
}
