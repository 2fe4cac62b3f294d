//! The portable engine's generator (docs/design.md#5-the-network): U-Net encoder, optional ConvLSTM at the
//! bottleneck, decoder with skips, tanh mapped to [0, 1]. Loads the trainer's weight files.

use rand_chacha::ChaCha8Rng;

use super::config::reachable_taps;
use super::ops::{Conv2d, ConvTranspose2d, Tensor, UpsampleConvOut, sigmoid};
use super::{ModelKind, NetConfig, NetError, Weights};

/// Slope of the encoder's LeakyReLU.
pub const LEAKY_SLOPE: f32 = 0.2;

/// One frame's encoder outputs: every block's activations, the last being the bottleneck.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// Block outputs, shallowest first.
    pub blocks: Vec<Tensor>,
}

impl Encoded {
    /// The bottleneck features.
    #[allow(clippy::expect_used, reason = "an encoding has at least two blocks")]
    pub fn bottleneck(&self) -> &Tensor {
        self.blocks.last().expect("an encoding has at least two blocks")
    }
}

/// The ConvLSTM cell: gates `i, f, g, o` from one convolution over `[x, h]` (kernel cropped to
/// the taps that reach the bottleneck).
#[derive(Debug, Clone)]
struct ConvLstm {
    gates: Conv2d,
    hidden: usize,
}

impl ConvLstm {
    /// Runs from a zero state over `inputs`; returns the last hidden state.
    #[allow(clippy::expect_used, reason = "a ConvLSTM window has at least one frame")]
    fn run(&self, inputs: &[&Tensor]) -> Tensor {
        let first = inputs.first().expect("a ConvLSTM window has at least one frame");
        let (h_rows, w_cols) = (first.height, first.width);
        let mut h = Tensor::zeros(self.hidden, h_rows, w_cols);
        let mut c = vec![0.0f32; self.hidden * h_rows * w_cols];
        for x in inputs {
            let gates = self.gates.forward(&x.concat(&h));
            let n = self.hidden * h_rows * w_cols;
            let (i, rest) = gates.data.split_at(n);
            let (f, rest) = rest.split_at(n);
            let (g, o) = rest.split_at(n);
            for k in 0..n {
                c[k] = sigmoid(f[k]) * c[k] + sigmoid(i[k]) * g[k].tanh();
                h.data[k] = sigmoid(o[k]) * c[k].tanh();
            }
        }
        h
    }
}

/// Every parameter of the generator of `kind` at `config`: name and shape, as the trainer names
/// them (`g.enc.i.weight`, `g.dec.j.weight`, `g.out.*`, `g.lstm.*`).
pub fn parameter_shapes(kind: ModelKind, config: &NetConfig) -> Vec<(String, Vec<usize>)> {
    let mut out = Vec::new();
    let mut channels = kind.input_channels();
    for i in 0..config.depth {
        out.push((format!("g.enc.{i}.weight"), vec![config.encoder_width(i), channels, 4, 4]));
        channels = config.encoder_width(i);
    }
    for j in 0..config.depth - 1 {
        let (input, output) = config.decoder_channels(j);
        out.push((format!("g.dec.{j}.weight"), vec![input, output, 4, 4]));
    }
    out.push(("g.out.weight".into(), vec![1, config.output_channels_in(), 4, 4]));
    out.push(("g.out.bias".into(), vec![1]));
    if kind == ModelKind::Lstm {
        let (hidden, k) = (config.lstm_hidden, config.lstm_kernel);
        out.push(("g.lstm.weight".into(), vec![4 * hidden, channels + hidden, k, k]));
        out.push(("g.lstm.bias".into(), vec![4 * hidden]));
    }
    out
}

/// The generator of a `basic`, `lstm` or `pix2pix` weight file.
#[derive(Debug, Clone)]
pub struct Generator {
    kind: ModelKind,
    config: NetConfig,
    encoder: Vec<Conv2d>,
    decoder: Vec<ConvTranspose2d>,
    output: UpsampleConvOut,
    lstm: Option<ConvLstm>,
}

impl Generator {
    /// Builds the generator from a weight file, checking every tensor's shape against its config.
    pub fn from_weights(weights: &Weights) -> Result<Self, NetError> {
        weights.expect_kind(&[ModelKind::Basic, ModelKind::Lstm, ModelKind::Pix2pix])?;
        let config = &weights.config;
        config.validate()?;
        let mut encoder = Vec::with_capacity(config.depth);
        let mut channels = weights.kind.input_channels();
        for i in 0..config.depth {
            let width = config.encoder_width(i);
            let shape = [width, channels, 4, 4];
            let weight = weights.get(&format!("g.enc.{i}.weight"), &shape)?.to_vec();
            encoder.push(Conv2d::new(shape, weight, None, 2, [1, 1]));
            channels = width;
        }
        let decoder = (0..config.depth - 1)
            .map(|j| {
                let (input, output) = config.decoder_channels(j);
                let weight = weights.get(&format!("g.dec.{j}.weight"), &[input, output, 4, 4])?;
                Ok(ConvTranspose2d::new(input, output, weight))
            })
            .collect::<Result<Vec<_>, NetError>>()?;
        let out_in = config.output_channels_in();
        let out_weight = weights.get("g.out.weight", &[1, out_in, 4, 4])?;
        let out_bias = weights.get("g.out.bias", &[1])?[0];
        let lstm = if weights.kind == ModelKind::Lstm {
            let (hidden, k) = (config.lstm_hidden, config.lstm_kernel);
            let shape = [4 * hidden, channels + hidden, k, k];
            let weight = weights.get("g.lstm.weight", &shape)?.to_vec();
            let bias = weights.get("g.lstm.bias", &[4 * hidden])?.to_vec();
            let (rows, cols) = config.bottleneck_size();
            let (r0, nr, c0, nc) = reachable_taps(k, rows, cols);
            let gates = Conv2d::new(shape, weight, Some(bias), 1, [k / 2, k / 2]).cropped(r0, nr, c0, nc);
            Some(ConvLstm { gates, hidden })
        } else {
            None
        };
        Ok(Self {
            kind: weights.kind,
            config: config.clone(),
            encoder,
            decoder,
            output: UpsampleConvOut::new(out_in, out_weight, out_bias),
            lstm,
        })
    }

