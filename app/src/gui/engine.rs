//! How the GUI runs the per-frame pipeline (`deepgoal_core::pipeline`) away from the UI thread:
//! [`Worker`] runs it on a thread natively (latest request wins, stale ones are dropped), inline
//! in tests, and in slices where there are no threads (wasm): [`Pipeline::slice`] does one piece
//! of a frame's work at a time, and `compute` runs once the window is warm; the junction probe
//! follows a branch at a time. In the browser a pump (`web.rs`) runs the pieces between UI
//! frames, [`SLICE_BUDGET_MS`] at a time, and wakes the UI when a result is ready; without a pump
//! each poll does pieces for that long.

use deepgoal_core::label::LabelMap;
#[cfg(not(target_arch = "wasm32"))]
use deepgoal_core::net::{E2eNet, Generator};
pub use deepgoal_core::pipeline::{
    BranchRoute, FrameView, Models, Pipeline, Request, RouteChoice, Stage, stored_label, threshold,
};
use std::cell::RefCell;
use std::rc::Rc;

use web_time::Instant;

/// The shipped models embedded in the binary: cgan_lstm (else cgan_basic) and e2e. (The web
/// build embeds none: it fetches them.)
#[cfg(not(target_arch = "wasm32"))]
pub fn shipped_models() -> Models {
    let generator = ["lstm", "basic"]
        .into_iter()
        .find_map(crate::demo::shipped_weights)
        .and_then(Result::ok)
        .and_then(|w| Generator::from_weights(&w).ok());
    let e2e = crate::demo::shipped_weights("e2e").and_then(Result::ok).and_then(|w| E2eNet::from_weights(&w).ok());
    Models { generator, e2e }
}

/// How the app runs its engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compute {
    /// On a worker thread (the desktop).
    Thread,
    /// On the UI thread, at once (tests).
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    Inline,
    /// On the UI thread, in slices between UI frames (the browser: no threads).
    #[cfg_attr(not(any(test, target_arch = "wasm32")), allow(dead_code))]
    Sliced,
}

/// How long a sliced worker goes on with pieces of work at a time, milliseconds: a task of the
/// browser's pump, or a poll without one. Long enough that the pieces' own overhead (a task, a
/// poll) is small, short enough that a UI frame or an input waits for little.
pub const SLICE_BUDGET_MS: f64 = 40.0;

/// [`SLICE_BUDGET_MS`] until the first result: only a spinner is drawn meanwhile.
pub const FIRST_SLICE_BUDGET_MS: f64 = 400.0;

/// Runs the engine: on a thread natively, inline in tests, in slices where there are no threads.
pub enum Worker {
    /// A thread; the newest request wins.
    Thread {
        /// Requests to the thread.
        to: std::sync::mpsc::Sender<Job>,
        /// Results from it.
        from: std::sync::mpsc::Receiver<FrameView>,
    },
    /// Computed when asked, on the caller's thread.
    Inline {
        /// The engine.
        engine: Box<Pipeline>,
        /// The result of the last request.
        ready: Option<Box<FrameView>>,
    },
    /// Computed in slices on the caller's thread: at each [`Worker::receive`] call, or between
    /// UI frames by a pump (the browser's, in `web.rs`) that shares the state.
    Sliced(Rc<RefCell<Sliced>>),
}

/// A sliced worker's state: the engine, the request it works on, and what is done of it.
pub struct Sliced {
    /// The engine.
    engine: Box<Pipeline>,
    /// The newest request not computed yet.
    pending: Option<Request>,
    /// A frame shown without its junction probe yet, with the probe's next branch.
    probing: Option<(Box<FrameView>, usize)>,
    /// A result the pump computed, for the next [`Worker::receive`].
    ready: Option<Box<FrameView>>,
    /// Playing, the frame after the last one given out: its pieces are done ahead while the UI
    /// draws (the request that comes next is almost always for it).
    ahead: Option<Request>,
    /// How long a call of [`Sliced::work`] goes on with pieces of work, milliseconds (0: one
    /// piece a call).
    budget_ms: f64,
    /// The same until the first result is out (nothing is on screen to keep responsive).
    first_budget_ms: Option<f64>,
    /// Whether a frame is given out before its junction probe, then again with it (quick to
    /// see while paused), or once, with the probe (one UI frame per result while playing).
    probe_after: bool,
    /// Called when work arrives, with a pump installed: it schedules itself; polls then only
    /// take its results.
    pump: Option<Box<dyn Fn()>>,
}

