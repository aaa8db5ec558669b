//! Where the car was at each sample of a log: map-matching its GPS to the track's centre line,
//! the log's own distance, or the speed integrated; and the road's height there.

use super::LogError;
use crate::model::log::Log;
use crate::model::track::Track;

/// Half-width of the moving mean of the GPS's offset from the integrated speed, s.
pub const GPS_MEAN_S: f64 = 150.0;

/// Mean Earth radius, m (IUGG).
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// How the GPS frame relates to the track's x/y frame: the local tangent plane at
/// (`lat0_deg`, `lon0_deg`), turned by `rotation_deg` (counter-clockwise), is the track frame up
/// to a shift that the matcher finds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFrame {
    /// Latitude of the track frame's origin, degrees.
    pub lat0_deg: f64,
    /// Longitude of the track frame's origin, degrees.
    pub lon0_deg: f64,
    /// Rotation from east/north to the track's x/y, degrees.
    pub rotation_deg: f64,
}

impl GpsFrame {
    /// Latitude/longitude → track x/y, m (equirectangular projection about the origin, then the
    /// rotation): a few centimetres off over a 2 km circuit.
    pub fn to_xy(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let k = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
        let e = (lon_deg - self.lon0_deg) * k * self.lat0_deg.to_radians().cos();
        let n = (lat_deg - self.lat0_deg) * k;
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        (c * e - s * n, s * e + c * n)
    }

    /// Track x/y, m → latitude/longitude, degrees (the inverse of [`GpsFrame::to_xy`]).
    pub fn to_lat_lon(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let k = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        let (e, n) = (c * x_m + s * y_m, -s * x_m + c * y_m);
        (
            self.lat0_deg + n / k,
            self.lon0_deg + e / (k * self.lat0_deg.to_radians().cos()),
        )
    }
}

/// The track's centre line: distance and x/y of each node (a closed loop of `length_m`).
#[derive(Debug, Clone, PartialEq)]
pub struct Centreline {
    /// Distance from the line, m.
    pub s_m: Vec<f64>,
    /// x, m.
    pub x_m: Vec<f64>,
    /// y, m.
    pub y_m: Vec<f64>,
    /// Lap length, m.
    pub length_m: f64,
}

impl Centreline {
    /// The point at distance `s_m` (wrapped onto the lap), linear between nodes.
    pub fn point(&self, s_m: f64) -> (f64, f64) {
        let s = s_m.rem_euclid(self.length_m);
        let n = self.s_m.len();
        let i = self.s_m.partition_point(|&v| v <= s).saturating_sub(1);
        let j = (i + 1) % n;
        let s1 = if j == 0 { self.length_m } else { self.s_m[j] };
        let t = ((s - self.s_m[i]) / (s1 - self.s_m[i])).clamp(0.0, 1.0);
        (
            self.x_m[i] + t * (self.x_m[j] - self.x_m[i]),
            self.y_m[i] + t * (self.y_m[j] - self.y_m[i]),
        )
    }

    /// The nearest point on segment `i` (node i to the next) to (x, y): (distance along the
    /// lap, squared distance, the point).
    fn project(&self, i: usize, x: f64, y: f64) -> (f64, f64, (f64, f64)) {
        let n = self.s_m.len();
        let j = (i + 1) % n;
        let s1 = if j == 0 { self.length_m } else { self.s_m[j] };
        let (ax, ay, dx, dy) = (
            self.x_m[i],
            self.y_m[i],
            self.x_m[j] - self.x_m[i],
            self.y_m[j] - self.y_m[i],
        );
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((x - ax) * dx + (y - ay) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (px, py) = (ax + t * dx, ay + t * dy);
        let d2 = (x - px).powi(2) + (y - py).powi(2);
        (self.s_m[i] + t * (s1 - self.s_m[i]), d2, (px, py))
    }

    fn nearest_all(&self, x: f64, y: f64) -> (f64, f64, (f64, f64)) {
        (0..self.s_m.len())
            .map(|i| self.project(i, x, y))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0.0, f64::INFINITY, (x, y)))
    }

    /// The nearest point among the segments within `window_m` of distance `near_m` (wrapped).
    fn nearest_near(&self, near_m: f64, window_m: f64, x: f64, y: f64) -> (f64, f64) {
        let mut best = (near_m, f64::INFINITY);
        let n = self.s_m.len();
        for i in 0..n {
            let mut d = (self.s_m[i] - near_m).rem_euclid(self.length_m);
            if d > 0.5 * self.length_m {
                d -= self.length_m;
            }
            if d.abs() > window_m {
                continue;
            }
            let (s, d2, _) = self.project(i, x, y);
            if d2 < best.1 {
                best = (s, d2);
            }
        }
        best
    }
}

/// How the positions of a log were found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionSource {
    /// GPS map-matched to the centre line (and fused with the integrated speed).
    Gps,
    /// The log's `distance_m` column.
    LogDistance,
    /// The speed integrated from the line.
    IntegratedSpeed,
}

