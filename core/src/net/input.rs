//! What the network reads and writes, as images: the camera frame and the route image resized to
//! the input size and mapped to [−1, 1]; the training target from a label; the predicted
//! probability back to a mask at camera resolution (docs/design.md#5-the-network).

use image::imageops::{self, FilterType};
use image::{GrayImage, ImageBuffer, Luma, Pixel, RgbImage};

use super::ops::Tensor;
use super::{ModelKind, NetConfig};
use crate::label::{Class, LabelMap};

/// Threshold on the probability: the intention mask is `p > 0.5` (docs/design.md#5-the-network).
pub const MASK_THRESHOLD: f32 = 0.5;

/// Appends an RGB image, resized to `height × width` (bilinear), as three planes in [−1, 1].
fn push_planes(image: &RgbImage, height: usize, width: usize, out: &mut Vec<f32>) {
    let resized;
    let image = if (image.height() as usize, image.width() as usize) == (height, width) {
        image
    } else {
        resized = resize_triangle(image, width as u32, height as u32);
        &resized
    };
    for c in 0..3 {
        out.extend(image.pixels().map(|p| f32::from(p.0[c]) / 127.5 - 1.0));
    }
}

/// An image's three planes at `height × width` (resized if it is not that size), in [−1, 1]:
/// what [`generator_input`] and [`image_planes`] read of it, to compute once and reuse.
pub fn planes(image: &RgbImage, height: usize, width: usize) -> Vec<f32> {
    let mut data = Vec::with_capacity(3 * height * width);
    push_planes(image, height, width, &mut data);
    data
}

/// [`generator_input`] from the camera's [`planes`] computed already.
pub fn generator_input_from_planes(kind: ModelKind, config: &NetConfig, camera: &[f32], route: &RgbImage) -> Tensor {
    let (h, w) = (config.input_height, config.input_width);
    let mut data = Vec::with_capacity(kind.input_channels() * h * w);
    data.extend_from_slice(camera);
    if kind.input_channels() == 6 {
        push_planes(route, h, w, &mut data);
    }
    Tensor::from_data(kind.input_channels(), h, w, data)
}

/// The generator's input for one frame: camera planes, then route planes unless pix2pix.
pub fn generator_input(kind: ModelKind, config: &NetConfig, camera: &RgbImage, route: &RgbImage) -> Tensor {
    let (h, w) = (config.input_height, config.input_width);
    let mut data = Vec::with_capacity(kind.input_channels() * h * w);
    push_planes(camera, h, w, &mut data);
    if kind.input_channels() == 6 {
        push_planes(route, h, w, &mut data);
    }
    Tensor::from_data(kind.input_channels(), h, w, data)
}

/// Camera and route planes apart (the e2e baseline reads them through separate CNNs).
pub fn image_planes(image: &RgbImage, config: &NetConfig) -> Tensor {
    let mut data = Vec::with_capacity(3 * config.input_height * config.input_width);
    push_planes(image, config.input_height, config.input_width, &mut data);
    Tensor::from_data(3, config.input_height, config.input_width, data)
}

/// The training target: for each input pixel the share of label pixels it covers that are
/// intention (area-averaged), in [0, 1].
pub fn intention_target(label: &LabelMap, config: &NetConfig) -> Vec<f32> {
    let mask = label.mask(Class::Intention);
    let small = imageops::resize(&mask, config.input_width as u32, config.input_height as u32, FilterType::Triangle);
    small.pixels().map(|p| f32::from(p.0[0]) / 255.0).collect()
}

/// One axis of a triangle-filter resize: for each output index, the first input index and the
/// normalised weights of the inputs from there (`image::imageops`' sampling, step for step).
fn triangle_taps(size: u32, new_size: u32) -> Vec<(usize, Vec<f32>)> {
    let ratio = size as f32 / new_size as f32;
    let sratio = if ratio < 1.0 { 1.0 } else { ratio };
    let support = sratio;
    (0..new_size)
        .map(|out| {
            let centre = (out as f32 + 0.5) * ratio;
            let left = ((centre - support).floor() as i64).clamp(0, i64::from(size) - 1);
            let right = ((centre + support).ceil() as i64).clamp(left + 1, i64::from(size));
            let centre = centre - 0.5;
            let mut weights: Vec<f32> = (left..right)
                .map(|i| {
                    let x = ((i as f32 - centre) / sratio).abs();
                    if x < 1.0 { 1.0 - x } else { 0.0 }
                })
                .collect();
            let sum: f32 = weights.iter().fold(0.0, |s, w| s + w);
            weights.iter_mut().for_each(|w| *w /= sum);
            (left as usize, weights)
        })
        .collect()
}

