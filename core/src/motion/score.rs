//! The navigation score map (paper Fig. "Motion generation", (b)): every intention cell adds a
//! positive Gaussian kernel, every obstacle cell a negative one.
//!
//! The sum of kernels is the convolution of the signed cell image with one Gaussian, computed
//! separably: a 1-D pass along the columns, then one along the rows, with the kernel
//! truncated at [`TRUNCATE_SIGMAS`] σ and zero beyond the grid's edge.

use super::grid::{Grid, GridSpec, Layout, strides};
use super::{MotionConfig, MotionError};

/// The kernel is cut off this many standard deviations from its centre.
pub const TRUNCATE_SIGMAS: f64 = 3.0;

/// Scores over the ground grid: high on the intention, negative near obstacles. The sum of
/// kernels is computed as one separable convolution (two 1-D passes, kernel cut off at
/// [`TRUNCATE_SIGMAS`] σ, zero beyond the grid's edge).
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreMap {
    scores: Grid<f64>,
}

impl ScoreMap {
    /// Σ over intention cells of `intention_weight`·G minus Σ over obstacle cells of
    /// `obstacle_weight`·G, with G(d) = exp(−d² / 2σ²) (peak 1 at the cell itself). The result
    /// has the intention grid's layout.
    pub fn new(intention: &Grid<bool>, obstacles: &Grid<bool>, config: &MotionConfig) -> Result<Self, MotionError> {
        config.validate()?;
        if intention.spec() != obstacles.spec() {
            return Err(MotionError::GridMismatch { what: "the intention and obstacle grids" });
        }
        let spec = *intention.spec();
        let (intention_rows, obstacle_rows) = (intention.row_major_values(), obstacles.row_major_values());
        let signed = |i: bool, o: bool| {
            f64::from(u8::from(i)) * config.intention_weight - f64::from(u8::from(o)) * config.obstacle_weight
        };
        // The nonzero cells, row-major: a few hundred of the grid's thousands.
        let nonzero: Vec<(usize, f64)> = intention_rows
            .iter()
            .zip(obstacle_rows.iter())
            .enumerate()
            .filter(|&(_, (&i, &o))| i | o)
            .map(|(cell, (&i, &o))| (cell, signed(i, o)))
            .filter(|&(_, x)| x != 0.0)
            .collect();
        let kernel = gaussian_kernel(config.sigma_m / spec.cell_size_m());
        let scores = convolve_separable(&nonzero, spec.rows(), spec.cols(), &kernel);
        Ok(Self { scores: Grid::from_row_major(spec, intention.layout(), scores) })
    }

    /// The scores, one per cell.
    pub fn grid(&self) -> &Grid<f64> {
        &self.scores
    }

    /// The cells the map covers.
    pub fn spec(&self) -> &GridSpec {
        self.scores.spec()
    }

    /// The score at a ground point, interpolated bilinearly between cell centres (indices
    /// clamped at the edge cells); `None` off the grid.
    pub fn sample(&self, x_m: f64, y_m: f64) -> Option<f64> {
        let spec = self.spec();
        spec.contains(x_m, y_m).then(|| BilinearTap::at(spec, x_m, y_m).apply(&self.scores))
    }

    /// The same scores stored in `layout`.
    pub fn to_layout(&self, layout: Layout) -> Self {
        Self { scores: self.scores.to_layout(layout) }
    }
}

/// The four cells and weights of a bilinear sample, fixed for a point and a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct BilinearTap {
    row: [usize; 2],
    col: [usize; 2],
    /// Weight of the second row.
    t_row: f64,
    /// Weight of the second column.
    t_col: f64,
}

impl BilinearTap {
    /// The tap of a point on the grid (callers check [`GridSpec::contains`] first).
    pub(super) fn at(spec: &GridSpec, x_m: f64, y_m: f64) -> Self {
        let (fr, fc) = spec.fractional_cell(x_m, y_m);
        let axis = |f: f64, cells: usize| {
            let f = f.clamp(0.0, (cells - 1) as f64);
            let lo = f.floor() as usize;
            ([lo, (lo + 1).min(cells - 1)], f - lo as f64)
        };
        let (row, t_row) = axis(fr, spec.rows());
        let (col, t_col) = axis(fc, spec.cols());
        Self { row, col, t_row, t_col }
    }

    /// The interpolated value of `grid` (of the spec the tap was made for).
    pub(super) fn apply(&self, grid: &Grid<f64>) -> f64 {
        self.apply_to(&StridedValues::of(grid))
    }

