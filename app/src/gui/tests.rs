//! The app driven like a user would, through egui_kittest: keys, clicks and drags on the real
//! views, on the embedded demo drive with the shipped weights (computed inline, so each step
//! sees its result). The rendering test needs a wgpu adapter (`.ci/run` installs Mesa's
//! lavapipe) and fails with a message saying so where there is none.

use deepgoal_core::label::Class;
use egui::{Event, Key, Modifiers, PointerButton, Pos2, Rect, pos2, vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

use super::commands::UiCommand;
use super::engine::RouteChoice;
use super::state::Tool;
use super::{App, Setup};

fn harness(label_dir: &std::path::Path) -> Harness<'static, App> {
    harness_computing(label_dir, super::engine::Compute::Inline)
}

/// The demo in a window, its engine run as `compute` says.
fn harness_computing(label_dir: &std::path::Path, compute: super::engine::Compute) -> Harness<'static, App> {
    let setup = Setup::demo(Some(label_dir.to_path_buf())).expect("the embedded demo");
    Harness::builder()
        .with_size(vec2(1400.0, 860.0))
        .build_eframe(move |cc| App::new(&cc.egui_ctx, None, setup, compute))
}

fn drag(h: &mut Harness<'_, App>, points: &[Pos2]) {
    let (first, rest) = points.split_first().expect("a drag has points");
    h.event(Event::PointerMoved(*first));
    h.step();
    h.event(Event::PointerButton {
        pos: *first,
        button: PointerButton::Primary,
        pressed: true,
        modifiers: Modifiers::NONE,
    });
    h.step();
    for p in rest {
        h.event(Event::PointerMoved(*p));
        h.step();
    }
    let last = *points.last().expect("a drag has points");
    h.event(Event::PointerButton {
        pos: last,
        button: PointerButton::Primary,
        pressed: false,
        modifiers: Modifiers::NONE,
    });
    h.run_steps(2);
}

fn intention_pixels(h: &Harness<'_, App>) -> usize {
    let view = h.state().view.as_ref().expect("a computed frame");
    let p = view.probability.as_ref().expect("the shipped network predicts");
    p.pixels().filter(|q| q.0[0] > 127).count()
}

#[test]
fn the_demo_opens_plays_and_steps_by_keys() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path());
    h.run_steps(3);
    let view = h.state().view.as_ref().expect("the first frame is computed");
    assert_eq!(view.request.frame, 0);
    assert!(view.plan.is_some(), "score map and curves on the first frame: {:?}", view.errors);
    assert!(!h.state().markers().junctions.is_empty(), "the demo drive passes junctions");
    h.key_press(Key::ArrowRight);
    h.run_steps(2);
    assert_eq!(h.state().state.session.frame, 1);
    assert_eq!(h.state().view.as_ref().unwrap().request.frame, 1, "the views show the new frame");
    h.key_press(Key::End);
    h.run_steps(2);
    assert_eq!(h.state().state.session.frame, h.state().state.session.drive.len() - 1);
    h.key_press(Key::Home);
    h.key_press(Key::Space);
    h.run_steps(2);
    assert!(h.state().state.session.playing);
    // Playing advances frames with time (the harness steps 1/60 s at a time).
    h.run_steps(40);
    assert!(h.state().state.session.frame > 0, "playback moved on");
    h.get_by_label("pause").click();
    h.run_steps(2);
    assert!(!h.state().state.session.playing);
    // Overlay and resolution keys.
    h.key_press(Key::Period);
    h.key_press(Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().state.settings.resolution_n, 9);
    assert!(h.state().state.settings.overlays.contains(&super::state::Overlay::Laser));
    assert_eq!(h.state().view.as_ref().unwrap().plan.as_ref().unwrap().candidates.len(), 9);
}

