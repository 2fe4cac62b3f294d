//! The shape of the intention network (docs/design.md#5-the-network): input size, widths, depth, dropout and the
//! ConvLSTM, with the paper's configuration and the small one the demo weights use.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::NetError;

/// Which network a weight file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// cGAN generator on camera + route (6 channels), one frame at a time.
    Basic,
    /// `Basic` with a ConvLSTM at the bottleneck over the last k frames.
    Lstm,
    /// The same generator without the route channels (3 channels): the no-route control.
    Pix2pix,
    /// End-to-end baseline after Hecker et al. 2018: camera + route frames → (v, ω).
    E2e,
}

impl ModelKind {
    /// Every kind, in the order the CLI lists them.
    pub const ALL: [ModelKind; 4] = [ModelKind::Basic, ModelKind::Lstm, ModelKind::Pix2pix, ModelKind::E2e];

    /// The name used on the command line and in weight files.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Basic => "basic",
            ModelKind::Lstm => "lstm",
            ModelKind::Pix2pix => "pix2pix",
            ModelKind::E2e => "e2e",
        }
    }

    /// Channels of the generator's input: camera RGB, plus route RGB unless pix2pix.
    pub fn input_channels(self) -> usize {
        match self {
            ModelKind::Pix2pix => 3,
            _ => 6,
        }
    }

    /// Whether the network reads a window of k frames rather than one.
    pub fn is_sequential(self) -> bool {
        matches!(self, ModelKind::Lstm | ModelKind::E2e)
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ModelKind {
    type Err = NetError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ModelKind::ALL
            .into_iter()
            .find(|kind| kind.name() == s)
            .ok_or_else(|| NetError::Config(format!("unknown model '{s}' (expected basic, lstm, pix2pix or e2e)")))
    }
}

/// Shape of the generator (and of the e2e baseline's input); see docs/design.md#5-the-network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// Input rows the camera and route images are resized to.
    pub input_height: usize,
    /// Input columns.
    pub input_width: usize,
    /// Width of the first encoder block; each block doubles it up to `max_width`.
    pub base_width: usize,
    /// Widest encoder block (paper: 512).
    pub max_width: usize,
    /// Encoder blocks; the bottleneck is input / 2^depth (1×2 in both presets).
    pub depth: usize,
    /// Dropout probability of the encoder's deep blocks and the decoder's first three.
    pub dropout: f32,
    /// Encoder blocks (counted from 1) from which dropout applies (paper: 4, i.e. blocks 4–7).
    pub encoder_dropout_from: usize,
    /// Decoder blocks (from the bottleneck) with dropout (paper: 3).
    pub decoder_dropout_blocks: usize,
    /// Hidden channels of the ConvLSTM (must equal the bottleneck width so cgan_lstm reuses
    /// cgan_basic's decoder).
    pub lstm_hidden: usize,
    /// Kernel size of the ConvLSTM's gate convolution (odd; padding keeps the size).
    pub lstm_kernel: usize,
    /// Frames in one ConvLSTM / e2e window (k).
    pub frames: usize,
}

impl NetConfig {
    /// The paper's configuration: 128×256, widths 64…512, 7 down blocks, ConvLSTM 512 / k5.
    pub fn paper() -> Self {
        Self {
            input_height: 128,
            input_width: 256,
            base_width: 64,
            max_width: 512,
            depth: 7,
            dropout: 0.5,
            encoder_dropout_from: 4,
            decoder_dropout_blocks: 3,
            lstm_hidden: 512,
            lstm_kernel: 5,
            frames: 4,
        }
    }

    /// The shipped demo weights' configuration: trains on two CPU cores and runs live. The input
    /// keeps the paper's 128 rows (a turn 10–25 m ahead spans ~20 → 8 rows; at 64 rows ~10 → 4,
    /// see ARCHITECTURE.md); width 16 → widths 16…128; a 3×3 ConvLSTM, which on the 1×2
    /// bottleneck reaches exactly the taps a 5×5 one does, at 36 % of its weights. Dropout only
    /// in the decoder's first three blocks, none in the encoder: the route can only reach the
    /// output through the deep blocks, and at 128 channels the paper's 50 % dropout there
    /// held training back (same data and batches: L1 0.059 against 0.043 after two epochs,
    /// branch-following 54.2 % against 56.7 %; ARCHITECTURE.md).
    pub fn demo() -> Self {
        Self {
            base_width: 16,
            max_width: 128,
            encoder_dropout_from: 8,
            lstm_hidden: 128,
            lstm_kernel: 3,
            ..Self::paper()
        }
    }

    /// A preset by name (`paper` or `demo`).
    pub fn preset(name: &str) -> Result<Self, NetError> {
        match name {
            "paper" => Ok(Self::paper()),
            "demo" => Ok(Self::demo()),
            _ => Err(NetError::Config(format!("unknown preset '{name}' (expected paper or demo)"))),
        }
    }

    /// Width of encoder block `i` (0-based).
    pub fn encoder_width(&self, i: usize) -> usize {
        (self.base_width << i.min(20)).min(self.max_width)
    }

    /// Input and output channels of decoder block `j` (0 at the bottleneck): the first reads the
    /// bottleneck, the others the previous block concatenated with the encoder's skip.
    pub fn decoder_channels(&self, j: usize) -> (usize, usize) {
        let input =
            if j == 0 { self.encoder_width(self.depth - 1) } else { 2 * self.encoder_width(self.depth - 1 - j) };
        (input, self.encoder_width(self.depth - 2 - j))
    }

    /// Input channels of the output layer: the last decoder block and the first encoder block.
    pub fn output_channels_in(&self) -> usize {
        2 * self.encoder_width(0)
    }

