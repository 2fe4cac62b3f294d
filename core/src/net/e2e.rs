//! The end-to-end baseline after Hecker et al. 2018, adapted to one camera: a PilotNet-style CNN
//! per camera frame and a small CNN on the route image, features concatenated, an LSTM over the
//! k frames, a fully connected head → speed v and angular speed ω (curvature = ω / v).
//!
//! The layer table here is the one both engines build from; outputs are scaled by
//! [`SPEED_SCALE_MPS`] and [`YAW_RATE_SCALE_RAD_S`] so the regression sees values near 1.

use super::ops::{Conv2d, Linear, Tensor, sigmoid};
use super::{ModelKind, NetConfig, NetError, Weights};

/// A convolution of the baseline: output channels, kernel, stride (no padding, bias, ReLU).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvSpec {
    /// Output channels.
    pub out_channels: usize,
    /// Square kernel side.
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
}

const fn spec(out_channels: usize, kernel: usize, stride: usize) -> ConvSpec {
    ConvSpec { out_channels, kernel, stride }
}

/// PilotNet's five convolutions (widths 24, 36, 48, 64, 64) on the camera frame.
pub const CAMERA_CONVS: [ConvSpec; 5] =
    [spec(24, 5, 2), spec(36, 5, 2), spec(48, 5, 2), spec(64, 3, 1), spec(64, 3, 1)];
/// The route image's small CNN.
pub const ROUTE_CONVS: [ConvSpec; 4] = [spec(16, 5, 2), spec(32, 5, 2), spec(32, 3, 2), spec(32, 3, 2)];
/// Camera features after the fully connected layer.
pub const CAMERA_FEATURES: usize = 100;
/// Route features after the fully connected layer.
pub const ROUTE_FEATURES: usize = 64;
/// LSTM hidden size.
pub const LSTM_HIDDEN: usize = 128;
/// Hidden layer of the head.
pub const HEAD_HIDDEN: usize = 64;
/// Speed that maps to an output of 1, m/s.
pub const SPEED_SCALE_MPS: f32 = 10.0;
/// Angular speed that maps to an output of 1, rad/s.
pub const YAW_RATE_SCALE_RAD_S: f32 = 0.5;
/// Below this speed a frame's curvature ω / v is not meaningful (excluded from its metrics).
pub const MIN_CURVATURE_SPEED_MPS: f32 = 0.5;

/// Flattened size after a stack of convolutions on a `channels × h × w` input.
pub fn flattened_size(convs: &[ConvSpec], h: usize, w: usize) -> usize {
    let (mut h, mut w, mut c) = (h, w, 3);
    for conv in convs {
        h = (h - conv.kernel) / conv.stride + 1;
        w = (w - conv.kernel) / conv.stride + 1;
        c = conv.out_channels;
    }
    c * h * w
}

/// Checks a stack of convolutions leaves at least one pixel of an `h × w` input.
pub fn check_input(convs: &[ConvSpec], h: usize, w: usize) -> Result<(), NetError> {
    let (mut h, mut w) = (h, w);
    for conv in convs {
        if h < conv.kernel || w < conv.kernel {
            return Err(NetError::Config(format!(
                "input too small for the e2e baseline's {}×{} convolution",
                conv.kernel, conv.kernel
            )));
        }
        h = (h - conv.kernel) / conv.stride + 1;
        w = (w - conv.kernel) / conv.stride + 1;
    }
    Ok(())
}

