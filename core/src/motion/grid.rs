//! The vehicle-frame ground grid: which cell covers which ground, and grids of values over it
//! stored in either memory order.

use nalgebra::Point2;

use super::{MotionConfig, MotionError};

/// The cells of the ground grid in the vehicle frame. Rows run along the vehicle's x
/// (forward), row 0 the rearmost; columns along y (left), column 0 the rightmost. The grid is
/// symmetric about y = 0, so mirroring a scene left to right mirrors its cells exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    cell_size_m: f64,
    /// 1 / `cell_size_m`: cells are found by multiplying, the same way on every path.
    cells_per_m: f64,
    x_min_m: f64,
    y_min_m: f64,
    x_max_m: f64,
    y_max_m: f64,
    rows: usize,
    cols: usize,
}

impl GridSpec {
    /// The grid of a validated configuration: `behind_m` behind to `ahead_m` ahead (rounded up
    /// to whole cells), ±`half_width_m` to the sides.
    pub fn from_config(config: &MotionConfig) -> Result<Self, MotionError> {
        config.validate()?;
        let cells = |length_m: f64| ((length_m / config.cell_size_m - 1e-9).ceil() as usize).max(1);
        let rows = cells(config.ahead_m + config.behind_m);
        let cols = cells(2.0 * config.half_width_m);
        let cell_size_m = config.cell_size_m;
        let (x_min_m, y_min_m) = (-config.behind_m, -(cols as f64) * cell_size_m / 2.0);
        Ok(Self {
            cell_size_m,
            cells_per_m: 1.0 / cell_size_m,
            x_min_m,
            y_min_m,
            x_max_m: x_min_m + rows as f64 * cell_size_m,
            y_max_m: y_min_m + cols as f64 * cell_size_m,
            rows,
            cols,
        })
    }

    /// Side of one cell, metres.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    /// Number of rows (along x, forward).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (along y, left).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Rear edge of row 0, metres.
    pub fn x_min_m(&self) -> f64 {
        self.x_min_m
    }

    /// Front edge of the last row, metres.
    pub fn x_max_m(&self) -> f64 {
        self.x_max_m
    }

    /// Right edge of column 0, metres.
    pub fn y_min_m(&self) -> f64 {
        self.y_min_m
    }

    /// Left edge of the last column, metres.
    pub fn y_max_m(&self) -> f64 {
        self.y_max_m
    }

    /// Whether the ground point (x, y) lies on the grid (false for NaN).
    #[inline]
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        // Non-short-circuit `&`, so callers testing many points stay free of branches.
        (x_m >= self.x_min_m) & (x_m < self.x_max_m) & (y_m >= self.y_min_m) & (y_m < self.y_max_m)
    }

    /// The (row, column) of the cell covering (x, y), or `None` off the grid.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        self.contains(x_m, y_m).then(|| self.clamped_cell(x_m, y_m))
    }

    /// The cell covering (x, y) for a point on the grid; off the grid (NaN included) some cell
    /// on its edge, never out of bounds.
    pub(super) fn clamped_cell(&self, x_m: f64, y_m: f64) -> (usize, usize) {
        self.clamped_cell_of_scaled(self.scaled(x_m, y_m))
    }

    /// (x, y) in cells from the grid's corner: the cell is the integer part of each.
    #[inline]
    pub(super) fn scaled(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        ((x_m - self.x_min_m) * self.cells_per_m, (y_m - self.y_min_m) * self.cells_per_m)
    }

    /// [`GridSpec::clamped_cell`] of a point already [`GridSpec::scaled`].
    #[inline]
    pub(super) fn clamped_cell_of_scaled(&self, (row, col): (f64, f64)) -> (usize, usize) {
        // Float-to-int casts saturate (NaN → 0), and the clamp covers rounding at the far edge.
        // Through i32: x86 converts f64 to i32 in one instruction, to usize in several.
        let index = |f: f64, cells: usize| (f as i32).clamp(0, cells as i32 - 1) as usize;
        (index(row, self.rows), index(col, self.cols))
    }

    /// The centre of a cell in the vehicle frame, metres.
    pub fn cell_centre(&self, row: usize, col: usize) -> Point2<f64> {
        Point2::new(
            self.x_min_m + (row as f64 + 0.5) * self.cell_size_m,
            self.y_min_m + (col as f64 + 0.5) * self.cell_size_m,
        )
    }

    /// Continuous (row, column) coordinates of a ground point, cell centres at whole numbers.
    pub fn fractional_cell(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        ((x_m - self.x_min_m) * self.cells_per_m - 0.5, (y_m - self.y_min_m) * self.cells_per_m - 0.5)
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Whether the grid has no cells (never, for a spec built from a valid config).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Marks the cells of points given [`GridSpec::scaled`], remembering the last cell marked:
/// a scan's neighbouring returns mostly fall in one cell, and then the scaled point lies in
/// [row, row + 1) × [col, col + 1), whose integer parts are that cell, so nothing needs
/// converting or storing. The cells are exactly those of [`GridSpec::clamped_cell`].
///
/// The marked cells live in the caller's row-major `Vec<bool>`, the last cell in two locals
/// (a struct holding both made the bench's obstacle step 25 µs against 18 µs: the stores to
/// the cells kept the last cell out of registers).
#[derive(Debug, Clone, Copy)]
pub(super) struct CellMarker {
    /// The last cell marked, as (row, col); NaN before the first (no point is in its cell).
    last: (f64, f64),
}

impl CellMarker {
    pub(super) fn new() -> Self {
        Self { last: (f64::NAN, f64::NAN) }
    }

    /// Marks the cell of `scaled` in `cells` (row-major over `spec`).
    #[inline]
    pub(super) fn mark(&mut self, spec: &GridSpec, cells: &mut [bool], scaled: (f64, f64)) {
        let (row, col) = self.last;
        if (scaled.0 >= row) & (scaled.0 < row + 1.0) & (scaled.1 >= col) & (scaled.1 < col + 1.0) {
            return;
        }
        let (row, col) = spec.clamped_cell_of_scaled(scaled);
        cells[row * spec.cols + col] = true;
        self.last = (row as f64, col as f64);
    }
}

/// The memory order of a [`Grid`]'s values; results never depend on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// Row after row: (row, col) at `row · cols + col`.
    #[default]
    RowMajor,
    /// Column after column: (row, col) at `col · rows + row`.
    ColumnMajor,
}