#[test]
fn junction_presets_change_the_intention() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path());
    h.run_steps(2);
    // A junction frame where both a left and a right branch exist.
    let frames = h.state().markers().junctions.clone();
    let mut found = None;
    for f in frames.into_iter().step_by(3) {
        h.state_mut().state.session.frame = f;
        h.run_steps(2);
        let view = h.state().view.as_ref().unwrap();
        let on_road = view.junction.iter().filter(|b| b.on_road).count();
        if on_road >= 2 {
            found = Some(f);
            break;
        }
    }
    let frame = found.expect("a junction with two branches on the road");
    let branches: Vec<_> =
        h.state().view.as_ref().unwrap().junction.iter().filter(|b| b.on_road).map(|b| b.branch).collect();
    let mut masks = Vec::new();
    for b in &branches {
        let label = format!(
            "{} ({})",
            b.name(),
            match b.name() {
                "left" => 1,
                "straight" => 2,
                _ => 3,
            }
        );
        h.get_by_label(&label).click();
        h.run_steps(3);
        let view = h.state().view.as_ref().unwrap();
        assert_eq!(view.request.frame, frame);
        assert!(
            matches!(&view.request.route, RouteChoice::Fake { name, .. } if name == b.name()),
            "{:?}",
            view.request.route
        );
        masks.push(view.probability.as_ref().unwrap().clone());
    }
    let differing = masks[0].pixels().zip(masks[1].pixels()).filter(|(a, b)| (a.0[0] > 127) != (b.0[0] > 127)).count();
    assert!(
        differing > 200,
        "{branches:?} at frame {frame}: the intention changes with the route ({differing} pixels)"
    );
    // Undo goes back through the presets to the recorded route.
    for _ in &branches {
        h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
        h.run_steps(1);
    }
    h.run_steps(2);
    assert_eq!(h.state().state.session.route, RouteChoice::Recorded);
}

#[test]
fn a_route_drawn_on_the_map_is_what_the_network_sees() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path());
    h.run_steps(3);
    let before = intention_pixels(&h);
    h.get_by_label("draw route").click();
    h.run_steps(2);
    let map: Rect = h.state().views.map.rect.expect("the map view is drawn");
    // From the vehicle (the map follows it: the centre) sharply to the right of the screen.
    let c = map.center();
    let points: Vec<Pos2> = (0..=12)
        .map(|k| c + vec2(6.0 * k as f32, 0.0))
        .chain((1..=12).map(|k| c + vec2(72.0, 6.0 * k as f32)))
        .collect();
    drag(&mut h, &points);
    let view = h.state().view.as_ref().unwrap();
    let RouteChoice::Fake { name, points_m } = &view.request.route else { panic!("{:?}", view.request.route) };
    assert_eq!(name, "drawn");
    assert!(points_m.len() > 20, "resampled every metre: {}", points_m.len());
    assert_ne!(intention_pixels(&h), before, "a different route gives a different intention");
}