    /// The network kind.
    pub fn kind(&self) -> ModelKind {
        self.kind
    }

    /// Its configuration.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// Frames the prediction for one frame reads: k for lstm, else 1.
    pub fn window(&self) -> usize {
        if self.lstm.is_some() { self.config.frames } else { 1 }
    }

    /// The encoder on one input (`input_channels × H × W`, values in [−1, 1]). With `dropout`
    /// the deep blocks drop as in training (the paper's setting); without, they are identity.
    pub fn encode(&self, input: &Tensor, mut dropout: Option<&mut ChaCha8Rng>) -> Encoded {
        assert_eq!(
            (input.channels, input.height, input.width),
            (self.kind.input_channels(), self.config.input_height, self.config.input_width),
            "generator input size"
        );
        let mut blocks: Vec<Tensor> = Vec::with_capacity(self.encoder.len());
        for (i, conv) in self.encoder.iter().enumerate() {
            let mut x = conv.forward(blocks.last().unwrap_or(input));
            if self.config.encoder_has_norm(i) {
                x.instance_norm();
            }
            x.leaky_relu(LEAKY_SLOPE);
            if self.config.encoder_has_dropout(i)
                && let Some(rng) = dropout.as_deref_mut()
            {
                x.dropout(self.config.dropout, rng);
            }
            blocks.push(x);
        }
        Encoded { blocks }
    }

    /// The decoder: `bottleneck` (the last block, or the ConvLSTM's output) and the skips of
    /// `encoded` → the intention probability, `1 × H × W` in [0, 1].
    pub fn decode(&self, encoded: &Encoded, bottleneck: &Tensor, mut dropout: Option<&mut ChaCha8Rng>) -> Tensor {
        let depth = self.config.depth;
        let mut x = bottleneck.clone();
        for (j, deconv) in self.decoder.iter().enumerate() {
            x = if j == 0 { deconv.forward(&x) } else { deconv.forward_concat(&[&x, &encoded.blocks[depth - 1 - j]]) };
            x.instance_norm();
            x.relu();
            if j < self.config.decoder_dropout_blocks
                && let Some(rng) = dropout.as_deref_mut()
            {
                x.dropout(self.config.dropout, rng);
            }
        }
        let mut out = self.output.forward_concat(&[&x, &encoded.blocks[0]]);
        out.tanh();
        out.data.iter_mut().for_each(|v| *v = 0.5 * (*v + 1.0));
        out
    }

    /// The bottleneck the decoder reads for the last of `window` (oldest first): the ConvLSTM
    /// run from zero over the window, or the last frame's own bottleneck without one.
    #[allow(clippy::expect_used, reason = "a window has at least one frame")]
    pub fn temporal_bottleneck(&self, window: &[&Encoded]) -> Tensor {
        let last = window.last().expect("a window has at least one frame");
        match &self.lstm {
            Some(lstm) => lstm.run(&window.iter().map(|e| e.bottleneck()).collect::<Vec<_>>()),
            None => last.bottleneck().clone(),
        }
    }

    /// The intention probability for the last of `inputs` (oldest first; one frame is enough
    /// without a ConvLSTM, and only the last `window()` are read).
    #[allow(clippy::expect_used, reason = "at least one input")]
    pub fn predict(&self, inputs: &[Tensor], mut dropout: Option<&mut ChaCha8Rng>) -> Tensor {
        let start = inputs.len().saturating_sub(self.window());
        let encoded: Vec<Encoded> = inputs[start..].iter().map(|x| self.encode(x, dropout.as_deref_mut())).collect();
        let window: Vec<&Encoded> = encoded.iter().collect();
        let bottleneck = self.temporal_bottleneck(&window);
        self.decode(window.last().expect("at least one input"), &bottleneck, dropout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_weights_of_every_generator_kind_load_and_predict_a_probability() {
        let config = NetConfig {
            input_height: 32,
            input_width: 64,
            depth: 5,
            base_width: 4,
            max_width: 16,
            lstm_hidden: 16,
            ..NetConfig::demo()
        };
        for kind in [ModelKind::Basic, ModelKind::Lstm, ModelKind::Pix2pix] {
            let generator = Generator::from_weights(&Weights::random(kind, &config, 1)).unwrap();
            let input = Tensor::from_data(kind.input_channels(), 32, 64, vec![0.25; kind.input_channels() * 32 * 64]);
            let p = generator.predict(&[input.clone(), input], None);
            assert_eq!((p.channels, p.height, p.width), (1, 32, 64));
            assert!(p.data.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }

    #[test]
    fn a_weight_file_of_another_config_is_refused_naming_the_tensor() {
        let mut weights = Weights::random(ModelKind::Basic, &NetConfig::demo(), 1);
        weights.config.base_width = 32;
        weights.config.max_width = 256;
        weights.config.lstm_hidden = 256;
        let err = Generator::from_weights(&weights).unwrap_err().to_string();
        assert!(err.contains("g.enc.0.weight") && err.contains("shape"), "{err}");
    }
}