/// `imageops::resize(image, width, height, FilterType::Triangle)`, the same weights, sums and
/// rounding in the same order (so the same bytes: a test compares them), without its per-pixel
/// generic conversions: the GUI resizes every route's intention and every camera frame.
pub fn resize_triangle<P>(image: &ImageBuffer<P, Vec<u8>>, width: u32, height: u32) -> ImageBuffer<P, Vec<u8>>
where
    P: Pixel<Subpixel = u8> + 'static,
{
    let (w, h) = image.dimensions();
    if (w, h) == (width, height) || w == 0 || h == 0 {
        return imageops::resize(image, width, height, FilterType::Triangle);
    }
    let c = usize::from(P::CHANNEL_COUNT);
    let src = image.as_raw();
    // Vertical first, into f32, as the crate does.
    let mut tmp = vec![0.0f32; w as usize * height as usize * c];
    let row = w as usize * c;
    for (y, (top, weights)) in triangle_taps(h, height).into_iter().enumerate() {
        let out = &mut tmp[y * row..(y + 1) * row];
        for (k, &wt) in weights.iter().enumerate() {
            let input = &src[(top + k) * row..(top + k + 1) * row];
            for (o, &v) in out.iter_mut().zip(input) {
                *o += f32::from(v) * wt;
            }
        }
    }
    // Then horizontal, rounded to the nearest byte.
    let taps = triangle_taps(w, width);
    let mut out = vec![0u8; width as usize * height as usize * c];
    let out_row = width as usize * c;
    for y in 0..height as usize {
        let input = &tmp[y * row..(y + 1) * row];
        let output = &mut out[y * out_row..(y + 1) * out_row];
        for (x, (left, weights)) in taps.iter().enumerate() {
            for ch in 0..c {
                let mut t = 0.0f32;
                for (k, &wt) in weights.iter().enumerate() {
                    t += input[(left + k) * c + ch] * wt;
                }
                output[x * c + ch] = round_byte(t.clamp(0.0, 255.0));
            }
        }
    }
    ImageBuffer::from_raw(width, height, out)
        .unwrap_or_else(|| imageops::resize(image, width, height, FilterType::Triangle))
}

/// The predicted probability (`1 × H × W`) resized to `width × height` (bilinear), as 0–255.
pub fn probability_image(probability: &Tensor, width: u32, height: u32) -> GrayImage {
    let small = GrayImage::from_fn(probability.width as u32, probability.height as u32, |x, y| {
        let p = probability.data[y as usize * probability.width + x as usize];
        Luma([round_byte(p.clamp(0.0, 1.0) * 255.0)])
    });
    resize_triangle(&small, width, height)
}

/// `v.round() as u8` for `v` in [0, 255], without the call to `roundf` that `round` is on a
/// target without SSE4.1: the sum `v + 0.5` may round up past the half in floating point,
/// which the comparison (exact in f64) undoes.
#[inline]
fn round_byte(v: f32) -> u8 {
    let r = (v + 0.5) as u8;
    if f64::from(r) - f64::from(v) > 0.5 { r - 1 } else { r }
}

/// The per-pixel mean and standard deviation of dropout samples of the same frame's intention
/// probability (all the same size; `None` without samples).
pub fn sample_mean_spread(samples: &[Tensor]) -> Option<(Tensor, Tensor)> {
    let first = samples.first()?;
    let n = samples.len() as f32;
    let mut mean = vec![0.0f32; first.data.len()];
    let mut square = vec![0.0f32; first.data.len()];
    for sample in samples {
        for ((m, q), &p) in mean.iter_mut().zip(&mut square).zip(&sample.data) {
            *m += p / n;
            *q += p * p / n;
        }
    }
    let spread = mean.iter().zip(&square).map(|(m, q)| (q - m * m).max(0.0).sqrt()).collect();
    let (c, h, w) = (first.channels, first.height, first.width);
    Some((Tensor::from_data(c, h, w, mean), Tensor::from_data(c, h, w, spread)))
}

