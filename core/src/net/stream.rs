//! Streaming prediction along a drive, as the GUI runs it (docs/design.md#5-the-network): each frame's encoder
//! output is computed once and cached; the ConvLSTM reruns from zero over the last k cached
//! bottlenecks and the last one is decoded, identical to the training window [t − k + 1, t].
//! Near the start of a drive the window is shorter (frames before 0 do not exist).

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::e2e::{Control, E2eNet};
use super::generator::{Encoded, Generator};
use super::ops::Tensor;

/// Per-frame values of the last `window` frames, keyed by frame index.
#[derive(Debug, Clone)]
pub struct FrameCache<T> {
    window: usize,
    entries: VecDeque<(usize, T)>,
}

impl<T> FrameCache<T> {
    /// An empty cache for windows of `window` frames (at least 1).
    pub fn new(window: usize) -> Self {
        Self { window: window.max(1), entries: VecDeque::new() }
    }

    /// The window ending at frame `t`: `max(0, t − k + 1) ..= t`.
    pub fn window_of(&self, t: usize) -> std::ops::RangeInclusive<usize> {
        t.saturating_sub(self.window - 1)..=t
    }

    /// Values of the window ending at `t`, oldest first; computes the missing ones with `make`
    /// and forgets those outside the window.
    pub fn fill<E>(&mut self, t: usize, mut make: impl FnMut(usize) -> Result<T, E>) -> Result<Vec<&T>, E> {
        let window = self.window_of(t);
        self.entries.retain(|(f, _)| window.contains(f));
        for frame in window.clone() {
            if !self.entries.iter().any(|(f, _)| *f == frame) {
                let value = make(frame)?;
                self.entries.push_back((frame, value));
            }
        }
        self.entries.make_contiguous().sort_by_key(|(f, _)| *f);
        Ok(self.entries.iter().map(|(_, v)| v).collect())
    }

    /// The oldest frame of the window ending at `t` that is not cached yet.
    pub fn missing(&self, t: usize) -> Option<usize> {
        self.window_of(t).find(|frame| !self.entries.iter().any(|(f, _)| f == frame))
    }

    /// Every frame of the window ending at `t` that is not cached yet, oldest first.
    pub fn missing_frames(&self, t: usize) -> Vec<usize> {
        self.window_of(t).filter(|frame| !self.entries.iter().any(|(f, _)| f == frame)).collect()
    }

    /// Computes and caches one missing frame of the window ending at `t` with `make`; returns
    /// whether there was one. Lets a caller with no threads (wasm) spread a window's work over
    /// several UI frames; [`FrameCache::fill`] then finds it cached.
    pub fn fill_one<E>(&mut self, t: usize, make: impl FnOnce(usize) -> Result<T, E>) -> Result<bool, E> {
        let window = self.window_of(t);
        self.entries.retain(|(f, _)| window.contains(f));
        let Some(frame) = self.missing(t) else { return Ok(false) };
        let value = make(frame)?;
        self.entries.push_back((frame, value));
        Ok(true)
    }

    /// Frames currently cached.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Forgets everything (new drive, new weights, new route).
    pub fn clear(&mut self) {
        self.entries.clear();
    }
}

/// The generator along a drive, dropout off (the GUI's stable display).
#[derive(Debug, Clone)]
pub struct StreamingGenerator {
    generator: std::sync::Arc<Generator>,
    cache: FrameCache<Encoded>,
}

impl StreamingGenerator {
    /// Streams `generator`.
    pub fn new(generator: Generator) -> Self {
        Self::shared(std::sync::Arc::new(generator))
    }

    /// Streams a generator that other streams share (one per route shown, say).
    pub fn shared(generator: std::sync::Arc<Generator>) -> Self {
        let window = generator.window();
        Self { generator, cache: FrameCache::new(window) }
    }

    /// The network.
    pub fn generator(&self) -> &Generator {
        &self.generator
    }

    /// The intention probability of frame `t`; `input_of(f)` gives frame f's input tensor.
    #[allow(clippy::expect_used, reason = "the window holds t")]
    pub fn predict<E>(&mut self, t: usize, mut input_of: impl FnMut(usize) -> Result<Tensor, E>) -> Result<Tensor, E> {
        let generator = &self.generator;
        let window = self.cache.fill(t, |f| Ok(generator.encode(&input_of(f)?, None)))?;
        let bottleneck = generator.temporal_bottleneck(&window);
        Ok(generator.decode(window.last().expect("the window holds t"), &bottleneck, None))
    }

