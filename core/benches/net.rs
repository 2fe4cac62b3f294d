//! Generator inference, one frame, 2 threads: the portable engine and (with `--features train`)
//! libtorch through tch, same weights and inputs, at the demo and paper configs; plus the
//! cgan_lstm streaming step (encode the new frame, ConvLSTM over the last k, decode) whole and
//! in its three parts, and the
//! resizes around it (the intention to camera size, the camera to the input size).
//!
//! With `DEEPGOAL_NET_BENCH_DIR` set, the weights (`{config}.safetensors`) and the input
//! (`{config}.input.f32`, raw little-endian) are written there for `scripts/bench-net.sh`, whose
//! PyTorch eager peer runs the same network.
//! Run: `cargo bench -p deepgoal-core --bench net [--features train]`.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "a benchmark or example stops at the first bad step")]

use criterion::{Criterion, criterion_group, criterion_main};
use deepgoal_core::net::generator::Encoded;
use deepgoal_core::net::ops::Tensor;
use deepgoal_core::net::{Generator, ModelKind, NetConfig, Weights};
use std::hint::black_box;

fn input(kind: ModelKind, config: &NetConfig, seed: u32) -> Tensor {
    let n = kind.input_channels() * config.input_height * config.input_width;
    let data = (0..n).map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ seed) % 2001) as f32 / 1000.0 - 1.0).collect();
    Tensor::from_data(kind.input_channels(), config.input_height, config.input_width, data)
}

fn configs() -> [(&'static str, NetConfig); 2] {
    [("demo", NetConfig::demo()), ("paper", NetConfig::paper())]
}

fn portable(c: &mut Criterion) {
    let export = std::env::var_os("DEEPGOAL_NET_BENCH_DIR").map(std::path::PathBuf::from);
    let mut group = c.benchmark_group("generator");
    group.sample_size(10);
    for (name, config) in configs() {
        let weights = Weights::random(ModelKind::Basic, &config, 7);
        let generator = Generator::from_weights(&weights).expect("random weights fit");
        let x = input(ModelKind::Basic, &config, 1);
        if let Some(dir) = &export {
            std::fs::create_dir_all(dir).expect("bench dir");
            weights.write(&dir.join(format!("{name}.safetensors"))).expect("write weights");
            let bytes: Vec<u8> = x.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(dir.join(format!("{name}.input.f32")), bytes).expect("write input");
        }
        group.bench_function(format!("portable/{name}/basic_frame"), |b| {
            b.iter(|| generator.predict(black_box(std::slice::from_ref(&x)), None))
        });
        #[cfg(feature = "train")]
        torch::bench(&mut group, name, &weights, &x);
    }
    let config = NetConfig::demo();
    let lstm = Generator::from_weights(&Weights::random(ModelKind::Lstm, &config, 8)).expect("random weights fit");
    let cached: Vec<Encoded> =
        (0..config.frames as u32).map(|s| lstm.encode(&input(ModelKind::Lstm, &config, s), None)).collect();
    let x = input(ModelKind::Lstm, &config, 99);
    group.bench_function("portable/demo/lstm_stream_step", |b| {
        b.iter(|| {
            let newest = lstm.encode(black_box(&x), None);
            let mut window: Vec<&Encoded> = cached[1..].iter().collect();
            window.push(&newest);
            let bottleneck = lstm.temporal_bottleneck(&window);
            lstm.decode(&newest, &bottleneck, None)
        })
    });
    // The step's three parts, to see where it goes.
    group.bench_function("portable/demo/lstm_step_encode", |b| b.iter(|| lstm.encode(black_box(&x), None)));
    let window: Vec<&Encoded> = cached.iter().collect();
    group.bench_function("portable/demo/lstm_step_convlstm", |b| {
        b.iter(|| lstm.temporal_bottleneck(black_box(&window)))
    });
    let bottleneck = lstm.temporal_bottleneck(&window);
    group.bench_function("portable/demo/lstm_step_decode", |b| {
        b.iter(|| lstm.decode(black_box(&cached[3]), &bottleneck, None))
    });
    group.finish();
}

#[cfg(feature = "train")]
mod torch {
    use super::*;
    use criterion::measurement::WallTime;
    use deepgoal_core::net::torch::{TorchNet, import};
    use tch::{Device, nn};

    pub fn bench(group: &mut criterion::BenchmarkGroup<'_, WallTime>, name: &str, weights: &Weights, x: &Tensor) {
        tch::set_num_threads(2);
        let vs = nn::VarStore::new(Device::Cpu);
        let Ok(TorchNet::Generator(g)) = TorchNet::new(&vs, ModelKind::Basic, &weights.config) else {
            panic!("a generator")
        };
        import(&vs, weights, "g.", &[]).expect("same shapes");
        let t = tch::Tensor::from_slice(&x.data).view([1, 1, x.channels as i64, x.height as i64, x.width as i64]);
        group.bench_function(format!("tch/{name}/basic_frame"), |b| {
            b.iter(|| tch::no_grad(|| g.forward_sequence(black_box(&t), false, false)))
        });
    }
}

/// The two resizes of every frame: the intention up to camera size (once per route shown) and
/// the camera down to the input size (once per frame), `image`'s own against
/// `net::input::resize_triangle`, which gives the same bytes.
fn resizes(c: &mut Criterion) {
    use deepgoal_core::net::input::resize_triangle;
    use image::imageops::{FilterType, resize};
    let small = image::GrayImage::from_fn(256, 128, |x, y| image::Luma([((x * 7 + y * 3) % 255) as u8]));
    let camera = image::RgbImage::from_fn(648, 314, |x, y| image::Rgb([(x % 255) as u8, (y % 255) as u8, 7]));
    let mut group = c.benchmark_group("resize");
    group
        .bench_function("intention_up/image", |b| b.iter(|| resize(black_box(&small), 648, 314, FilterType::Triangle)));
    group.bench_function("intention_up/ours", |b| b.iter(|| resize_triangle(black_box(&small), 648, 314)));
    group
        .bench_function("camera_down/image", |b| b.iter(|| resize(black_box(&camera), 256, 128, FilterType::Triangle)));
    group.bench_function("camera_down/ours", |b| b.iter(|| resize_triangle(black_box(&camera), 256, 128)));
    group.finish();
}

criterion_group!(benches, portable, resizes);
criterion_main!(benches);
