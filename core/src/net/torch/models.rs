//! The networks in libtorch (crate `tch`): generator, ConvLSTM, PatchGAN discriminator and the
//! e2e baseline, with the parameter names the portable engine reads (docs/design.md#5-the-network).

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use crate::net::config::reachable_taps;
use crate::net::e2e::{
    CAMERA_CONVS, CAMERA_FEATURES, ConvSpec, HEAD_HIDDEN, LSTM_HIDDEN, ROUTE_CONVS, ROUTE_FEATURES, flattened_size,
};
use crate::net::generator::LEAKY_SLOPE;
use crate::net::{ModelKind, NetConfig};

/// The GAN's weight init: N(0, 0.02) (docs/design.md#5-the-network).
fn gan_init() -> nn::Init {
    nn::Init::Randn { mean: 0.0, stdev: 0.02 }
}

fn instance_norm(x: &Tensor) -> Tensor {
    x.instance_norm::<Tensor>(None, None, None, None, true, 0.1, 1e-5, false)
}

/// PReLU with a fixed slope: one kernel forward and one back. (tch's `leaky_relu` has no slope;
/// the maximum of x and slope · x took about ten passes over the tensor in its backward.)
fn leaky_relu(x: &Tensor) -> Tensor {
    x.prelu(&Tensor::full([1], f64::from(LEAKY_SLOPE), (Kind::Float, x.device())))
}

/// `x` of shape `[n, c, h, w]` → `[b, t, c, h, w]`.
fn unflatten_time(x: &Tensor, batch: i64, time: i64) -> Tensor {
    let s = x.size();
    x.view([batch, time, s[1], s[2], s[3]])
}

/// The U-Net generator, with a ConvLSTM at the bottleneck for `lstm`.
#[derive(Debug)]
pub struct TorchGenerator {
    /// Which variant.
    pub kind: ModelKind,
    /// Its configuration.
    pub config: NetConfig,
    encoder: Vec<nn::Conv2D>,
    decoder: Vec<nn::ConvTranspose2D>,
    output: nn::Conv2D,
    lstm: Option<(Tensor, Tensor)>,
}

impl TorchGenerator {
    /// Creates the variables under `path` (named `enc.i.weight`, `dec.j.weight`, `out.*`,
    /// `lstm.*`), initialised N(0, 0.02).
    pub fn new(path: &nn::Path, kind: ModelKind, config: &NetConfig) -> Self {
        let conv =
            |stride, padding, bias| nn::ConvConfig { stride, padding, bias, ws_init: gan_init(), ..Default::default() };
        let mut channels = kind.input_channels() as i64;
        let encoder = (0..config.depth)
            .map(|i| {
                let width = config.encoder_width(i) as i64;
                let layer = nn::conv2d(path / "enc" / i, channels, width, 4, conv(2, 1, false));
                channels = width;
                layer
            })
            .collect();
        let decoder = (0..config.depth - 1)
            .map(|j| {
                let (input, output) = config.decoder_channels(j);
                let c = nn::ConvTransposeConfig {
                    stride: 2,
                    padding: 1,
                    bias: false,
                    ws_init: gan_init(),
                    ..Default::default()
                };
                nn::conv_transpose2d(path / "dec" / j, input as i64, output as i64, 4, c)
            })
            .collect();
        let output = nn::conv2d(path / "out", config.output_channels_in() as i64, 1, 4, conv(1, 1, true));
        let lstm = (kind == ModelKind::Lstm).then(|| {
            let (hidden, k) = (config.lstm_hidden as i64, config.lstm_kernel as i64);
            let p = path / "lstm";
            (p.var("weight", &[4 * hidden, channels + hidden, k, k], gan_init()), p.zeros("bias", &[4 * hidden]))
        });
        Self { kind, config: config.clone(), encoder, decoder, output, lstm }
    }

    /// Encoder blocks of `[n, c, H, W]` inputs, shallowest first.
    pub fn encode(&self, x: &Tensor, train: bool) -> Vec<Tensor> {
        let mut blocks: Vec<Tensor> = Vec::with_capacity(self.encoder.len());
        for (i, conv) in self.encoder.iter().enumerate() {
            let mut y = conv.forward(blocks.last().unwrap_or(x));
            if self.config.encoder_has_norm(i) {
                y = instance_norm(&y);
            }
            y = leaky_relu(&y);
            if self.config.encoder_has_dropout(i) {
                y = y.dropout(f64::from(self.config.dropout), train);
            }
            blocks.push(y);
        }
        blocks
    }

