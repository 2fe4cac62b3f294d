//! The renderer and the laser agree with `Camera::project` and with the world: lane markings,
//! kerbs and a placed obstacle appear where the camera model says, and the laser measures the
//! obstacle at its true range. Labels drawn later from the same camera then line up. Each check
//! runs with the default look and with drawn appearances (camera raised, lowered and pitched,
//! other colours, markings and light), rendered through the camera their drive would record.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use deepgoal_core::drive::{CameraMeta, LaserScan};
use deepgoal_core::geometry::{Camera, Laser, Pose2, Pose3};
use deepgoal_core::map::{GeoOrigin, Oneway, RoadClass, RoadMap, Way};
use deepgoal_core::sim::FrameRenderer;
use deepgoal_core::sim::appearance::Appearance;
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::render::Look;
use deepgoal_core::sim::world::{ObjectKind, Prism, World, WorldConfig};
use image::RgbImage;
use nalgebra::{Point2, Point3};

const HALF_WIDTH_M: f64 = 3.5;

/// One straight two-way road along +x, nothing else but a red box at (15, 1.75).
fn straight_road_world(config: &WorldConfig) -> World {
    let nodes = vec![Point2::new(-60.0, 0.0), Point2::new(250.0, 0.0)];
    let way = Way {
        osm_id: 1,
        class: RoadClass::Residential,
        oneway: Oneway::No,
        lanes: 2,
        width_m: 2.0 * HALF_WIDTH_M,
        nodes: vec![0, 1],
        roundabout: false,
    };
    let map = RoadMap::from_parts(GeoOrigin::default(), nodes, vec![way], Vec::new());
    let mut world = World::build(&map, config, 1);
    world.prisms.push(Prism::oriented_box(
        Pose2::new(15.0, 1.75, 0.0),
        1.0,
        1.0,
        0.0,
        1.5,
        [0.8, 0.05, 0.05],
        ObjectKind::Car,
    ));
    world.rebuild_object_index();
    world
}

fn luma(img: &RgbImage, u: u32, v: u32) -> f64 {
    let p = img.get_pixel(u, v).0;
    0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])
}

/// The name of the default look among [`renders`].
const DEFAULT_LOOK: &str = "default";

/// One frame from the road's start, and what it was rendered with.
struct Rendered {
    look: String,
    image: RgbImage,
    scan: LaserScan,
    camera: Camera,
    laser: Laser,
}

/// The default look, then drawn appearances, two of them at the extremes of camera height and
/// pitch. Trees and parked cars stay out, so that only the box stands on the road.
fn renders() -> Vec<Rendered> {
    let drawn = [
        Appearance::draw(1),
        Appearance::draw(2),
        Appearance { camera_height_offset_m: 0.15, camera_pitch_offset_rad: 2f64.to_radians(), ..Appearance::draw(3) },
        Appearance {
            camera_height_offset_m: -0.15,
            camera_pitch_offset_rad: -2f64.to_radians(),
            ..Appearance::draw(4)
        },
    ];
    let configured = CameraMeta::from(&Camera::default_front());
    let default = (
        DEFAULT_LOOK.to_string(),
        WorldConfig::bare(),
        configured.clone(),
        Look::default(),
        Preset::Noon.illumination(),
    );
    let looks = drawn.iter().enumerate().map(|(i, a)| {
        let world =
            WorldConfig { tree_spacing_m: 0.0, parked_cars_per_km: 0.0, ..a.world_config(&WorldConfig::bare()) };
        (format!("appearance {i}"), world, a.camera(&configured), a.look(), a.illumination(Preset::Noon))
    });
    std::iter::once(default)
        .chain(looks)
        .map(|(look, world, camera, paint, illumination)| {
            let world = straight_road_world(&world);
            let camera = camera.to_camera().unwrap();
            let laser = Laser::vlp16();
            let mut renderer = FrameRenderer::new(&world, camera.clone(), laser.clone()).with_look(paint);
            let frame = renderer.render(&Pose3::planar(Pose2::new(0.0, 0.0, 0.0)), 0.0, &illumination, 1);
            Rendered { look, image: frame.image, scan: frame.scan, camera, laser }
        })
        .collect()
}

