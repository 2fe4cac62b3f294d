//! A training run's folder besides its checkpoint: `steps.csv` (losses per batch), `log.csv`
//! (per epoch), `losses.png` and the per-epoch sample sheets; and what a weight file records
//! about the run that made it. The trainer writes them after every epoch and reads
//! `steps.csv` back on resume.

use std::path::Path;

use image::{Rgb, RgbImage};
use tch::Tensor;

use super::train::{Plane, StepLosses, Trainer, batch_planes};
use crate::fsio::write_atomic;
use crate::net::data::TrainingSet;
use crate::net::{ModelKind, NetError};

/// Test frames shown in each epoch's sample image.
pub const SAMPLE_FRAMES: usize = 4;

/// The header of `steps.csv`.
pub const STEPS_HEADER: &str = "batch,d,g_gan,l1,command";

/// The header of `log.csv`.
pub const LOG_HEADER: &str = "epoch,batches,d,g_gan,l1,command,seconds";

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> NetError + '_ {
    move |e| NetError::RunFile { path: path.to_path_buf(), message: e.to_string() }
}

fn bad(path: &Path, message: String) -> NetError {
    NetError::RunFile { path: path.to_path_buf(), message }
}

/// One batch's losses as the progress line shows them.
pub fn loss_text(model: ModelKind, l: &StepLosses) -> String {
    match model {
        ModelKind::E2e => format!("mse {:.4}", l.command),
        _ => format!("D {:.3} G {:.3} L1 {:.4}", l.d, l.g_gan, l.l1),
    }
}

/// A path as a weight file records it: absolute paths (of this machine) by their last component.
pub fn portable(arg: &str) -> String {
    let path = Path::new(arg);
    if path.is_absolute() {
        path.file_name().map_or_else(|| arg.to_string(), |n| n.to_string_lossy().into_owned())
    } else {
        arg.to_string()
    }
}

/// Writes every batch's losses as `steps.csv`.
pub fn write_steps(path: &Path, steps: &[StepLosses]) -> Result<(), NetError> {
    let mut text = format!("{STEPS_HEADER}\n");
    for (i, s) in steps.iter().enumerate() {
        text.push_str(&format!("{},{},{},{},{}\n", i + 1, s.d, s.g_gan, s.l1, s.command));
    }
    write_atomic(path, text.as_bytes()).map_err(io(path))
}

/// The first `batches` rows of a run's `steps.csv` (the checkpoint's; later rows were lost
/// work); none when the file is not there.
pub fn read_steps(path: &Path, batches: usize) -> Result<Vec<StepLosses>, NetError> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1).take(batches) {
        let v: Vec<f64> = line
            .split(',')
            .skip(1)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|_| bad(path, format!("line {}: not numbers", n + 1)))?;
        let [d, g_gan, l1, command] = v[..] else {
            return Err(bad(path, format!("line {}: expected 5 columns", n + 1)));
        };
        out.push(StepLosses { d, g_gan, l1, command });
    }
    Ok(out)
}

/// Adds epoch `epoch`'s mean losses to `log.csv`; a repeated epoch (resumed after a crash
/// mid-epoch) replaces its row.
pub fn append_log(path: &Path, epoch: usize, batches: usize, mean: &StepLosses, seconds: f64) -> Result<(), NetError> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|_| format!("{LOG_HEADER}\n"));
    let prefix = format!("{epoch},");
    let mut lines: Vec<&str> = text.lines().filter(|l| !l.starts_with(&prefix)).collect();
    let row = format!("{epoch},{batches},{},{},{},{},{seconds:.1}", mean.d, mean.g_gan, mean.l1, mean.command);
    lines.push(&row);
    write_atomic(path, (lines.join("\n") + "\n").as_bytes()).map_err(io(path))
}

fn write_png(path: &Path, image: &RgbImage) -> Result<(), NetError> {
    crate::fsio::write_png(path, image).map_err(io(path))
}