#[test]
fn a_painted_stroke_undoes_redoes_saves_and_is_there_after_reopening() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path());
    h.run_steps(3);
    h.key_press(Key::ArrowRight);
    h.key_press(UiCommand::SetTool(Tool::Brush).shortcuts()[0].logical_key);
    h.run_steps(2);
    assert_eq!(h.state().state.settings.tool, Tool::Brush);
    let frame = h.state().state.session.frame;
    let image: Rect = h.state().views.camera.image_rect.expect("the camera view is drawn");
    // A stroke across the upper part of the image (sky and buildings: no intention there).
    let points: Vec<Pos2> = (0..10)
        .map(|k| pos2(image.min.x + image.width() * (0.2 + 0.06 * k as f32), image.min.y + image.height() * 0.2))
        .collect();
    drag(&mut h, &points);
    let painted = h.state().state.session.edited(frame).expect("the stroke edited the label").clone();
    let generated = super::engine::stored_label(&h.state().state.session.drive, frame).unwrap().0;
    assert!(painted.count(Class::Intention) > generated.count(Class::Intention) + 100);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run_steps(2);
    assert!(h.state().state.session.edited(frame).is_none(), "undone");
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().state.session.edited(frame), Some(&painted), "redone");
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run_steps(2);
    assert!(h.state().state.session.dirty_frames().is_empty(), "{}", h.state().state.status);
    // The pipeline's cached label of the frame is not served stale after the save.
    let view = h.state().view.as_ref().unwrap();
    assert_eq!(view.request.frame, frame);
    assert!(view.label_corrected, "the saved label reaches the pipeline at once");
    assert_eq!(view.label.as_deref(), Some(&painted));
    drop(h);

    // Reopen: the demo drive reads its corrected labels from the same folder.
    let mut h = harness(dir.path());
    h.state_mut().state.session.frame = frame;
    h.run_steps(3);
    let view = h.state().view.as_ref().unwrap();
    assert!(view.label_corrected, "frame {frame} opens with its corrected label");
    assert_eq!(view.label.as_deref(), Some(&painted));
    assert!(h.state().state.session.corrected_frames().contains(&frame), "the timeline marks it");
}

#[test]
fn the_window_renders_the_camera_with_its_overlay() {
    let dir = tempfile::tempdir().unwrap();
    let setup = Setup::demo(Some(dir.path().to_path_buf())).unwrap();
    let mut h = Harness::builder()
        .with_size(vec2(1400.0, 860.0))
        .wgpu()
        .build_eframe(move |cc| App::new(&cc.egui_ctx, None, setup, super::engine::Compute::Inline));
    h.state_mut().state.session.frame = 90;
    h.run_steps(4);
    let rendered = match h.render() {
        Ok(image) => image,
        Err(e) => panic!("no wgpu adapter to render with ({e}): install Mesa's lavapipe (mesa-vulkan-drivers)"),
    };
    let out = std::env::temp_dir().join("deepgoal-gui-render.png");
    rendered.save(&out).unwrap();
    let image = h.state().views.camera.image_rect.unwrap();
    let view = h.state().view.as_ref().unwrap();
    let p = view.probability.as_ref().unwrap();
    let label = view.label.as_ref().unwrap();
    let scale = image.width() / p.width() as f32;
    let ppp = rendered.width() as f32 / 1400.0;
    // A pixel the prediction and the demonstration share is blue-tinted on screen, one neither
    // has (the sky) is not.
    let mut checked = 0;
    for (u, v) in [(p.width() / 2, p.height() - 20), (p.width() / 2, p.height() - 40)] {
        let both = p.get_pixel(u, v).0[0] > 127 && label.class_at(u, v) == Some(Class::Intention);
        if !both {
            continue;
        }
        let s = image.min + vec2((u as f32 + 0.5) * scale, (v as f32 + 0.5) * scale);
        let px = rendered.get_pixel((s.x * ppp) as u32, (s.y * ppp) as u32).0;
        assert!(px[2] > px[0] && px[2] > px[1], "intersection pixel ({u}, {v}) drawn {px:?}: {}", out.display());
        checked += 1;
    }
    assert!(checked > 0, "frame 90 has a shared region at the bottom centre");
    // The top centre (sky or facades, outside both regions and the insets) shows the camera.
    let (u, v) = (p.width() / 2, 8);
    assert!(p.get_pixel(u, v).0[0] <= 127 && label.class_at(u, v) != Some(Class::Intention));
    let s = image.min + vec2((u as f32 + 0.5) * scale, (v as f32 + 0.5) * scale);
    let px = rendered.get_pixel((s.x * ppp) as u32, (s.y * ppp) as u32).0;
    let camera = view.camera.get_pixel(u, v).0;
    for k in 0..3 {
        assert!(px[k].abs_diff(camera[k]) < 40, "untinted pixel drawn {px:?}, camera {camera:?}");
    }
}

