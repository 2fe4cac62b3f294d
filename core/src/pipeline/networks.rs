//! The models of a pipeline and what they keep between frames: the camera frames with their
//! input planes, route images per (route, frame), the generator's streams per route shown and
//! the intentions they gave, and the e2e net's window. A recorded drive's
//! [`Pipeline`](super::Pipeline) and a live drive's [`LivePipeline`](super::live::LivePipeline)
//! fill them each from its own frames and run the same predictions on them.

use std::sync::Arc;

use image::RgbImage;
use lru::LruCache;

use super::cache::{self, CacheSizes, Intention, RouteKey};
use super::{DROPOUT_SEED, Models, RouteChoice, frame};
use crate::net::e2e::Control;
use crate::net::input::{image_planes, planes, probability_image, sample_mean_spread};
use crate::net::ops::Tensor;
use crate::net::stream::{StreamingE2e, StreamingGenerator};
use crate::net::{Generator, ModelKind, NetConfig};

/// A decoded camera frame and its planes at the networks' input sizes.
pub(super) struct CameraFrame {
    pub(super) image: Arc<RgbImage>,
    /// (height, width, planes) per input size of the models.
    pub(super) planes: Vec<(usize, usize, Vec<f32>)>,
}

impl CameraFrame {
    /// The planes at `config`'s input size, if computed.
    pub(super) fn planes_of(&self, config: &NetConfig) -> Option<&[f32]> {
        self.planes
            .iter()
            .find(|(h, w, _)| (*h, *w) == (config.input_height, config.input_width))
            .map(|(_, _, p)| p.as_slice())
    }
}

/// One prediction a frame needs: the generator at `frame` on the stream `stream`, shown at
/// each frame of the window the route that frame showed.
pub(super) struct Job {
    /// The stream (and the intention's cache key): a route, or a probe branch's slot.
    pub(super) stream: RouteKey,
    pub(super) frame: usize,
    pub(super) samples: Option<usize>,
    /// Per frame of the window, oldest first: the route shown and its key.
    pub(super) shown: Vec<(usize, RouteChoice, RouteKey)>,
}

impl Job {
    /// `route` at every frame of the window ending at `frame`.
    pub(super) fn on_route(route: &RouteChoice, frame: usize, window: usize, samples: Option<usize>) -> Self {
        let key = RouteKey::of(route);
        let shown = (frame.saturating_sub(window - 1)..=frame).map(|f| (f, route.clone(), key)).collect();
        Self { stream: key, frame, samples, shown }
    }

    /// The key of the route shown at frame `f`.
    pub(super) fn key_at(&self, f: usize) -> Option<RouteKey> {
        self.shown.iter().find(|(g, _, _)| *g == f).map(|(_, _, k)| *k)
    }
}

/// The models and their caches.
pub(super) struct Networks {
    pub(super) generator: Option<Arc<Generator>>,
    pub(super) e2e: Option<StreamingE2e>,
    /// The route the e2e window was filled with.
    pub(super) e2e_route: Option<RouteKey>,
    pub(super) streams: LruCache<RouteKey, StreamingGenerator>,
    pub(super) cameras: LruCache<usize, CameraFrame>,
    pub(super) route_images: LruCache<(RouteKey, usize), Arc<RgbImage>>,
    pub(super) intentions: LruCache<(RouteKey, usize, Option<usize>), Intention>,
    /// The camera's image size (width, height): intentions are made at it.
    size: (u32, u32),
}

impl Networks {
    /// `models` with empty caches of `sizes`, for a camera of `size` (width, height).
    pub(super) fn new(models: Models, sizes: &CacheSizes, size: (u32, u32)) -> Self {
        let mut networks = Self {
            generator: None,
            e2e: None,
            e2e_route: None,
            streams: cache::bounded(sizes.streams),
            cameras: cache::bounded(sizes.cameras),
            route_images: cache::bounded(sizes.route_images),
            intentions: cache::bounded(sizes.intentions),
            size,
        };
        networks.set_models(models);
        networks
    }

    /// Replaces the models (every cached prediction goes).
    pub(super) fn set_models(&mut self, models: Models) {
        self.generator = models.generator.map(Arc::new);
        self.e2e = models.e2e.map(StreamingE2e::new);
        self.e2e_route = None;
        self.streams.clear();
        self.intentions.clear();
        // Their planes are of the old models' input sizes.
        self.cameras.clear();
    }

    /// The generator's kind, if there is one.
    pub(super) fn model(&self) -> Option<ModelKind> {
        self.generator.as_ref().map(|g| g.kind())
    }

    /// The longest window of the models (1 without one or for single-frame models).
    pub(super) fn window(&self) -> usize {
        self.generator.as_ref().map_or(1, |g| g.window()).max(self.e2e.as_ref().map_or(1, |e| e.net().config().frames))
    }