/// The intention mask at `width × height`: probability above [`MASK_THRESHOLD`] → 255.
pub fn intention_mask(probability: &Tensor, width: u32, height: u32) -> GrayImage {
    let mut image = probability_image(probability, width, height);
    let cut = (MASK_THRESHOLD * 255.0) as u8;
    image.pixels_mut().for_each(|p| p.0[0] = if p.0[0] > cut { 255 } else { 0 });
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_byte_is_round_on_every_value_near_a_half_and_the_ends() {
        let mut values = vec![0.0f32, 255.0, 254.9999, 0.49999997, 0.5, 0.50000006];
        for k in 0..255u16 {
            let half = f32::from(k) + 0.5;
            values.extend([half, f32::from_bits(half.to_bits() - 1), f32::from_bits(half.to_bits() + 1), f32::from(k)]);
        }
        for v in values {
            assert_eq!(round_byte(v), v.round() as u8, "{v:e}");
        }
    }

    #[test]
    fn the_triangle_resize_gives_the_image_crates_bytes() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // Up (the intention to camera size), down (the camera to the input size), odd sizes.
        for ((w, h), (nw, nh)) in
            [((256, 128), (648, 314)), ((648, 314), (256, 128)), ((7, 5), (13, 3)), ((9, 9), (4, 17))]
        {
            let gray = GrayImage::from_fn(w, h, |_, _| Luma([rng.random()]));
            let expected = imageops::resize(&gray, nw, nh, FilterType::Triangle);
            assert!(resize_triangle(&gray, nw, nh) == expected, "gray {w}×{h} → {nw}×{nh}");
            let rgb = RgbImage::from_fn(w, h, |_, _| image::Rgb([rng.random(), rng.random(), rng.random()]));
            let expected = imageops::resize(&rgb, nw, nh, FilterType::Triangle);
            assert!(resize_triangle(&rgb, nw, nh) == expected, "rgb {w}×{h} → {nw}×{nh}");
        }
    }
    use image::Rgb;

    #[test]
    fn samples_give_their_mean_and_spread_per_pixel() {
        let sample = |a: f32, b: f32| Tensor::from_data(1, 1, 2, vec![a, b]);
        let (mean, spread) = sample_mean_spread(&[sample(0.0, 0.5), sample(1.0, 0.5)]).unwrap();
        assert_eq!(mean.data, [0.5, 0.5]);
        assert_eq!(spread.data, [0.5, 0.0], "one pixel split, one agreed");
        assert!(sample_mean_spread(&[]).is_none());
    }

    #[test]
    fn inputs_are_resized_and_mapped_to_minus_one_one() {
        let config = NetConfig::demo();
        let camera = RgbImage::from_pixel(648, 314, Rgb([255, 0, 128]));
        let route = RgbImage::from_pixel(256, 128, Rgb([0, 255, 0]));
        let x = generator_input(ModelKind::Basic, &config, &camera, &route);
        assert_eq!((x.channels, x.height, x.width), (6, 128, 256));
        assert_eq!((x.plane(0)[0], x.plane(1)[0], x.plane(3)[5], x.plane(4)[5]), (1.0, -1.0, -1.0, 1.0));
        assert!((x.plane(2)[7] - 0.0039).abs() < 1e-3);
        assert_eq!(generator_input(ModelKind::Pix2pix, &config, &camera, &route).channels, 3);
    }

    #[test]
    fn the_target_is_the_intention_share_and_the_mask_thresholds_it() {
        let config = NetConfig { input_height: 4, input_width: 8, depth: 2, ..NetConfig::demo() };
        let mut ids = GrayImage::from_pixel(16, 8, Luma([Class::Free.id()]));
        for v in 4..8 {
            for u in 0..16 {
                ids.put_pixel(u, v, Luma([Class::Intention.id()]));
            }
        }
        let target = intention_target(&LabelMap::from_ids(ids).unwrap(), &config);
        assert_eq!(target.len(), 32);
        assert!(target[..8].iter().all(|&t| t == 0.0) && target[24..].iter().all(|&t| t == 1.0), "{target:?}");
        let p = Tensor::from_data(1, 4, 8, target);
        let mask = intention_mask(&p, 16, 8);
        assert_eq!(mask.get_pixel(3, 7).0[0], 255);
        assert_eq!(mask.get_pixel(3, 0).0[0], 0);
    }
}
