//! The portable engine's kernels: a CHW tensor of one image and the layers the generator and
//! the e2e baseline use, with convolutions lowered to `gemm` (pure Rust, SIMD, native and wasm).
//!
//! Transposed convolutions run as four per-phase 2×2 convolutions and the generator's last
//! layer (upsample → pad → conv to one channel) as one gemm on the low-resolution input plus a
//! 16-tap gather; both give the same numbers as the direct forms (tests below). The decoder and
//! output layers read the U-Net's `[x, skip]` in place instead of a concatenated copy; tanh and
//! instance norm are vectorisable (a rational tanh, f32 lane sums).

use rand::Rng;

/// One image's activations: `channels × height × width`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    /// Channels.
    pub channels: usize,
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Values, `data[(c * height + y) * width + x]`.
    pub data: Vec<f32>,
}

impl Tensor {
    /// A tensor of zeros.
    pub fn zeros(channels: usize, height: usize, width: usize) -> Self {
        Self { channels, height, width, data: vec![0.0; channels * height * width] }
    }

    /// A tensor from its values; panics when the length does not match (a programming error).
    pub fn from_data(channels: usize, height: usize, width: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), channels * height * width, "tensor data length");
        Self { channels, height, width, data }
    }

    /// Values of one pixel per channel plane.
    pub fn plane_len(&self) -> usize {
        self.height * self.width
    }

    /// One channel's plane.
    pub fn plane(&self, c: usize) -> &[f32] {
        let n = self.plane_len();
        &self.data[c * n..(c + 1) * n]
    }

    /// Channel-wise concatenation (the U-Net skip, the ConvLSTM's `[x, h]`).
    pub fn concat(&self, other: &Tensor) -> Tensor {
        assert_eq!((self.height, self.width), (other.height, other.width), "concat sizes");
        let mut data = Vec::with_capacity(self.data.len() + other.data.len());
        data.extend_from_slice(&self.data);
        data.extend_from_slice(&other.data);
        Tensor::from_data(self.channels + other.channels, self.height, self.width, data)
    }

    /// `max(x, slope·x)` in place.
    pub fn leaky_relu(&mut self, slope: f32) {
        self.data.iter_mut().for_each(|v| *v = v.max(*v * slope));
    }

    /// `max(x, 0)` in place.
    pub fn relu(&mut self) {
        self.data.iter_mut().for_each(|v| *v = v.max(0.0));
    }

    /// `tanh` in place ([`fast_tanh`]).
    pub fn tanh(&mut self) {
        self.data.iter_mut().for_each(|v| *v = fast_tanh(*v));
    }

    /// Instance normalisation without affine parameters (PyTorch `InstanceNorm2d`, eps 1e-5):
    /// each channel to zero mean and unit (biased) variance over its plane, channels in parallel
    /// when the tensor is large.
    pub fn instance_norm(&mut self) {
        let n = self.plane_len();
        if n == 0 {
            return;
        }
        let normalise = |plane: &mut [f32]| {
            let mean = (lane_sum(plane, |v| v) / n as f64) as f32;
            let var = lane_sum(plane, |v| (v - mean) * (v - mean)) / n as f64;
            let scale = (1.0 / (var + 1e-5).sqrt()) as f32;
            plane.iter_mut().for_each(|v| *v = (*v - mean) * scale);
        };
        #[cfg(feature = "parallel")]
        if self.data.len() >= 1 << 15 {
            use rayon::prelude::*;
            self.data.par_chunks_exact_mut(n).for_each(normalise);
            return;
        }
        self.data.chunks_exact_mut(n).for_each(normalise);
    }

    /// Inverted dropout (zero with probability `p`, scale the rest by 1 / (1 − p)), as the
    /// trainer's `dropout(train = true)`.
    pub fn dropout(&mut self, p: f32, rng: &mut impl Rng) {
        let keep_scale = 1.0 / (1.0 - p);
        self.data.iter_mut().for_each(|v| *v = if rng.random::<f32>() < p { 0.0 } else { *v * keep_scale });
    }
}

/// `Σ f(v)` over `values` in 16 f32 lanes (vectorised), the lanes and the tail added in f64:
/// each lane sums a 16th of the values, so a plane of 8,192 stays within ~1e-6 relative.
fn lane_sum(values: &[f32], f: impl Fn(f32) -> f32) -> f64 {
    const LANES: usize = 16;
    let mut lanes = [0.0f32; LANES];
    let chunks = values.chunks_exact(LANES);
    let tail = chunks.remainder();
    for chunk in chunks {
        for (acc, &v) in lanes.iter_mut().zip(chunk) {
            *acc += f(v);
        }
    }
    lanes.iter().map(|&v| f64::from(v)).sum::<f64>() + tail.iter().map(|&v| f64::from(f(v))).sum::<f64>()
}