    /// The ConvLSTM over bottlenecks `[b, t, c, h, w]` from a zero state: every step's hidden
    /// state, `[b, t, c, h, w]`. The kernel is cropped to the taps that reach data.
    fn run_lstm(&self, weight: &Tensor, bias: &Tensor, x: &Tensor) -> Tensor {
        let s = x.size();
        let (b, t, h, w) = (s[0], s[1], s[3] as usize, s[4] as usize);
        let hidden = self.config.lstm_hidden as i64;
        let k = self.config.lstm_kernel;
        let (r0, nr, c0, nc) = reachable_taps(k, h, w);
        let cropped = weight.narrow(2, r0 as i64, nr as i64).narrow(3, c0 as i64, nc as i64);
        let padding = [(k / 2 - r0) as i64, (k / 2 - c0) as i64];
        let mut state_h = Tensor::zeros([b, hidden, s[3], s[4]], (x.kind(), x.device()));
        let mut state_c = state_h.zeros_like();
        let mut outputs = Vec::with_capacity(t as usize);
        for step in 0..t {
            let input = Tensor::cat(&[x.select(1, step), state_h.shallow_clone()], 1);
            let gates = input.conv2d(&cropped, Some(bias), [1, 1], padding, [1, 1], 1).chunk(4, 1);
            let (i, f, g, o) = (gates[0].sigmoid(), gates[1].sigmoid(), gates[2].tanh(), gates[3].sigmoid());
            state_c = f * &state_c + i * g;
            state_h = o * state_c.tanh();
            outputs.push(state_h.shallow_clone());
        }
        Tensor::stack(&outputs, 1)
    }

    /// The decoder of one step: `bottleneck` and the encoder skips → tanh output `[n, 1, H, W]`.
    fn decode(&self, blocks: &[Tensor], bottleneck: &Tensor, train: bool) -> Tensor {
        let depth = self.config.depth;
        let mut x = bottleneck.shallow_clone();
        for (j, deconv) in self.decoder.iter().enumerate() {
            if j > 0 {
                x = Tensor::cat(&[&x, &blocks[depth - 1 - j]], 1);
            }
            x = instance_norm(&deconv.forward(&x)).relu();
            if j < self.config.decoder_dropout_blocks {
                x = x.dropout(f64::from(self.config.dropout), train);
            }
        }
        let x = Tensor::cat(&[&x, &blocks[0]], 1);
        let s = x.size();
        let up = x.upsample_nearest2d([2 * s[2], 2 * s[3]], None, None).constant_pad_nd([1, 0, 1, 0]);
        self.output.forward(&up).tanh()
    }

    /// The output for every step of `[b, t, c, H, W]` inputs (in [−1, 1]): `[b, t, 1, H, W]`,
    /// tanh range. Without a ConvLSTM each frame is decoded on its own. With
    /// `frozen_encoder` the encoder runs without gradients (cgan_lstm fine-tuning).
    #[allow(clippy::expect_used, reason = "depth ≥ 2")]
    pub fn forward_sequence(&self, x: &Tensor, train: bool, frozen_encoder: bool) -> Tensor {
        let s = x.size();
        let (b, t) = (s[0], s[1]);
        let flat = x.view([b * t, s[2], s[3], s[4]]);
        let blocks =
            if frozen_encoder { tch::no_grad(|| self.encode(&flat, train)) } else { self.encode(&flat, train) };
        let last = blocks.last().expect("depth ≥ 2");
        let bottleneck = match &self.lstm {
            Some((weight, bias)) => {
                let seq = self.run_lstm(weight, bias, &unflatten_time(last, b, t));
                let sz = seq.size();
                seq.view([b * t, sz[2], sz[3], sz[4]])
            }
            None => last.shallow_clone(),
        };
        unflatten_time(&self.decode(&blocks, &bottleneck, train), b, t)
    }
}

/// The PatchGAN discriminator on (intention, image, route): widths base…8·base (capped), stride
/// 2, instance norm except the first, LeakyReLU 0.2, then ZeroPad + conv → a patch grid.
#[derive(Debug)]
pub struct Discriminator {
    convs: Vec<nn::Conv2D>,
    output: nn::Conv2D,
}

impl Discriminator {
    /// Creates the variables under `path`; `input_channels` = 1 + the generator's input.
    pub fn new(path: &nn::Path, input_channels: usize, config: &NetConfig) -> Self {
        let mut channels = input_channels as i64;
        let convs = (0..4)
            .map(|i| {
                let width = config.encoder_width(i) as i64;
                let c =
                    nn::ConvConfig { stride: 2, padding: 1, bias: i == 0, ws_init: gan_init(), ..Default::default() };
                let layer = nn::conv2d(path / "conv" / i, channels, width, 4, c);
                channels = width;
                layer
            })
            .collect();
        let c = nn::ConvConfig { padding: 1, ws_init: gan_init(), ..Default::default() };
        Self { convs, output: nn::conv2d(path / "out", channels, 1, 4, c) }
    }