    /// Keeps camera frame `f` with the models' input planes, once per frame (a resize each):
    /// every route shown reads them.
    pub(super) fn put_camera(&mut self, f: usize, image: Arc<RgbImage>) {
        let mut sizes = Vec::new();
        let configs = [self.generator.as_ref().map(|g| g.config()), self.e2e.as_ref().map(|e| e.net().config())];
        for config in configs.into_iter().flatten() {
            let size = (config.input_height, config.input_width);
            if !sizes.iter().any(|(h, w, _)| (*h, *w) == size) {
                sizes.push((size.0, size.1, planes(&image, size.0, size.1)));
            }
        }
        self.cameras.put(f, CameraFrame { image, planes: sizes });
    }

    /// Renders with `render`, on every core, the route images `jobs` need over their windows
    /// that are not cached yet.
    pub(super) fn ensure_route_images(
        &mut self,
        jobs: &[Job],
        render: impl Fn(&RouteChoice, usize) -> Result<RgbImage, String> + Sync,
    ) -> Vec<String> {
        let mut missing: Vec<(&RouteChoice, RouteKey, usize)> = Vec::new();
        for (f, route, key) in jobs.iter().flat_map(|j| &j.shown) {
            if !self.route_images.contains(&(*key, *f)) && !missing.iter().any(|m| m.1 == *key && m.2 == *f) {
                missing.push((route, *key, *f));
            }
        }
        let rendered = crate::parallel::map(&missing, |(route, _, f)| render(route, *f));
        let mut errors = Vec::new();
        for ((_, key, f), image) in missing.iter().zip(rendered) {
            match image {
                Ok(image) => {
                    self.route_images.put((*key, *f), Arc::new(image));
                }
                Err(e) => errors.push(e),
            }
        }
        errors
    }

    /// Runs the generator on each job and, given `e2e_at` (a route and frame), the e2e net
    /// there, all at once on the cores there are (cameras and route images of their windows
    /// cached), and caches the intentions. Returns each job's intention or error, and the e2e
    /// curvature (none without an e2e net).
    #[allow(clippy::type_complexity, reason = "the two results of one parallel run")]
    pub(super) fn run(
        &mut self,
        jobs: &[Job],
        e2e_at: Option<(RouteKey, usize)>,
    ) -> (Vec<Result<Intention, String>>, Option<Result<Option<f64>, String>>) {
        // Each job not cached yet, with its route's stream taken out of the cache while it works
        // (two jobs of one route, now and a delay ago, share its stream in turn).
        let mut results: Vec<Option<Result<Intention, String>>> = Vec::new();
        let mut owners: Vec<(usize, StreamingGenerator)> = Vec::new();
        let mut sharers: Vec<usize> = Vec::new();
        for (i, job) in jobs.iter().enumerate() {
            if let Some(hit) = self.intentions.get(&(job.stream, job.frame, job.samples)) {
                results.push(Some(Ok(hit.clone())));
                continue;
            }
            results.push(None);
            let Some(generator) = &self.generator else { continue };
            if owners.iter().any(|(k, _)| jobs[*k].stream == job.stream) {
                sharers.push(i);
            } else {
                let stream =
                    self.streams.pop(&job.stream).unwrap_or_else(|| StreamingGenerator::shared(generator.clone()));
                owners.push((i, stream));
            }
        }
        let mut e2e = e2e_at.and_then(|_| self.e2e.take());
        if let (Some(e2e), Some((key, _))) = (&mut e2e, e2e_at) {
            on_route(e2e, &mut self.e2e_route, key);
        }
        let (w, h) = self.size;
        let (cameras, route_images) = (&self.cameras, &self.route_images);
        // Every kernel forks on its own too: one prediction per core was measured slower
        // (ARCHITECTURE.md, "One per-frame pipeline").
        let predict = |stream: &mut StreamingGenerator, job: &Job| predict(stream, job, cameras, route_images, (w, h));
        let (owned, e2e_result) = crate::parallel::join(
            || crate::parallel::map_mut(&mut owners, |(i, stream)| predict(stream, &jobs[*i])),
            || match (e2e.as_mut(), e2e_at) {
                (Some(e), Some((key, t))) => Some(e2e_curvature(e, cameras, route_images, key, t)),
                _ => None,
            },
        );
        for ((i, _), result) in owners.iter().zip(owned) {
            results[*i] = Some(result);
        }
        for i in sharers {
            let job = &jobs[i];
            if let Some((_, stream)) = owners.iter_mut().find(|(k, _)| jobs[*k].stream == job.stream) {
                results[i] = Some(predict(stream, job));
            }
        }
        if e2e.is_some() {
            self.e2e = e2e;
        }
        for (i, stream) in owners {
            self.streams.put(jobs[i].stream, stream);
        }
        let intentions = jobs
            .iter()
            .zip(results)
            .map(|(job, result)| {
                let result = result.unwrap_or_else(|| Err("no generator".into()));
                if let Ok(intention) = &result {
                    self.intentions.put((job.stream, job.frame, job.samples), intention.clone());
                }
                result
            })
            .collect();
        (intentions, e2e_result)
    }
}