/// `tanh` by the rational approximation of Eigen's `generic_fast_tanh_float` (a degree-13 odd
/// polynomial over a degree-6 even one, clamped to ±7.905 where f32 tanh is ±1): branch-free,
/// so loops over it vectorise, within 1e-6 of the exact value (test below). The exact
/// `f32::tanh` took ~0.3 ms of the generator's output layer per frame at the demo config.
pub fn fast_tanh(x: f32) -> f32 {
    const ALPHA: [f32; 7] =
        [4.893_524_6e-3, 6.372_619_3e-4, 1.485_722_4e-5, 5.122_297e-8, -8.604_672e-11, 2.000_188e-13, -2.760_768_5e-16];
    const BETA: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347e-4, 1.198_258_4e-6];
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let p = ALPHA.iter().rev().fold(0.0, |acc, &a| acc * x2 + a) * x;
    let q = BETA.iter().rev().fold(0.0, |acc, &b| acc * x2 + b);
    p / q
}

/// Channels, rows and columns of the channel-wise concatenation of `parts` (all one size).
#[allow(clippy::expect_used, reason = "at least one input")]
fn concat_size(parts: &[&Tensor]) -> (usize, usize, usize) {
    let first = parts.first().expect("at least one input");
    assert!(parts.iter().all(|p| (p.height, p.width) == (first.height, first.width)), "concat sizes");
    (parts.iter().map(|p| p.channels).sum(), first.height, first.width)
}

thread_local! {
    /// Scratch for a gemm's right-hand side that is written whole before it is read: reused
    /// from layer to layer and frame to frame, so it is neither allocated nor zeroed each time.
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `f` on `len` values of this thread's scratch (what an earlier call left there: `f` writes
/// every value before it reads it).
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f32]) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buffer) => {
            if buffer.len() < len {
                buffer.resize(len, 0.0);
            }
            f(&mut buffer[..len])
        }
        // In use further up this thread's stack (a task run while it waits on another): a
        // buffer of its own.
        Err(_) => f(&mut vec![0.0; len]),
    })
}

/// `out (m×n) = a (m×k) · b (k×n)`, all row-major, on threads when the product is large enough.
pub fn matmul(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], out: &mut [f32]) {
    assert!(a.len() == m * k && b.len() == k * n, "matmul sizes");
    gemm_rows(m, n, k, Strided { data: a, row_stride: k }, Strided { data: b, row_stride: n }, out, false, true);
}

/// A row-major matrix whose row `r` starts at `data[r·row_stride]`; rows may overlap (shifted
/// views of one padded image) or skip columns (a block of a wider matrix).
#[derive(Debug, Clone, Copy)]
struct Strided<'a> {
    data: &'a [f32],
    row_stride: usize,
}

/// `out (m×n) (+)= A (m×k) · B (k×n)`, added to `out` when `accumulate`.
#[allow(clippy::too_many_arguments)]
fn gemm_rows(
    m: usize,
    n: usize,
    k: usize,
    a: Strided<'_>,
    b: Strided<'_>,
    out: &mut [f32],
    accumulate: bool,
    threads: bool,
) {
    assert!(out.len() == m * n, "matmul sizes");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            out.fill(0.0);
        }
        return;
    }
    assert!(a.data.len() >= (m - 1) * a.row_stride + k, "matmul left-hand side too short");
    assert!(b.data.len() >= (k - 1) * b.row_stride + n, "matmul right-hand side too short");
    // SAFETY: every element `a[i·a_row_stride + r]` with i < m, r < k lies inside `a`, every
    // `b[r·b_row_stride + j]` with r < k, j < n inside `b` (asserted), `out` holds the m×n
    // row-major matrix (asserted) and does not alias the inputs (&mut).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.data.as_ptr(),
            1,
            a.row_stride as isize,
            b.data.as_ptr(),
            1,
            b.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            if threads { parallelism(m * n * k) } else { gemm::Parallelism::None },
        );
    }
}

/// Threads for one gemm: small products stay on the calling thread.
fn parallelism(work: usize) -> gemm::Parallelism {
    #[cfg(feature = "parallel")]
    if work >= 1 << 18 {
        return gemm::Parallelism::Rayon(0);
    }
    let _ = work;
    gemm::Parallelism::None
}