impl Sliced {
    /// Whether a request is still being worked on.
    pub fn busy(&self) -> bool {
        self.pending.is_some() || self.probing.is_some()
    }

    /// Whether the pump has anything to do: a request, or pieces of the next frame ahead.
    #[cfg_attr(not(any(test, target_arch = "wasm32")), allow(dead_code))]
    pub fn has_work(&self) -> bool {
        self.busy() || self.ahead.is_some()
    }

    /// Installs a pump: `schedule` is called whenever work arrives, and the pump then calls
    /// [`Sliced::pump`] until the work is done.
    #[cfg_attr(not(any(test, target_arch = "wasm32")), allow(dead_code))]
    pub fn install_pump(&mut self, schedule: impl Fn() + 'static) {
        self.pump = Some(Box::new(schedule));
        if self.busy() {
            schedule_pump(self);
        }
    }

    /// Pieces of work for the budget, the result kept for the next [`Worker::receive`]:
    /// whether a result is ready.
    #[cfg_attr(not(any(test, target_arch = "wasm32")), allow(dead_code))]
    pub fn pump(&mut self) -> bool {
        if let Some(view) = self.work() {
            self.ready = Some(Box::new(view));
        }
        self.ready.is_some()
    }

    /// Pieces of work until the budget is spent: a piece is a decode, a route image or an
    /// encoder pass, or one branch of the probe. The result when one is complete.
    fn work(&mut self) -> Option<FrameView> {
        let started = Instant::now();
        let budget = self.first_budget_ms.unwrap_or(self.budget_ms);
        let spent = || started.elapsed().as_secs_f64() * 1e3 >= budget;
        let Sliced { engine, pending, probing, .. } = self;
        loop {
            while let Some((view, next)) = probing {
                let Some(branch) = view.junction.get(*next).cloned() else {
                    return probing.take().map(|(v, _)| *v);
                };
                *next += 1;
                let (t, n) = (view.request.frame, view.request.resolution_n);
                let points = engine.laser_points(t);
                match engine.probe_branch(t, &branch, &points, n) {
                    Ok(Some(r)) => view.probe.push(r),
                    Ok(None) => {}
                    // The error names its branch.
                    Err(e) => view.errors.push(e),
                }
                if spent() {
                    return None;
                }
            }
            let Some(request) = pending.as_ref() else {
                // Nothing asked for: pieces of the next frame, until it has only its last work.
                while let Some(ahead) = &self.ahead {
                    if !engine.slice(ahead) {
                        self.ahead = None;
                    } else if spent() {
                        return None;
                    }
                }
                return None;
            };
            while engine.slice(request) {
                if spent() {
                    return None;
                }
            }
            let request = pending.take()?;
            self.ahead = None;
            self.first_budget_ms = None;
            // The frame without the probe first, then the probe a branch at a time.
            let mut view = engine.compute(&Request { probe: false, ..request.clone() });
            view.request = request.clone();
            if !self.probe_after {
                // Playing: the next frame is likely asked for next.
                self.ahead = Some(Request { frame: request.frame + 1, ..request.clone() });
            }
            if !(request.probe && !view.junction.is_empty() && view.model.is_some()) {
                return Some(view);
            }
            if self.probe_after {
                *probing = Some((Box::new(view.clone()), 0));
                return Some(view);
            }
            *probing = Some((Box::new(view), 0));
            if spent() {
                return None;
            }
        }
    }
}

/// Tells `sliced`'s pump, if it has one, that there is work.
fn schedule_pump(sliced: &Sliced) {
    if let Some(schedule) = &sliced.pump {
        schedule();
    }
}

/// What the worker thread is asked to do.
pub enum Job {
    /// Compute a frame.
    Frame(Request),
    /// Replace the models.
    Models(Box<Models>),
    /// Labels saved (frame, corrected label): the pipeline shows and scores them from now on.
    Labels(Vec<(usize, LabelMap)>),
}

impl Job {
    /// Applies a job that is no frame to `engine`; gives a frame request back.
    fn apply(self, engine: &mut Pipeline) -> Option<Request> {
        match self {
            Job::Frame(request) => Some(request),
            Job::Models(m) => {
                engine.set_models(*m);
                None
            }
            Job::Labels(labels) => {
                engine.set_saved_labels(labels);
                None
            }
        }
    }
}