#[test]
fn a_bad_folder_or_weights_file_gives_a_message_and_keeps_the_drive() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness(dir.path());
    h.run_steps(2);
    let empty = tempfile::tempdir().unwrap();
    h.state_mut().open_folder(empty.path().to_path_buf());
    for _ in 0..200 {
        h.run_steps(1);
        if h.state().opening.is_none() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let status = h.state().state.status.clone();
    assert!(status.starts_with("cannot open") && status.contains(&empty.path().display().to_string()), "{status}");
    assert_eq!(h.state().state.session.drive.source_name(), "embedded demo drive");
    let bad = empty.path().join("bad weights.safetensors");
    std::fs::write(&bad, b"not a safetensors file").unwrap();
    h.state_mut().load_weights(&bad);
    let status = h.state().state.status.clone();
    assert!(status.starts_with("cannot load") && status.contains("bad weights.safetensors"), "{status}");
    h.run_steps(2);
    assert!(h.state().view.as_ref().unwrap().probability.is_some(), "the shipped network still runs");
}

#[test]
fn the_sliced_engine_spreads_a_frame_over_polls_and_computes_what_inline_does() {
    // The web build's path (no threads) without its pump, one piece of work per poll.
    use super::engine::{Job, Pipeline, Request, Worker, shipped_models};
    use std::sync::Arc;
    let drive = Arc::new(crate::demo::demo_drive().unwrap());
    let map = Some(Arc::new(crate::demo::demo_map().unwrap()));
    let request = Request::recorded;
    let mut inline = Worker::inline(Pipeline::new(drive.clone(), map.clone(), shipped_models()));
    let mut sliced = Worker::sliced_for(Pipeline::new(drive.clone(), map.clone(), shipped_models()), 0.0);
    let mut budgeted = Worker::sliced_for(Pipeline::new(drive, map, shipped_models()), 1e9);
    let polls_for = |worker: &mut Worker, frame| {
        worker.send(Job::Frame(request(frame)));
        let mut polls = 1;
        loop {
            assert!(worker.busy());
            if let Some(view) = worker.receive() {
                assert!(!worker.busy());
                return (polls, view);
            }
            polls += 1;
            assert!(polls < 50, "no result after {polls} polls");
        }
    };
    let (polls, b) = polls_for(&mut sliced, 40);
    // An lstm window of 4 frames and the e2e net's window, each frame encoded in its own slice.
    assert!(polls >= 5, "the first frame came after {polls} polls: not sliced");
    // With time to spare, one poll does every piece.
    let (polls, whole) = polls_for(&mut budgeted, 40);
    assert_eq!(polls, 1, "pieces within the budget wait for the next poll");
    assert_eq!(whole.probability, b.probability);
    inline.send(Job::Frame(request(40)));
    let a = inline.receive().expect("inline computes at once");
    assert_eq!(b.request.frame, 40);
    assert!(b.probability.is_some() && b.plan.is_some(), "{:?}", b.errors);
    assert_eq!(a.probability, b.probability, "same intention either way");
    assert_eq!(a.e2e_curvature_per_m, b.e2e_curvature_per_m);
    // The next frame needs one new encoding of each net.
    let (polls, next) = polls_for(&mut sliced, 41);
    assert_eq!(next.request.frame, 41);
    assert!((2..=3).contains(&polls), "{polls} polls for one more frame");

    // With the junction probe: the frame first, then the probe a branch per poll.
    let probed = |frame| Request { probe: true, ..request(frame) };
    inline.send(Job::Frame(probed(42)));
    let a = inline.receive().unwrap();
    assert!(a.probe.len() >= 2, "a junction with branches ahead of frame 42");
    sliced.send(Job::Frame(probed(42)));
    let mut views = Vec::new();
    for _ in 0..20 {
        if let Some(v) = sliced.receive() {
            views.push(v);
        }
        if !sliced.busy() {
            break;
        }
    }
    assert_eq!(views.len(), 2, "the frame, then the frame with its probe");
    assert!(views[0].probe.is_empty() && views[0].probability == a.probability);
    let masks = |v: &super::engine::FrameView| v.probe.iter().map(|p| (p.branch, p.mask.clone())).collect::<Vec<_>>();
    assert_eq!(masks(&views[1]), masks(&a), "the sliced probe predicts what the inline one does");
}

