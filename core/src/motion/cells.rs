//! Perception onto the ground grid (paper Fig. "Motion generation", (a)): intention pixels
//! back-projected to the ground under the flat-ground assumption, laser points above the
//! ground as obstacle cells.

use image::GrayImage;
use nalgebra::Point3;

use super::grid::{CellMarker, Grid, GridSpec, Layout};
use super::{MotionConfig, MotionError};
use crate::geometry::Camera;

/// Mask values above this are intention (network output > 0.5 on a 0…255 scale).
pub const INTENTION_THRESHOLD: u8 = 127;

/// Consecutive pixels of one image row whose centres see the same cell.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PixelRun {
    /// Row-major index of the first pixel.
    start: u32,
    /// Number of pixels.
    len: u32,
    /// Row-major index of the cell.
    cell: u32,
}

impl PixelRun {
    fn end(&self) -> u32 {
        self.start + self.len
    }
}

/// A camera's pixel→cell lookup table, computed once, so mapping a mask onto the grid is one
/// pass over the mask.
///
/// A pixel belongs to the cell its centre's ground point falls in. Far away an image row
/// spans more than a cell (at 30 m one row of the default camera covers ≈ 1.8 m), so some
/// cells hold no pixel centre; each of those takes the pixel that sees its centre instead,
/// and the far grid has no holes between rows.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundProjector {
    spec: GridSpec,
    width: u32,
    height: u32,
    /// Pixel runs in pixel order; they do not overlap.
    runs: Vec<PixelRun>,
    /// `runs[row_starts[v]..row_starts[v + 1]]` are the runs of image row v.
    row_starts: Vec<usize>,
    /// (pixel, cell) of the cells no pixel centre falls in.
    centre_pixels: Vec<(u32, u32)>,
}

impl GroundProjector {
    /// The table of `camera` over `spec`; errors when no pixel sees ground on the grid (a
    /// camera pitched up so far that the ground it sees lies beyond the grid).
    pub fn new(camera: &Camera, spec: &GridSpec) -> Result<Self, MotionError> {
        let (width, height) = (camera.width(), camera.height());
        let cell_id = |(row, col): (usize, usize)| (row * spec.cols() + col) as u32;
        let mut runs: Vec<PixelRun> = Vec::new();
        let mut row_starts = Vec::with_capacity(height as usize + 1);
        let mut has_pixel = vec![false; spec.len()];
        for v in 0..height {
            row_starts.push(runs.len());
            for u in 0..width {
                let ground = camera.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5);
                let Some(cell) = ground.and_then(|p| spec.cell_of(p.x, p.y)).map(cell_id) else {
                    continue;
                };
                has_pixel[cell as usize] = true;
                let pixel = v * width + u;
                let row_runs = row_starts[v as usize];
                match runs[row_runs..].last_mut() {
                    Some(run) if run.cell == cell && run.end() == pixel => run.len += 1,
                    _ => runs.push(PixelRun { start: pixel, len: 1, cell }),
                }
            }
        }
        row_starts.push(runs.len());
        let mut centre_pixels = Vec::new();
        for row in 0..spec.rows() {
            for col in 0..spec.cols() {
                let cell = cell_id((row, col));
                let centre = spec.cell_centre(row, col);
                if has_pixel[cell as usize] {
                    continue;
                }
                if let Some(uv) = camera.project_in_image(&Point3::new(centre.x, centre.y, 0.0)) {
                    centre_pixels.push((uv.y as u32 * width + uv.x as u32, cell));
                }
            }
        }
        if runs.is_empty() && centre_pixels.is_empty() {
            return Err(MotionError::NoGroundInGrid {
                horizon_row: camera.horizon_row().filter(|v| v.is_finite()),
                height,
                ahead_m: spec.x_max_m(),
            });
        }
        Ok(Self { spec: *spec, width, height, runs, row_starts, centre_pixels })
    }

    /// The grid this table maps onto.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// The image size the table is for, pixels (width, height).
    pub fn image_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The cells that see an intention pixel (value > [`INTENTION_THRESHOLD`]) in `mask`.
    pub fn intention_cells(&self, mask: &GrayImage, layout: Layout) -> Result<Grid<bool>, MotionError> {
        if mask.dimensions() != (self.width, self.height) {
            return Err(MotionError::MaskSize {
                width: mask.width(),
                height: mask.height(),
                expected_width: self.width,
                expected_height: self.height,
            });
        }
        let pixels = mask.as_raw();
        let width = self.width as usize;
        let mut cells = vec![false; self.spec.len()];
        for (v, bounds) in self.row_starts.windows(2).enumerate() {
            let runs = &self.runs[bounds[0]..bounds[1]];
            if runs.is_empty() {
                continue;
            }
            let row_start = v * width;
            let Some((first, last)) = intention_span(&pixels[row_start..row_start + width]) else {
                continue;
            };
            // Only the runs between the row's first and last intention pixel can see one.
            let (first, last) = ((row_start + first) as u32, (row_start + last) as u32);
            let from = runs.partition_point(|run| run.end() <= first);
            for run in runs[from..].iter().take_while(|run| run.start <= last) {
                let cell = &mut cells[run.cell as usize];
                if !*cell {
                    let start = run.start as usize;
                    *cell = pixels[start..start + run.len as usize].iter().any(|&p| p > INTENTION_THRESHOLD);
                }
            }
        }
        for &(pixel, cell) in &self.centre_pixels {
            cells[cell as usize] |= pixels[pixel as usize] > INTENTION_THRESHOLD;
        }
        Ok(Grid::from_row_major(self.spec, layout, cells))
    }

    /// Every (pixel, cell) pair of the table, pixel and cell indices row-major, in no
    /// particular order: what a peer implementation compares with.
    pub fn pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let runs = self.runs.iter().flat_map(|r| (r.start..r.end()).map(move |p| (p as usize, r.cell as usize)));
        runs.chain(self.centre_pixels.iter().map(|&(p, c)| (p as usize, c as usize)))
    }
}