/// Lowers a convolution's input to columns: row `(c, ty, tx)`, column `(oy, ox)` holds
/// `x[c][oy·stride + offsets_y[ty]][ox·stride + offsets_x[tx]]`, zero outside the image.
/// Channels are lowered in parallel (the gemm after it is too).
#[allow(clippy::expect_used, reason = "im2col rows")]
fn im2col(x: &Tensor, stride: usize, offsets_y: &[isize], offsets_x: &[isize], out_h: usize, out_w: usize) -> Vec<f32> {
    let n = out_h * out_w;
    let per_channel = offsets_y.len() * offsets_x.len() * n;
    let mut cols = vec![0.0f32; x.channels * per_channel];
    let fill = |(c, rows): (usize, &mut [f32])| {
        let plane = x.plane(c);
        let mut rows = rows.chunks_exact_mut(n);
        for &dy in offsets_y {
            for &dx in offsets_x {
                let row = rows.next().expect("im2col rows");
                for oy in 0..out_h {
                    let iy = (oy * stride) as isize + dy;
                    if iy < 0 || iy >= x.height as isize {
                        continue;
                    }
                    let src = &plane[iy as usize * x.width..(iy as usize + 1) * x.width];
                    let dst = &mut row[oy * out_w..(oy + 1) * out_w];
                    // Columns whose source lies inside the image: ox ∈ [lo, hi).
                    let lo = if dx < 0 { ((-dx) as usize).div_ceil(stride) } else { 0 };
                    let hi = ((x.width as isize - dx).max(0) as usize).div_ceil(stride).min(out_w);
                    if lo >= hi {
                        continue;
                    }
                    if stride == 1 {
                        let start = (lo as isize + dx) as usize;
                        dst[lo..hi].copy_from_slice(&src[start..start + (hi - lo)]);
                    } else {
                        for (ox, d) in dst.iter_mut().enumerate().take(hi).skip(lo) {
                            *d = src[((ox * stride) as isize + dx) as usize];
                        }
                    }
                }
            }
        }
    };
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        cols.par_chunks_exact_mut(per_channel.max(1)).enumerate().for_each(fill);
    }
    #[cfg(not(feature = "parallel"))]
    cols.chunks_exact_mut(per_channel.max(1)).enumerate().for_each(fill);
    cols
}

/// A 2-D convolution with optional bias; weights in PyTorch's `[out, in, kh, kw]` layout.
#[derive(Debug, Clone)]
pub struct Conv2d {
    out_channels: usize,
    in_channels: usize,
    kernel_h: usize,
    kernel_w: usize,
    stride: usize,
    pad_h: usize,
    pad_w: usize,
    weight: Vec<f32>,
    bias: Option<Vec<f32>>,
    /// For the U-Net's `k4, s2, p1` convolutions: the weights as `[out, (in, dy, dx, ry, rx)]`,
    /// the polyphase form's gemm (see [`Conv2d::forward_polyphase`]).
    polyphase: Option<Vec<f32>>,
}

impl Conv2d {
    /// A convolution from PyTorch-layout weights `[out, in, kh, kw]`, symmetric padding.
    pub fn new(shape: [usize; 4], weight: Vec<f32>, bias: Option<Vec<f32>>, stride: usize, pad: [usize; 2]) -> Self {
        let [out_channels, in_channels, kernel_h, kernel_w] = shape;
        assert_eq!(weight.len(), shape.iter().product::<usize>(), "conv weight length");
        assert!(bias.as_ref().is_none_or(|b| b.len() == out_channels), "conv bias length");
        let polyphase = (kernel_h == 4 && kernel_w == 4 && stride == 2 && pad == [1, 1]).then(|| {
            // Column (c, tap (dy, dx), ry, rx) ← kernel element (2·dy + ry, 2·dx + rx).
            let mut m = Vec::with_capacity(weight.len());
            for oc in 0..out_channels {
                for ic in 0..in_channels {
                    for tap in 0..4 {
                        let (dy, dx) = (tap / 2, tap % 2);
                        for ry in 0..2 {
                            for rx in 0..2 {
                                m.push(weight[((oc * in_channels + ic) * 4 + 2 * dy + ry) * 4 + 2 * dx + rx]);
                            }
                        }
                    }
                }
            }
            m
        });
        Self {
            out_channels,
            in_channels,
            kernel_h,
            kernel_w,
            stride,
            pad_h: pad[0],
            pad_w: pad[1],
            weight,
            bias,
            polyphase,
        }
    }

    /// The same convolution restricted to kernel rows `row0..row0 + rows` and columns
    /// `col0..col0 + cols`, padding reduced to match: identical output wherever the dropped taps
    /// only ever meet padding (the ConvLSTM on a 1×2 bottleneck, docs/design.md#5-the-network).
    pub fn cropped(&self, row0: usize, rows: usize, col0: usize, cols: usize) -> Self {
        assert!(
            row0 + rows <= self.kernel_h && col0 + cols <= self.kernel_w && row0 <= self.pad_h && col0 <= self.pad_w
        );
        let mut weight = Vec::with_capacity(self.out_channels * self.in_channels * rows * cols);
        for oc_ic in 0..self.out_channels * self.in_channels {
            let taps = &self.weight[oc_ic * self.kernel_h * self.kernel_w..][..self.kernel_h * self.kernel_w];
            for ky in row0..row0 + rows {
                weight.extend_from_slice(&taps[ky * self.kernel_w + col0..ky * self.kernel_w + col0 + cols]);
            }
        }
        Self {
            kernel_h: rows,
            kernel_w: cols,
            pad_h: self.pad_h - row0,
            pad_w: self.pad_w - col0,
            weight,
            polyphase: None,
            ..self.clone()
        }
    }