#[test]
fn a_pumped_sliced_worker_works_between_polls_and_gives_a_playing_frame_once_with_its_probe() {
    // The browser's pump: work arrives, the pump is told; polls only take its results.
    use super::engine::{Job, Pipeline, Request, Worker, shipped_models};
    use std::cell::Cell;
    use std::rc::Rc;
    use std::sync::Arc;
    let drive = Arc::new(crate::demo::demo_drive().unwrap());
    let map = Some(Arc::new(crate::demo::demo_map().unwrap()));
    let mut inline = Worker::inline(Pipeline::new(drive.clone(), map.clone(), shipped_models()));
    let mut worker = Worker::sliced_for(Pipeline::new(drive, map, shipped_models()), 0.0);
    let state = worker.sliced_state().expect("a sliced worker shares its state");
    let told = Rc::new(Cell::new(0));
    let counter = told.clone();
    state.borrow_mut().install_pump(move || counter.set(counter.get() + 1));
    assert_eq!(told.get(), 0, "no work yet");
    let probed = Request { probe: true, ..Request::recorded(42) };
    inline.send(Job::Frame(probed.clone()));
    let a = inline.receive().unwrap();
    assert!(a.probe.len() >= 2, "a junction with branches ahead of frame 42");

    // Playing: the frame comes out once, with its probe.
    worker.set_probe_after(false);
    worker.send(Job::Frame(probed.clone()));
    assert_eq!(told.get(), 1, "the pump is told of the work");
    assert!(worker.pumping() && !worker.busy(), "the pump works, the UI need not poll");
    for _ in 0..5 {
        assert!(worker.receive().is_none(), "a poll does no work with a pump");
    }
    let mut pumps = 0;
    while !state.borrow_mut().pump() {
        pumps += 1;
        assert!(pumps < 100, "no result after {pumps} pumps");
    }
    assert!(pumps >= 5, "one piece a pump with no budget ({pumps} pumps)");
    assert!(!state.borrow().busy(), "done with the frame and its probe");
    let view = worker.receive().expect("the pump's result");
    assert!(worker.receive().is_none(), "given out once");
    assert_eq!(view.request, probed);
    assert_eq!(view.probability, a.probability);
    let masks = |v: &super::engine::FrameView| v.probe.iter().map(|p| (p.branch, p.mask.clone())).collect::<Vec<_>>();
    assert_eq!(masks(&view), masks(&a), "the probe came with the frame");

    // Meanwhile the pump does the next frame's pieces.
    assert!(state.borrow().has_work(), "the next frame's pieces are done ahead");
    let mut ahead = 0;
    while state.borrow().has_work() {
        assert!(!state.borrow_mut().pump(), "no result for a frame nobody asked for");
        ahead += 1;
        assert!(ahead < 50, "pieces ahead for ever");
    }
    assert!(ahead >= 2, "the next frame's decode, route image and encoder passes ({ahead} pumps)");

    // Paused: the next frame shows before its probe, its pieces done already.
    worker.set_probe_after(true);
    worker.send(Job::Frame(Request { probe: true, ..Request::recorded(43) }));
    assert_eq!(told.get(), 2);
    assert!(state.borrow_mut().pump(), "one pump finishes a frame whose pieces were done ahead");
    let early = worker.receive().unwrap();
    assert!(early.probe.is_empty() && state.borrow().busy(), "the frame first, its probe to come");
    while !state.borrow_mut().pump() {}
    assert!(!worker.receive().unwrap().probe.is_empty());
}

