//! The portable engine against libtorch (feature `train`): same weights, same inputs, dropout
//! off, max abs difference ≤ 1e-4 on the output, for basic, lstm (a k-frame window and the
//! streaming path), pix2pix and e2e; on random weights and on the shipped ones.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use std::collections::BTreeMap;
use std::path::Path;

use deepgoal_core::net::ops::Tensor as Plain;
use deepgoal_core::net::stream::{StreamingE2e, StreamingGenerator};
use deepgoal_core::net::torch::TorchNet;
use deepgoal_core::net::{E2eNet, Generator, ModelKind, NetConfig, Weights};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Tensor, nn};

const TOLERANCE: f32 = 1e-4;

fn random_inputs(seed: u64, frames: usize, channels: usize, config: &NetConfig) -> Vec<Plain> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (h, w) = (config.input_height, config.input_width);
    (0..frames)
        .map(|_| Plain::from_data(channels, h, w, (0..channels * h * w).map(|_| rng.random_range(-1.0..1.0)).collect()))
        .collect()
}

fn to_torch(frames: &[Plain]) -> Tensor {
    let data: Vec<f32> = frames.iter().flat_map(|f| f.data.iter().copied()).collect();
    let f = &frames[0];
    Tensor::from_slice(&data).view([1, frames.len() as i64, f.channels as i64, f.height as i64, f.width as i64])
}

fn max_difference(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// A VarStore holding `weights` (or random ones, scaled up from the N(0, 0.02) init so the
/// ConvLSTM's gates and every layer matter), and the weights as the portable engine reads them.
fn torch_net(kind: ModelKind, config: &NetConfig, weights: Option<&Weights>) -> (nn::VarStore, TorchNet, Weights) {
    tch::manual_seed(3);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = TorchNet::new(&vs, kind, config).unwrap();
    match weights {
        Some(w) => {
            deepgoal_core::net::torch::import(&vs, w, deepgoal_core::net::torch::prefix_of(kind), &[]).unwrap();
        }
        None => tch::no_grad(|| {
            for (_, mut t) in vs.variables() {
                let fresh = t.randn_like() * 0.1;
                t.copy_(&fresh);
            }
        }),
    }
    let exported = TorchNet::weights(&vs, kind, config, BTreeMap::new());
    let bytes = exported.to_bytes().unwrap();
    (vs, net, Weights::from_bytes(&bytes, "parity").unwrap())
}

fn torch_generator_output(net: &TorchNet, frames: &[Plain]) -> Vec<f32> {
    let TorchNet::Generator(g) = net else { panic!("a generator") };
    let out = tch::no_grad(|| (g.forward_sequence(&to_torch(frames), false, false) + 1.0) * 0.5);
    let last = out.select(1, frames.len() as i64 - 1).contiguous().view([-1]);
    Vec::<f32>::try_from(&last).unwrap()
}

fn check_generator(kind: ModelKind, config: &NetConfig, weights: Option<&Weights>) {
    let (_vs, net, portable_weights) = torch_net(kind, config, weights);
    let generator = Generator::from_weights(&portable_weights).unwrap();
    let window = generator.window();
    let frames = random_inputs(11, window + 2, kind.input_channels(), config);
    // The window ending at the last frame, both engines.
    let last_window = &frames[frames.len() - window..];
    let reference = torch_generator_output(&net, last_window);
    let portable = generator.predict(last_window, None);
    let d = max_difference(&reference, &portable.data);
    eprintln!("{kind}: window max |tch − portable| = {d:.2e}");
    assert!(d <= TOLERANCE, "{kind}: window difference {d}");
    // Streaming along all frames reaches the same output at the last one.
    let mut stream = StreamingGenerator::new(generator);
    let mut streamed = None;
    for t in 0..frames.len() {
        streamed = Some(stream.predict(t, |f| Ok::<_, ()>(frames[f].clone())).unwrap());
    }
    let d = max_difference(&reference, &streamed.unwrap().data);
    assert!(d <= TOLERANCE, "{kind}: streaming difference {d}");
    assert!(reference.iter().any(|&p| p > 0.6) && reference.iter().any(|&p| p < 0.4), "{kind}: a non-trivial output");
}

fn check_e2e(config: &NetConfig, weights: Option<&Weights>) {
    let (_vs, net, portable_weights) = torch_net(ModelKind::E2e, config, weights);
    let TorchNet::E2e(torch_e2e) = &net else { panic!("e2e") };
    let k = config.frames;
    let cameras = random_inputs(21, k, 3, config);
    let routes = random_inputs(22, k, 3, config);
    let reference = tch::no_grad(|| torch_e2e.forward(&to_torch(&cameras), &to_torch(&routes)));
    let reference = Vec::<f32>::try_from(&reference.view([-1])).unwrap();
    let mut stream = StreamingE2e::new(E2eNet::from_weights(&portable_weights).unwrap());
    let mut command = None;
    for t in 0..k {
        command = Some(stream.predict(t, |f| Ok::<_, ()>((cameras[f].clone(), routes[f].clone()))).unwrap());
    }
    let command = command.unwrap();
    let portable = [
        command.speed_mps / deepgoal_core::net::e2e::SPEED_SCALE_MPS,
        command.yaw_rate_rad_s / deepgoal_core::net::e2e::YAW_RATE_SCALE_RAD_S,
    ];
    let d = max_difference(&reference, &portable);
    eprintln!("e2e: max |tch − portable| = {d:.2e}, outputs {reference:?}");
    assert!(d <= TOLERANCE, "e2e difference {d} ({reference:?} vs {portable:?})");
}

#[test]
fn random_weights_agree_between_libtorch_and_the_portable_engine() {
    let config = NetConfig::demo();
    for kind in [ModelKind::Basic, ModelKind::Lstm, ModelKind::Pix2pix] {
        check_generator(kind, &config, None);
    }
    check_e2e(&config, None);
}

#[test]
fn the_shipped_weights_agree_between_libtorch_and_the_portable_engine() {
    // The checkout cargo runs the test in (set at run time), not the one it was compiled in: a
    // target folder shared between clones would otherwise read another clone's files.
    let manifest_dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| env!("CARGO_MANIFEST_DIR").into());
    let dir = Path::new(&manifest_dir).join("../assets/weights");
    // All four ship with the project: a missing one is a failure, not a skip.
    for kind in ModelKind::ALL {
        let path = dir.join(format!("{kind}.safetensors"));
        let weights = Weights::read(&path).unwrap_or_else(|e| panic!("shipped {kind} weights: {e}"));
        match kind {
            ModelKind::E2e => check_e2e(&weights.config.clone(), Some(&weights)),
            _ => check_generator(kind, &weights.config.clone(), Some(&weights)),
        }
    }
}
