//! Showing a generator each branch of each junction frame in turn, and the panel that shows
//! what it did.

use std::path::Path;
use std::sync::Arc;

use image::{GrayImage, Rgb, RgbImage};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{BranchTrial, responses};
use crate::drive::Drive;
use crate::eval::{EvalError, write_png};
use crate::geometry::Pose2;
use crate::label::branch::exclusive_cover;
use crate::label::branch::{Junction, branch_route_points};
use crate::net::Generator;
use crate::net::input::{intention_mask, planes};
use crate::pipeline::RouteChoice;
use crate::pipeline::frame::{self, Viewpoint};
use crate::route::align::DriveAlignment;
use crate::route::fake::Branch;
use crate::route::local::{LocalRouteConfig, RoadLayer};

/// Camera with the exclusive regions tinted (left blue, straight green, right red, shared
/// white) | camera with the prediction (magenta) | the route image shown.
pub fn trial_panel(camera: &RgbImage, junction: &Junction, prediction: &GrayImage, route: &RgbImage) -> RgbImage {
    let (w, h) = camera.dimensions();
    let mut out = RgbImage::new(2 * w + route.width(), h.max(route.height()));
    let tint = |p: &mut Rgb<u8>, c: [u8; 3]| {
        for (v, c) in p.0.iter_mut().zip(c) {
            *v = ((u16::from(*v) + u16::from(c)) / 2) as u8;
        }
    };
    let mut regions = camera.clone();
    for (x, y, p) in regions.enumerate_pixels_mut() {
        let inside: Vec<usize> =
            (0..junction.regions.len()).filter(|&b| junction.regions[b].get_pixel(x, y).0[0] != 0).collect();
        if let [b] = inside[..] {
            tint(
                p,
                match junction.routes[b].branch {
                    Branch::Left => [0, 80, 255],
                    Branch::Straight => [0, 220, 0],
                    Branch::Right => [255, 0, 0],
                },
            );
        } else if inside.len() > 1 {
            tint(p, [255, 255, 255]);
        }
    }
    let mut predicted = camera.clone();
    for (x, y, p) in predicted.enumerate_pixels_mut() {
        if prediction.get_pixel(x, y).0[0] != 0 {
            tint(p, [255, 0, 255]);
        }
    }
    image::imageops::replace(&mut out, &regions, 0, 0);
    image::imageops::replace(&mut out, &predicted, i64::from(w), 0);
    image::imageops::replace(&mut out, route, i64::from(2 * w), 0);
    out
}

/// The trials of one junction frame: each branch's route shown to `generator` in turn.
fn junction_trials(
    generator: &Generator,
    drive: &Drive,
    alignment: &DriveAlignment,
    roads: &RoadLayer,
    j: &Junction,
    dropout: bool,
    panels: Option<&Path>,
) -> Result<Vec<BranchTrial>, EvalError> {
    let (kind, config) = (generator.kind(), generator.config());
    let route_config = LocalRouteConfig::default();
    let pose = |t: usize| -> Pose2 { drive.poses()[t].pose.to_pose2() };
    let branches: Vec<_> = j.routes.iter().map(|r| r.branch).collect();
    // The window's camera frames, decoded once for every branch.
    let window = j.frame.saturating_sub(generator.window() - 1)..=j.frame;
    let cameras = window.clone().map(|f| drive.frame_image(f)).collect::<Result<Vec<_>, _>>()?;
    let camera_planes: Vec<_> = cameras.iter().map(|c| planes(c, config.input_height, config.input_width)).collect();
    let mut masks = Vec::new();
    for (route, centre) in j.routes.iter().zip(&j.centre_lines) {
        // As in training: the aligned route's last metres behind, then the branch.
        let points = branch_route_points(alignment, j.frame, centre, &route_config);
        let shown = RouteChoice::Fake { name: route.branch.name().into(), points_m: Arc::new(points) };
        let route_images = window
            .clone()
            .map(|f| frame::route_image(roads, &shown, &Viewpoint::Pose(pose(f)), &route_config))
            .collect::<Result<Vec<_>, _>>()?;
        let inputs: Vec<_> = camera_planes
            .iter()
            .zip(&route_images)
            .map(|(planes, route_image)| frame::generator_input(kind, config, planes, route_image))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(j.frame as u64 ^ ((route.branch as u64) << 32));
        let probability = generator.predict(&inputs, dropout.then_some(&mut rng));
        let mask = intention_mask(&probability, drive.camera().width(), drive.camera().height());
        // The window always holds the junction frame itself, last.
        if let (Some(dir), Some(camera), Some(route_image)) = (panels, cameras.last(), route_images.last()) {
            let panel = trial_panel(camera, j, &mask, route_image);
            write_png(&dir.join(format!("{:06}_{}.png", j.frame, route.branch.name())), &panel)?;
        }
        masks.push(mask);
    }
    let response = responses(&masks.iter().collect::<Vec<_>>());
    Ok(j.routes
        .iter()
        .zip(&masks)
        .zip(response)
        .map(|((route, mask), response)| BranchTrial {
            frame: j.frame,
            junction: j.node,
            branches: branches.clone(),
            shown: route.branch,
            scores: exclusive_cover(mask, &j.regions),
            response,
        })
        .collect())
}

/// Every branch of every junction shown to `generator` in turn: one trial each. With `panels`,
/// draws each trial there (the folder is created).
pub fn branch_trials(
    generator: &Generator,
    drive: &Drive,
    alignment: &DriveAlignment,
    roads: &RoadLayer,
    found: &[Junction],
    dropout: bool,
    panels: Option<&Path>,
) -> Result<Vec<BranchTrial>, EvalError> {
    if let Some(dir) = panels {
        std::fs::create_dir_all(dir).map_err(|source| EvalError::Io { path: dir.to_path_buf(), source })?;
    }
    let per_junction =
        crate::parallel::try_map(found, |j| junction_trials(generator, drive, alignment, roads, j, dropout, panels))?;
    Ok(per_junction.into_iter().flatten().collect())
}