    /// Output channels.
    pub fn out_channels(&self) -> usize {
        self.out_channels
    }

    /// Output rows and columns for an `h`×`w` input.
    pub fn output_size(&self, h: usize, w: usize) -> (usize, usize) {
        ((h + 2 * self.pad_h - self.kernel_h) / self.stride + 1, (w + 2 * self.pad_w - self.kernel_w) / self.stride + 1)
    }

    /// The convolution of `x`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        assert_eq!(x.channels, self.in_channels, "conv input channels");
        let mut out = match &self.polyphase {
            Some(taps) if x.height.is_multiple_of(2) && x.width.is_multiple_of(2) => self.forward_polyphase(x, taps),
            _ => self.forward_im2col(x),
        };
        if let Some(bias) = &self.bias {
            let n = out.plane_len();
            for (plane, b) in out.data.chunks_exact_mut(n).zip(bias) {
                plane.iter_mut().for_each(|v| *v += b);
            }
        }
        out
    }

    /// `k4, s2, p1` on an even-sized input. The zero-padded input split by row and column
    /// parity, `q[(c, ry, rx)][a][b] = padded[c][2a + ry][2b + rx]` (`a ≤ H/2`, `b ≤ W/2`), turns
    /// the convolution into a stride-1 2×2 one on 4·C planes: `out[oy][ox] = Σ_{dy, dx} W_(dy,dx)
    /// · q[·][oy + dy][ox + dx]`. With the planes flat and one column wider than the output, a
    /// tap's shift is one offset `dy·(W/2 + 1) + dx` into every plane, so the gemm's columns are
    /// built by 16·C contiguous copies (im2col's strided gather happens once, in the split); the
    /// extra column is computed and dropped.
    fn forward_polyphase(&self, x: &Tensor, taps: &[f32]) -> Tensor {
        let n = (x.height / 2) * (x.width / 2 + 1);
        with_scratch(16 * x.channels * n, |cols| self.polyphase_gemm(x, taps, cols))
    }

    /// [`Conv2d::forward_polyphase`] with its gemm's columns in `cols` (each value written
    /// before it is read).
    fn polyphase_gemm(&self, x: &Tensor, taps: &[f32], cols: &mut [f32]) -> Tensor {
        let (h, w) = (x.height, x.width);
        let (out_h, out_w) = (h / 2, w / 2);
        let (grid_h, grid_w) = (out_h + 1, out_w + 1);
        // One spare value per plane: the dropped column's last tap reads one past the grid.
        let plane_len = grid_h * grid_w + 1;
        let n = out_h * grid_w;
        let mut q = vec![0.0f32; 4 * x.channels * plane_len];
        let lower = |((c, planes), cols): ((usize, &mut [f32]), &mut [f32])| {
            let src = x.plane(c);
            for (phase, dst) in planes.chunks_exact_mut(plane_len).enumerate() {
                let (ry, rx) = (phase / 2, phase % 2);
                // Grid row a holds input row 2a + ry − 1, grid column b input column 2b + rx − 1.
                for a in (1 - ry)..(out_h + 1 - ry) {
                    let row = &src[(2 * a + ry - 1) * w..][..w];
                    let dst = &mut dst[a * grid_w + 1 - rx..][..out_w];
                    for (b, d) in dst.iter_mut().enumerate() {
                        *d = row[2 * b + 1 - rx];
                    }
                }
            }
            // Rows (tap, c, ry, rx) of the gemm's right-hand side, this channel's 16.
            for (row, dst) in cols.chunks_exact_mut(n).enumerate() {
                let (tap, phase) = (row / 4, row % 4);
                let offset = (tap / 2) * grid_w + tap % 2;
                dst.copy_from_slice(&planes[phase * plane_len + offset..][..n]);
            }
        };
        #[cfg(feature = "parallel")]
        {
            use rayon::prelude::*;
            q.par_chunks_exact_mut(4 * plane_len).enumerate().zip(cols.par_chunks_exact_mut(16 * n)).for_each(lower);
        }
        #[cfg(not(feature = "parallel"))]
        q.chunks_exact_mut(4 * plane_len).enumerate().zip(cols.chunks_exact_mut(16 * n)).for_each(lower);

        let mut grid = vec![0.0f32; self.out_channels * n];
        matmul(self.out_channels, n, 16 * x.channels, taps, cols, &mut grid);
        let mut out = Tensor::zeros(self.out_channels, out_h, out_w);
        for (dst, src) in out.data.chunks_exact_mut(out_w).zip(grid.chunks_exact(grid_w)) {
            dst.copy_from_slice(&src[..out_w]);
        }
        out
    }

    /// Any convolution, lowered by im2col to one gemm.
    fn forward_im2col(&self, x: &Tensor) -> Tensor {
        let (out_h, out_w) = self.output_size(x.height, x.width);
        let offsets = |k: usize, pad: usize| (0..k).map(|t| t as isize - pad as isize).collect::<Vec<_>>();
        let cols = im2col(
            x,
            self.stride,
            &offsets(self.kernel_h, self.pad_h),
            &offsets(self.kernel_w, self.pad_w),
            out_h,
            out_w,
        );
        let mut out = Tensor::zeros(self.out_channels, out_h, out_w);
        let k = self.in_channels * self.kernel_h * self.kernel_w;
        matmul(self.out_channels, out_h * out_w, k, &self.weight, &cols, &mut out.data);
        out
    }
}