/// Luminance in linear light (the sRGB encoding undone), in which blurring is an average.
fn linear_luma(img: &RgbImage, u: u32, v: u32) -> f64 {
    let linear = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
    };
    let [r, g, b] = img.get_pixel(u, v).0.map(linear);
    0.2126 * r + 0.7152 * g + 0.0722 * b
}

/// Sub-pixel centre of the bright line in `lo..=hi` along row `v`: the mean column (pixel
/// centres at +0.5) of the light above the darkest pixel, over the run around the brightest
/// pixel that stays above a fifth of its height. Far away the line is a texel or two wide and
/// bilinear filtering spreads it over several pixels with its peak on a texel centre; the
/// filtered light keeps the line's centre, its brightest pixel does not.
fn line_centre(img: &RgbImage, v: u32, lo: u32, hi: u32) -> f64 {
    let light = |u: u32| linear_luma(img, u, v);
    let peak = (lo..=hi).max_by(|&a, &b| light(a).total_cmp(&light(b))).unwrap();
    let floor = (lo..=hi).map(light).fold(f64::INFINITY, f64::min);
    let above = |u: &u32| light(*u) > floor + 0.2 * (light(peak) - floor);
    let first = (lo..=peak).rev().take_while(above).last().unwrap();
    let last = (peak..=hi).take_while(above).last().unwrap();
    let (sum, weight) = (first..=last).fold((0.0, 0.0), |(sum, weight), u| {
        let w = light(u) - floor;
        (sum + w * (f64::from(u) + 0.5), weight + w)
    });
    sum / weight
}

/// Sub-pixel column where the luma along row `v` first rises above `threshold` in `lo..hi`,
/// linearly interpolated between pixel centres (exact for a box-filtered step edge).
fn rising_edge(img: &RgbImage, v: u32, lo: u32, hi: u32, threshold: f64) -> Option<f64> {
    (lo + 1..hi).find_map(|u| {
        let (a, b) = (luma(img, u - 1, v), luma(img, u, v));
        (a <= threshold && b > threshold).then(|| f64::from(u) - 0.5 + (threshold - a) / (b - a))
    })
}

#[test]
fn lane_markings_and_kerbs_appear_where_the_camera_projects_them() {
    for Rendered { look, image: img, camera, .. } in renders() {
        markings_and_kerbs_line_up(&look, &img, &camera);
    }
}

fn markings_and_kerbs_line_up(look: &str, img: &RgbImage, camera: &Camera) {
    let edge_line_y = -(HALF_WIDTH_M - 0.35);
    for x_m in [8.0, 12.0, 16.0] {
        // The row whose centre sees the ground near x_m, and the exact ground distance it sees
        // (with no camera roll a row maps to one forward distance).
        let v = camera.project(&Point3::new(x_m, 0.0, 0.0)).expect("in front").y.floor() as u32;
        let ground_x =
            camera.back_project_ground(camera.intrinsics().cx, f64::from(v) + 0.5).expect("below the horizon").x;

        let expected = camera.project(&Point3::new(ground_x, edge_line_y, 0.0)).unwrap();
        // The painted line's centre is where the camera projects it. At 16 m the ground's
        // texels are 16 cm, which blur the line into the kerb's edge 35 cm beside it: there a
        // drawn look's narrow or yellowed line is no longer what stands out, so only the
        // default look's is measured.
        if x_m < 16.0 || look == DEFAULT_LOOK {
            let (lo, hi) = ((expected.x - 8.0) as u32, (expected.x + 8.0) as u32);
            let centre = line_centre(img, v, lo, hi);
            assert!(
                (centre - expected.x).abs() <= 1.0,
                "{look}: edge line at {x_m} m: column {centre:.2}, projected {:.2}",
                expected.x
            );
        }

        // Asphalt → kerb: where the luma steps up right of the edge line.
        let kerb = camera.project(&Point3::new(ground_x, -HALF_WIDTH_M, 0.0)).unwrap();
        let sidewalk = camera.project(&Point3::new(ground_x, -HALF_WIDTH_M - 0.25, 0.0)).unwrap();
        // Asphalt level: the darkest pixel between the edge line and the kerb; kerb level: the
        // brightest on the kerb stone (both blurred a little by the texture filter).
        let darkest =
            (expected.x as u32..kerb.x as u32).min_by(|&a, &b| luma(img, a, v).total_cmp(&luma(img, b, v))).unwrap();
        let (asphalt, kerb_luma) =
            (luma(img, darkest, v), (kerb.x as u32..=sidewalk.x as u32).map(|u| luma(img, u, v)).fold(0.0, f64::max));
        assert!(kerb_luma > asphalt + 30.0, "{look}: the kerb is lighter than asphalt ({kerb_luma} vs {asphalt})");
        let threshold = (asphalt + kerb_luma) / 2.0;
        let edge = rising_edge(img, v, darkest, sidewalk.x as u32, threshold).expect("a kerb edge");
        assert!((edge - kerb.x).abs() <= 1.0, "{look}: kerb at {x_m} m: column {edge:.2}, projected {:.2}", kerb.x);
    }
}