#[test]
fn playback_waits_for_each_frame_it_asked_for_instead_of_skipping() {
    // The desktop's worker thread, playing at 4x with the harness's steps of 1/4 s: a step is a
    // second of the drive (3.3 frames), far more than the worker computes between steps.
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness_computing(dir.path(), super::engine::Compute::Thread);
    let ctx = h.ctx.clone();
    h.state_mut().start(&ctx, &super::Start { frame: Some(40), speed: Some(4.0), ..Default::default() });
    h.key_press(Key::Space);
    let mut shown: Vec<usize> = Vec::new();
    let started = std::time::Instant::now();
    while shown.len() < 5 && started.elapsed() < std::time::Duration::from_secs(120) {
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let app = h.state();
        assert!(app.state.session.playing);
        // (The app's first request, frame 0, may come back first.)
        if let Some(v) = &app.view
            && v.request.frame >= 40
            && shown.last() != Some(&v.request.frame)
        {
            shown.push(v.request.frame);
        }
        let last = shown.last().copied().unwrap_or(40);
        assert!(
            app.state.session.frame <= last + 1,
            "playback at {} ran ahead of frame {last}",
            app.state.session.frame
        );
    }
    assert!(shown.len() >= 5, "playback moved on: {shown:?}");
    assert!(shown.windows(2).all(|w| w[1] == w[0] + 1), "every frame shown, none skipped: {shown:?}");
}

#[test]
fn a_start_speed_sets_playback_speed_within_its_range() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness_computing(dir.path(), super::engine::Compute::Sliced);
    let ctx = h.ctx.clone();
    assert_eq!(h.state().state.settings.speed, 1.0);
    h.state_mut().start(&ctx, &super::Start { speed: Some(4.0), ..Default::default() });
    assert_eq!(h.state().state.settings.speed, 4.0);
    assert!(h.state().state.session.playing, "no frame given: it plays");
    h.state_mut().start(&ctx, &super::Start { speed: Some(100.0), frame: Some(3), ..Default::default() });
    assert_eq!(h.state().state.settings.speed, 4.0, "clamped to 4x");
    h.state_mut().start(&ctx, &super::Start { speed: Some(f32::NAN), frame: Some(3), ..Default::default() });
    assert_eq!(h.state().state.settings.speed, 1.0, "not a number: 1x");
}

#[test]
fn the_app_on_the_sliced_engine_shows_frames_and_reports_its_rate() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = harness_computing(dir.path(), super::engine::Compute::Sliced);
    let ctx = h.ctx.clone();
    h.state_mut().start(&ctx, &super::Start { frame: Some(40), ..Default::default() });
    h.run_steps(12);
    assert_eq!(h.state().view.as_ref().expect("computed in slices").request.frame, 40);
    assert!(h.state().camera_rect().is_some_and(|r| r.width() > 100.0));
    h.key_press(Key::ArrowRight);
    h.run_steps(6);
    assert_eq!(h.state().view.as_ref().unwrap().request.frame, 41);
    assert!(h.state().results >= 2 && h.state().rate_hz() > 0.0);
    // The profiler saw the results: where their time went.
    let profile = &h.state().profile;
    assert!(profile.median_ms(None).is_some_and(|ms| ms > 0.0));
    assert!(profile.median_ms(Some(super::engine::Stage::Networks)).is_some());
}

