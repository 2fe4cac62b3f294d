//! A prepared dataset (`deepgoal prepare`) in memory at the network's input size: per frame the
//! camera and route planes and the intention target as bytes, the e2e command from the
//! demonstration, and the manifest's k-frame samples. Shared by the trainer and evaluation.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use image::RgbImage;

use super::input::{image_planes, intention_target};
use super::{NetConfig, NetError};
use crate::dataset::{DatasetIndex, Sample, Split, layout, parse_manifest};
use crate::drive::Drive;
use crate::label::LabelMap;
use crate::motion::{human_curvature, speed_mps};
use crate::route::fake::Branch;

/// Travel over which the e2e target's curvature is measured, metres (motion's default).
pub const COMMAND_LOOKAHEAD_M: f64 = 5.0;

/// One frame at the input size, channel-major bytes.
#[derive(Debug, Clone)]
pub struct FrameData {
    /// Camera RGB, `3 × H × W`, 0–255.
    pub camera: Vec<u8>,
    /// Route image RGB, `3 × H × W`, 0–255.
    pub route: Vec<u8>,
    /// Intention share per pixel, `H × W`, 0–255.
    pub target: Vec<u8>,
    /// The demonstrated (speed m/s, yaw rate rad/s), where the drive has enough travel left.
    pub command: Option<[f32; 2]>,
}

impl FrameData {
    /// The generator's input tensor of this frame (camera, then route unless pix2pix).
    pub fn generator_input(&self, kind: super::ModelKind, height: usize, width: usize) -> super::ops::Tensor {
        let planes = |b: &[u8]| b.iter().map(|&v| f32::from(v) / 127.5 - 1.0).collect::<Vec<f32>>();
        let mut data = planes(&self.camera);
        if kind.input_channels() == 6 {
            data.extend(planes(&self.route));
        }
        super::ops::Tensor::from_data(kind.input_channels(), height, width, data)
    }
}

/// Which of a split's samples to load.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Subset {
    /// At most this many, evenly spread over the manifest (split by `junction_share`).
    pub limit: Option<usize>,
    /// The share of the samples drawn from the junction frames that `prepare --branches` wrote
    /// branch samples for (each branch sample and the drive's own sample of the same frame: the
    /// same camera comes with every branch's route and label, and only the route tells them
    /// apart), the rest from the other frames. `Some(1.0)`: junction frames only; `None`: the
    /// manifest as it is.
    pub junction_share: Option<f64>,
}

impl Subset {
    /// At most `limit` samples of all (none: all of them).
    pub fn limit(limit: Option<usize>) -> Self {
        Self { limit, junction_share: None }
    }

    /// Applies the subset to a split's samples, in manifest order. Without a limit, all the
    /// junction samples are kept and as many others as the share asks for (as far as there are);
    /// with one, the share splits it, and the other frames fill what the junctions cannot.
    pub fn select(&self, samples: Vec<Sample>) -> Vec<Sample> {
        let Some(share) = self.junction_share else {
            return spread(samples, self.limit);
        };
        let junctions: HashSet<(usize, usize)> =
            samples.iter().filter(|s| s.branch.is_some()).map(|s| (s.drive, s.frame)).collect();
        let (at_junction, others): (Vec<_>, Vec<_>) =
            samples.into_iter().enumerate().partition(|(_, s)| junctions.contains(&(s.drive, s.frame)));
        let (junction_count, other_count) = match self.limit {
            Some(limit) => {
                let junction_count = at_junction.len().min((limit as f64 * share).round() as usize);
                (junction_count, limit.saturating_sub(junction_count))
            }
            None => (at_junction.len(), (at_junction.len() as f64 * (1.0 - share) / share).round() as usize),
        };
        let mut kept = spread(at_junction, Some(junction_count));
        kept.extend(spread(others, Some(other_count)));
        kept.sort_unstable_by_key(|(i, _)| *i);
        kept.into_iter().map(|(_, s)| s).collect()
    }
}

/// At most `limit` of `items`, evenly spread, in order.
fn spread<T: Clone>(items: Vec<T>, limit: Option<usize>) -> Vec<T> {
    match limit.filter(|&l| l < items.len()) {
        Some(limit) => (0..limit).map(|i| items[i * items.len() / limit].clone()).collect(),
        None => items,
    }
}