    /// Whether encoder block `i` (0-based) has instance norm: all but the first and the last.
    pub fn encoder_has_norm(&self, i: usize) -> bool {
        i != 0 && i != self.depth - 1
    }

    /// Whether encoder block `i` (0-based) has dropout.
    pub fn encoder_has_dropout(&self, i: usize) -> bool {
        i + 1 >= self.encoder_dropout_from
    }

    /// Rows and columns of the bottleneck.
    pub fn bottleneck_size(&self) -> (usize, usize) {
        (self.input_height >> self.depth, self.input_width >> self.depth)
    }

    /// Checks the sizes fit together; every constructor of a network calls it.
    pub fn validate(&self) -> Result<(), NetError> {
        let fail = |msg: String| Err(NetError::Config(msg));
        if self.depth < 2 || self.depth > 10 {
            return fail(format!("depth {} is outside 2…10", self.depth));
        }
        let step = 1usize << self.depth;
        if self.input_height == 0
            || self.input_width == 0
            || !self.input_height.is_multiple_of(step)
            || !self.input_width.is_multiple_of(step)
        {
            return fail(format!(
                "input {}×{} is not a positive multiple of 2^depth = {step}",
                self.input_height, self.input_width
            ));
        }
        if self.base_width == 0 || self.max_width < self.base_width {
            return fail(format!("widths {}…{} are not increasing", self.base_width, self.max_width));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return fail(format!("dropout {} is outside [0, 1)", self.dropout));
        }
        let bottleneck = self.encoder_width(self.depth - 1);
        if self.lstm_hidden != bottleneck {
            return fail(format!("lstm_hidden {} differs from the bottleneck width {bottleneck}", self.lstm_hidden));
        }
        if self.lstm_kernel == 0 || self.lstm_kernel.is_multiple_of(2) {
            return fail(format!("lstm_kernel {} is not odd", self.lstm_kernel));
        }
        if self.frames == 0 || self.frames > 64 {
            return fail(format!("frames {} is outside 1…64", self.frames));
        }
        Ok(())
    }

    /// Reads a config from TOML text, validated.
    pub fn from_toml(text: &str) -> Result<Self, NetError> {
        let config: Self = toml::from_str(text).map_err(|e| NetError::Config(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// The config as TOML text (what weight files carry in their metadata).
    #[allow(clippy::expect_used, reason = "a NetConfig always serializes")]
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a NetConfig always serializes")
    }
}

/// Rows and columns of the ConvLSTM kernel that can reach data on an `h`×`w` bottleneck with
/// "same" padding: `(first_row, rows, first_col, cols)`. On the paper's 1×2 bottleneck a 5×5
/// kernel only reaches taps [2, 1..4), 88 % of its weights never touch data (docs/design.md#5-the-network).
pub fn reachable_taps(kernel: usize, h: usize, w: usize) -> (usize, usize, usize, usize) {
    let pad = kernel / 2;
    let span = |n: usize| {
        let first = pad.saturating_sub(n - 1);
        let last = (pad + n - 1).min(kernel - 1);
        (first, last - first + 1)
    };
    let (row0, rows) = span(h);
    let (col0, cols) = span(w);
    (row0, rows, col0, cols)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_keep_a_one_by_two_bottleneck() {
        for config in [NetConfig::paper(), NetConfig::demo()] {
            config.validate().unwrap();
            assert_eq!(config.bottleneck_size(), (1, 2));
        }
        let paper = NetConfig::paper();
        let widths: Vec<usize> = (0..paper.depth).map(|i| paper.encoder_width(i)).collect();
        assert_eq!(widths, [64, 128, 256, 512, 512, 512, 512]);
        assert_eq!(paper.decoder_channels(0), (512, 512));
        assert_eq!(paper.decoder_channels(5), (256, 64));
        assert_eq!(paper.output_channels_in(), 128);
    }

    #[test]
    fn config_round_trips_through_toml() {
        let config = NetConfig::demo();
        assert_eq!(NetConfig::from_toml(&config.to_toml()).unwrap(), config);
    }

    #[test]
    fn bad_configs_are_rejected_with_the_reason() {
        let odd = NetConfig { input_height: 100, ..NetConfig::demo() };
        assert!(odd.validate().unwrap_err().to_string().contains("multiple of 2^depth"));
        let hidden = NetConfig { lstm_hidden: 7, ..NetConfig::demo() };
        assert!(hidden.validate().unwrap_err().to_string().contains("bottleneck width"));
        let even = NetConfig { lstm_kernel: 4, ..NetConfig::demo() };
        assert!(even.validate().is_err());
        assert!(NetConfig::from_toml("input_height = 'tall'").is_err());
        assert!("vgg".parse::<ModelKind>().is_err());
    }

    #[test]
    fn reachable_taps_of_a_five_kernel_on_one_by_two_are_row_two_cols_one_to_three() {
        assert_eq!(reachable_taps(5, 1, 2), (2, 1, 1, 3));
        assert_eq!(reachable_taps(5, 8, 8), (0, 5, 0, 5));
        assert_eq!(reachable_taps(3, 1, 1), (1, 1, 1, 1));
        // On the 1×2 bottleneck 3×3 and 5×5 reach the same 1×3 window (centre row, offsets −1…1).
        let (k3, k5) = (reachable_taps(3, 1, 2), reachable_taps(5, 1, 2));
        assert_eq!((k3.1, k3.3, k3.0 as i64 - 1, k3.2 as i64 - 1), (k5.1, k5.3, k5.0 as i64 - 2, k5.2 as i64 - 2));
    }
}
