//! The paper's intention metrics (§Experiments, docs/design.md#7-evaluation), at camera resolution with a 2 px
//! border excluded: IoU of the predicted and demonstrated regions; cover_rate, the share of the
//! predicted centre line inside the demonstrated region; Δyaw, the angle between the two centre
//! lines' least-squares directions, degrees. A centre line is the per-row midpoint of a region.

use image::GrayImage;

/// Pixels along each edge left out of every metric.
pub const BORDER_PX: u32 = 2;

/// The metrics of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntentionScores {
    /// Intersection over union.
    pub iou: f64,
    /// Share of the predicted centre line's points inside the demonstrated region (`None`: the
    /// prediction is empty).
    pub cover_rate: Option<f64>,
    /// Angle between the two centre lines, degrees (`None`: a region spans fewer than 2 rows).
    pub delta_yaw_deg: Option<f64>,
}

/// Per-row midpoints `(row, column)` of a mask's non-zero pixels inside the border.
pub fn centre_line(mask: &GrayImage) -> Vec<(f64, f64)> {
    let (w, h) = mask.dimensions();
    (BORDER_PX..h.saturating_sub(BORDER_PX))
        .filter_map(|y| {
            let inside = |x: &u32| mask.get_pixel(*x, y).0[0] != 0;
            let cols = BORDER_PX..w.saturating_sub(BORDER_PX);
            let first = cols.clone().find(inside)?;
            let last = cols.rev().find(inside).unwrap_or(first);
            Some((f64::from(y), (f64::from(first) + f64::from(last)) / 2.0))
        })
        .collect()
}

/// Angle of the least-squares line through centre-line points to the image horizontal, degrees
/// in [0, 180): the fit is column = a·row + b (the lines run up the image), direction (a, −1).
pub fn direction_deg(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let (my, mx) = points.iter().fold((0.0, 0.0), |(a, b), (y, x)| (a + y / n, b + x / n));
    let (syy, syx) = points.iter().fold((0.0, 0.0), |(a, b), (y, x)| (a + (y - my).powi(2), b + (y - my) * (x - mx)));
    if syy <= 0.0 {
        return None;
    }
    let slope = syx / syy;
    // Going up the image (row decreasing) the column changes by −slope per row.
    Some((1.0f64).atan2(-slope).to_degrees().rem_euclid(180.0))
}

/// Intersection over union of two masks (same size, 0 / non-zero) inside the border; 1 when
/// both are empty.
pub fn iou(a: &GrayImage, b: &GrayImage) -> f64 {
    let (w, h) = a.dimensions();
    let (mut inter, mut union) = (0usize, 0usize);
    for y in BORDER_PX..h.saturating_sub(BORDER_PX) {
        for x in BORDER_PX..w.saturating_sub(BORDER_PX) {
            let (p, d) = (a.get_pixel(x, y).0[0] != 0, b.get_pixel(x, y).0[0] != 0);
            inter += usize::from(p && d);
            union += usize::from(p || d);
        }
    }
    if union == 0 { 1.0 } else { inter as f64 / union as f64 }
}

/// The metrics of a predicted mask against the demonstrated one (same size, 0 / non-zero).
pub fn score(prediction: &GrayImage, demonstrated: &GrayImage) -> IntentionScores {
    let iou = iou(prediction, demonstrated);
    let predicted_line = centre_line(prediction);
    let cover_rate = (!predicted_line.is_empty()).then(|| {
        let inside = predicted_line
            .iter()
            .filter(|(y, x)| demonstrated.get_pixel(x.round() as u32, *y as u32).0[0] != 0)
            .count();
        inside as f64 / predicted_line.len() as f64
    });
    let delta_yaw_deg = direction_deg(&predicted_line).zip(direction_deg(&centre_line(demonstrated))).map(|(a, b)| {
        let d = (a - b).abs();
        d.min(180.0 - d)
    });
    IntentionScores { iou, cover_rate, delta_yaw_deg }
}

/// Means over frames: IoU, cover_rate and Δyaw (each over the frames where it is defined).
pub fn mean(scores: &[IntentionScores]) -> (f64, f64, f64) {
    let avg = |v: Vec<f64>| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    (
        avg(scores.iter().map(|s| s.iou).collect()),
        avg(scores.iter().filter_map(|s| s.cover_rate).collect()),
        avg(scores.iter().filter_map(|s| s.delta_yaw_deg).collect()),
    )
}

