//! The menu bar and the help overlay, both read from the [`UiCommand`] table: a menu per
//! [`Menu`], each command with its shortcut; the status on the right.

use super::App;
use super::commands::{Menu, UiCommand};
use super::state::Action;

impl App {
    /// Whether `command` can act now (undo with something to undo, the live drive's keys
    /// during one, a junction preset with that branch ahead).
    fn enabled(&self, command: UiCommand) -> bool {
        let (undo, redo) = self.state.session.can_undo();
        match command {
            UiCommand::Undo => undo,
            UiCommand::Redo => redo,
            UiCommand::Branch(b) => self.view.as_ref().is_some_and(|v| v.junction.iter().any(|r| r.branch == b)),
            c => c.in_live().is_none_or(|live| live == self.live.is_some()),
        }
    }

    /// The menu bar: the commands of each menu, the settings that are sliders, the status.
    pub(super) fn menu_bar_ui(&mut self, ui: &mut egui::Ui, commands: &mut Vec<UiCommand>, actions: &mut Vec<Action>) {
        egui::MenuBar::new().ui(ui, |ui| {
            for menu in Menu::ALL {
                ui.menu_button(menu.title(), |ui| {
                    for command in
                        UiCommand::all().into_iter().filter(|c| c.menu() == menu && c.available() && !c.held())
                    {
                        let button = egui::Button::new(command.name()).shortcut_text(command.key_text());
                        if ui.add_enabled(self.enabled(command), button).clicked() {
                            commands.push(command);
                        }
                    }
                    self.menu_extras_ui(ui, menu, actions);
                });
            }
            ui.separator();
            self.status_ui(ui);
        });
    }

    /// What a menu holds besides commands: recent drives, the propagation reach, the samples.
    fn menu_extras_ui(&mut self, ui: &mut egui::Ui, menu: Menu, actions: &mut Vec<Action>) {
        match menu {
            #[cfg(not(target_arch = "wasm32"))]
            Menu::File => {
                ui.menu_button("recent drives", |ui| {
                    for path in self.state.settings.recent_drives.clone() {
                        if ui.button(path.display().to_string()).clicked() {
                            self.open_folder(path);
                        }
                    }
                });
            }
            Menu::Edit => {
                let mut frames = self.state.settings.propagate_frames;
                if ui.add(egui::Slider::new(&mut frames, 1..=30).text("frames to propagate to")).changed() {
                    actions.push(Action::SetPropagateFrames(frames));
                }
            }
            Menu::Motion => {
                let mut samples = self.state.settings.dropout_samples;
                let slider = egui::Slider::new(&mut samples, 1..=16).text("dropout samples per frame");
                if ui.add_enabled(self.state.settings.dropout, slider).changed() {
                    actions.push(Action::SetDropoutSamples(samples));
                }
            }
            _ => {}
        }
    }

    /// The network, its time per frame, a drive being opened, unsaved labels.
    fn status_ui(&self, ui: &mut egui::Ui) {
        if let Some(view) = &self.view {
            ui.label(view.model.map_or("no network".to_string(), |k| format!("network: {k}")));
            ui.label(format!("inference {:.0} ms · {:.1} Hz", view.latency_ms, self.rate_hz()));
            if let Some(e) = view.errors.first() {
                ui.colored_label(egui::Color32::RED, e);
            }
        }
        if let Some((path, _)) = &self.opening {
            ui.spinner();
            ui.label(format!("opening {}…", path.display()));
        }
        let dirty = self.state.session.dirty_frames().len();
        if dirty > 0 {
            ui.colored_label(
                egui::Color32::YELLOW,
                format!("{dirty} unsaved label{}", if dirty == 1 { "" } else { "s" }),
            );
        }
    }

    /// The key table over the views while help is open (`?`, F1): every command with a key, by
    /// menu.
    pub(super) fn help_ui(&self, ctx: &egui::Context, actions: &mut Vec<Action>) {
        if !self.state.session.help_open {
            return;
        }
        let mut open = true;
        egui::Window::new("Keys").open(&mut open).collapsible(false).resizable(false).show(ctx, |ui| {
            egui::Grid::new("keys").striped(true).num_columns(2).show(ui, |ui| {
                for menu in Menu::ALL {
                    let keyed: Vec<UiCommand> = UiCommand::all()
                        .into_iter()
                        .filter(|c| c.menu() == menu && c.available() && !c.shortcuts().is_empty())
                        .collect();
                    if keyed.is_empty() {
                        continue;
                    }
                    ui.strong(menu.title());
                    ui.end_row();
                    for command in keyed {
                        ui.monospace(command.key_text());
                        ui.label(command.name());
                        ui.end_row();
                    }
                }
            });
        });
        if !open {
            actions.push(Action::ToggleHelp);
        }
    }
}