/// The generator's intention of `job` at camera size `(w, h)`, its inputs from the caches.
pub(super) fn predict(
    stream: &mut StreamingGenerator,
    job: &Job,
    cameras: &LruCache<usize, CameraFrame>,
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    (w, h): (u32, u32),
) -> Result<Intention, String> {
    let generator = stream.generator();
    let (kind, config) = (generator.kind(), generator.config().clone());
    let input = |f| {
        let key = job.key_at(f).ok_or_else(|| format!("frame {f}: outside the job's window"))?;
        generator_input_from(kind, &config, cameras, route_images, key, f)
    };
    let (probability, spread) = match job.samples {
        None => (stream.predict(job.frame, input)?, None),
        Some(n) => {
            let samples = stream.predict_samples(job.frame, input, n.max(1), DROPOUT_SEED)?;
            let (mean, spread) = sample_mean_spread(&samples).ok_or("no dropout samples")?;
            (mean, Some(spread))
        }
    };
    // 0.5, the largest spread of a probability, shows as 255.
    let spread = spread.map(|mut s| {
        s.data.iter_mut().for_each(|v| *v *= 2.0);
        Arc::new(probability_image(&s, w, h))
    });
    Ok(Intention { probability: Arc::new(probability_image(&probability, w, h)), spread })
}

/// The generator's input of frame `f` shown the route `key`, from the caches.
pub(super) fn generator_input_from(
    kind: ModelKind,
    config: &NetConfig,
    cameras: &LruCache<usize, CameraFrame>,
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    key: RouteKey,
    f: usize,
) -> Result<Tensor, String> {
    let camera = window_camera(cameras, f)?;
    // pix2pix reads no route.
    let route = if kind == ModelKind::Pix2pix { &*camera.image } else { route_of(route_images, key, f)? };
    let (h, w) = (config.input_height, config.input_width);
    match camera.planes_of(config) {
        Some(camera_planes) => Ok(frame::generator_input(kind, config, camera_planes, route)),
        None => Ok(frame::generator_input(kind, config, &planes(&camera.image, h, w), route)),
    }
}

/// The e2e command's curvature of frame `t` shown the route `key`, its inputs from the caches.
pub(super) fn e2e_curvature(
    e2e: &mut StreamingE2e,
    cameras: &LruCache<usize, CameraFrame>,
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    key: RouteKey,
    t: usize,
) -> Result<Option<f64>, String> {
    Ok(e2e_control(e2e, cameras, route_images, key, t)?.curvature_per_m().map(f64::from))
}

/// The e2e command of frame `t` shown the route `key`, its inputs from the caches.
pub(super) fn e2e_control(
    e2e: &mut StreamingE2e,
    cameras: &LruCache<usize, CameraFrame>,
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    key: RouteKey,
    t: usize,
) -> Result<Control, String> {
    let config = e2e.net().config().clone();
    e2e.predict(t, |f| e2e_input(&config, cameras, route_images, key, f))
}

/// Points the e2e window at the route `key`: its features of another route go.
pub(super) fn on_route(e2e: &mut StreamingE2e, shown: &mut Option<RouteKey>, key: RouteKey) {
    if *shown != Some(key) {
        e2e.clear();
        *shown = Some(key);
    }
}

/// The camera image a window reads for frame `f`: its own, or where it did not decode, the next
/// frame's that did (a few frames on at most).
pub(super) fn window_camera(cameras: &LruCache<usize, CameraFrame>, f: usize) -> Result<&CameraFrame, String> {
    (f..f + 8).find_map(|g| cameras.peek(&g)).ok_or_else(|| format!("frame {f}: no camera image"))
}

/// The cached route image of frame `f` on the route `key`.
pub(super) fn route_of(
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    key: RouteKey,
    f: usize,
) -> Result<&RgbImage, String> {
    route_images.peek(&(key, f)).map(|r| &**r).ok_or_else(|| format!("frame {f}: no route image"))
}

/// The e2e net's (camera, route) planes of frame `f` from the caches.
pub(super) fn e2e_input(
    config: &NetConfig,
    cameras: &LruCache<usize, CameraFrame>,
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    key: RouteKey,
    f: usize,
) -> Result<(Tensor, Tensor), String> {
    let camera = window_camera(cameras, f)?;
    let route = route_of(route_images, key, f)?;
    let camera = match camera.planes_of(config) {
        Some(planes) => Tensor::from_data(3, config.input_height, config.input_width, planes.to_vec()),
        None => image_planes(&camera.image, config),
    };
    Ok((camera, image_planes(route, config)))
}
