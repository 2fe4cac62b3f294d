//! Labels line up with the pictures: on a simulated street the laser's obstacle pixels fall on
//! the rendered obstacle, and on the demo drive the intention region lies on the road.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use deepgoal_core::drive::Drive;
use deepgoal_core::geometry::{Camera, Laser, Pose2, Pose3};
use deepgoal_core::label::{Class, IntentionStrip, LabelConfig, compose_label, label_frame};
use deepgoal_core::map::{GeoOrigin, Oneway, RoadClass, RoadMap, Way};
use deepgoal_core::sim::FrameRenderer;
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::world::{ObjectKind, Prism, World, WorldConfig};
use image::Rgb;
use nalgebra::Point2;
use std::path::Path;

/// A straight two-way road along +x, 7 m wide, with a red 1 m box 1.5 m high at (15, 1.75).
fn street_with_a_box() -> World {
    let nodes = vec![Point2::new(-60.0, 0.0), Point2::new(250.0, 0.0)];
    let way = Way {
        osm_id: 1,
        class: RoadClass::Residential,
        oneway: Oneway::No,
        lanes: 2,
        width_m: 7.0,
        nodes: vec![0, 1],
        roundabout: false,
    };
    let map = RoadMap::from_parts(GeoOrigin::default(), nodes, vec![way], Vec::new());
    let config = WorldConfig::bare();
    let mut world = World::build(&map, &config, 1);
    let pose = Pose2::new(15.0, 1.75, 0.0);
    world.prisms.push(Prism::oriented_box(pose, 1.0, 1.0, 0.0, 1.5, [0.8, 0.05, 0.05], ObjectKind::Car));
    world.rebuild_object_index();
    world
}

fn is_red(p: &Rgb<u8>) -> bool {
    p.0[0] > 120 && p.0[1] < 80 && p.0[2] < 80
}

#[test]
fn obstacle_pixels_from_the_simulated_laser_fall_on_the_rendered_obstacle() {
    let world = street_with_a_box();
    let (camera, laser) = (Camera::default_front(), Laser::vlp16());
    let mut renderer = FrameRenderer::new(&world, camera.clone(), laser.clone());
    let frame = renderer.render(&Pose3::planar(Pose2::default()), 0.0, &Preset::Noon.illumination(), 1);
    let track: Vec<Pose2> = (0..40).map(|i| Pose2::new(f64::from(i), -1.75, 0.0)).collect();
    let strip = IntentionStrip::from_track(&track, 25.0, 1.8, 0.25).unwrap();
    let points = frame.scan.points_vehicle(&laser);
    let map = compose_label(&camera, &laser, Some(&points), &strip, &LabelConfig::default());

    let (mut obstacle, mut obstacle_on_red, mut red, mut red_covered) = (0, 0, 0, 0);
    for (u, v, p) in frame.image.enumerate_pixels() {
        let is_obstacle = map.class_at(u, v) == Some(Class::Obstacle);
        obstacle += usize::from(is_obstacle);
        obstacle_on_red += usize::from(is_obstacle && is_red(p));
        red += usize::from(is_red(p));
        red_covered += usize::from(is_obstacle && is_red(p));
    }
    println!("obstacle {obstacle}, on red {obstacle_on_red}, red {red}, covered {red_covered}");
    assert!(obstacle > 200, "the box gives obstacle pixels: {obstacle}");
    assert!(obstacle_on_red * 10 >= obstacle * 8, "{obstacle_on_red} of {obstacle} obstacle pixels are on the box");
    assert!(red_covered * 10 >= red * 6, "{red_covered} of {red} box pixels are obstacle");
    assert!(map.count(Class::Intention) > 0 && map.count(Class::Free) > 0 && map.count(Class::Unknown) > 0);
}

#[test]
fn on_the_demo_drive_the_intention_region_lies_on_the_road() {
    let drive = Drive::open(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo")).unwrap();
    let camera = drive.camera();
    let horizon_v = camera.horizon_row().unwrap();
    for t in [0, 50, 100, 150, 200, 250] {
        let label = label_frame(&drive, t, &LabelConfig::default()).unwrap();
        let image = drive.frame_image(t).unwrap();
        let (mut intention, mut lower_half, mut grey) = (0, 0, 0);
        for (u, v, p) in image.enumerate_pixels() {
            if label.map.class_at(u, v) != Some(Class::Intention) {
                continue;
            }
            assert!(f64::from(v) > horizon_v, "frame {t}: intention at ({u}, {v}) above the horizon");
            let (max, min) = (p.0.iter().max().copied().unwrap_or(0), p.0.iter().min().copied().unwrap_or(0));
            intention += 1;
            lower_half += usize::from(v >= camera.height() / 2);
            grey += usize::from(u32::from(max - min) * 100 <= 15 * u32::from(max.max(1)));
        }
        println!(
            "frame {t}: {intention} intention, {lower_half} in the lower half, {grey} grey; strip {:.1} m",
            label.strip.length_m()
        );
        assert!(intention > 5000, "frame {t}: only {intention} intention pixels");
        assert!(lower_half * 10 >= intention * 9, "frame {t}: {lower_half} of {intention} in the lower half");
        assert!(grey * 10 >= intention * 9, "frame {t}: {grey} of {intention} intention pixels are road-grey");
        assert!(label.map.count(Class::Free) > 0 && label.map.count(Class::Unknown) > 0);
    }
    let last = label_frame(&drive, drive.len() - 1, &LabelConfig::default()).unwrap();
    assert!(!last.strip.reaches_horizon() && last.map.count(Class::Intention) == 0, "no future, no intention");
}

/// The world knows where the road is: on the demo drive, the intention region's pixels
/// back-project onto carriageway (asphalt or markings), not sidewalk or grass.
#[test]
fn on_the_demo_drive_the_intention_region_is_on_the_carriageway_in_the_world() {
    use deepgoal_core::map::osm::{MapOptions, read_osm};
    use deepgoal_core::sim::world::Surface;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let drive = Drive::open(&root.join("assets/demo")).unwrap();
    let map = read_osm(&root.join("assets/maps/helsinki.osm.pbf"), &MapOptions::default()).unwrap();
    // The demo's world: the README's seed 7 (see tests/demo_drive.rs).
    let world = World::build(&map, &deepgoal_core::sim::SimConfig::default().world, 7);
    let camera = drive.camera();
    let mut shares = Vec::new();
    for t in (0..250).step_by(25) {
        let label = label_frame(&drive, t, &LabelConfig::default()).unwrap();
        let iso = drive.poses()[t].pose.to_isometry();
        let (mut road, mut total) = (0usize, 0usize);
        for (u, v, p) in label.map.mask(Class::Intention).enumerate_pixels() {
            if p.0[0] == 0 {
                continue;
            }
            let Some(ground) = camera.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5) else { continue };
            let m = iso * ground;
            total += 1;
            road += usize::from(matches!(world.surface_at(Point2::new(m.x, m.y)), Surface::Asphalt | Surface::Marking));
        }
        assert!(total > 1000, "frame {t}: {total} intention pixels");
        let share = road as f64 / total as f64;
        // The simulated driver cuts corners a little in tight turns (pure pursuit), so the
        // swept strip can graze the inner kerb there (frame 150: 83 %).
        assert!(share > 0.8, "frame {t}: {:.1} % of the intention is on the carriageway", 100.0 * share);
        shares.push(share);
    }
    let mean = shares.iter().sum::<f64>() / shares.len() as f64;
    assert!(mean > 0.97, "on average {:.1} % of the intention is on the carriageway", 100.0 * mean);
}
