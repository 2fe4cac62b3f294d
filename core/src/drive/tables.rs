//! The CSV files of a drive: `poses.csv`, `gps.csv` and `route.csv`, read with line-numbered
//! errors and written with round-trip precision.

use std::path::Path;

use nalgebra::Point2;

use super::{DriveError, GpsFix, TimedPose};
use crate::geometry::Pose3;

/// Columns of `poses.csv`, in order.
pub(super) const POSES_HEADER: [&str; 7] = ["t_s", "x_m", "y_m", "z_m", "yaw_rad", "pitch_rad", "roll_rad"];
/// Columns of `gps.csv`, in order.
pub(super) const GPS_HEADER: [&str; 4] = ["t_s", "lat_deg", "lon_deg", "fix_quality"];
/// Columns of `route.csv`, in order.
pub(super) const ROUTE_HEADER: [&str; 2] = ["x_m", "y_m"];

/// One data row: its 1-based line and its fields.
struct Row {
    line: usize,
    fields: csv::StringRecord,
}

impl Row {
    /// Column `i` (named `name`) as a finite number.
    fn number(&self, path: &Path, i: usize, name: &str) -> Result<f64, DriveError> {
        let text = self.fields.get(i).unwrap_or("");
        let value: f64 = text.parse().map_err(|_| {
            DriveError::at_line(path.to_path_buf(), self.line, format!("{name} is not a number: {text:?}"))
        })?;
        if value.is_nan() {
            Err(self.bad(path, format!("{name} is NaN")))
        } else if value.is_infinite() {
            Err(self.bad(path, format!("{name} is infinite")))
        } else {
            Ok(value)
        }
    }

    fn bad(&self, path: &Path, message: String) -> DriveError {
        DriveError::at_line(path.to_path_buf(), self.line, message)
    }
}

/// Parses a CSV file whose header must be exactly `header`.
fn read_rows(bytes: &[u8], path: &Path, header: &[&str]) -> Result<Vec<Row>, DriveError> {
    let expected = header.join(",");
    let csv_error = |e: csv::Error| {
        let line = e.position().map_or(1, |p| p.line() as usize);
        let message = match e.kind() {
            csv::ErrorKind::UnequalLengths { len, .. } => {
                format!("{len} fields, expected {} ({expected})", header.len())
            }
            csv::ErrorKind::Utf8 { .. } => "not UTF-8 text".to_string(),
            _ => e.to_string(),
        };
        DriveError::at_line(path.to_path_buf(), line, message)
    };
    let mut reader = csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).from_reader(bytes);
    let found = reader.headers().map_err(csv_error)?.clone();
    let header_error = |message: String| DriveError::at_line(path.to_path_buf(), 1, message);
    if found.iter().all(str::is_empty) {
        return Err(header_error(format!("empty file, expected the header {expected}")));
    }
    if let Some(missing) = header.iter().find(|h| !found.iter().any(|f| f == **h)) {
        return Err(header_error(format!("column {missing} is missing (the header must be {expected})")));
    }
    if let Some(extra) = found.iter().find(|f| !header.contains(f)) {
        return Err(header_error(format!("unexpected column {extra:?} (the header must be {expected})")));
    }
    if found.len() != header.len() || found.iter().zip(header).any(|(f, h)| f != *h) {
        return Err(header_error(format!(
            "columns must be in the order {expected}, found {}",
            found.iter().collect::<Vec<_>>().join(",")
        )));
    }
    let mut rows = Vec::new();
    for record in reader.records() {
        let fields = record.map_err(csv_error)?;
        let line = fields.position().map_or(rows.len() + 2, |p| p.line() as usize);
        rows.push(Row { line, fields });
    }
    Ok(rows)
}

/// Errors unless `t_s` is after the previous row's time.
fn check_increasing(row: &Row, path: &Path, previous: Option<f64>, t_s: f64) -> Result<(), DriveError> {
    match previous {
        Some(p) if t_s <= p => {
            Err(row.bad(path, format!("t_s {t_s} is not after the previous row's {p} (times must strictly increase)")))
        }
        _ => Ok(()),
    }
}

