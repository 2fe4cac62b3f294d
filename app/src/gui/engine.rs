//! How the GUI runs the per-frame pipeline (`deepgoal_core::pipeline`) away from the UI thread:
//! [`Worker`] runs it on a thread natively (latest request wins, stale ones are dropped), inline
//! in tests, and in slices spread over UI frames where there are no threads (wasm):
//! [`Pipeline::slice`] does one piece of a frame's work at a time, and `compute` runs once the
//! window is warm; the junction probe follows a branch at a time. Each UI frame does pieces for
//! up to [`SLICE_BUDGET_MS`].

use deepgoal_core::label::LabelMap;
#[cfg(not(target_arch = "wasm32"))]
use deepgoal_core::net::{E2eNet, Generator};
pub use deepgoal_core::pipeline::{
    BranchRoute, FrameView, Models, Pipeline, Request, RouteChoice, Stage, stored_label, threshold,
};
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

/// How long a sliced worker's [`Worker::receive`] goes on with pieces of work, milliseconds: the
/// browser draws a UI frame between calls, which costs more than a piece (a software WebGL),
/// so a frame finishes in fewer UI frames when each does a few pieces.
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
    /// Computed in slices at each [`Worker::receive`] call (for [`SLICE_BUDGET_MS`]), on the
    /// caller's thread.
    Sliced {
        /// The engine.
        engine: Box<Pipeline>,
        /// The newest request not computed yet.
        pending: Option<Request>,
        /// A frame shown without its junction probe yet, with the probe's next branch.
        probing: Option<(Box<FrameView>, usize)>,
        /// How long a poll goes on with pieces of work, milliseconds (0: one piece a poll).
        budget_ms: f64,
        /// The same until the first result is out (nothing is on screen to keep responsive).
        first_budget_ms: Option<f64>,
    },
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
        Worker::Sliced {
            engine: Box::new(engine),
            pending: None,
            probing: None,
            budget_ms: SLICE_BUDGET_MS,
            first_budget_ms: Some(FIRST_SLICE_BUDGET_MS),
        }
    }

    /// [`Worker::sliced`], each poll going on with pieces for `budget_ms` (0: one piece), the
    /// first result too.
    #[cfg(test)]
    pub fn sliced_for(engine: Pipeline, budget_ms: f64) -> Self {
        Worker::Sliced { engine: Box::new(engine), pending: None, probing: None, budget_ms, first_budget_ms: None }
    }

    /// Whether a request is still being worked on in slices (the caller should poll again
    /// next UI frame).
    pub fn busy(&self) -> bool {
        matches!(self, Worker::Sliced { pending: Some(_), .. } | Worker::Sliced { probing: Some(_), .. })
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
            Worker::Sliced { engine, pending, probing, .. } => {
                *probing = None;
                if let Some(request) = job.apply(engine) {
                    *pending = Some(request);
                }
            }
        }
    }

    /// The newest result, if one arrived. A sliced worker does one slice of work here.
    pub fn receive(&mut self) -> Option<FrameView> {
        match self {
            Worker::Thread { from, .. } => from.try_iter().last(),
            Worker::Inline { ready, .. } => ready.take().map(|v| *v),
            Worker::Sliced { engine, pending, probing, budget_ms, first_budget_ms } => {
                // Pieces of work until the UI frame's share is spent: a piece is a decode, a
                // route image or an encoder pass, or one branch of the probe.
                let started = Instant::now();
                let budget = first_budget_ms.unwrap_or(*budget_ms);
                let spent = || started.elapsed().as_secs_f64() * 1e3 >= budget;
                while let Some((view, next)) = probing {
                    // The frame was shown meanwhile.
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
                while engine.slice(pending.as_ref()?) {
                    if spent() {
                        return None;
                    }
                }
                let request = pending.take()?;
                *first_budget_ms = None;
                // The frame without the probe first, then the probe a branch at a time.
                let mut view = engine.compute(&Request { probe: false, ..request.clone() });
                view.request = request.clone();
                if request.probe && !view.junction.is_empty() && view.model.is_some() {
                    *probing = Some((Box::new(view.clone()), 0));
                }
                Some(view)
            }
        }
    }
}