/// `ConvTranspose2d(k = 4, stride 2, padding 1, no bias)`: doubles the size. Run as four 2×2
/// convolutions, one per output phase (row parity, column parity), each as four gemms (one per
/// tap) reading the zero-padded input in place: with the planes flat and two columns wider than
/// the input, a tap's shift is one offset into every plane; the padding columns are computed and
/// dropped.
#[derive(Debug, Clone)]
pub struct ConvTranspose2d {
    out_channels: usize,
    in_channels: usize,
    /// Per phase `2·py + px` and tap `2·ty + tx`: the `[out, in]` weight matrix.
    taps: [[Vec<f32>; 4]; 4],
}

/// For output parity 0 the taps are kernel rows 3 and 1 at input offsets −1 and 0; for parity 1
/// rows 2 and 0 at offsets 0 and +1 (from `oy = 2·iy − 1 + ky`).
const PHASE_TAPS: [[(usize, isize); 2]; 2] = [[(3, -1), (1, 0)], [(2, 0), (0, 1)]];

impl ConvTranspose2d {
    /// From PyTorch-layout weights `[in, out, 4, 4]`.
    pub fn new(in_channels: usize, out_channels: usize, weight: &[f32]) -> Self {
        assert_eq!(weight.len(), in_channels * out_channels * 16, "conv-transpose weight length");
        let tap = |p: usize, t: usize| {
            let (ky, kx) = (PHASE_TAPS[p / 2][t / 2].0, PHASE_TAPS[p % 2][t % 2].0);
            let mut m = Vec::with_capacity(out_channels * in_channels);
            for oc in 0..out_channels {
                for ic in 0..in_channels {
                    m.push(weight[((ic * out_channels + oc) * 4 + ky) * 4 + kx]);
                }
            }
            m
        };
        let phase = |p: usize| [tap(p, 0), tap(p, 1), tap(p, 2), tap(p, 3)];
        Self { out_channels, in_channels, taps: [phase(0), phase(1), phase(2), phase(3)] }
    }

    /// The transposed convolution of `x`: `2h × 2w`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_concat(&[x])
    }

    /// The transposed convolution of the channel-wise concatenation of `parts` (the U-Net's
    /// `[x, skip]`), read in place: each part is copied once, into the padded planes.
    pub fn forward_concat(&self, parts: &[&Tensor]) -> Tensor {
        let (channels, h, w) = concat_size(parts);
        assert_eq!(channels, self.in_channels, "conv-transpose input channels");
        let row = w + 2;
        // Two spare values per plane: the dropped columns' last taps read past the padded image.
        let plane_len = (h + 2) * row + 2;
        let mut padded = vec![0.0f32; channels * plane_len];
        let sources = parts.iter().flat_map(|part| part.data.chunks_exact(h * w));
        for (dst, src) in padded.chunks_exact_mut(plane_len).zip(sources) {
            for (dst, src) in dst[row + 1..].chunks_mut(row).zip(src.chunks_exact(w)) {
                dst[..w].copy_from_slice(src);
            }
        }
        let n = h * row;
        // The four phases are independent: one task each, gemm on the task's thread.
        let phase = |p: usize| {
            let mut grid = vec![0.0f32; self.out_channels * n];
            for (t, weights) in self.taps[p].iter().enumerate() {
                let (dy, dx) = (PHASE_TAPS[p / 2][t / 2].1, PHASE_TAPS[p % 2][t % 2].1);
                let offset = ((1 + dy) as usize) * row + (1 + dx) as usize;
                gemm_rows(
                    self.out_channels,
                    n,
                    channels,
                    Strided { data: weights, row_stride: channels },
                    Strided { data: &padded[offset..], row_stride: plane_len },
                    &mut grid,
                    t > 0,
                    false,
                );
            }
            grid
        };
        #[cfg(feature = "parallel")]
        let phases: Vec<Vec<f32>> = {
            use rayon::prelude::*;
            (0..4).into_par_iter().map(phase).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let phases: Vec<Vec<f32>> = (0..4).map(phase).collect();
        let mut out = Tensor::zeros(self.out_channels, 2 * h, 2 * w);
        for (p, grid) in phases.iter().enumerate() {
            let (py, px) = (p / 2, p % 2);
            for (oc_iy, src) in grid.chunks_exact(row).enumerate() {
                let (oc, iy) = (oc_iy / h, oc_iy % h);
                let dst = &mut out.data[(oc * 2 * h + 2 * iy + py) * 2 * w..][..2 * w];
                for (d, v) in dst[px..].iter_mut().step_by(2).zip(&src[..w]) {
                    *d = *v;
                }
            }
        }
        out
    }
}