#[test]
fn the_web_demos_f16_weights_predict_what_the_f32_ones_do() {
    // The web build downloads the shipped weights rounded to f16 (scripts/build-web.sh).
    use super::engine::{Job, Models, Pipeline, Request, Worker, shipped_models, threshold};
    use deepgoal_core::net::{StoredDtype, Weights};
    use std::sync::Arc;
    let drive = Arc::new(crate::demo::demo_drive().unwrap());
    let map = Some(Arc::new(crate::demo::demo_map().unwrap()));
    let halved = |kind: &str| {
        let w = crate::demo::shipped_weights(kind).unwrap().unwrap();
        Weights::from_bytes(&w.to_bytes_as(StoredDtype::F16).unwrap(), "f16").unwrap()
    };
    let mut f16 = Models { generator: None, e2e: None };
    f16.load(&halved("lstm")).unwrap();
    f16.load(&halved("e2e")).unwrap();
    let mut full = Worker::inline(Pipeline::new(drive.clone(), map.clone(), shipped_models()));
    let mut half = Worker::inline(Pipeline::new(drive, map, f16));
    let mut differing = 0;
    let mut total = 0;
    for frame in [10, 40, 70, 95] {
        let request = Request::recorded(frame);
        full.send(Job::Frame(request.clone()));
        half.send(Job::Frame(request));
        let (va, vb) = (full.receive().unwrap(), half.receive().unwrap());
        let (a, b) = (threshold(va.probability.as_ref().unwrap()), threshold(vb.probability.as_ref().unwrap()));
        differing += a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
        total += a.pixels().len();
        let index = |v: &super::engine::FrameView| v.plan.as_ref().map(|p| p.command.index);
        assert_eq!(index(&va), index(&vb), "frame {frame}: the same curve is chosen");
    }
    let share = differing as f64 / total as f64;
    eprintln!("f16 vs f32 mask pixels differing: {:.4} %", 100.0 * share);
    assert!(share < 0.005, "{:.3} % of mask pixels differ", 100.0 * share);
}

#[test]
fn dropout_sampling_shows_the_samples_mean_and_where_they_disagree() {
    use super::engine::{Pipeline, Request, shipped_models};
    use std::sync::Arc;
    let drive = Arc::new(crate::demo::demo_drive().unwrap());
    let mut engine = Pipeline::new(drive, Some(Arc::new(crate::demo::demo_map().unwrap())), shipped_models());
    let request = |dropout_samples| Request { dropout_samples, ..Request::recorded(60) };
    let plain = engine.compute(&request(None));
    assert!(plain.spread.is_none(), "no spread without dropout");
    let sampled = engine.compute(&request(Some(4)));
    let spread = sampled.spread.as_ref().expect("a spread with dropout samples");
    assert!(spread.pixels().any(|p| p.0[0] > 16), "four dropout samples disagree somewhere");
    assert_ne!(sampled.probability, plain.probability, "the mean of samples is not the dropout-free pass");
    let again = engine.compute(&request(Some(4)));
    assert_eq!(again.probability, sampled.probability, "a frame's samples are seeded: the same each time");
    // A single sample has no spread to show.
    let one = engine.compute(&request(Some(1)));
    assert!(one.spread.as_ref().is_some_and(|s| s.pixels().all(|p| p.0[0] == 0)));
}