    /// [`BilinearTap::apply`] with the grid's memory order looked up once, for many taps.
    pub(super) fn apply_to(&self, grid: &StridedValues<'_>) -> f64 {
        let g = |r: usize, c: usize| grid.values[self.row[r] * grid.row_stride + self.col[c] * grid.col_stride];
        let near = g(0, 0) * (1.0 - self.t_col) + g(0, 1) * self.t_col;
        let far = g(1, 0) * (1.0 - self.t_col) + g(1, 1) * self.t_col;
        near * (1.0 - self.t_row) + far * self.t_row
    }
}

/// A grid's values with the offsets between rows and between columns, so a cell is one
/// multiply-add away whatever the layout.
pub(super) struct StridedValues<'a> {
    values: &'a [f64],
    row_stride: usize,
    col_stride: usize,
}

impl<'a> StridedValues<'a> {
    pub(super) fn of(grid: &'a Grid<f64>) -> Self {
        let (col_stride, row_stride) = strides(grid.layout(), grid.spec().rows(), grid.spec().cols());
        Self { values: grid.values(), row_stride, col_stride }
    }
}

/// exp(−k² / 2σ²) for k = −r…r cells, r = ⌊3σ + ½⌋ (the radius `scipy.ndimage` uses), not
/// normalised: a cell's own contribution is its weight.
pub(super) fn gaussian_kernel(sigma_cells: f64) -> Vec<f64> {
    let radius = (TRUNCATE_SIGMAS * sigma_cells + 0.5).floor() as i64;
    (-radius..=radius).map(|k| (-0.5 * (k * k) as f64 / (sigma_cells * sigma_cells)).exp()).collect()
}

/// Convolves a `rows × cols` grid, zero but for `nonzero` ((row-major cell, value), in
/// row-major order), along the columns (within each row), then along the rows, zero beyond
/// the edges; the result is row-major.
///
/// The cells are sparse (a strip of intention, a few obstacles), so the first pass scatters
/// each nonzero cell's weighted kernel into its row, inputs in column order, and the second
/// gathers, for each output row, only the rows that hold something. Either way every output
/// sums its taps in kernel order, exactly as the textbook gather over all taps does (the taps
/// left out would add zeros). Computed row-major whatever the grids' layout, so the sums, and
/// the scores, do not depend on it.
fn convolve_separable(nonzero: &[(usize, f64)], rows: usize, cols: usize, kernel: &[f64]) -> Vec<f64> {
    let radius = kernel.len() / 2;
    // Along the columns, into `pass`: input column c0 reaches output c0 + radius − k through
    // tap k.
    let mut pass = vec![0.0; rows * cols];
    let mut nonzero_rows = vec![false; rows];
    for &(cell, x) in nonzero {
        let (r, c0) = (cell / cols, cell % cols);
        nonzero_rows[r] = true;
        let line = &mut pass[r * cols..(r + 1) * cols];
        for k in (c0 + radius + 1).saturating_sub(cols)..kernel.len().min(c0 + radius + 1) {
            line[c0 + radius - k] += kernel[k] * x;
        }
    }
    // Along the rows: output row r gathers the rows r + k − radius that hold something, a
    // block of columns at a time kept in registers.
    let mut out = vec![0.0; rows * cols];
    let mut taps: Vec<(f64, usize)> = Vec::with_capacity(kernel.len());
    for (r, out_row) in out.chunks_exact_mut(cols).enumerate() {
        taps.clear();
        taps.extend(kernel.iter().enumerate().filter_map(|(k, &w)| {
            let source = (r + k).checked_sub(radius).filter(|&s| s < rows && nonzero_rows[s])?;
            Some((w, source * cols))
        }));
        let mut blocks = out_row.chunks_exact_mut(COLUMN_BLOCK);
        for (b, block) in blocks.by_ref().enumerate() {
            let mut sums = [0.0; COLUMN_BLOCK];
            for &(w, source) in &taps {
                let start = source + b * COLUMN_BLOCK;
                for (sum, &x) in sums.iter_mut().zip(&pass[start..start + COLUMN_BLOCK]) {
                    *sum += w * x;
                }
            }
            block.copy_from_slice(&sums);
        }
        let done = cols - blocks.into_remainder().len();
        for c in done..cols {
            out_row[c] = taps.iter().fold(0.0, |sum, &(w, source)| sum + w * pass[source + c]);
        }
    }
    out
}