/// The top bit of each byte of a word: a mask byte is above [`INTENTION_THRESHOLD`] (127)
/// exactly when its top bit is set, so a row is scanned eight pixels per test.
const TOP_BITS: u64 = 0x8080_8080_8080_8080;
const _: () = assert!(INTENTION_THRESHOLD == 127, "the word scan tests the top bit");

/// The first and last column of `row` above [`INTENTION_THRESHOLD`]: 32-pixel blocks tested
/// four words at a time from either end, then the pixels of the block that has one.
fn intention_span(row: &[u8]) -> Option<(usize, usize)> {
    let (blocks, tail) = row.as_chunks::<SPAN_BLOCK>();
    let hit = |block: &[u8; SPAN_BLOCK]| {
        let (words, _) = block.as_chunks::<8>();
        words.iter().fold(0, |bits, word| bits | u64::from_le_bytes(*word)) & TOP_BITS != 0
    };
    let above = |p: &u8| *p > INTENTION_THRESHOLD;
    let tail_start = blocks.len() * SPAN_BLOCK;
    let first = match blocks.iter().position(hit) {
        Some(b) => b * SPAN_BLOCK + blocks[b].iter().position(above)?,
        None => tail_start + tail.iter().position(above)?,
    };
    let last = match tail.iter().rposition(above) {
        Some(j) => tail_start + j,
        None => {
            let b = blocks.iter().rposition(hit)?;
            b * SPAN_BLOCK + blocks[b].iter().rposition(above)?
        }
    };
    Some((first, last))
}

/// Pixels per block of [`intention_span`]'s scan.
const SPAN_BLOCK: usize = 32;

