//! Per-drive appearance: how a drive looks beyond its route and preset. With
//! [`AppearanceConfig::randomize`] on, each drive draws its own from its seed (never from its
//! place in the plan): ground colours and texture, markings, trees, parked cars, facades,
//! building heights, sun, clouds and fog, the camera's height and pitch, exposure, white
//! balance, sensor noise and JPEG quality. Labels stay exact because the drive is rendered
//! with the camera its `drive.toml` records.

use super::illumination::{Illumination, Preset};
use super::render::{GroundPalette, ImageResponse, Look};
use super::world::WorldConfig;
use crate::drive::CameraMeta;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::ops::RangeInclusive;

/// Whether drives draw an appearance of their own (the `[appearance]` table of the simulator
/// configuration).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct AppearanceConfig {
    /// Draw each drive's appearance from its seed; off, every drive has the default look.
    pub randomize: bool,
}

impl AppearanceConfig {
    /// The appearance of the drive with `seed`, or `None` when not randomizing.
    pub fn for_drive(&self, seed: u64) -> Option<Appearance> {
        self.randomize.then(|| Appearance::draw(seed))
    }
}

// What `Appearance::draw` draws from; each field's documentation says its range in words.
const ASPHALT_TONE: RangeInclusive<f64> = 0.12..=0.22;
const ASPHALT_GRAIN: RangeInclusive<f64> = 0.08..=0.16;
const GRAIN_PER_M: RangeInclusive<f64> = 15.0..=40.0;
const PATCH_PER_M: RangeInclusive<f64> = 0.04..=0.16;
const PAVEMENT_LIGHTNESS: RangeInclusive<f64> = 0.32..=0.5;
const KERB_LIGHTNESS: RangeInclusive<f64> = 0.5..=0.66;
const GREY_WARMTH: RangeInclusive<f64> = -0.04..=0.04;
const GRASS_LUSH_RGB: [f64; 3] = [0.12, 0.28, 0.07];
const GRASS_DRY_RGB: [f64; 3] = [0.3, 0.3, 0.12];
const GRASS_BRIGHTNESS: RangeInclusive<f64> = 0.8..=1.15;
const MARKING_WHITE_RGB: [f64; 3] = [0.8, 0.8, 0.76];
const MARKING_YELLOW_RGB: [f64; 3] = [0.8, 0.66, 0.3];
const MARKING_BRIGHTNESS: RangeInclusive<f64> = 0.85..=1.05;
const MARKING_WIDTH_M: RangeInclusive<f64> = 0.1..=0.2;
const DASH_M: RangeInclusive<f64> = 1.5..=4.5;
const DASH_GAP_M: RangeInclusive<f64> = 3.0..=9.0;
const TREE_SPACING_M: RangeInclusive<f64> = 8.0..=40.0;
const PARKED_CARS_PER_KM: RangeInclusive<f64> = 0.0..=30.0;
const FACADE_BRIGHTNESS: RangeInclusive<f64> = 0.85..=1.1;
const FACADE_WARMTH: RangeInclusive<f64> = -0.1..=0.1;
const BUILDING_HEIGHT_SCALE: RangeInclusive<f64> = 0.7..=1.4;
const WEATHER_MIX: RangeInclusive<f64> = 0.0..=0.5;
const SUN_ELEVATION_RAD: RangeInclusive<f64> = 0.1..=1.2;
const SUN_AZIMUTH_RAD: RangeInclusive<f64> = 0.0..=std::f64::consts::TAU;
const UNIT: RangeInclusive<f64> = 0.0..=1.0;
const VISIBILITY_SCALE: RangeInclusive<f64> = 0.6..=1.5;
const CAMERA_HEIGHT_OFFSET_M: RangeInclusive<f64> = -0.15..=0.15;
/// ±2°.
const CAMERA_PITCH_OFFSET_RAD: RangeInclusive<f64> = -0.034_906_585..=0.034_906_585;
const EXPOSURE_GAIN: RangeInclusive<f64> = 0.8..=1.2;
const WHITE_BALANCE: RangeInclusive<f64> = 0.9..=1.1;
const NOISE_AMPLITUDE: RangeInclusive<f64> = 0.002..=0.02;
const JPEG_QUALITY: RangeInclusive<u8> = 60..=95;

