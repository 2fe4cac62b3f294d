//! Seedless, deterministic hash noise for procedural textures (asphalt grain, grass, leaves,
//! sensor noise). A pure function of its inputs, so tiles and frames render bit-identically
//! whatever order they are made in.

/// A 32-bit integer hash (lowbias32 by Chris Wellons).
#[inline]
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Hash of a 2D lattice point and a channel, mapped to [0, 1).
#[inline]
pub fn lattice(ix: i32, iy: i32, channel: u32) -> f32 {
    let h = hash32((ix as u32).wrapping_mul(0x9e37_79b9) ^ hash32((iy as u32) ^ channel.wrapping_mul(0x85eb_ca6b)));
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Bilinear value noise in [0, 1) at (x, y) in lattice units.
#[inline]
pub fn value_noise(x: f32, y: f32, channel: u32) -> f32 {
    let fx = x.floor();
    let fy = y.floor();
    let ix = fx as i32;
    let iy = fy as i32;
    let tx = x - fx;
    let ty = y - fy;
    let sx = tx * tx * (3.0 - 2.0 * tx);
    let sy = ty * ty * (3.0 - 2.0 * ty);
    let a = lattice(ix, iy, channel);
    let b = lattice(ix + 1, iy, channel);
    let c = lattice(ix, iy + 1, channel);
    let d = lattice(ix + 1, iy + 1, channel);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Two octaves of value noise, roughly in [0, 1).
#[inline]
pub fn fractal_noise(x: f32, y: f32, channel: u32) -> f32 {
    0.65 * value_noise(x, y, channel) + 0.35 * value_noise(2.03 * x + 17.0, 2.03 * y - 5.0, channel + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_deterministic_bounded_and_not_constant() {
        let mut min = f32::MAX;
        let mut max = f32::MIN;
        for i in 0..1000 {
            let x = i as f32 * 0.37;
            let v = fractal_noise(x, x * 0.5, 3);
            assert_eq!(v, fractal_noise(x, x * 0.5, 3));
            min = min.min(v);
            max = max.max(v);
        }
        assert!(min >= 0.0 && max < 1.0);
        assert!(max - min > 0.5, "noise spans only {min}..{max}");
    }
}