    /// Patch logits of `[n, c, H, W]` inputs.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let mut y = x.shallow_clone();
        for (i, conv) in self.convs.iter().enumerate() {
            y = conv.forward(&y);
            if i > 0 {
                y = instance_norm(&y);
            }
            y = leaky_relu(&y);
        }
        self.output.forward(&y.constant_pad_nd([1, 0, 1, 0]))
    }
}

/// The e2e baseline (see `net::e2e` for the layer table).
#[derive(Debug)]
pub struct TorchE2e {
    camera: Vec<(nn::Conv2D, i64)>,
    camera_fc: nn::Linear,
    route: Vec<(nn::Conv2D, i64)>,
    route_fc: nn::Linear,
    lstm_ih: nn::Linear,
    lstm_hh: nn::Linear,
    head: [nn::Linear; 2],
}

fn conv_stack(path: &nn::Path, specs: &[ConvSpec]) -> Vec<(nn::Conv2D, i64)> {
    let mut channels = 3;
    specs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let c = nn::ConvConfig { stride: s.stride as i64, ..Default::default() };
            let layer = nn::conv2d(path / i, channels, s.out_channels as i64, s.kernel as i64, c);
            channels = s.out_channels as i64;
            (layer, channels)
        })
        .collect()
}

impl TorchE2e {
    /// Creates the variables under `path` (`cam.i`, `cam_fc`, `route.i`, `route_fc`, `lstm.ih`,
    /// `lstm.hh`, `head.0`, `head.1`).
    pub fn new(path: &nn::Path, config: &NetConfig) -> Self {
        let (h, w) = (config.input_height, config.input_width);
        let linear = |name: &str, i: usize, o: usize| nn::linear(path / name, i as i64, o as i64, Default::default());
        let features = CAMERA_FEATURES + ROUTE_FEATURES;
        Self {
            camera: conv_stack(&(path / "cam"), &CAMERA_CONVS),
            camera_fc: linear("cam_fc", flattened_size(&CAMERA_CONVS, h, w), CAMERA_FEATURES),
            route: conv_stack(&(path / "route"), &ROUTE_CONVS),
            route_fc: linear("route_fc", flattened_size(&ROUTE_CONVS, h, w), ROUTE_FEATURES),
            lstm_ih: nn::linear(path / "lstm" / "ih", features as i64, 4 * LSTM_HIDDEN as i64, Default::default()),
            lstm_hh: nn::linear(path / "lstm" / "hh", LSTM_HIDDEN as i64, 4 * LSTM_HIDDEN as i64, Default::default()),
            head: [
                nn::linear(path / "head" / 0, LSTM_HIDDEN as i64, HEAD_HIDDEN as i64, Default::default()),
                nn::linear(path / "head" / 1, HEAD_HIDDEN as i64, 2, Default::default()),
            ],
        }
    }

    /// Scaled (v, ω) of the last frame of `[b, t, 3, H, W]` camera and route windows: `[b, 2]`.
    pub fn forward(&self, camera: &Tensor, route: &Tensor) -> Tensor {
        let s = camera.size();
        let (b, t) = (s[0], s[1]);
        let stack = |convs: &[(nn::Conv2D, i64)], fc: &nn::Linear, x: &Tensor| {
            let mut y = x.view([b * t, 3, s[3], s[4]]);
            for (conv, _) in convs {
                y = conv.forward(&y).relu();
            }
            fc.forward(&y.flatten(1, -1)).relu()
        };
        let features =
            Tensor::cat(&[stack(&self.camera, &self.camera_fc, camera), stack(&self.route, &self.route_fc, route)], 1)
                .view([b, t, -1]);
        let mut h = Tensor::zeros([b, LSTM_HIDDEN as i64], (Kind::Float, camera.device()));
        let mut c = h.zeros_like();
        for step in 0..t {
            let gates = (self.lstm_ih.forward(&features.select(1, step)) + self.lstm_hh.forward(&h)).chunk(4, 1);
            c = gates[1].sigmoid() * &c + gates[0].sigmoid() * gates[2].tanh();
            h = gates[3].sigmoid() * c.tanh();
        }
        self.head[1].forward(&self.head[0].forward(&h).relu())
    }
}