/// Direct sunlight through cloud cover `c` is (1 − `CLOUD_SHADE` · c) of a clear sky's.
const CLOUD_SHADE: f32 = 0.7;

/// A drive's look, drawn from its seed and recorded as the `[appearance]` table of its
/// `drive.toml`. Ranges are those [`Appearance::draw`] draws from; the default look's value
/// follows in brackets. Colours are linear RGB.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Appearance {
    /// Mean asphalt albedo, 0.12–0.22 (0.17).
    pub asphalt_tone: f64,
    /// Amplitude of the asphalt's fine grain, 0.08–0.16 (0.125).
    pub asphalt_grain: f64,
    /// Asphalt grain cells per metre, 15–40 (25).
    pub grain_per_m: f64,
    /// Patches (asphalt repairs, grass tufts) per metre, 0.04–0.16 (0.08).
    pub patch_per_m: f64,
    /// Paving slabs: a grey of lightness 0.32–0.5 tinted warm or cool by up to 4 %
    /// ((0.42, 0.41, 0.39)).
    pub pavement_rgb: [f64; 3],
    /// Kerb stone: a grey of lightness 0.5–0.66 tinted by up to 4 % ((0.55, 0.55, 0.53)).
    pub kerb_rgb: [f64; 3],
    /// Grass: between lush and dry green, brightness 0.8–1.15 ((0.16, 0.27, 0.09)).
    pub grass_rgb: [f64; 3],
    /// Lane marking paint: white to yellowish, brightness 0.85–1.05 ((0.78, 0.78, 0.74)).
    pub marking_rgb: [f64; 3],
    /// Lane marking width, metres, 0.1–0.2 (0.15).
    pub marking_width_m: f64,
    /// Dash length of dashed markings, metres, 1.5–4.5 (3).
    pub dash_m: f64,
    /// Gap between dashes, metres, 3–9 (6).
    pub dash_gap_m: f64,
    /// Mean spacing of street trees, metres, 8–40 (14).
    pub tree_spacing_m: f64,
    /// Parked cars per kilometre of road side, 0–30 (10).
    pub parked_cars_per_km: f64,
    /// Gain on the facade palette: 0.85–1.1, warmer or cooler by up to 10 % ((1, 1, 1)).
    pub facade_tint_rgb: [f64; 3],
    /// Factor on building heights, 0.7–1.4 (1).
    pub building_height_scale: f64,
    /// The preset the drive's own is blended with, any of the six.
    pub weather_preset: Preset,
    /// Weight of `weather_preset` in that blend, 0–0.5 (0).
    pub weather_mix: f64,
    /// Sun elevation above the horizon, radians, 0.1–1.2 (the preset's).
    pub sun_elevation_rad: f64,
    /// Sun azimuth, radians counter-clockwise from east, 0–2π (the preset's).
    pub sun_azimuth_rad: f64,
    /// Cloud cover, 0–1 (the preset's); the direct sun is dimmed or brightened against the
    /// blended preset's cover as (1 − 0.7 · cover).
    pub clouds: f64,
    /// Factor on the blended preset's visibility (fog), 0.6–1.5 (1).
    pub visibility_scale: f64,
    /// Camera height above its configured mounting, metres, −0.15–0.15 (0).
    pub camera_height_offset_m: f64,
    /// Camera pitch (down positive) added to its configured mounting, radians, ±2° (0).
    pub camera_pitch_offset_rad: f64,
    /// Gain on the image's exposure, 0.8–1.2 (1).
    pub exposure_gain: f64,
    /// White balance: red and blue gains 0.9–1.1, green 1 ((1, 1, 1)).
    pub white_balance_rgb: [f64; 3],
    /// Half-width of the uniform per-pixel sensor noise, linear intensity, 0.002–0.02 (0.006).
    pub noise_amplitude: f64,
    /// JPEG quality of the frames, 60–95 (90).
    pub jpeg_quality: u8,
}