/// One panel per loss (D red, G adversarial blue, L1 green; e2e: MSE), a 25-batch moving mean,
/// each scaled to its own range.
pub fn plot_losses(path: &Path, model: ModelKind, steps: &[StepLosses]) -> Result<(), NetError> {
    let series: Vec<(Vec<f64>, Rgb<u8>)> = match model {
        ModelKind::E2e => vec![(steps.iter().map(|s| s.command).collect(), Rgb([200, 120, 0]))],
        _ => vec![
            (steps.iter().map(|s| s.d).collect(), Rgb([200, 40, 40])),
            (steps.iter().map(|s| s.g_gan).collect(), Rgb([40, 80, 200])),
            (steps.iter().map(|s| s.l1).collect(), Rgb([30, 150, 60])),
        ],
    };
    let (w, panel_h) = (600u32, 150u32);
    let mut image = RgbImage::from_pixel(w, panel_h * series.len() as u32, Rgb([255, 255, 255]));
    for (p, (values, colour)) in series.iter().enumerate() {
        let smooth: Vec<f64> = (0..values.len())
            .map(|i| {
                let lo = i.saturating_sub(24);
                values[lo..=i].iter().sum::<f64>() / (i + 1 - lo) as f64
            })
            .collect();
        let (lo, hi) = smooth.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let span = (hi - lo).max(1e-12);
        let top = p as u32 * panel_h;
        for x in 0..w {
            image.put_pixel(x, top + panel_h - 1, Rgb([180, 180, 180]));
        }
        for (i, v) in smooth.iter().enumerate() {
            let x = (i as u64 * u64::from(w - 1) / (smooth.len() as u64 - 1).max(1)) as u32;
            let y = top + 5 + ((hi - v) / span * f64::from(panel_h - 10)) as u32;
            image.put_pixel(x, y.min(top + panel_h - 2), *colour);
        }
    }
    write_png(path, &image)
}

fn plane_image(t: &Tensor, h: usize, w: usize) -> RgbImage {
    let values = Vec::<f32>::try_from(&t.contiguous().view([-1])).unwrap_or_default();
    let channels = values.len() / (h * w);
    RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let at = |c: usize| {
            let v = values[(c.min(channels - 1) * h + y as usize) * w + x as usize];
            ((v + 1.0) * 127.5).clamp(0.0, 255.0) as u8
        };
        Rgb([at(0), at(1), at(2)])
    })
}

/// Camera | route | target | prediction for the first test frames, one row each.
pub fn write_samples(path: &Path, trainer: &Trainer, data: &TrainingSet) -> Result<(), NetError> {
    let (h, w) = (data.height, data.width);
    let model = trainer.config().model;
    let rows: Vec<_> = data.samples.iter().take(SAMPLE_FRAMES).collect();
    let mut sheet = RgbImage::from_pixel(4 * w as u32, (h * rows.len()) as u32, Rgb([0, 0, 0]));
    for (r, sample) in rows.iter().enumerate() {
        let one = [*sample];
        let last = |plane| batch_planes(data, &one, false, plane).select(1, 0).select(0, 0);
        let mut panels = vec![plane_image(&last(Plane::Camera), h, w), plane_image(&last(Plane::Route), h, w)];
        panels.push(plane_image(&last(Plane::Target), h, w));
        let sequential = model.is_sequential();
        let camera = batch_planes(data, &one, sequential, Plane::Camera);
        let input = if model.input_channels() == 6 {
            Tensor::cat(&[camera, batch_planes(data, &one, sequential, Plane::Route)], 2)
        } else {
            camera
        };
        if let Some(p) = trainer.predict(&input) {
            let steps = p.size()[1];
            let probability = p.select(1, steps - 1).select(0, 0) * 2.0 - 1.0;
            panels.push(plane_image(&probability, h, w));
        }
        for (c, panel) in panels.iter().enumerate() {
            image::imageops::replace(&mut sheet, panel, (c * w) as i64, (r * h) as i64);
        }
    }
    write_png(path, &sheet)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn losses(k: f64) -> StepLosses {
        StepLosses { d: k, g_gan: 2.0 * k, l1: 0.5 * k, command: 0.0 }
    }

    #[test]
    fn steps_round_trip_and_a_resume_reads_only_the_checkpoints_batches() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("steps.csv");
        let steps: Vec<StepLosses> = (1..=5).map(|k| losses(f64::from(k))).collect();
        write_steps(&path, &steps).unwrap();
        assert_eq!(read_steps(&path, 5).unwrap(), steps);
        assert_eq!(read_steps(&path, 3).unwrap(), steps[..3]);
        assert!(read_steps(&dir.path().join("none.csv"), 3).unwrap().is_empty());
        std::fs::write(&path, format!("{STEPS_HEADER}\n1,0.5,x,1,0\n")).unwrap();
        let err = read_steps(&path, 1).unwrap_err().to_string();
        assert!(err.contains("steps.csv") && err.contains("line 2"), "{err}");
    }

    #[test]
    fn a_repeated_epoch_replaces_its_log_row() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        append_log(&path, 1, 10, &losses(1.0), 5.0).unwrap();
        append_log(&path, 2, 20, &losses(2.0), 5.0).unwrap();
        append_log(&path, 2, 20, &losses(3.0), 6.0).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows.len(), 3, "{text}");
        assert_eq!(rows[0], LOG_HEADER);
        assert!(rows[2].starts_with("2,20,3,6,1.5,0,6.0"), "{text}");
    }

    #[test]
    fn absolute_paths_are_recorded_by_their_name_only() {
        assert_eq!(portable("/home/someone/data/combo_ds"), "combo_ds");
        assert_eq!(portable("runs/basic"), "runs/basic");
    }
}