    /// `samples` dropout samples of frame `t`'s intention (the paper's test-time sampling),
    /// each seeded by (`seed`, `t`, sample) so a frame shows the same samples every time. A
    /// network without encoder dropout (the demo preset) reuses the cached encodings and the
    /// ConvLSTM's output and samples only the decoder; one with encoder dropout (the paper
    /// preset) encodes the window again for every sample.
    pub fn predict_samples<E>(
        &mut self,
        t: usize,
        mut input_of: impl FnMut(usize) -> Result<Tensor, E>,
        samples: usize,
        seed: u64,
    ) -> Result<Vec<Tensor>, E> {
        let generator = &self.generator;
        let rng =
            |k: usize| ChaCha8Rng::seed_from_u64(seed ^ (t as u64).wrapping_mul(0x9e37_79b9) ^ ((k as u64) << 48));
        let config = generator.config();
        if (0..config.depth).any(|i| config.encoder_has_dropout(i)) {
            let first = t.saturating_sub(generator.window() - 1);
            let inputs = (first..=t).map(&mut input_of).collect::<Result<Vec<_>, E>>()?;
            return Ok((0..samples).map(|k| generator.predict(&inputs, Some(&mut rng(k)))).collect());
        }
        let window = self.cache.fill(t, |f| Ok(generator.encode(&input_of(f)?, None)))?;
        let bottleneck = generator.temporal_bottleneck(&window);
        let Some(newest) = window.last() else { return Ok(Vec::new()) };
        Ok((0..samples).map(|k| generator.decode(newest, &bottleneck, Some(&mut rng(k)))).collect())
    }

    /// Encodes one frame of `t`'s window that is not cached yet (a slice of
    /// [`StreamingGenerator::predict`]'s work); returns whether there was one.
    pub fn warm<E>(&mut self, t: usize, input_of: impl FnOnce(usize) -> Result<Tensor, E>) -> Result<bool, E> {
        let generator = &self.generator;
        self.cache.fill_one(t, |f| Ok(generator.encode(&input_of(f)?, None)))
    }

    /// The frames of `t`'s window whose encoding is not cached: the inputs `predict` will ask for.
    pub fn missing_frames(&self, t: usize) -> Vec<usize> {
        self.cache.missing_frames(t)
    }

    /// Whether frame `t`'s window is all encoded (predict then only runs the ConvLSTM and decoder).
    pub fn is_warm(&self, t: usize) -> bool {
        self.cache.missing(t).is_none()
    }

    /// Forgets the cached encodings (their inputs changed).
    pub fn clear(&mut self) {
        self.cache.clear();
    }
}

/// The e2e baseline along a drive.
#[derive(Debug, Clone)]
pub struct StreamingE2e {
    net: E2eNet,
    cache: FrameCache<Vec<f32>>,
}

impl StreamingE2e {
    /// Streams `net`.
    pub fn new(net: E2eNet) -> Self {
        let window = net.config().frames;
        Self { net, cache: FrameCache::new(window) }
    }

    /// The network.
    pub fn net(&self) -> &E2eNet {
        &self.net
    }

    /// The command of frame `t`; `input_of(f)` gives frame f's (camera, route) planes.
    pub fn predict<E>(
        &mut self,
        t: usize,
        mut input_of: impl FnMut(usize) -> Result<(Tensor, Tensor), E>,
    ) -> Result<Control, E> {
        let net = &self.net;
        let window = self.cache.fill(t, |f| {
            let (camera, route) = input_of(f)?;
            Ok(net.features(&camera, &route))
        })?;
        let window: Vec<&[f32]> = window.into_iter().map(Vec::as_slice).collect();
        Ok(net.command(&window))
    }

    /// Computes one frame's features of `t`'s window that are not cached yet; returns whether
    /// there was one.
    pub fn warm<E>(
        &mut self,
        t: usize,
        input_of: impl FnOnce(usize) -> Result<(Tensor, Tensor), E>,
    ) -> Result<bool, E> {
        let net = &self.net;
        self.cache.fill_one(t, |f| {
            let (camera, route) = input_of(f)?;
            Ok(net.features(&camera, &route))
        })
    }

    /// The frames of `t`'s window whose features are not cached.
    pub fn missing_frames(&self, t: usize) -> Vec<usize> {
        self.cache.missing_frames(t)
    }

    /// Forgets the cached features.
    pub fn clear(&mut self) {
        self.cache.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cache_computes_each_frame_once_and_keeps_only_the_window() {
        let mut cache = FrameCache::new(4);
        let made = std::cell::RefCell::new(Vec::new());
        let mut make = |f: usize| -> Result<usize, ()> {
            made.borrow_mut().push(f);
            Ok(f * 10)
        };
        assert_eq!(cache.fill(1, &mut make).unwrap(), [&0, &10], "a short window at the start");
        assert_eq!(cache.fill(5, &mut make).unwrap(), [&20, &30, &40, &50]);
        assert_eq!(cache.fill(6, &mut make).unwrap(), [&30, &40, &50, &60]);
        assert_eq!(*made.borrow(), [0, 1, 2, 3, 4, 5, 6], "no frame computed twice");
        assert_eq!(cache.fill(4, &mut make).unwrap(), [&10, &20, &30, &40], "stepping back refills");
        made.borrow_mut().clear();
        assert_eq!(cache.missing(6), Some(5));
        assert!(cache.fill_one(6, make).unwrap());
        assert_eq!(cache.missing(6), Some(6));
        assert!(cache.fill_one(6, make).unwrap());
        assert_eq!(cache.missing(6), None);
        assert!(!cache.fill_one(6, make).unwrap(), "nothing left to fill");
        assert_eq!(cache.fill(6, &mut make).unwrap(), [&30, &40, &50, &60]);
        assert_eq!(*made.borrow(), [5, 6], "fill_one made only the missing frames, fill none again");
        assert_eq!(cache.len(), 4);
    }
}