/// The generator's output layer: `Upsample(×2, nearest) → ZeroPad(1, 0, 1, 0) → Conv2d(c → 1,
/// k4, p1) + bias`, before tanh. The upsampled image repeats each input pixel 2×2, so output
/// pixel `(2a + py, 2b + px)` sums a 2×2, 2×3, 3×2 or 3×3 neighbourhood of input pixels with
/// kernel taps added together; one gemm gives the channel sums of those 25 combined taps on the
/// low-resolution input, then each output phase adds its shifted planes.
#[derive(Debug, Clone)]
pub struct UpsampleConvOut {
    in_channels: usize,
    /// `[25 combined taps, in]`, in the order of [`Self::combined_taps`].
    taps: Vec<f32>,
    bias: f32,
}

impl UpsampleConvOut {
    /// From PyTorch-layout weights `[1, in, 4, 4]` and the bias.
    pub fn new(in_channels: usize, weight: &[f32], bias: f32) -> Self {
        assert_eq!(weight.len(), in_channels * 16, "output conv weight length");
        let combined = Self::combined_taps();
        let mut taps = vec![0.0; combined.len() * in_channels];
        for (row, &(py, px, dy, dx)) in combined.iter().enumerate() {
            for ky in (0..4).filter(|&ky| Self::shift(py, ky) == dy) {
                for kx in (0..4).filter(|&kx| Self::shift(px, kx) == dx) {
                    for ic in 0..in_channels {
                        taps[row * in_channels + ic] += weight[ic * 16 + ky * 4 + kx];
                    }
                }
            }
        }
        Self { in_channels, taps, bias }
    }

    /// The input row (column) offset kernel row `k` reads for output parity `p`: output row
    /// `2a + p` reads upsampled row `2a + p + k − 2` (two rows of padding above), input row
    /// `a + ⌊(p + k − 2) / 2⌋`.
    fn shift(p: usize, k: usize) -> isize {
        (p + k) as isize / 2 - 1
    }

    /// `(py, px, dy, dx)`: every output phase and the input offsets its taps reach.
    fn combined_taps() -> Vec<(usize, usize, isize, isize)> {
        let offsets = |p: usize| if p == 0 { -1..=0 } else { -1..=1 };
        let mut out = Vec::with_capacity(25);
        for py in 0..2 {
            for px in 0..2 {
                for dy in offsets(py) {
                    for dx in offsets(px) {
                        out.push((py, px, dy, dx));
                    }
                }
            }
        }
        out
    }

    /// One channel at twice the input size.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_concat(&[x])
    }

    /// [`Self::forward`] of the channel-wise concatenation of `parts`, read in place: one gemm
    /// per part on its block of the taps' columns, summed.
    pub fn forward_concat(&self, parts: &[&Tensor]) -> Tensor {
        let (channels, h, w) = concat_size(parts);
        assert_eq!(channels, self.in_channels, "output conv input channels");
        let combined = Self::combined_taps();
        let mut sums = vec![0.0f32; combined.len() * h * w];
        let mut first_channel = 0;
        for (i, part) in parts.iter().enumerate() {
            let taps = Strided { data: &self.taps[first_channel..], row_stride: channels };
            let rows = Strided { data: &part.data, row_stride: h * w };
            gemm_rows(combined.len(), h * w, part.channels, taps, rows, &mut sums, i > 0, true);
            first_channel += part.channels;
        }
        // Each phase on its own low-resolution plane: `phase[a][b] += sums[a + dy][b + dx]`.
        let mut phases = vec![self.bias; 4 * h * w];
        for (&(py, px, dy, dx), plane) in combined.iter().zip(sums.chunks_exact(h * w)) {
            let phase = &mut phases[(2 * py + px) * h * w..][..h * w];
            let rows = (-dy).max(0) as usize..(h as isize - dy.max(0)) as usize;
            let cols = (-dx).max(0) as usize..(w as isize - dx.max(0)) as usize;
            for a in rows {
                let src = &plane[(a as isize + dy) as usize * w..][..w];
                let dst = &mut phase[a * w..][..w];
                let src = &src[(cols.start as isize + dx) as usize..][..cols.len()];
                dst[cols.clone()].iter_mut().zip(src).for_each(|(d, s)| *d += s);
            }
        }
        let (out_h, out_w) = (2 * h, 2 * w);
        let mut out = Tensor::zeros(1, out_h, out_w);
        for (p, phase) in phases.chunks_exact(h * w).enumerate() {
            let (py, px) = (p / 2, p % 2);
            for (a, src) in phase.chunks_exact(w).enumerate() {
                let row = &mut out.data[(2 * a + py) * out_w..][..out_w];
                for (d, v) in row[px..].iter_mut().step_by(2).zip(src) {
                    *d = *v;
                }
            }
        }
        out
    }
}