/// The cells holding a laser point (vehicle frame) between the configured obstacle heights.
pub fn obstacle_cells(
    points_vehicle: &[Point3<f64>],
    spec: &GridSpec,
    config: &MotionConfig,
    layout: Layout,
) -> Grid<bool> {
    let (low_m, high_m) = (config.obstacle_min_height_m, config.obstacle_max_height_m);
    let (mut marker, mut cells) = (CellMarker::new(), vec![false; spec.len()]);
    for p in points_vehicle {
        // The height first: half of a scan is ground, in long runs, so this branch predicts well.
        if (p.z >= low_m) & (p.z <= high_m) && spec.contains(p.x, p.y) {
            marker.mark(spec, &mut cells, spec.scaled(p.x, p.y));
        }
    }
    Grid::from_row_major(*spec, layout, cells)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::forward_camera_rotation;
    use image::Luma;
    use nalgebra::{Isometry3, Translation3};

    fn spec() -> GridSpec {
        GridSpec::from_config(&MotionConfig::default()).unwrap()
    }

    #[test]
    fn a_pixel_lands_in_the_cell_under_its_ground_point() {
        let camera = Camera::default_front();
        let projector = GroundProjector::new(&camera, &spec()).unwrap();
        let mut mask = GrayImage::new(648, 314);
        let uv = camera.project(&Point3::new(10.1, 2.2, 0.0)).unwrap();
        mask.put_pixel(uv.x as u32, uv.y as u32, Luma([255]));
        let cells = projector.intention_cells(&mask, Layout::RowMajor).unwrap();
        assert_eq!(cells.set_cells(), vec![(20, 34)]);
        mask.put_pixel(uv.x as u32, uv.y as u32, Luma([INTENTION_THRESHOLD]));
        assert_eq!(projector.intention_cells(&mask, Layout::RowMajor).unwrap().count(), 0, "0.5 is not intention");
    }

    #[test]
    fn a_full_mask_covers_the_seen_ground_without_holes_between_far_rows() {
        let camera = Camera::default_front();
        let s = spec();
        let projector = GroundProjector::new(&camera, &s).unwrap();
        let cells = projector.intention_cells(&GrayImage::from_pixel(648, 314, Luma([255])), Layout::RowMajor).unwrap();
        for row in 0..s.rows() {
            for col in 0..s.cols() {
                let centre = s.cell_centre(row, col);
                let seen = camera.project_in_image(&Point3::new(centre.x, centre.y, 0.0)).is_some();
                if seen {
                    assert_eq!(cells.get(row, col), Some(true), "cell ({row}, {col}) at {centre}");
                }
            }
        }
        assert_eq!(cells.get(0, 30), Some(false), "right under the vehicle is out of view");
    }

    #[test]
    fn skipping_rows_and_runs_without_intention_changes_no_cell() {
        let s = spec();
        let projector = GroundProjector::new(&Camera::default_front(), &s).unwrap();
        let mut mask = GrayImage::new(648, 314);
        for (i, p) in mask.pixels_mut().enumerate() {
            if (i * 7919) % 1013 < 2 {
                *p = Luma([200]);
            }
        }
        let mut expected = vec![false; s.len()];
        for (pixel, cell) in projector.pairs() {
            expected[cell] |= mask.as_raw()[pixel] > INTENTION_THRESHOLD;
        }
        let cells = projector.intention_cells(&mask, Layout::RowMajor).unwrap();
        assert!(cells.count() > 100);
        assert_eq!(cells.values(), &expected[..]);
    }

    proptest::proptest! {
        #[test]
        fn the_word_scan_finds_the_first_and_last_intention_pixel(
            row in proptest::collection::vec(proptest::sample::select(vec![0u8, 1, 126, 127, 128, 129, 200, 255]), 0..80),
            sparse in proptest::bool::ANY,
        ) {
            // Sparse rows: mostly zeros, so hits land anywhere, the tail included.
            let row: Vec<u8> = row.iter().enumerate().map(|(i, &p)| if sparse && i % 7 != 3 { 0 } else { p }).collect();
            let above = |p: &u8| *p > INTENTION_THRESHOLD;
            let expected = row.iter().position(above).zip(row.iter().rposition(above));
            proptest::prop_assert_eq!(intention_span(&row), expected);
        }
    }

    #[test]
    fn a_camera_whose_ground_lies_beyond_the_grid_is_refused_clearly() {
        // Pitched 24° up: Camera::new accepts it (the bottom rows see ground ≈ 100 m away), but
        // none of that ground is on a 30 m grid.
        let intrinsics = *Camera::default_front().intrinsics();
        let mount =
            Isometry3::from_parts(Translation3::new(1.2, 0.0, 1.5), forward_camera_rotation(-24f64.to_radians()));
        let camera = Camera::new(intrinsics, mount).unwrap();
        let err = GroundProjector::new(&camera, &spec()).unwrap_err();
        let message = err.to_string();
        assert!(matches!(err, MotionError::NoGroundInGrid { .. }), "{message}");
        assert!(message.contains("horizon") && message.contains("30"), "{message}");
    }

    #[test]
    fn a_mask_of_the_wrong_size_is_refused() {
        let projector = GroundProjector::new(&Camera::default_front(), &spec()).unwrap();
        let err = projector.intention_cells(&GrayImage::new(256, 128), Layout::RowMajor).unwrap_err();
        assert!(err.to_string().contains("256×128"), "{err}");
    }

    #[test]
    fn laser_points_between_the_heights_are_obstacles_and_others_not() {
        let config = MotionConfig::default();
        let points = [
            Point3::new(5.1, 0.1, 1.0),
            Point3::new(6.1, 0.1, 0.1),
            Point3::new(7.1, 0.1, 3.5),
            Point3::new(8.1, 0.1, f64::NAN),
            Point3::new(f64::NAN, 0.1, 1.0),
            Point3::new(-3.0, 0.1, 1.0),
        ];
        let cells = obstacle_cells(&points, &spec(), &config, Layout::ColumnMajor);
        assert_eq!(cells.set_cells(), vec![(10, 30)]);
    }
}
