//! What the pipeline keeps between frames, each keyed by what it depends on: decoded camera
//! frames, route images per (route, frame), the generator's streaming encodings per route
//! shown, intentions per (route, frame, dropout samples) and stored labels per frame. Every
//! cache is bounded (least recently used goes first), so a long drive costs no more memory
//! than a short one.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::num::NonZeroUsize;
use std::sync::Arc;

use image::GrayImage;
use lru::LruCache;

use super::RouteChoice;

/// Which route a cached value was computed for: equal keys, equal routes (a hash of the
/// route's kind, offset and points, so a fake route drawn anew with the same points is the
/// same route).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RouteKey(u64);

impl RouteKey {
    /// The key of `route`.
    pub fn of(route: &RouteChoice) -> Self {
        let mut h = DefaultHasher::new();
        match route {
            RouteChoice::Recorded => 0u8.hash(&mut h),
            RouteChoice::Offset(o) => {
                1u8.hash(&mut h);
                [o.dx_m, o.dy_m, o.dyaw_rad].map(f64::to_bits).hash(&mut h);
            }
            RouteChoice::Fake { name, points_m } => {
                2u8.hash(&mut h);
                name.hash(&mut h);
                for p in points_m.iter() {
                    [p.x.to_bits(), p.y.to_bits()].hash(&mut h);
                }
            }
        }
        Self(h.finish())
    }

    /// The key of a probe slot: one way through one junction, whatever the frame.
    pub fn slot(junction: usize, branch: crate::route::fake::Branch) -> Self {
        let mut h = DefaultHasher::new();
        3u8.hash(&mut h);
        junction.hash(&mut h);
        branch.name().hash(&mut h);
        Self(h.finish())
    }
}

/// A predicted intention at camera size: the probability (0–255; with dropout samples, their
/// mean) and, with samples, their spread.
#[derive(Debug, Clone)]
pub struct Intention {
    /// Probability per pixel, 0–255.
    pub probability: Arc<GrayImage>,
    /// With dropout samples, the standard deviation per pixel (0–255 for 0–0.5).
    pub spread: Option<Arc<GrayImage>>,
}

/// A bounded cache: the least recently used entry goes when it is full.
pub fn bounded<K: Hash + Eq, V>(capacity: usize) -> LruCache<K, V> {
    LruCache::new(NonZeroUsize::new(capacity.max(1)).unwrap_or(NonZeroUsize::MIN))
}

/// How many entries each cache keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CacheSizes {
    /// Decoded camera frames.
    pub cameras: usize,
    /// Route images, (route, frame).
    pub route_images: usize,
    /// Streaming generators, one per route shown (the drive's route and the probe's branches).
    pub streams: usize,
    /// Intentions, (route, frame, samples): a vision delay reads one of a few frames ago.
    pub intentions: usize,
    /// Stored labels.
    pub labels: usize,
}

impl Default for CacheSizes {
    fn default() -> Self {
        Self { cameras: 16, route_images: 96, streams: 6, intentions: 96, labels: 8 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::route::local::RouteOffset;
    use nalgebra::Point2;

    #[test]
    fn equal_routes_share_a_key_and_different_ones_do_not() {
        let fake = |name: &str, x: f64| RouteChoice::Fake {
            name: name.into(),
            points_m: Arc::new(vec![Point2::new(0.0, 0.0), Point2::new(x, 1.0)]),
        };
        assert_eq!(RouteKey::of(&fake("left", 3.0)), RouteKey::of(&fake("left", 3.0)));
        assert_ne!(RouteKey::of(&fake("left", 3.0)), RouteKey::of(&fake("left", 3.5)));
        assert_ne!(RouteKey::of(&fake("left", 3.0)), RouteKey::of(&fake("right", 3.0)));
        let offset = |dx_m| RouteChoice::Offset(RouteOffset { dx_m, dy_m: 0.0, dyaw_rad: 0.0 });
        assert_ne!(RouteKey::of(&offset(1.0)), RouteKey::of(&offset(1.5)));
        assert_ne!(RouteKey::of(&offset(0.0)), RouteKey::of(&RouteChoice::Recorded));
    }
}