/// One value per cell of a [`GridSpec`], addressed by (row, column) whatever the layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid<T> {
    spec: GridSpec,
    layout: Layout,
    values: Vec<T>,
}

impl<T: Copy> Grid<T> {
    /// Every cell holds `value`.
    pub fn filled(spec: GridSpec, layout: Layout, value: T) -> Self {
        Self { spec, layout, values: vec![value; spec.len()] }
    }

    /// Cell (row, col) holds `value_at(row, col)`.
    pub fn from_fn(spec: GridSpec, layout: Layout, mut value_at: impl FnMut(usize, usize) -> T) -> Self {
        let values = match layout {
            Layout::RowMajor => {
                (0..spec.rows).flat_map(|r| (0..spec.cols).map(move |c| (r, c))).map(|(r, c)| value_at(r, c)).collect()
            }
            Layout::ColumnMajor => {
                (0..spec.cols).flat_map(|c| (0..spec.rows).map(move |r| (r, c))).map(|(r, c)| value_at(r, c)).collect()
            }
        };
        Self { spec, layout, values }
    }

    /// Takes `spec.len()` values row by row and stores them in `layout`.
    pub(super) fn from_row_major(spec: GridSpec, layout: Layout, values: Vec<T>) -> Self {
        let grid = Self { spec, layout: Layout::RowMajor, values };
        if layout == Layout::RowMajor { grid } else { grid.to_layout(layout) }
    }

    /// The cells this grid covers.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// The memory order of [`Grid::values`].
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The value of cell (row, col); `None` off the grid.
    pub fn get(&self, row: usize, col: usize) -> Option<T> {
        self.index(row, col).map(|i| self.values[i])
    }

    /// Sets cell (row, col); a cell off the grid is ignored.
    pub fn set(&mut self, row: usize, col: usize, value: T) {
        if let Some(i) = self.index(row, col) {
            self.values[i] = value;
        }
    }

    /// The values in memory order (see [`Grid::layout`]).
    pub fn values(&self) -> &[T] {
        &self.values
    }

    /// The same values stored in `layout`.
    pub fn to_layout(&self, layout: Layout) -> Self {
        let (rows, cols) = (self.spec.rows, self.spec.cols);
        Self::from_fn(self.spec, layout, |r, c| self.values[offset(self.layout, rows, cols, r, c)])
    }

    /// Row by row, the values of all cells.
    pub fn to_row_major_vec(&self) -> Vec<T> {
        self.to_layout(Layout::RowMajor).values
    }

    /// Row by row, the values of all cells, borrowed when the grid is row-major already.
    pub(super) fn row_major_values(&self) -> std::borrow::Cow<'_, [T]>
    where
        [T]: ToOwned<Owned = Vec<T>>,
    {
        match self.layout {
            Layout::RowMajor => std::borrow::Cow::Borrowed(&self.values),
            Layout::ColumnMajor => std::borrow::Cow::Owned(self.to_row_major_vec()),
        }
    }