/// Every parameter of the e2e network at `config`: name and shape.
pub fn parameter_shapes(config: &NetConfig) -> Vec<(String, Vec<usize>)> {
    let (h, w) = (config.input_height, config.input_width);
    let mut out = Vec::new();
    for (prefix, specs) in [("e2e.cam", &CAMERA_CONVS[..]), ("e2e.route", &ROUTE_CONVS[..])] {
        let mut channels = 3;
        for (i, s) in specs.iter().enumerate() {
            out.push((format!("{prefix}.{i}.weight"), vec![s.out_channels, channels, s.kernel, s.kernel]));
            out.push((format!("{prefix}.{i}.bias"), vec![s.out_channels]));
            channels = s.out_channels;
        }
    }
    let features = CAMERA_FEATURES + ROUTE_FEATURES;
    let linears = [
        ("e2e.cam_fc", CAMERA_FEATURES, flattened_size(&CAMERA_CONVS, h, w)),
        ("e2e.route_fc", ROUTE_FEATURES, flattened_size(&ROUTE_CONVS, h, w)),
        ("e2e.lstm.ih", 4 * LSTM_HIDDEN, features),
        ("e2e.lstm.hh", 4 * LSTM_HIDDEN, LSTM_HIDDEN),
        ("e2e.head.0", HEAD_HIDDEN, LSTM_HIDDEN),
        ("e2e.head.1", 2, HEAD_HIDDEN),
    ];
    for (name, o, i) in linears {
        out.push((format!("{name}.weight"), vec![o, i]));
        out.push((format!("{name}.bias"), vec![o]));
    }
    out
}

/// The predicted command of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    /// Speed, m/s.
    pub speed_mps: f32,
    /// Angular speed (yaw rate, positive = left), rad/s.
    pub yaw_rate_rad_s: f32,
}

impl Control {
    /// From the network's scaled outputs.
    pub fn from_outputs(outputs: [f32; 2]) -> Self {
        Self { speed_mps: outputs[0] * SPEED_SCALE_MPS, yaw_rate_rad_s: outputs[1] * YAW_RATE_SCALE_RAD_S }
    }

    /// Curvature ω / v, 1/m; `None` below [`MIN_CURVATURE_SPEED_MPS`].
    pub fn curvature_per_m(&self) -> Option<f32> {
        (self.speed_mps >= MIN_CURVATURE_SPEED_MPS).then(|| self.yaw_rate_rad_s / self.speed_mps)
    }
}

/// The portable engine's e2e network.
#[derive(Debug, Clone)]
pub struct E2eNet {
    config: NetConfig,
    camera: Vec<Conv2d>,
    camera_fc: Linear,
    route: Vec<Conv2d>,
    route_fc: Linear,
    lstm_ih: Linear,
    lstm_hh: Linear,
    head: [Linear; 2],
}

fn conv_stack(weights: &Weights, prefix: &str, specs: &[ConvSpec]) -> Result<Vec<Conv2d>, NetError> {
    let mut channels = 3;
    specs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let shape = [s.out_channels, channels, s.kernel, s.kernel];
            let weight = weights.get(&format!("{prefix}.{i}.weight"), &shape)?.to_vec();
            let bias = weights.get(&format!("{prefix}.{i}.bias"), &[s.out_channels])?.to_vec();
            channels = s.out_channels;
            Ok(Conv2d::new(shape, weight, Some(bias), s.stride, [0, 0]))
        })
        .collect()
}

fn linear(weights: &Weights, name: &str, out: usize, input: usize) -> Result<Linear, NetError> {
    let weight = weights.get(&format!("{name}.weight"), &[out, input])?.to_vec();
    let bias = weights.get(&format!("{name}.bias"), &[out])?.to_vec();
    Ok(Linear::new(out, input, weight, bias))
}