impl Appearance {
    /// The appearance of the drive with `seed`: every value uniform in its range, rounded to
    /// four decimals (so `drive.toml` reads plainly).
    pub fn draw(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6170_7065_6172_616e);
        let rng = &mut rng;
        let grass = uniform(rng, UNIT);
        let grass_brightness = uniform(rng, GRASS_BRIGHTNESS);
        // Most markings are white; a few are yellowed.
        let yellow = uniform(rng, UNIT).powi(2);
        let marking_brightness = uniform(rng, MARKING_BRIGHTNESS);
        Self {
            asphalt_tone: uniform(rng, ASPHALT_TONE),
            asphalt_grain: uniform(rng, ASPHALT_GRAIN),
            grain_per_m: uniform(rng, GRAIN_PER_M),
            patch_per_m: uniform(rng, PATCH_PER_M),
            pavement_rgb: tinted(rng, PAVEMENT_LIGHTNESS, GREY_WARMTH),
            kerb_rgb: tinted(rng, KERB_LIGHTNESS, GREY_WARMTH),
            grass_rgb: std::array::from_fn(|k| {
                round4(grass_brightness * (GRASS_LUSH_RGB[k] + (GRASS_DRY_RGB[k] - GRASS_LUSH_RGB[k]) * grass))
            }),
            marking_rgb: std::array::from_fn(|k| {
                round4(
                    marking_brightness
                        * (MARKING_WHITE_RGB[k] + (MARKING_YELLOW_RGB[k] - MARKING_WHITE_RGB[k]) * yellow),
                )
            }),
            marking_width_m: uniform(rng, MARKING_WIDTH_M),
            dash_m: uniform(rng, DASH_M),
            dash_gap_m: uniform(rng, DASH_GAP_M),
            tree_spacing_m: uniform(rng, TREE_SPACING_M),
            parked_cars_per_km: uniform(rng, PARKED_CARS_PER_KM),
            facade_tint_rgb: tinted(rng, FACADE_BRIGHTNESS, FACADE_WARMTH),
            building_height_scale: uniform(rng, BUILDING_HEIGHT_SCALE),
            weather_preset: Preset::ALL[rng.random_range(0..Preset::ALL.len())],
            weather_mix: uniform(rng, WEATHER_MIX),
            sun_elevation_rad: uniform(rng, SUN_ELEVATION_RAD),
            sun_azimuth_rad: uniform(rng, SUN_AZIMUTH_RAD),
            clouds: uniform(rng, UNIT),
            visibility_scale: uniform(rng, VISIBILITY_SCALE),
            camera_height_offset_m: uniform(rng, CAMERA_HEIGHT_OFFSET_M),
            camera_pitch_offset_rad: uniform(rng, CAMERA_PITCH_OFFSET_RAD),
            exposure_gain: uniform(rng, EXPOSURE_GAIN),
            white_balance_rgb: [uniform(rng, WHITE_BALANCE), 1.0, uniform(rng, WHITE_BALANCE)],
            noise_amplitude: uniform(rng, NOISE_AMPLITUDE),
            jpeg_quality: rng.random_range(JPEG_QUALITY),
        }
    }

    /// What the renderer paints with: the ground palette and the image response.
    pub fn look(&self) -> Look {
        let rgb = |c: [f64; 3]| c.map(|v| v as f32);
        Look {
            ground: GroundPalette {
                asphalt_tone: self.asphalt_tone as f32,
                asphalt_grain: self.asphalt_grain as f32,
                grain_per_m: self.grain_per_m as f32,
                patch_per_m: self.patch_per_m as f32,
                pavement_rgb: rgb(self.pavement_rgb),
                kerb_rgb: rgb(self.kerb_rgb),
                grass_rgb: rgb(self.grass_rgb),
                marking_rgb: rgb(self.marking_rgb),
            },
            image: ImageResponse {
                exposure_gain: self.exposure_gain as f32,
                white_balance_rgb: rgb(self.white_balance_rgb),
                noise_amplitude: self.noise_amplitude as f32,
            },
        }
    }

    /// `base` with this appearance's markings, trees, parked cars, facades and building heights.
    pub fn world_config(&self, base: &WorldConfig) -> WorldConfig {
        WorldConfig {
            marking_width_m: self.marking_width_m,
            dash_m: self.dash_m,
            dash_gap_m: self.dash_gap_m,
            tree_spacing_m: self.tree_spacing_m,
            parked_cars_per_km: self.parked_cars_per_km,
            facade_tint_rgb: self.facade_tint_rgb.map(|v| v as f32),
            building_height_scale: self.building_height_scale,
            ..base.clone()
        }
    }

    /// The drive's lighting: `preset` blended with `weather_preset`, under this appearance's
    /// sun, clouds and visibility.
    pub fn illumination(&self, preset: Preset) -> Illumination {
        let mut ill = preset.illumination().blended(&self.weather_preset.illumination(), self.weather_mix as f32);
        let clouds = self.clouds as f32;
        let sun = (1.0 - CLOUD_SHADE * clouds) / (1.0 - CLOUD_SHADE * ill.clouds);
        ill.sun_rgb = ill.sun_rgb.map(|c| c * sun);
        ill.clouds = clouds;
        ill.sun_elevation_rad = self.sun_elevation_rad as f32;
        ill.sun_azimuth_rad = self.sun_azimuth_rad as f32;
        ill.visibility_m *= self.visibility_scale as f32;
        ill
    }

    /// The camera `base`, raised by the height offset and pitched about the vehicle's lateral
    /// axis by the pitch offset (intrinsics unchanged).
    pub fn camera(&self, base: &CameraMeta) -> CameraMeta {
        let [w, x, y, z] = base.rotation_wxyz;
        let mounted = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        // A positive rotation about the vehicle's y axis (left) tips the view down.
        let pitch = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.camera_pitch_offset_rad);
        let q = (pitch * mounted).into_inner();
        let [tx, ty, tz] = base.translation_m;
        CameraMeta {
            translation_m: [tx, ty, tz + self.camera_height_offset_m],
            rotation_wxyz: [q.w, q.i, q.j, q.k],
            ..base.clone()
        }
    }

    /// The `[appearance]` table of `drive.toml`.
    #[allow(clippy::expect_used, reason = "an appearance is numbers and a preset name: always a TOML table")]
    pub fn to_table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("an appearance is numbers and a preset name: always a TOML table")
    }

    /// The appearance recorded in a `drive.toml`'s `[appearance]` table.
    pub fn from_table(table: &toml::Table) -> Result<Self, toml::de::Error> {
        table.clone().try_into()
    }
}

