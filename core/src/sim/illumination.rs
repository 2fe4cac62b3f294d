//! Illumination and weather presets, so that simulated drives differ the way the paper's 21
//! drives over three days do.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A named lighting/weather condition for a whole drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Low warm sun from the east, long contrast.
    Morning,
    /// High white sun.
    Noon,
    /// Low orange sun, dim.
    Evening,
    /// Flat grey light, no sun.
    Overcast,
    /// After rain: dark wet asphalt with sheen.
    Wet,
    /// Dense fog: contrast falls with distance.
    Fog,
}

impl Preset {
    /// All presets, in a fixed order.
    pub const ALL: [Preset; 6] =
        [Preset::Morning, Preset::Noon, Preset::Evening, Preset::Overcast, Preset::Wet, Preset::Fog];

    /// The preset's lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Morning => "morning",
            Preset::Noon => "noon",
            Preset::Evening => "evening",
            Preset::Overcast => "overcast",
            Preset::Wet => "wet",
            Preset::Fog => "fog",
        }
    }

    /// The lighting parameters of this preset.
    pub fn illumination(self) -> Illumination {
        let base = Illumination {
            sun_azimuth_rad: 1.0,
            sun_elevation_rad: 0.9,
            sun_rgb: [1.0, 0.97, 0.92],
            ambient_rgb: [0.42, 0.45, 0.5],
            sky_zenith_rgb: [0.25, 0.45, 0.85],
            sky_horizon_rgb: [0.7, 0.8, 0.92],
            fog_rgb: [0.72, 0.78, 0.86],
            visibility_m: 900.0,
            exposure: 1.0,
            wetness: 0.0,
            clouds: 0.25,
        };
        match self {
            Preset::Morning => Illumination {
                sun_azimuth_rad: 0.2,
                sun_elevation_rad: 0.3,
                sun_rgb: [1.0, 0.85, 0.65],
                ambient_rgb: [0.38, 0.4, 0.48],
                sky_zenith_rgb: [0.35, 0.5, 0.8],
                sky_horizon_rgb: [0.95, 0.82, 0.7],
                fog_rgb: [0.85, 0.8, 0.75],
                visibility_m: 600.0,
                exposure: 0.95,
                ..base
            },
            Preset::Noon => base,
            Preset::Evening => Illumination {
                sun_azimuth_rad: 3.6,
                sun_elevation_rad: 0.18,
                sun_rgb: [1.0, 0.62, 0.35],
                ambient_rgb: [0.3, 0.27, 0.33],
                sky_zenith_rgb: [0.22, 0.25, 0.5],
                sky_horizon_rgb: [0.98, 0.62, 0.4],
                fog_rgb: [0.7, 0.52, 0.45],
                visibility_m: 700.0,
                exposure: 0.75,
                ..base
            },
            Preset::Overcast => Illumination {
                sun_rgb: [0.0, 0.0, 0.0],
                ambient_rgb: [0.78, 0.8, 0.82],
                sky_zenith_rgb: [0.62, 0.64, 0.67],
                sky_horizon_rgb: [0.8, 0.81, 0.83],
                fog_rgb: [0.76, 0.77, 0.79],
                visibility_m: 500.0,
                exposure: 0.92,
                clouds: 0.9,
                ..base
            },
            Preset::Wet => Illumination {
                sun_rgb: [0.15, 0.15, 0.16],
                ambient_rgb: [0.62, 0.64, 0.68],
                sky_zenith_rgb: [0.45, 0.48, 0.53],
                sky_horizon_rgb: [0.68, 0.7, 0.73],
                fog_rgb: [0.6, 0.62, 0.66],
                visibility_m: 350.0,
                exposure: 0.85,
                wetness: 1.0,
                clouds: 0.8,
                ..base
            },
            Preset::Fog => Illumination {
                sun_rgb: [0.05, 0.05, 0.05],
                ambient_rgb: [0.78, 0.78, 0.8],
                sky_zenith_rgb: [0.8, 0.81, 0.82],
                sky_horizon_rgb: [0.85, 0.86, 0.87],
                fog_rgb: [0.84, 0.85, 0.86],
                visibility_m: 70.0,
                exposure: 0.95,
                clouds: 0.0,
                ..base
            },
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Preset {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::ALL.into_iter().find(|p| p.name() == s).ok_or_else(|| {
            let names: Vec<_> = Preset::ALL.iter().map(|p| p.name()).collect();
            format!("unknown preset {s:?}; expected one of {}", names.join(", "))
        })
    }
}

/// Lighting of a drive: a sun, an ambient term, a sky gradient and fog.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Illumination {
    /// Sun azimuth in the map frame, radians counter-clockwise from east.
    pub sun_azimuth_rad: f32,
    /// Sun elevation above the horizon, radians.
    pub sun_elevation_rad: f32,
    /// Direct sunlight colour and strength.
    pub sun_rgb: [f32; 3],
    /// Sky (ambient) light.
    pub ambient_rgb: [f32; 3],
    /// Sky colour straight up.
    pub sky_zenith_rgb: [f32; 3],
    /// Sky colour at the horizon.
    pub sky_horizon_rgb: [f32; 3],
    /// Colour that distant things fade to.
    pub fog_rgb: [f32; 3],
    /// Distance at which contrast falls to 1/e, metres.
    pub visibility_m: f32,
    /// Overall gain applied before tone mapping.
    pub exposure: f32,
    /// 0 dry … 1 wet (darker ground, sky reflection on asphalt).
    pub wetness: f32,
    /// Cloud cover 0 … 1.
    pub clouds: f32,
}