impl E2eNet {
    /// Builds the network from an `e2e` weight file.
    pub fn from_weights(weights: &Weights) -> Result<Self, NetError> {
        weights.expect_kind(&[ModelKind::E2e])?;
        let config = weights.config.clone();
        config.validate()?;
        let (h, w) = (config.input_height, config.input_width);
        check_input(&CAMERA_CONVS, h, w)?;
        check_input(&ROUTE_CONVS, h, w)?;
        let features = CAMERA_FEATURES + ROUTE_FEATURES;
        Ok(Self {
            camera: conv_stack(weights, "e2e.cam", &CAMERA_CONVS)?,
            camera_fc: linear(weights, "e2e.cam_fc", CAMERA_FEATURES, flattened_size(&CAMERA_CONVS, h, w))?,
            route: conv_stack(weights, "e2e.route", &ROUTE_CONVS)?,
            route_fc: linear(weights, "e2e.route_fc", ROUTE_FEATURES, flattened_size(&ROUTE_CONVS, h, w))?,
            lstm_ih: linear(weights, "e2e.lstm.ih", 4 * LSTM_HIDDEN, features)?,
            lstm_hh: linear(weights, "e2e.lstm.hh", 4 * LSTM_HIDDEN, LSTM_HIDDEN)?,
            head: [
                linear(weights, "e2e.head.0", HEAD_HIDDEN, LSTM_HIDDEN)?,
                linear(weights, "e2e.head.1", 2, HEAD_HIDDEN)?,
            ],
            config,
        })
    }

    /// Its configuration (input size, k).
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// One frame's features: camera CNN and route CNN, each through its fully connected layer.
    pub fn features(&self, camera: &Tensor, route: &Tensor) -> Vec<f32> {
        let stack = |convs: &[Conv2d], fc: &Linear, x: &Tensor| {
            let mut x = x.clone();
            for conv in convs {
                x = conv.forward(&x);
                x.relu();
            }
            let mut y = fc.forward(&x.data);
            y.iter_mut().for_each(|v| *v = v.max(0.0));
            y
        };
        let mut out = stack(&self.camera, &self.camera_fc, camera);
        out.extend(stack(&self.route, &self.route_fc, route));
        out
    }

    /// The command for the last of a window of per-frame features (oldest first).
    pub fn command(&self, window: &[&[f32]]) -> Control {
        let mut h = vec![0.0f32; LSTM_HIDDEN];
        let mut c = vec![0.0f32; LSTM_HIDDEN];
        for x in window {
            let a = self.lstm_ih.forward(x);
            let b = self.lstm_hh.forward(&h);
            let n = LSTM_HIDDEN;
            for k in 0..n {
                let gate = |g: usize| a[g * n + k] + b[g * n + k];
                c[k] = sigmoid(gate(1)) * c[k] + sigmoid(gate(0)) * gate(2).tanh();
                h[k] = sigmoid(gate(3)) * c[k].tanh();
            }
        }
        let mut hidden = self.head[0].forward(&h);
        hidden.iter_mut().for_each(|v| *v = v.max(0.0));
        let out = self.head[1].forward(&hidden);
        Control::from_outputs([out[0], out[1]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flattened_sizes_follow_the_valid_convolutions() {
        // 128 → 62 → 29 → 13 → 11 → 9 rows, 256 → 126 → 61 → 29 → 27 → 25 columns.
        assert_eq!(flattened_size(&CAMERA_CONVS, 128, 256), 64 * 9 * 25);
        assert!(check_input(&CAMERA_CONVS, 16, 32).is_err());
    }

    #[test]
    fn random_e2e_weights_load_and_give_a_command() {
        let config = NetConfig { input_height: 64, input_width: 128, depth: 6, ..NetConfig::demo() };
        let net = E2eNet::from_weights(&Weights::random(ModelKind::E2e, &config, 2)).unwrap();
        let x = Tensor::from_data(3, 64, 128, vec![0.1; 3 * 64 * 128]);
        let features = net.features(&x, &x);
        assert_eq!(features.len(), CAMERA_FEATURES + ROUTE_FEATURES);
        assert!(net.command(&[&features, &features]).speed_mps.is_finite());
    }

    #[test]
    fn curvature_is_undefined_when_nearly_stopped() {
        assert_eq!(Control { speed_mps: 0.2, yaw_rate_rad_s: 0.1 }.curvature_per_m(), None);
        assert_eq!(Control::from_outputs([1.0, 0.2]).curvature_per_m(), Some(0.01));
    }
}
