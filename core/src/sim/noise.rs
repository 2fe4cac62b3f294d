//! Seedless, deterministic hash noise for procedural textures (asphalt grain, grass, leaves,
//! sensor noise). A pure function of its inputs, so tiles and frames render bit-identically
//! whatever order they are made in.

/// ⌊x⌋ as an integer, without a libm call (`f32::floor` is one on baseline x86-64).
/// Valid for |x| < 2³¹.
#[inline(always)]
pub fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i - i32::from((i as f32) > x)
}

/// ⌊x⌋ as an integer, without a libm call. Valid for |x| < 2⁶³.
#[inline(always)]
pub fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - i64::from((i as f64) > x)
}

/// 2^x for x ≤ 0 to about 1e-4 relative error (fog and falloff factors, not physics).
#[inline(always)]
pub fn fast_exp2_neg(x: f32) -> f32 {
    if x < -126.0 {
        return 0.0;
    }
    let i = floor_i32(x);
    let f = x - i as f32;
    // Minimax cubic for 2^f on [0, 1).
    let p = 1.0 + f * (0.695_556_9 + f * (0.226_173_57 + f * 0.078_024_52));
    f32::from_bits(p.to_bits().wrapping_add((i << 23) as u32))
}

/// e^x for x ≤ 0, see [`fast_exp2_neg`].
#[inline(always)]
pub fn fast_exp_neg(x: f32) -> f32 {
    fast_exp2_neg(x * std::f32::consts::LOG2_E)
}

/// log₂ x for x ≥ 1 to about 0.01 (levels of detail).
#[inline(always)]
pub fn fast_log2(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // mantissa in [1, 2)
    exponent as f32 + (m - 1.0) * (1.346_555_8 - 0.346_555_8 * (m - 1.0))
}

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
    let ix = floor_i32(x);
    let iy = floor_i32(y);
    let tx = x - ix as f32;
    let ty = y - iy as f32;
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
    fn fast_floor_exp_and_log_match_libm() {
        for i in -2000..2000 {
            let x = i as f32 * 0.0137;
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
            assert_eq!(floor_i64(f64::from(x) * 1e3), (f64::from(x) * 1e3).floor() as i64);
            if x <= 0.0 {
                let (fast, exact) = (fast_exp_neg(x), x.exp());
                assert!((fast - exact).abs() <= 2e-4 * exact + 1e-7, "exp({x}): {fast} vs {exact}");
            }
        }
        assert_eq!(floor_i32(-1.0), -1);
        assert_eq!(floor_i32(-0.5), -1);
        assert_eq!(fast_exp_neg(-200.0), 0.0);
        for i in 0..3000 {
            let x = 1.0 + i as f32 * 0.37;
            assert!((fast_log2(x) - x.log2()).abs() < 0.01, "log2({x}): {}", fast_log2(x));
        }
    }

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