/// The samples of one split and every frame they read.
#[derive(Debug, Clone)]
pub struct TrainingSet {
    /// The dataset folder.
    pub dir: PathBuf,
    /// Input rows.
    pub height: usize,
    /// Input columns.
    pub width: usize,
    /// The manifest rows of the split (possibly a deterministic subset).
    pub samples: Vec<Sample>,
    frames: HashMap<FrameKey, FrameData>,
}

/// A frame as one sample sees it: drive, frame, and for a branch sample its last frame and
/// branch (its route images and labels are its own).
type FrameKey = (usize, usize, Option<(usize, Branch)>);

fn frame_key(sample: &Sample, f: usize) -> FrameKey {
    (sample.drive, f, sample.branch.map(|b| (sample.frame, b)))
}

fn dataset_error(path: &Path, message: impl std::fmt::Display) -> NetError {
    NetError::Dataset { path: path.to_path_buf(), message: message.to_string() }
}

fn to_bytes(planes: &[f32]) -> Vec<u8> {
    planes.iter().map(|v| ((v + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8).collect()
}

fn read_rgb(path: &Path) -> Result<RgbImage, NetError> {
    Ok(image::open(path).map_err(|e| dataset_error(path, e))?.to_rgb8())
}

fn read_frame(dir: &Path, drive: &Drive, sample: &Sample, f: usize, config: &NetConfig) -> Result<FrameData, NetError> {
    let camera = drive.frame_image(f).map_err(|e| dataset_error(&drive.file_path(""), e))?;
    let (route_path, label_path) = layout::sample_frame(sample, f);
    let route = read_rgb(&dir.join(route_path))?;
    let label_path = dir.join(label_path);
    let ids = image::open(&label_path).map_err(|e| dataset_error(&label_path, e))?.to_luma8();
    let label = LabelMap::from_ids(ids).map_err(|e| dataset_error(&label_path, e))?;
    let poses = drive.poses();
    // A branch not taken has no demonstrated command.
    let command = speed_mps(poses, f)
        .zip(human_curvature(poses, f, COMMAND_LOOKAHEAD_M))
        .filter(|_| sample.branch.is_none())
        .map(|(v, k)| [v as f32, (k * v) as f32]);
    Ok(FrameData {
        camera: to_bytes(&image_planes(&camera, config).data),
        route: to_bytes(&image_planes(&route, config).data),
        target: intention_target(&label, config).iter().map(|v| (v * 255.0).round() as u8).collect(),
        command,
    })
}

impl TrainingSet {
    /// Loads the samples of `split` that `subset` selects and the frames they read (all k with
    /// `whole_windows`, else only each sample's last), resized to `config`'s input size.
    pub fn load(
        dir: &Path,
        config: &NetConfig,
        split: Split,
        subset: Subset,
        whole_windows: bool,
    ) -> Result<Self, NetError> {
        let index_path = dir.join(layout::DATASET_TOML);
        let text = std::fs::read_to_string(&index_path).map_err(|e| dataset_error(&index_path, e))?;
        let index: DatasetIndex = toml::from_str(&text).map_err(|e| dataset_error(&index_path, e))?;
        let manifest_path = dir.join(layout::MANIFEST_CSV);
        let text = std::fs::read_to_string(&manifest_path).map_err(|e| dataset_error(&manifest_path, e))?;
        let samples = subset.select(
            parse_manifest(&text, &manifest_path)
                .map_err(|e| dataset_error(&manifest_path, e))?
                .into_iter()
                .filter(|s| s.split == split)
                .collect(),
        );
        if let Some(s) = samples.iter().find(|s| s.drive >= index.drives.len()) {
            return Err(dataset_error(
                &manifest_path,
                format!(
                    "sample of frame {} names drive {}, dataset.toml lists {}",
                    s.frame,
                    s.drive,
                    index.drives.len()
                ),
            ));
        }
        // Each frame once, with the first sample that reads it (the key says all that matters).
        let mut needed: Vec<(FrameKey, &Sample)> = if whole_windows {
            samples.iter().flat_map(|s| s.frames.iter().map(move |&f| (frame_key(s, f), s))).collect()
        } else {
            samples.iter().map(|s| (frame_key(s, s.frame), s)).collect()
        };
        needed.sort_unstable_by_key(|(key, _)| *key);
        needed.dedup_by_key(|(key, _)| *key);
        let mut drives = HashMap::new();
        for &((d, _, _), _) in &needed {
            if let std::collections::hash_map::Entry::Vacant(e) = drives.entry(d) {
                let listed = Path::new(&index.drives[d].path);
                let path = if listed.exists() { listed.to_path_buf() } else { dir.join(listed) };
                e.insert(Drive::open(&path).map_err(|e| dataset_error(&index_path, e))?);
            }
        }
        let load = |&(key, sample): &(FrameKey, &Sample)| {
            read_frame(dir, &drives[&key.0], sample, key.1, config).map(|data| (key, data))
        };
        #[cfg(feature = "parallel")]
        let frames: Result<HashMap<_, _>, NetError> = {
            use rayon::prelude::*;
            needed.par_iter().map(load).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let frames: Result<HashMap<_, _>, NetError> = needed.iter().map(load).collect();
        Ok(Self {
            dir: dir.to_path_buf(),
            height: config.input_height,
            width: config.input_width,
            samples,
            frames: frames?,
        })
    }

    /// Frame `f` of `sample`'s window (every frame a sample reads is loaded).
    pub fn frame(&self, sample: &Sample, f: usize) -> &FrameData {
        &self.frames[&frame_key(sample, f)]
    }

    /// Frames held in memory.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::FrameClass;

    fn sample(drive: usize, frame: usize, branch: Option<Branch>) -> Sample {
        Sample { split: Split::Train, drive, frame, frames: vec![frame], class: FrameClass::Turning, branch }
    }

    #[test]
    fn junction_share_one_keeps_each_branch_frame_with_its_own_sample() {
        let samples = vec![
            sample(0, 5, None),
            sample(0, 6, None),
            sample(0, 6, Some(Branch::Left)),
            sample(1, 6, None),
            sample(1, 9, Some(Branch::Right)),
            sample(1, 9, None),
        ];
        let kept = Subset { limit: None, junction_share: Some(1.0) }.select(samples.clone());
        let keys: Vec<_> = kept.iter().map(|s| (s.drive, s.frame, s.branch)).collect();
        assert_eq!(keys, [(0, 6, None), (0, 6, Some(Branch::Left)), (1, 9, Some(Branch::Right)), (1, 9, None)]);
        // The limit applies after the junction filter, evenly spread.
        let two = Subset { limit: Some(2), junction_share: Some(1.0) }.select(samples.clone());
        assert_eq!(two.iter().map(|s| (s.drive, s.frame)).collect::<Vec<_>>(), [(0, 6), (1, 9)]);
        assert_eq!(Subset::default().select(samples.clone()).len(), samples.len());
        assert_eq!(Subset::limit(Some(3)).select(samples).len(), 3);
    }

    #[test]
    fn junction_share_mixes_in_other_frames_in_manifest_order() {
        // Frames 0..10 of one drive; 2 and 7 are junction frames with a branch sample each.
        let mut samples: Vec<Sample> = (0..10).map(|f| sample(0, f, None)).collect();
        samples.insert(3, sample(0, 2, Some(Branch::Left)));
        samples.insert(9, sample(0, 7, Some(Branch::Right)));
        let keys = |subset: Subset| -> Vec<_> {
            subset.select(samples.clone()).iter().map(|s| (s.frame, s.branch.is_some())).collect()
        };
        // Half: the four junction samples and four of the eight others, evenly spread.
        let half = keys(Subset { limit: None, junction_share: Some(0.5) });
        assert_eq!(half.iter().filter(|(f, _)| *f == 2 || *f == 7).count(), 4);
        assert_eq!(half.iter().map(|(f, _)| *f).collect::<Vec<_>>(), [0, 2, 2, 3, 5, 7, 7, 8]);
        // A limit splits by the share: 1 of 4 at junctions, 3 others.
        let quarter = keys(Subset { limit: Some(4), junction_share: Some(0.25) });
        assert_eq!(quarter, [(0, false), (2, false), (3, false), (6, false)]);
    }
}