/// Parses `poses.csv`.
pub(super) fn parse_poses(bytes: &[u8], path: &Path) -> Result<Vec<TimedPose>, DriveError> {
    let mut poses: Vec<TimedPose> = Vec::new();
    for row in read_rows(bytes, path, &POSES_HEADER)? {
        let mut v = [0.0; 7];
        for (i, name) in POSES_HEADER.iter().enumerate() {
            v[i] = row.number(path, i, name)?;
        }
        check_increasing(&row, path, poses.last().map(|p| p.t_s), v[0])?;
        poses.push(TimedPose {
            t_s: v[0],
            pose: Pose3 { x_m: v[1], y_m: v[2], z_m: v[3], yaw_rad: v[4], pitch_rad: v[5], roll_rad: v[6] },
        });
    }
    Ok(poses)
}

/// Parses `gps.csv`.
pub(super) fn parse_gps(bytes: &[u8], path: &Path) -> Result<Vec<GpsFix>, DriveError> {
    let mut fixes: Vec<GpsFix> = Vec::new();
    for row in read_rows(bytes, path, &GPS_HEADER)? {
        let t_s = row.number(path, 0, "t_s")?;
        let lat_deg = row.number(path, 1, "lat_deg")?;
        let lon_deg = row.number(path, 2, "lon_deg")?;
        let quality = row.fields.get(3).unwrap_or("");
        let fix_quality = quality
            .parse()
            .map_err(|_| row.bad(path, format!("fix_quality is not an integer in 0..=255: {quality:?}")))?;
        if lat_deg.abs() > 90.0 {
            return Err(row.bad(path, format!("lat_deg {lat_deg} is outside [-90, 90]")));
        }
        if lon_deg.abs() > 180.0 {
            return Err(row.bad(path, format!("lon_deg {lon_deg} is outside [-180, 180]")));
        }
        check_increasing(&row, path, fixes.last().map(|f| f.t_s), t_s)?;
        fixes.push(GpsFix { t_s, lat_deg, lon_deg, fix_quality });
    }
    Ok(fixes)
}

/// Parses `route.csv`.
pub(super) fn parse_route(bytes: &[u8], path: &Path) -> Result<Vec<Point2<f64>>, DriveError> {
    let mut route = Vec::new();
    for row in read_rows(bytes, path, &ROUTE_HEADER)? {
        route.push(Point2::new(row.number(path, 0, "x_m")?, row.number(path, 1, "y_m")?));
    }
    check_route(&route, path)?;
    Ok(route)
}

/// Errors unless a route has at least two points, all finite.
pub(super) fn check_route(route: &[Point2<f64>], path: &Path) -> Result<(), DriveError> {
    if route.len() < 2 {
        return Err(DriveError::in_file(
            path.to_path_buf(),
            format!("the route needs at least 2 points, found {}", route.len()),
        ));
    }
    if let Some(i) = route.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(DriveError::in_file(
            path.to_path_buf(),
            format!("route point {i} ({}, {}) is not finite", route[i].x, route[i].y),
        ));
    }
    Ok(())
}

/// A CSV table with `header` and one line per row; numbers use Rust's shortest round-trip
/// form, so reading gives back the exact values.
fn table<const N: usize>(header: &[&str], rows: impl Iterator<Item = [String; N]>) -> String {
    let mut text = header.join(",");
    text.push('\n');
    for row in rows {
        text.push_str(&row.join(","));
        text.push('\n');
    }
    text
}

/// The text of `poses.csv`.
pub(super) fn poses_csv(poses: &[TimedPose]) -> String {
    table(
        &POSES_HEADER,
        poses.iter().map(|p| {
            let q = &p.pose;
            [p.t_s, q.x_m, q.y_m, q.z_m, q.yaw_rad, q.pitch_rad, q.roll_rad].map(|v| v.to_string())
        }),
    )
}

/// The text of `gps.csv`.
pub(super) fn gps_csv(fixes: &[GpsFix]) -> String {
    table(
        &GPS_HEADER,
        fixes
            .iter()
            .map(|f| [f.t_s.to_string(), f.lat_deg.to_string(), f.lon_deg.to_string(), f.fix_quality.to_string()]),
    )
}

