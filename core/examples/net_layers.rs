//! Per-layer timing of the portable generator at the demo config, random weights: each
//! convolution and each normalisation in a loop of its own (warm caches, so the figures are
//! lower bounds; the whole network's time is `cargo bench -p deepgoal-core --bench net`).
//! Run alone on the machine: `cargo run --release -p deepgoal-core --example net_layers`.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "a benchmark or example stops at the first bad step")]

use deepgoal_core::net::NetConfig;
use deepgoal_core::net::ops::{Conv2d, ConvTranspose2d, Tensor, UpsampleConvOut};
use std::hint::black_box;
use std::time::Instant;

const ROUNDS: usize = 200;

fn values(n: usize, seed: u32) -> Vec<f32> {
    (0..n).map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ seed) % 2001) as f32 / 1000.0 - 1.0).collect()
}

/// Milliseconds per call of `f`, after a few warm-up calls; printed with `name`.
fn time(name: &str, mut f: impl FnMut()) -> f64 {
    for _ in 0..5 {
        f();
    }
    let start = Instant::now();
    for _ in 0..ROUNDS {
        f();
    }
    let ms = start.elapsed().as_secs_f64() * 1e3 / ROUNDS as f64;
    println!("{name:34} {ms:7.3} ms");
    ms
}

fn main() {
    let config = NetConfig::demo();
    let (mut h, mut w, mut c) = (config.input_height, config.input_width, 6);
    let mut total = 0.0;
    let mut skips: Vec<Tensor> = Vec::new();
    for i in 0..config.depth {
        let oc = config.encoder_width(i);
        let conv = Conv2d::new([oc, c, 4, 4], values(oc * c * 16, i as u32), None, 2, [1, 1]);
        let x = skips.last().cloned().unwrap_or_else(|| Tensor::from_data(c, h, w, values(c * h * w, 9)));
        total += time(&format!("encoder {i}: conv {c}→{oc} on {h}×{w}"), || {
            black_box(conv.forward(&x));
        });
        let mut y = conv.forward(&x);
        total += time(&format!("  norm {oc}×{}×{}", h / 2, w / 2), || {
            let mut z = y.clone();
            z.instance_norm();
            black_box(z);
        });
        y.instance_norm();
        skips.push(y);
        (h, w, c) = (h / 2, w / 2, oc);
    }
    let mut x = skips[config.depth - 1].clone();
    for j in 0..config.depth - 1 {
        if j > 0 {
            x = x.concat(&skips[config.depth - 1 - j]);
        }
        let (_, oc) = config.decoder_channels(j);
        let deconv = ConvTranspose2d::new(x.channels, oc, &values(x.channels * oc * 16, 40 + j as u32));
        total += time(&format!("decoder {j}: deconv {}→{oc} on {}×{}", x.channels, x.height, x.width), || {
            black_box(deconv.forward(&x));
        });
        let mut y = deconv.forward(&x);
        total += time(&format!("  norm {oc}×{}×{}", y.height, y.width), || {
            let mut z = y.clone();
            z.instance_norm();
            black_box(z);
        });
        y.instance_norm();
        x = y;
    }
    let input = x.concat(&skips[0]);
    let output = UpsampleConvOut::new(input.channels, &values(input.channels * 16, 77), 0.1);
    total += time(&format!("output: {} channels on {}×{}", input.channels, input.height, input.width), || {
        black_box(output.forward(&input));
    });
    println!("sum of the layers (norms include a copy) {total:.3} ms");
}