#[test]
fn the_pipeline_serves_no_stale_intention_after_the_route_changes_or_a_step_back() {
    use super::engine::{Pipeline, Request, RouteChoice, shipped_models};
    use deepgoal_core::route::local::RouteOffset;
    use std::sync::Arc;
    let drive = Arc::new(crate::demo::demo_drive().unwrap());
    let map = Some(Arc::new(crate::demo::demo_map().unwrap()));
    let fresh = |request: &Request| Pipeline::new(drive.clone(), map.clone(), shipped_models()).compute(request);
    let mut pipeline = Pipeline::new(drive.clone(), map.clone(), shipped_models());
    let recorded = Request::recorded(60);
    let shifted = Request {
        route: RouteChoice::Offset(RouteOffset { dx_m: 0.0, dy_m: 2.5, dyaw_rad: 0.2 }),
        ..Request::recorded(60)
    };
    let a = pipeline.compute(&recorded);
    let b = pipeline.compute(&shifted);
    assert!(a.errors.is_empty() && b.errors.is_empty(), "{:?} {:?}", a.errors, b.errors);
    assert_ne!(a.route_image, b.route_image, "the offset route draws another image");
    // The views redraw what they key by a result's id: two results of one frame share the
    // camera image but not their id.
    assert!(Arc::ptr_eq(&a.camera, &b.camera));
    assert_ne!(super::camera_view::view_id(&a), super::camera_view::view_id(&b));
    assert_ne!(a.probability, b.probability, "and the network sees it");
    let b_fresh = fresh(&shifted);
    assert_eq!(b.route_image, b_fresh.route_image);
    assert_eq!(b.probability, b_fresh.probability, "no encoding of the recorded route leaks into the offset one");
    assert_eq!(b.e2e_curvature_per_m, b_fresh.e2e_curvature_per_m, "nor into the e2e window");
    let again = pipeline.compute(&recorded);
    assert_eq!(again.probability, a.probability, "back on the recorded route");
    assert_eq!(again.e2e_curvature_per_m, a.e2e_curvature_per_m);
    // A step back and a jump ahead: what a fresh pipeline computes there.
    for frame in [59, 75] {
        let view = pipeline.compute(&Request::recorded(frame));
        let other = fresh(&Request::recorded(frame));
        assert_eq!(view.probability, other.probability, "frame {frame}");
        assert_eq!(view.e2e_curvature_per_m, other.e2e_curvature_per_m, "frame {frame}");
    }
    // The probe's branches: the same through a warm pipeline as through a fresh one.
    let probed = |frame| Request { probe: true, ..Request::recorded(frame) };
    for frame in [40, 41, 42] {
        let view = pipeline.compute(&probed(frame));
        let other = fresh(&probed(frame));
        let masks =
            |v: &super::engine::FrameView| v.probe.iter().map(|p| (p.branch, p.mask.clone())).collect::<Vec<_>>();
        assert!(!view.probe.is_empty(), "a junction ahead of frame {frame}");
        assert_eq!(masks(&view), masks(&other), "frame {frame}");
    }
    // Just after a junction comes into view: the frames before it, which saw no branch, are
    // shown one that stays put as the window moves on, so the warm streams stay right.
    let appears = (1..drive.len())
        .find(|&t| t > 45 && pipeline.junction(t - 1).is_empty() && !pipeline.junction(t).is_empty())
        .expect("a junction coming into view");
    for frame in appears..appears + 3 {
        let view = pipeline.compute(&probed(frame));
        let other = fresh(&probed(frame));
        let masks =
            |v: &super::engine::FrameView| v.probe.iter().map(|p| (p.branch, p.mask.clone())).collect::<Vec<_>>();
        assert!(!view.probe.is_empty(), "a junction ahead of frame {frame}");
        assert_eq!(masks(&view), masks(&other), "frame {frame}, {appears} the first with the junction");
    }
}

#[test]
fn a_frame_that_does_not_decode_shows_its_error_and_the_others_still_play() {
    use super::engine::{Pipeline, Request, shipped_models};
    use std::sync::Arc;
    let bad = 50;
    let drive = crate::demo::demo_drive_edited(|files| {
        files.insert(format!("frames/{bad:06}.jpg"), b"not a jpeg".to_vec());
    })
    .unwrap();
    let map = Some(Arc::new(crate::demo::demo_map().unwrap()));
    let mut pipeline = Pipeline::new(Arc::new(drive), map, shipped_models());
    for frame in 46..56 {
        let view = pipeline.compute(&Request { probe: true, ..Request::recorded(frame) });
        if frame == bad {
            assert!(
                view.errors.iter().any(|e| e.contains(&format!("{bad:06}.jpg")) || e.contains("frame")),
                "{:?}",
                view.errors
            );
        } else {
            assert!(view.errors.is_empty(), "frame {frame}: {:?}", view.errors);
            assert!(view.probability.is_some() && view.plan.is_some(), "frame {frame} still predicts");
        }
    }
}