    fn index(&self, row: usize, col: usize) -> Option<usize> {
        (row < self.spec.rows && col < self.spec.cols)
            .then(|| offset(self.layout, self.spec.rows, self.spec.cols, row, col))
    }
}

impl Grid<bool> {
    /// The number of set cells.
    pub fn count(&self) -> usize {
        self.values.iter().filter(|&&v| v).count()
    }

    /// (row, column) of every set cell, row by row.
    pub fn set_cells(&self) -> Vec<(usize, usize)> {
        let (rows, cols) = (self.spec.rows, self.spec.cols);
        (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (r, c)))
            .filter(|&(r, c)| self.values[offset(self.layout, rows, cols, r, c)])
            .collect()
    }
}

/// Where (row, col) lives in memory for a `rows × cols` grid in `layout`.
pub(super) fn offset(layout: Layout, rows: usize, cols: usize, row: usize, col: usize) -> usize {
    match layout {
        Layout::RowMajor => row * cols + col,
        Layout::ColumnMajor => col * rows + row,
    }
}

/// Memory offsets between neighbours along a row (next column) and along a column (next row).
pub(super) fn strides(layout: Layout, rows: usize, cols: usize) -> (usize, usize) {
    match layout {
        Layout::RowMajor => (1, cols),
        Layout::ColumnMajor => (rows, 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> GridSpec {
        GridSpec::from_config(&MotionConfig::default()).unwrap()
    }

    #[test]
    fn the_default_grid_is_60_by_60_half_metre_cells_from_the_rear_axle_forward() {
        let s = spec();
        assert_eq!((s.rows(), s.cols()), (60, 60));
        assert_eq!((s.x_min_m(), s.x_max_m(), s.y_min_m(), s.y_max_m()), (0.0, 30.0, -15.0, 15.0));
        assert_eq!(s.cell_of(0.1, -14.9), Some((0, 0)));
        assert_eq!(s.cell_of(29.9, 14.9), Some((59, 59)));
        assert_eq!(s.cell_of(10.0, 0.2), Some((20, 30)), "just left of the centre line is column 30");
        assert_eq!(s.cell_of(10.0, -0.2), Some((20, 29)));
        assert_eq!(s.cell_of(-0.1, 0.0), None, "behind the vehicle");
        assert_eq!(s.cell_of(30.0, 0.0), None);
        assert_eq!(s.cell_of(f64::NAN, 0.0), None);
        assert_eq!(s.cell_centre(20, 30), Point2::new(10.25, 0.25));
    }

    proptest::proptest! {
        #[test]
        fn the_marker_marks_exactly_the_clamped_cells(
            points in proptest::collection::vec(
                (proptest::sample::select(vec![0.0, 0.5, 1.0, 7.25, 29.5, 29.999_999_999_999_996, 30.0]), -0.6f64..0.6,
                 proptest::sample::select(vec![-15.0, -14.5, -0.5, 0.0, 0.25, 14.5, 14.999_999_999_999_998]), -0.6f64..0.6),
                0..60,
            ),
            jitter in proptest::bool::ANY,
        ) {
            // Points on cell edges and the grid's far edges, in runs (repeated) and not.
            let s = spec();
            let mut marker = CellMarker::new();
            let mut marked = vec![false; s.len()];
            let mut expected = vec![false; s.len()];
            for &(x, dx, y, dy) in &points {
                let (x, y) = if jitter { (x + dx, y + dy) } else { (x, y) };
                for _ in 0..2 {
                    let (row, col) = s.clamped_cell(x, y);
                    expected[row * s.cols() + col] = true;
                    marker.mark(&s, &mut marked, s.scaled(x, y));
                }
            }
            proptest::prop_assert_eq!(marked, expected);
        }
    }

    #[test]
    fn a_grid_reads_the_same_in_either_layout() {
        let s = spec();
        let a = Grid::from_fn(s, Layout::RowMajor, |r, c| r * 1000 + c);
        let b = a.to_layout(Layout::ColumnMajor);
        assert_ne!(a.values(), b.values());
        for (r, c) in [(0, 0), (3, 7), (59, 0), (0, 59), (59, 59)] {
            assert_eq!(a.get(r, c), Some(r * 1000 + c));
            assert_eq!(b.get(r, c), a.get(r, c));
        }
        assert_eq!(a.get(60, 0), None);
        assert_eq!(b.to_row_major_vec(), a.values());
    }
}