/// The road the log was driven on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Road {
    /// The scenario's track (grade from its profile).
    Track,
    /// A straight road of constant grade (sin θ).
    Flat {
        /// sin θ (positive uphill in the direction of travel).
        sin_grade: f64,
    },
    /// A road whose height is the log's `altitude_m`.
    Altitude,
}

/// Positions along the road for each sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Positions {
    /// Distance from the start (the line, on the track), m; not wrapped.
    pub distance_m: Vec<f64>,
    /// Road height, m.
    pub elevation_m: Vec<f64>,
    /// cos θ of the grade.
    pub cos_grade: Vec<f64>,
    /// Where the distance came from.
    pub source: PositionSource,
    /// RMS distance of the GPS fixes from the centre line after matching, m.
    pub gps_rms_m: Option<f64>,
}

/// The speed integrated by the trapezoid rule, m.
pub fn integrated_distance(t: &[f64], v: &[f64]) -> Vec<f64> {
    let mut d = vec![0.0; t.len()];
    for i in 1..t.len() {
        d[i] = d[i - 1] + 0.5 * (v[i] + v[i - 1]) * (t[i] - t[i - 1]);
    }
    d
}

/// Centred moving average over `half_s` either side in time.
pub fn moving_average(t: &[f64], y: &[f64], half_s: f64) -> Vec<f64> {
    let mut prefix = vec![0.0; y.len() + 1];
    for (i, v) in y.iter().enumerate() {
        prefix[i + 1] = prefix[i] + v;
    }
    let (mut lo, mut hi) = (0, 0);
    let mut out = Vec::with_capacity(y.len());
    for &ti in t {
        while t[lo] < ti - half_s {
            lo += 1;
        }
        while hi < t.len() && t[hi] <= ti + half_s {
            hi += 1;
        }
        out.push((prefix[hi] - prefix[lo]) / (hi - lo) as f64);
    }
    out
}

/// Map-matches the GPS of `log` to `line`: the fixes are taken into the track frame, the frame
/// is aligned to the centre line (rigid iterative closest point), and each fix is projected onto
/// the nearest segment within reach of the previous one (so that a crossover is not mistaken for
/// the other road). Returns the unwrapped distance and the RMS distance off the line.
#[allow(clippy::needless_range_loop)]
fn map_match(log: &Log, line: &Centreline, frame: &GpsFrame) -> (Vec<f64>, f64) {
    let (lat, lon) = match (&log.lat_deg, &log.lon_deg) {
        (Some(a), Some(b)) => (a, b),
        _ => return (Vec::new(), f64::NAN),
    };
    let mut pts: Vec<(f64, f64)> = lat
        .iter()
        .zip(lon)
        .map(|(&a, &b)| frame.to_xy(a, b))
        .collect();
    // Align: rigid 2-D Procrustes against the nearest centre-line points, on a subsample.
    let stride = (pts.len() / 1500).max(1);
    for _ in 0..30 {
        let sub: Vec<(f64, f64)> = pts.iter().step_by(stride).copied().collect();
        let near: Vec<(f64, f64)> = sub.iter().map(|&(x, y)| line.nearest_all(x, y).2).collect();
        let n = sub.len() as f64;
        let (mx, my) = sub
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        let (nx, ny) = near
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        let (mut sxy, mut sdot) = (0.0, 0.0);
        for (p, q) in sub.iter().zip(&near) {
            let (ax, ay, bx, by) = (p.0 - mx, p.1 - my, q.0 - nx, q.1 - ny);
            sdot += ax * bx + ay * by;
            sxy += ax * by - ay * bx;
        }
        let th = sxy.atan2(sdot);
        let (s, c) = th.sin_cos();
        let shift = ((nx - mx).powi(2) + (ny - my).powi(2)).sqrt();
        for p in pts.iter_mut() {
            let (ax, ay) = (p.0 - mx, p.1 - my);
            *p = (c * ax - s * ay + nx, s * ax + c * ay + ny);
        }
        if shift < 0.01 && th.abs() < 1e-6 {
            break;
        }
    }
    // Sequential projection with continuity.
    let mut d = Vec::with_capacity(pts.len());
    let (s0, d20, _) = line.nearest_all(pts[0].0, pts[0].1);
    // A start just before the line counts as negative distance.
    let mut prev = if s0 > 0.5 * line.length_m {
        s0 - line.length_m
    } else {
        s0
    };
    d.push(prev);
    let mut sq = d20;
    for i in 1..pts.len() {
        let step = log.speed_mps[i - 1].max(log.speed_mps[i]) * (log.time_s[i] - log.time_s[i - 1]);
        let predicted = prev + step;
        let (s, d2) = line.nearest_near(predicted, 30.0 + 2.0 * step, pts[i].0, pts[i].1);
        let mut ds = (s - predicted).rem_euclid(line.length_m);
        if ds > 0.5 * line.length_m {
            ds -= line.length_m;
        }
        prev = predicted + ds;
        sq += d2;
        d.push(prev);
    }
    (d, (sq / pts.len() as f64).sqrt())
}