/// The intention scores of `generator` on every sample of `data` (a prepared dataset's
/// split), with its class: the prediction at the sample's last frame (over its window for a
/// sequential model) against the dataset's label, at label resolution. Dropout, when on, is
/// seeded by the sample.
pub fn score_dataset(
    generator: &crate::net::Generator,
    data: &crate::net::data::TrainingSet,
    dropout: bool,
    progress: &dyn crate::progress::Progress,
) -> Result<Vec<(crate::dataset::FrameClass, IntentionScores)>, crate::eval::EvalError> {
    use rand::SeedableRng;
    let kind = generator.kind();
    progress.begin("samples", data.samples.len() as u64);
    let scored = crate::parallel::try_map(&data.samples, |s| -> Result<_, crate::eval::EvalError> {
        let frames = if kind.is_sequential() { &s.frames[..] } else { &s.frames[s.frames.len() - 1..] };
        let inputs: Vec<_> =
            frames.iter().map(|&f| data.frame(s, f).generator_input(kind, data.height, data.width)).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64((s.drive as u64) << 32 | s.frame as u64);
        let probability = generator.predict(&inputs, dropout.then_some(&mut rng));
        let label_path = data.dir.join(crate::dataset::layout::label(s.drive, s.frame));
        let ids = image::open(&label_path)
            .map_err(|e| crate::eval::EvalError::Input(format!("reading {}: {e}", label_path.display())))?;
        let label = crate::label::LabelMap::from_ids(ids.to_luma8())
            .map_err(|e| crate::eval::EvalError::Input(format!("{}: {e}", label_path.display())))?;
        let demonstrated = label.mask(crate::label::Class::Intention);
        let predicted = crate::net::input::intention_mask(&probability, demonstrated.width(), demonstrated.height());
        progress.advance(1);
        Ok((s.class, score(&predicted, &demonstrated)))
    })?;
    progress.end();
    Ok(scored)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    /// A mask of the pixels where `inside(x, y)`.
    fn mask(inside: impl Fn(u32, u32) -> bool) -> GrayImage {
        GrayImage::from_fn(40, 30, |x, y| Luma([if inside(x, y) { 255 } else { 0 }]))
    }

    #[test]
    fn identical_regions_score_perfectly_and_disjoint_ones_not_at_all() {
        let a = mask(|x, y| (15..25).contains(&x) && y > 10);
        let s = score(&a, &a);
        assert_eq!((s.iou, s.cover_rate, s.delta_yaw_deg), (1.0, Some(1.0), Some(0.0)));
        let b = mask(|x, y| (2..8).contains(&x) && y > 10);
        let s = score(&b, &a);
        assert_eq!((s.iou, s.cover_rate), (0.0, Some(0.0)));
    }

    #[test]
    fn a_vertical_strip_points_at_ninety_degrees_and_a_leaning_one_less() {
        let vertical = centre_line(&mask(|x, _| (18..22).contains(&x)));
        assert!((direction_deg(&vertical).unwrap() - 90.0).abs() < 1e-9);
        // Leaning right going up: column grows as the row falls, 45° to the horizontal.
        let leaning = centre_line(&mask(|x, y| (x as i32 - (35 - y as i32)).abs() <= 1));
        assert!((direction_deg(&leaning).unwrap() - 45.0).abs() < 1.0, "{:?}", direction_deg(&leaning));
        let s = score(&mask(|x, y| (x as i32 - (35 - y as i32)).abs() <= 1), &mask(|x, _| (18..22).contains(&x)));
        assert!((s.delta_yaw_deg.unwrap() - 45.0).abs() < 1.0);
    }

    #[test]
    fn the_border_is_left_out_and_an_empty_prediction_has_no_cover() {
        let edge = mask(|x, _| x < 2);
        let empty = mask(|_, _| false);
        let s = score(&edge, &empty);
        assert_eq!((s.iou, s.cover_rate, s.delta_yaw_deg), (1.0, None, None));
    }
}