impl Worker {
    /// A worker thread around `engine`; `wake` is called after each result.
    pub fn spawn(mut engine: Pipeline, wake: impl Fn() + Send + 'static) -> Self {
        let (to, jobs) = std::sync::mpsc::channel::<Job>();
        let (results, from) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            while let Ok(job) = jobs.recv() {
                let mut pending = Some(job);
                let mut frame = None;
                // Drain: apply every model change, keep only the newest frame request.
                while let Some(job) = pending.take().or_else(|| jobs.try_recv().ok()) {
                    if let Some(r) = job.apply(&mut engine) {
                        frame = Some(r);
                    }
                }
                if let Some(request) = frame {
                    if results.send(engine.compute(&request)).is_err() {
                        break;
                    }
                    wake();
                }
            }
        });
        Worker::Thread { to, from }
    }

    /// A worker that computes on the caller's thread.
    pub fn inline(engine: Pipeline) -> Self {
        Worker::Inline { engine: Box::new(engine), ready: None }
    }

    /// A worker that computes a slice of the newest request each time it is polled.
    pub fn sliced(engine: Pipeline) -> Self {
        Self::sliced_with(engine, SLICE_BUDGET_MS, Some(FIRST_SLICE_BUDGET_MS))
    }

    fn sliced_with(engine: Pipeline, budget_ms: f64, first_budget_ms: Option<f64>) -> Self {
        Worker::Sliced(Rc::new(RefCell::new(Sliced {
            engine: Box::new(engine),
            pending: None,
            probing: None,
            ready: None,
            ahead: None,
            budget_ms,
            first_budget_ms,
            probe_after: true,
            pump: None,
        })))
    }

    /// [`Worker::sliced`], each poll going on with pieces for `budget_ms` (0: one piece), the
    /// first result too.
    #[cfg(test)]
    pub fn sliced_for(engine: Pipeline, budget_ms: f64) -> Self {
        Self::sliced_with(engine, budget_ms, None)
    }

    /// A sliced worker's state, for a pump that runs it between UI frames.
    #[cfg_attr(not(target_arch = "wasm32"), allow(dead_code))]
    pub fn sliced_state(&self) -> Option<Rc<RefCell<Sliced>>> {
        match self {
            Worker::Sliced(shared) => Some(shared.clone()),
            _ => None,
        }
    }

    /// Whether the caller should poll again next UI frame: a sliced worker without a pump
    /// that has work left.
    pub fn busy(&self) -> bool {
        matches!(self, Worker::Sliced(shared) if shared.borrow().pump.is_none() && shared.borrow().busy())
    }

    /// Whether a result is being worked on by a pump (which wakes the UI when it is ready).
    pub fn pumping(&self) -> bool {
        matches!(self, Worker::Sliced(shared) if shared.borrow().pump.is_some() && shared.borrow().busy())
    }

    /// Whether a sliced worker gives a frame out before its junction probe and again with it
    /// (`true`, the default), or once with it.
    pub fn set_probe_after(&mut self, after: bool) {
        if let Worker::Sliced(shared) = self {
            shared.borrow_mut().probe_after = after;
        }
    }

    /// Asks for a job.
    pub fn send(&mut self, job: Job) {
        match self {
            Worker::Thread { to, .. } => {
                // The thread only stops when the app does.
                let _ = to.send(job);
            }
            Worker::Inline { engine, ready } => {
                if let Some(request) = job.apply(engine) {
                    *ready = Some(Box::new(engine.compute(&request)));
                }
            }
            Worker::Sliced(shared) => {
                let mut sliced = shared.borrow_mut();
                sliced.probing = None;
                if let Some(request) = job.apply(&mut sliced.engine) {
                    sliced.pending = Some(request);
                    schedule_pump(&sliced);
                }
            }
        }
    }

    /// The newest result, if one arrived. A sliced worker does one slice of work here.
    pub fn receive(&mut self) -> Option<FrameView> {
        match self {
            Worker::Thread { from, .. } => from.try_iter().last(),
            Worker::Inline { ready, .. } => ready.take().map(|v| *v),
            Worker::Sliced(shared) => {
                let mut sliced = shared.borrow_mut();
                match sliced.ready.take() {
                    Some(view) => Some(*view),
                    None if sliced.pump.is_some() => None,
                    None => sliced.work(),
                }
            }
        }
    }
}