impl Illumination {
    /// Unit vector towards the sun in the map frame.
    pub fn sun_direction(&self) -> [f32; 3] {
        let (se, ce) = self.sun_elevation_rad.sin_cos();
        let (sa, ca) = self.sun_azimuth_rad.sin_cos();
        [ce * ca, ce * sa, se]
    }

    /// `self` moved a share `t` (0 … 1) of the way towards `other`, every parameter alike: the
    /// continuum between presets.
    pub fn blended(&self, other: &Illumination, t: f32) -> Illumination {
        let mix = |a: f32, b: f32| a * (1.0 - t) + b * t;
        let mix3 = |a: [f32; 3], b: [f32; 3]| [mix(a[0], b[0]), mix(a[1], b[1]), mix(a[2], b[2])];
        Illumination {
            sun_azimuth_rad: mix(self.sun_azimuth_rad, other.sun_azimuth_rad),
            sun_elevation_rad: mix(self.sun_elevation_rad, other.sun_elevation_rad),
            sun_rgb: mix3(self.sun_rgb, other.sun_rgb),
            ambient_rgb: mix3(self.ambient_rgb, other.ambient_rgb),
            sky_zenith_rgb: mix3(self.sky_zenith_rgb, other.sky_zenith_rgb),
            sky_horizon_rgb: mix3(self.sky_horizon_rgb, other.sky_horizon_rgb),
            fog_rgb: mix3(self.fog_rgb, other.fog_rgb),
            visibility_m: mix(self.visibility_m, other.visibility_m),
            exposure: mix(self.exposure, other.exposure),
            wetness: mix(self.wetness, other.wetness),
            clouds: mix(self.clouds, other.clouds),
        }
    }

    /// Light falling on a surface with unit normal `n` (map frame), per channel.
    pub fn irradiance(&self, n: [f32; 3]) -> [f32; 3] {
        let s = self.sun_direction();
        let lambert = (n[0] * s[0] + n[1] * s[1] + n[2] * s[2]).max(0.0);
        // Vertical faces see half the sky.
        let sky = 0.75 + 0.25 * n[2];
        [
            self.ambient_rgb[0] * sky + self.sun_rgb[0] * lambert,
            self.ambient_rgb[1] * sky + self.sun_rgb[1] * lambert,
            self.ambient_rgb[2] * sky + self.sun_rgb[2] * lambert,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_from_their_names_and_reject_others() {
        for p in Preset::ALL {
            assert_eq!(p.name().parse::<Preset>(), Ok(p));
        }
        let err = "dusk".parse::<Preset>().unwrap_err();
        assert!(err.contains("dusk") && err.contains("overcast"));
    }

    #[test]
    fn blending_runs_from_one_preset_to_the_other() {
        let (noon, fog) = (Preset::Noon.illumination(), Preset::Fog.illumination());
        assert_eq!(noon.blended(&fog, 0.0), noon);
        assert_eq!(noon.blended(&fog, 1.0), fog);
        let half = noon.blended(&fog, 0.5);
        assert!(half.visibility_m < noon.visibility_m && half.visibility_m > fog.visibility_m);
        assert!(half.sun_rgb[0] < noon.sun_rgb[0] && half.sun_rgb[0] > fog.sun_rgb[0]);
    }

    #[test]
    fn the_sun_lights_faces_towards_it_more() {
        let ill = Preset::Noon.illumination();
        let up = ill.irradiance([0.0, 0.0, 1.0]);
        let down = ill.irradiance([0.0, 0.0, -1.0]);
        assert!(up[0] > down[0] + 0.5);
    }
}