#[test]
fn a_placed_obstacle_covers_exactly_its_projected_outline() {
    for Rendered { look, image: img, camera, .. } in renders() {
        // Red, whatever the light and white balance: far redder than green and blue.
        let red = |u: f64, v: f64| {
            let [r, g, b] = img.get_pixel(u as u32, v as u32).0.map(f64::from);
            r > 60.0 && r > 1.6 * g.max(b)
        };
        // Near face of the box: x = 14.5, y from 1.25 to 2.25, z from 0 to 1.5 (camera at y = 0).
        let top_left = camera.project(&Point3::new(14.5, 2.25, 1.5)).unwrap();
        let bottom_right = camera.project(&Point3::new(14.5, 1.25, 0.0)).unwrap();
        let (mid_u, mid_v) = ((top_left.x + bottom_right.x) / 2.0, (top_left.y + bottom_right.y) / 2.0);
        assert!(red(mid_u, mid_v), "{look}: the box centre is red");
        assert!(
            red(top_left.x + 1.0, mid_v) && !red(top_left.x - 1.5, mid_v),
            "{look}: left edge within 1 px of {:.2}",
            top_left.x
        );
        // Seen from the left of the road's centre the box also shows its side face (y = 1.25),
        // so the silhouette's right edge is the far vertical edge of that face.
        let far_right = camera.project(&Point3::new(15.5, 1.25, 0.75)).unwrap();
        assert!(red(bottom_right.x + 0.5 * (far_right.x - bottom_right.x), mid_v), "{look}: the side face is red too");
        assert!(
            red(far_right.x - 1.0, mid_v) && !red(far_right.x + 1.5, mid_v),
            "{look}: right edge within 1 px of {:.2}",
            far_right.x
        );
        assert!(
            red(mid_u, top_left.y + 1.0) && !red(mid_u, top_left.y - 1.5),
            "{look}: top edge within 1 px of {:.2}",
            top_left.y
        );
    }
}

#[test]
fn laser_returns_hit_the_obstacle_at_its_true_range() {
    for Rendered { look, scan, laser, .. } in renders() {
        let LaserScan::RangeImage { bins, range_mm, .. } = &scan else { panic!("simulated scans are range images") };
        let azimuth = (1.75f64 / 14.5).atan();
        let bin = laser.bin_of_azimuth(azimuth);
        let beam_azimuth = laser.azimuth_rad(bin);
        let mount_z = laser.vehicle_from_laser().translation.z;
        let mut hits = 0;
        for (beam, &elevation) in laser.beam_elevations_rad().iter().enumerate() {
            let horizontal = 14.5 / beam_azimuth.cos();
            let z = mount_z + horizontal * elevation.tan();
            if !(0.05..1.45).contains(&z) {
                continue;
            }
            let expected = horizontal / elevation.cos();
            let measured = f64::from(range_mm[beam * bins + bin]) / 1000.0;
            assert!((measured - expected).abs() < 0.1, "{look}: beam {beam}: {measured:.3} m vs {expected:.3} m");
            hits += 1;
        }
        assert!(hits >= 2, "{look}: only {hits} beams reach the box face");
        // A downward beam straight behind hits the ground at mount height / tan(depression).
        let behind = laser.bin_of_azimuth(std::f64::consts::PI - 0.001);
        let measured = f64::from(range_mm[behind]) / 1000.0;
        let expected = mount_z / (-laser.beam_elevations_rad()[0]).sin();
        assert!((measured - expected).abs() < 0.1, "{look}: ground return {measured} vs {expected}");
    }
}