/// The text of `route.csv`.
pub(super) fn route_csv(route: &[Point2<f64>]) -> String {
    table(&ROUTE_HEADER, route.iter().map(|p| [p.x.to_string(), p.y.to_string()]))
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "t_s,x_m,y_m,z_m,yaw_rad,pitch_rad,roll_rad\n";

    fn poses_err(text: &str) -> String {
        parse_poses(text.as_bytes(), Path::new("poses.csv")).unwrap_err().to_string()
    }

    #[test]
    fn poses_round_trip_exactly() {
        let poses: Vec<TimedPose> = (0..5)
            .map(|i| TimedPose {
                t_s: 0.3 * f64::from(i),
                pose: Pose3 {
                    x_m: 1.0 / 3.0 + f64::from(i),
                    y_m: -1e-9,
                    z_m: 123456.789,
                    yaw_rad: std::f64::consts::PI,
                    pitch_rad: 1e-300,
                    roll_rad: -0.1,
                },
            })
            .collect();
        let text = poses_csv(&poses);
        assert_eq!(parse_poses(text.as_bytes(), Path::new("p")).unwrap(), poses);
    }

    #[test]
    fn a_nan_pose_is_refused_with_its_line_and_column() {
        let text = format!("{HEADER}0,0,0,0,0,0,0\n0.3,NaN,0,0,0,0,0\n");
        assert_eq!(poses_err(&text), "poses.csv line 3: x_m is NaN");
        let text = format!("{HEADER}0,0,0,inf,0,0,0\n");
        assert_eq!(poses_err(&text), "poses.csv line 2: z_m is infinite");
        let text = format!("{HEADER}0,0,0,0,abc,0,0\n");
        assert!(poses_err(&text).contains("line 2: yaw_rad is not a number"));
    }

    #[test]
    fn time_going_backwards_or_standing_still_is_refused() {
        let text = format!("{HEADER}0,0,0,0,0,0,0\n0.3,0,0,0,0,0,0\n0.3,0,0,0,0,0,0\n");
        let msg = poses_err(&text);
        assert!(msg.starts_with("poses.csv line 4: t_s 0.3 is not after"), "{msg}");
    }

    #[test]
    fn a_missing_or_misplaced_column_is_named() {
        let msg = poses_err("t_s,x_m,y_m,yaw_rad,pitch_rad,roll_rad\n");
        assert!(msg.starts_with("poses.csv line 1: column z_m is missing"), "{msg}");
        let msg = poses_err("t_s,x_m,y_m,z_m,yaw_rad,pitch_rad,roll_rad,speed\n");
        assert!(msg.contains("unexpected column \"speed\""), "{msg}");
        let msg = poses_err("x_m,t_s,y_m,z_m,yaw_rad,pitch_rad,roll_rad\n");
        assert!(msg.contains("order"), "{msg}");
        assert!(poses_err("").contains("line 1: empty file"));
    }

    #[test]
    fn a_short_row_names_its_line() {
        let msg = poses_err(&format!("{HEADER}0,0,0,0,0,0,0\n0.3,1,2\n"));
        assert!(msg.starts_with("poses.csv line 3: 3 fields, expected 7"), "{msg}");
    }

    #[test]
    fn a_route_with_one_point_is_refused() {
        let err = parse_route(b"x_m,y_m\n1,2\n", Path::new("d/route.csv")).unwrap_err();
        assert_eq!(err.to_string(), "d/route.csv: the route needs at least 2 points, found 1");
        let err = parse_route(b"x_m,y_m\n", Path::new("d/route.csv")).unwrap_err();
        assert_eq!(err.to_string(), "d/route.csv: the route needs at least 2 points, found 0");
    }

    #[test]
    fn gps_values_are_range_checked() {
        let path = Path::new("gps.csv");
        let ok = "t_s,lat_deg,lon_deg,fix_quality\n0,48.1,11.5,4\n1,48.2,11.6,1\n";
        let fixes = parse_gps(ok.as_bytes(), path).unwrap();
        assert_eq!(parse_gps(gps_csv(&fixes).as_bytes(), path).unwrap(), fixes);
        let bad = "t_s,lat_deg,lon_deg,fix_quality\n0,98.1,11.5,4\n";
        assert!(parse_gps(bad.as_bytes(), path).unwrap_err().to_string().contains("line 2: lat_deg"));
        let bad = "t_s,lat_deg,lon_deg,fix_quality\n0,48.1,11.5,300\n";
        assert!(parse_gps(bad.as_bytes(), path).unwrap_err().to_string().contains("fix_quality"));
    }
}