/// Positions of every sample of `log` on `road`. On the track, GPS is used when the log has it
/// and a frame is given (fused with the integrated speed: the speed gives the shape, the GPS the
/// offset, averaged over ±[`GPS_MEAN_S`]); else the log's distance; else the integrated speed.
pub fn positions(
    log: &Log,
    road: Road,
    track: &Track,
    line: Option<&Centreline>,
    frame: Option<&GpsFrame>,
) -> Result<Positions, LogError> {
    let integrated = integrated_distance(&log.time_s, &log.speed_mps);
    let (mut distance_m, mut source, mut gps_rms_m) =
        (integrated.clone(), PositionSource::IntegratedSpeed, None);
    if let Some(d) = &log.distance_m {
        let d0 = d[0];
        distance_m = d.iter().map(|x| x - d0).collect();
        source = PositionSource::LogDistance;
    }
    if let (Road::Track, Some(line), Some(frame), Some(_)) = (road, line, frame, &log.lat_deg) {
        let (gps, rms) = map_match(log, line, frame);
        let diff: Vec<f64> = gps.iter().zip(&integrated).map(|(g, s)| g - s).collect();
        let offset = moving_average(&log.time_s, &diff, GPS_MEAN_S);
        distance_m = integrated.iter().zip(&offset).map(|(s, o)| s + o).collect();
        source = PositionSource::Gps;
        gps_rms_m = Some(rms);
    }
    let n = log.len();
    let (elevation_m, cos_grade) = match road {
        Road::Track => {
            let pts: Vec<_> = distance_m.iter().map(|&d| track.at(d)).collect();
            (
                pts.iter().map(|p| p.elevation_m).collect(),
                pts.iter().map(|p| p.cos_grade).collect(),
            )
        }
        Road::Flat { sin_grade } => (
            distance_m.iter().map(|d| d * sin_grade).collect(),
            vec![(1.0 - sin_grade * sin_grade).sqrt(); n],
        ),
        Road::Altitude => {
            let alt = log.altitude_m.as_ref().ok_or_else(|| {
                LogError::at(
                    &log.path,
                    "header",
                    "--road altitude needs an altitude_m column",
                )
            })?;
            (moving_average(&log.time_s, alt, 2.0), vec![1.0; n])
        }
    };
    Ok(Positions {
        distance_m,
        elevation_m,
        cos_grade,
        source,
        gps_rms_m,
    })
}

/// The grade sin θ at each sample: from the track's profile, the flat road's grade, or the
/// slope of the elevation between neighbouring samples.
pub fn sin_grades(road: Road, track: &Track, pos: &Positions) -> Vec<f64> {
    let d = &pos.distance_m;
    match road {
        Road::Track => d.iter().map(|&x| track.at(x).sin_grade).collect(),
        Road::Flat { sin_grade } => vec![sin_grade; d.len()],
        Road::Altitude => (0..d.len())
            .map(|i| {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(d.len() - 1));
                let dd = d[b] - d[a];
                if dd > 0.1 {
                    ((pos.elevation_m[b] - pos.elevation_m[a]) / dd).clamp(-0.3, 0.3)
                } else {
                    0.0
                }
            })
            .collect(),
    }
}

/// The times at which the distance crosses each multiple of `lap_m` (the lap line), linear
/// between samples.
pub fn line_crossings(t: &[f64], d: &[f64], lap_m: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut next = lap_m * ((d[0] / lap_m).floor() + 1.0);
    if d[0].abs() < 1e-9 {
        out.push(t[0]);
    }
    for i in 1..d.len() {
        while d[i] >= next && d[i] > d[i - 1] {
            let f = (next - d[i - 1]) / (d[i] - d[i - 1]);
            out.push(t[i - 1] + f * (t[i] - t[i - 1]));
            next += lap_m;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_round_trips() {
        let f = GpsFrame {
            lat0_deg: 34.845,
            lon0_deg: 136.539,
            rotation_deg: -0.9,
        };
        let (lat, lon) = f.to_lat_lon(1234.5, -678.9);
        let (x, y) = f.to_xy(lat, lon);
        assert!((x - 1234.5).abs() < 1e-6 && (y + 678.9).abs() < 1e-6);
    }

    #[test]
    fn crossings_of_a_constant_speed() {
        let t: Vec<f64> = (0..=100).map(|i| i as f64).collect();
        let d: Vec<f64> = t.iter().map(|x| 25.0 * x).collect();
        let c = line_crossings(&t, &d, 1000.0);
        assert_eq!(c, vec![0.0, 40.0, 80.0]);
    }
}