/// A fully connected layer, PyTorch layout `[out, in]`.
#[derive(Debug, Clone)]
pub struct Linear {
    out_features: usize,
    in_features: usize,
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl Linear {
    /// From weights `[out, in]` and bias `[out]`.
    pub fn new(out_features: usize, in_features: usize, weight: Vec<f32>, bias: Vec<f32>) -> Self {
        assert!(weight.len() == out_features * in_features && bias.len() == out_features, "linear sizes");
        Self { out_features, in_features, weight, bias }
    }

    /// `W·x + b`.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        assert_eq!(x.len(), self.in_features, "linear input length");
        let mut out = vec![0.0; self.out_features];
        matmul(self.out_features, 1, self.in_features, &self.weight, x, &mut out);
        out.iter_mut().zip(&self.bias).for_each(|(v, b)| *v += b);
        out
    }
}

/// Logistic sigmoid.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    /// The convolution straight from its definition.
    fn conv_direct(x: &Tensor, w: &[f32], shape: [usize; 4], stride: usize, pad: usize) -> Tensor {
        let [oc_n, ic_n, kh, kw] = shape;
        let out_h = (x.height + 2 * pad - kh) / stride + 1;
        let out_w = (x.width + 2 * pad - kw) / stride + 1;
        let mut out = Tensor::zeros(oc_n, out_h, out_w);
        for oc in 0..oc_n {
            for oy in 0..out_h {
                for ox in 0..out_w {
                    let mut acc = 0.0;
                    for ic in 0..ic_n {
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy = (oy * stride + ky) as isize - pad as isize;
                                let ix = (ox * stride + kx) as isize - pad as isize;
                                if iy >= 0 && ix >= 0 && (iy as usize) < x.height && (ix as usize) < x.width {
                                    acc += w[((oc * ic_n + ic) * kh + ky) * kw + kx]
                                        * x.data[(ic * x.height + iy as usize) * x.width + ix as usize];
                                }
                            }
                        }
                    }
                    out.data[(oc * out_h + oy) * out_w + ox] = acc;
                }
            }
        }
        out
    }

    fn assert_close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        assert!(worst < 1e-4, "max difference {worst}");
    }

    #[test]
    fn gemm_convolution_matches_the_definition_for_strided_and_same_padding() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // k4 s2 p1 on even sizes takes the polyphase path (down to the 1×2 bottleneck's 2×4 input
        // and a 1×1 output), on odd sizes im2col; the others im2col.
        for (shape, stride, pad, h, w) in [
            ([5, 3, 4, 4], 2, 1, 8, 12),
            ([6, 7, 4, 4], 2, 1, 2, 4),
            ([2, 3, 4, 4], 2, 1, 2, 2),
            ([3, 2, 4, 4], 2, 1, 7, 9),
            ([4, 2, 3, 3], 1, 1, 5, 7),
            ([3, 2, 5, 5], 2, 0, 13, 11),
        ] {
            let x = Tensor::from_data(shape[1], h, w, random(&mut rng, shape[1] * h * w));
            let weight = random(&mut rng, shape.iter().product());
            let conv = Conv2d::new(shape, weight.clone(), None, stride, [pad, pad]);
            assert_close(&conv.forward(&x).data, &conv_direct(&x, &weight, shape, stride, pad).data);
        }
    }

    #[test]
    fn cropped_kernel_gives_the_same_output_on_a_one_by_two_input() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let shape = [6, 4, 5, 5];
        let conv = Conv2d::new(shape, random(&mut rng, shape.iter().product()), Some(random(&mut rng, 6)), 1, [2, 2]);
        let x = Tensor::from_data(4, 1, 2, random(&mut rng, 8));
        let (r0, rows, c0, cols) = super::super::config::reachable_taps(5, 1, 2);
        assert_close(&conv.cropped(r0, rows, c0, cols).forward(&x).data, &conv.forward(&x).data);
    }

    /// ConvTranspose2d(k4, s2, p1) from its definition: every input pixel scatters its kernel.
    fn conv_transpose_direct(x: &Tensor, w: &[f32], oc_n: usize) -> Tensor {
        let (h, wd) = (x.height, x.width);
        let mut out = Tensor::zeros(oc_n, 2 * h, 2 * wd);
        for ic in 0..x.channels {
            for iy in 0..h {
                for ix in 0..wd {
                    let v = x.data[(ic * h + iy) * wd + ix];
                    for oc in 0..oc_n {
                        for ky in 0..4 {
                            for kx in 0..4 {
                                let oy = (2 * iy + ky) as isize - 1;
                                let ox = (2 * ix + kx) as isize - 1;
                                if oy >= 0 && ox >= 0 && (oy as usize) < 2 * h && (ox as usize) < 2 * wd {
                                    out.data[(oc * 2 * h + oy as usize) * 2 * wd + ox as usize] +=
                                        v * w[((ic * oc_n + oc) * 4 + ky) * 4 + kx];
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn per_phase_transposed_convolution_matches_the_scatter_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (ic, oc, h, w) in [(3, 5, 3, 4), (4, 2, 1, 2), (2, 3, 2, 1)] {
            let x = Tensor::from_data(ic, h, w, random(&mut rng, ic * h * w));
            let weight = random(&mut rng, ic * oc * 16);
            let fast = ConvTranspose2d::new(ic, oc, &weight).forward(&x);
            assert_close(&fast.data, &conv_transpose_direct(&x, &weight, oc).data);
        }
    }

    #[test]
    fn output_layer_matches_upsample_pad_then_convolve() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for (ic, h, w) in [(3, 4, 6), (2, 1, 2), (5, 3, 1)] {
            output_layer_case(&mut rng, ic, h, w);
        }
    }

    fn output_layer_case(rng: &mut ChaCha8Rng, ic: usize, h: usize, w: usize) {
        let x = Tensor::from_data(ic, h, w, random(rng, ic * h * w));
        let weight = random(rng, ic * 16);
        // Upsample ×2 and zero-pad one row on top and one column on the left, then conv k4 p1.
        let mut padded = Tensor::zeros(ic, 2 * h + 1, 2 * w + 1);
        for c in 0..ic {
            for y in 0..2 * h {
                for xx in 0..2 * w {
                    padded.data[(c * (2 * h + 1) + y + 1) * (2 * w + 1) + xx + 1] =
                        x.data[(c * h + y / 2) * w + xx / 2];
                }
            }
        }
        let mut direct = conv_direct(&padded, &weight, [1, ic, 4, 4], 1, 1);
        direct.data.iter_mut().for_each(|v| *v += 0.25);
        let fast = UpsampleConvOut::new(ic, &weight, 0.25).forward(&x);
        assert_eq!((fast.height, fast.width), (direct.height, direct.width));
        assert_close(&fast.data, &direct.data);
    }

    #[test]
    fn layers_read_a_concatenation_in_place_as_its_copy() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (h, w) = (3, 4);
        let x = Tensor::from_data(2, h, w, random(&mut rng, 2 * h * w));
        let skip = Tensor::from_data(3, h, w, random(&mut rng, 3 * h * w));
        let joined = x.concat(&skip);
        let deconv = ConvTranspose2d::new(5, 4, &random(&mut rng, 5 * 4 * 16));
        assert_eq!(deconv.forward_concat(&[&x, &skip]), deconv.forward(&joined));
        let out = UpsampleConvOut::new(5, &random(&mut rng, 5 * 16), -0.5);
        assert_close(&out.forward_concat(&[&x, &skip]).data, &out.forward(&joined).data);
        // The parts in the other order are another input: the test would catch a swapped block.
        assert_ne!(out.forward_concat(&[&skip, &x]), out.forward(&joined));
    }

    #[test]
    fn fast_tanh_is_within_a_millionth_of_tanh() {
        let worst = (-200_000..=200_000)
            .map(|i| i as f32 * 1e-4)
            .chain([-1e4, -30.0, 30.0, 1e4, f32::MIN_POSITIVE, 0.0])
            .map(|x| (f64::from(fast_tanh(x)) - f64::from(x).tanh()).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "max error {worst}");
    }

    #[test]
    fn instance_norm_gives_zero_mean_unit_variance_per_channel() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut x = Tensor::from_data(2, 3, 5, random(&mut rng, 30).iter().map(|v| v * 4.0 + 3.0).collect());
        x.instance_norm();
        for c in 0..2 {
            let p = x.plane(c);
            let mean: f32 = p.iter().sum::<f32>() / 15.0;
            let var: f32 = p.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 15.0;
            assert!(mean.abs() < 1e-5 && (var - 1.0).abs() < 1e-3, "mean {mean} var {var}");
        }
    }
}