/// Columns summed at once in the second pass (registers' worth; measured 12 against 4, 6, 20).
const COLUMN_BLOCK: usize = 12;

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> GridSpec {
        GridSpec::from_config(&MotionConfig::default()).unwrap()
    }

    #[test]
    fn one_intention_cell_spreads_a_unit_gaussian_and_one_obstacle_a_negative_one() {
        let config = MotionConfig::default();
        let s = spec();
        let mut intention = Grid::filled(s, Layout::RowMajor, false);
        intention.set(20, 20, true);
        let mut obstacles = Grid::filled(s, Layout::RowMajor, false);
        obstacles.set(40, 40, true);
        let map = ScoreMap::new(&intention, &obstacles, &config).unwrap();
        let sigma_cells = config.sigma_m / s.cell_size_m();
        let expected = |dr: f64, dc: f64| (-(dr * dr + dc * dc) / (2.0 * sigma_cells * sigma_cells)).exp();
        let at = |r, c| map.grid().get(r, c).unwrap();
        assert!((at(20, 20) - 1.0).abs() < 1e-12);
        assert!((at(21, 22) - expected(1.0, 2.0)).abs() < 1e-12);
        assert!((at(40, 40) + config.obstacle_weight).abs() < 1e-12);
        assert_eq!(at(20, 27), 0.0, "beyond 3σ the kernel is cut off");
        let c = s.cell_centre(20, 20);
        assert!((map.sample(c.x, c.y).unwrap() - 1.0).abs() < 1e-12, "a sample at a cell centre is that cell");
        let between = map.sample(c.x + 0.25, c.y).unwrap();
        assert!((between - (1.0 + expected(1.0, 0.0)) / 2.0).abs() < 1e-12);
        assert_eq!(map.sample(-1.0, 0.0), None);
    }

    #[test]
    fn scores_do_not_depend_on_the_memory_layout() {
        let config = MotionConfig::default();
        let s = spec();
        let intention = Grid::from_fn(s, Layout::RowMajor, |r, c| (r * 7 + c * 3) % 11 == 0);
        let obstacles = Grid::from_fn(s, Layout::RowMajor, |r, c| (r + 2 * c) % 17 == 0);
        let a = ScoreMap::new(&intention, &obstacles, &config).unwrap();
        let b = ScoreMap::new(
            &intention.to_layout(Layout::ColumnMajor),
            &obstacles.to_layout(Layout::ColumnMajor),
            &config,
        )
        .unwrap();
        assert_eq!(b.grid().layout(), Layout::ColumnMajor);
        assert_eq!(a.grid().to_row_major_vec(), b.grid().to_row_major_vec());
    }

    #[test]
    fn the_separable_passes_equal_the_direct_double_sum() {
        let config = MotionConfig { sigma_m: 0.8, ..MotionConfig::default() };
        let s = spec();
        let intention = Grid::from_fn(s, Layout::ColumnMajor, |r, c| (r * 5 + c) % 13 == 0);
        let obstacles = Grid::from_fn(s, Layout::ColumnMajor, |r, c| r == 2 || c == 58);
        let map = ScoreMap::new(&intention, &obstacles, &config).unwrap();
        let kernel = gaussian_kernel(config.sigma_m / s.cell_size_m());
        let radius = (kernel.len() / 2) as i64;
        for (r, c) in [(0, 0), (2, 30), (30, 30), (59, 58), (13, 0)] {
            let mut direct = 0.0;
            for dr in -radius..=radius {
                for dc in -radius..=radius {
                    let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                    if rr < 0 || cc < 0 {
                        continue;
                    }
                    let (rr, cc) = (rr as usize, cc as usize);
                    let signed = f64::from(u8::from(intention.get(rr, cc) == Some(true))) * config.intention_weight
                        - f64::from(u8::from(obstacles.get(rr, cc) == Some(true))) * config.obstacle_weight;
                    direct += signed * kernel[(dr + radius) as usize] * kernel[(dc + radius) as usize];
                }
            }
            assert!((map.grid().get(r, c).unwrap() - direct).abs() < 1e-9, "({r}, {c})");
        }
    }

    #[test]
    fn grids_of_different_specs_are_refused() {
        let config = MotionConfig::default();
        let other = GridSpec::from_config(&MotionConfig { ahead_m: 20.0, ..config.clone() }).unwrap();
        let err = ScoreMap::new(
            &Grid::filled(spec(), Layout::RowMajor, false),
            &Grid::filled(other, Layout::RowMajor, false),
            &config,
        )
        .unwrap_err();
        assert!(matches!(err, MotionError::GridMismatch { .. }), "{err}");
    }
}