/// Uniform in `range`, rounded to four decimals and kept inside it.
fn uniform(rng: &mut ChaCha8Rng, range: RangeInclusive<f64>) -> f64 {
    round4(rng.random_range(range.clone())).clamp(*range.start(), *range.end())
}

fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// A grey of a level in `level`, warmer (redder, positive) or cooler by a share in `warmth`.
fn tinted(rng: &mut ChaCha8Rng, level: RangeInclusive<f64>, warmth: RangeInclusive<f64>) -> [f64; 3] {
    let l = uniform(rng, level);
    let w = uniform(rng, warmth);
    [round4(l * (1.0 + w)), l, round4(l * (1.0 - w))]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::DriveMeta;
    use crate::geometry::{Camera, Laser};

    #[test]
    fn the_same_seed_draws_the_same_appearance_and_other_seeds_other_ones() {
        assert_eq!(Appearance::draw(7), Appearance::draw(7));
        let drawn: Vec<Appearance> = (0..20).map(Appearance::draw).collect();
        for (i, a) in drawn.iter().enumerate() {
            for b in &drawn[i + 1..] {
                assert_ne!(a, b);
                assert_ne!(a.asphalt_tone, b.asphalt_tone, "every value is drawn anew");
            }
        }
    }

    #[test]
    fn every_drawn_value_lies_in_its_documented_range() {
        let within = |range: &RangeInclusive<f64>, v: f64, what: &str| assert!(range.contains(&v), "{what} = {v}");
        let channels = |lo: f64, hi: f64, rgb: [f64; 3], what: &str| {
            assert!(rgb.iter().all(|c| (lo..=hi).contains(c)), "{what} = {rgb:?}");
        };
        let (mut yellowish, mut white) = (false, false);
        for seed in 0..300 {
            let a = Appearance::draw(seed);
            within(&ASPHALT_TONE, a.asphalt_tone, "asphalt_tone");
            within(&ASPHALT_GRAIN, a.asphalt_grain, "asphalt_grain");
            within(&GRAIN_PER_M, a.grain_per_m, "grain_per_m");
            within(&PATCH_PER_M, a.patch_per_m, "patch_per_m");
            channels(0.32 * 0.96, 0.5 * 1.04, a.pavement_rgb, "pavement_rgb");
            channels(0.5 * 0.96, 0.66 * 1.04, a.kerb_rgb, "kerb_rgb");
            assert!(a.kerb_rgb[1] > a.asphalt_tone + 0.25, "the kerb stays well lighter than asphalt");
            channels(0.8 * 0.07, 1.15 * 0.3, a.grass_rgb, "grass_rgb");
            assert!(a.grass_rgb[1] >= a.grass_rgb[0] && a.grass_rgb[1] > a.grass_rgb[2], "grass is green");
            channels(0.85 * 0.3, 1.05 * 0.8, a.marking_rgb, "marking_rgb");
            assert!(a.marking_rgb[0] >= a.marking_rgb[1] && a.marking_rgb[1] >= a.marking_rgb[2], "white to yellow");
            yellowish |= a.marking_rgb[2] < 0.6 * a.marking_rgb[0];
            white |= a.marking_rgb[2] > 0.9 * a.marking_rgb[0];
            within(&MARKING_WIDTH_M, a.marking_width_m, "marking_width_m");
            within(&DASH_M, a.dash_m, "dash_m");
            within(&DASH_GAP_M, a.dash_gap_m, "dash_gap_m");
            within(&TREE_SPACING_M, a.tree_spacing_m, "tree_spacing_m");
            within(&PARKED_CARS_PER_KM, a.parked_cars_per_km, "parked_cars_per_km");
            channels(0.85 * 0.9, 1.1 * 1.1, a.facade_tint_rgb, "facade_tint_rgb");
            within(&BUILDING_HEIGHT_SCALE, a.building_height_scale, "building_height_scale");
            within(&WEATHER_MIX, a.weather_mix, "weather_mix");
            within(&SUN_ELEVATION_RAD, a.sun_elevation_rad, "sun_elevation_rad");
            within(&SUN_AZIMUTH_RAD, a.sun_azimuth_rad, "sun_azimuth_rad");
            within(&UNIT, a.clouds, "clouds");
            within(&VISIBILITY_SCALE, a.visibility_scale, "visibility_scale");
            within(&(-0.15..=0.15), a.camera_height_offset_m, "camera_height_offset_m");
            within(&(-2f64.to_radians()..=2f64.to_radians()), a.camera_pitch_offset_rad, "camera_pitch_offset_rad");
            within(&EXPOSURE_GAIN, a.exposure_gain, "exposure_gain");
            channels(0.9, 1.1, a.white_balance_rgb, "white_balance_rgb");
            assert_eq!(a.white_balance_rgb[1], 1.0);
            within(&NOISE_AMPLITUDE, a.noise_amplitude, "noise_amplitude");
            assert!(JPEG_QUALITY.contains(&a.jpeg_quality), "jpeg_quality = {}", a.jpeg_quality);
        }
        assert!(yellowish && white, "markings range from white to yellowish");
    }

    #[test]
    fn the_appearance_round_trips_through_drive_toml_and_old_files_read_without_it() {
        let mut meta = DriveMeta::new(
            "t",
            0.3,
            &Camera::default_front(),
            &Laser::vlp16(),
            crate::drive::VehicleMeta { width_m: 1.8, length_m: 4.5 },
            crate::map::GeoOrigin::default(),
        );
        let old = toml::to_string(&meta).unwrap();
        assert!(!old.contains("appearance"));
        let read: DriveMeta = toml::from_str(&old).unwrap();
        assert_eq!(read.appearance, None, "a drive.toml without the table reads as before");

        let drawn = Appearance::draw(3);
        meta.appearance = Some(drawn.to_table());
        let text = toml::to_string(&meta).unwrap();
        assert!(text.contains("[appearance]") && text.contains("weather_preset = "), "{text}");
        let read: DriveMeta = toml::from_str(&text).unwrap();
        assert_eq!(Appearance::from_table(&read.appearance.unwrap()).unwrap(), drawn);
    }

    #[test]
    fn the_drawn_camera_is_raised_and_pitched_by_the_offsets_and_keeps_its_intrinsics() {
        let base = CameraMeta::from(&Camera::default_front());
        let a = Appearance { camera_height_offset_m: 0.12, camera_pitch_offset_rad: -0.03, ..Appearance::draw(1) };
        let moved = a.camera(&base);
        assert_eq!((moved.fx, moved.cy, moved.width), (base.fx, base.cy, base.width));
        assert!((moved.translation_m[2] - base.translation_m[2] - 0.12).abs() < 1e-12);
        let pitch_down = |meta: &CameraMeta| {
            let camera = meta.to_camera().unwrap();
            // The optical axis (camera z) in the vehicle frame.
            let axis = camera.vehicle_from_camera().rotation * Vector3::z();
            (-axis.z).atan2(axis.x)
        };
        let (before, after) = (pitch_down(&base), pitch_down(&moved));
        assert!((before - 5f64.to_radians()).abs() < 1e-9, "the default camera looks 5° down");
        assert!((after - before + 0.03).abs() < 1e-9, "pitched up by 0.03 rad: {before} → {after}");
        let roll = moved.to_camera().unwrap().vehicle_from_camera().rotation * Vector3::x();
        assert!(roll.z.abs() < 1e-12, "no roll: image rows stay level");
    }

    #[test]
    fn the_drawn_light_keeps_the_presets_character_and_uses_the_drawn_sun() {
        let a = Appearance { weather_mix: 0.0, clouds: 0.25, visibility_scale: 1.0, ..Appearance::draw(5) };
        let noon = Preset::Noon.illumination();
        let ill = a.illumination(Preset::Noon);
        assert_eq!(ill.sun_rgb, noon.sun_rgb, "the preset's own cloud cover leaves its sun as it is");
        assert_eq!(ill.sun_elevation_rad, a.sun_elevation_rad as f32);
        let cloudy = Appearance { clouds: 1.0, ..a.clone() }.illumination(Preset::Noon);
        assert!(cloudy.sun_rgb[0] < 0.5 * noon.sun_rgb[0], "full cover dims the sun");
        let foggy = Appearance { weather_preset: Preset::Fog, weather_mix: 0.5, ..a }.illumination(Preset::Noon);
        assert!(foggy.visibility_m < noon.visibility_m && foggy.visibility_m > Preset::Fog.illumination().visibility_m);
    }
}
