//! The track: elevation and grade by distance along a closed loop, an optional cornering speed
//! limit from the centre line's curvature, and the corner names.
//!
//! Elevation is piecewise linear between the profile's nodes, so the grade `sin θ = dz/ds` is
//! constant on each segment and `∫ m g sin θ ds = m g Δz` holds exactly. Distance is measured
//! along the road from the start/finish line; lookups wrap around the lap.

use super::lookup::Piece;
use super::table::{Table1, TableError};

/// A named corner (from the shipped corner table).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Corner {
    /// Turn number.
    pub turn: u32,
    /// Common name.
    pub name: String,
    /// Start of the corner, m from the line.
    pub start_m: f64,
    /// Apex, m from the line.
    pub apex_m: f64,
    /// End of the corner, m from the line.
    pub end_m: f64,
    /// Smallest centre-line radius, m (indicative).
    pub min_radius_m: f64,
}

/// The road at one position.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackPoint {
    /// Elevation, m.
    pub elevation_m: f64,
    /// sin θ of the grade (positive uphill).
    pub sin_grade: f64,
    /// cos θ of the grade.
    pub cos_grade: f64,
    /// Cornering speed envelope, m/s (infinite without a cornering limit).
    pub speed_limit_mps: f64,
}

/// Cornering speed limit: `v ≤ √(a_lat R)`, with braking planned at `brake_decel_mps2` ahead of
/// each corner.
#[derive(Debug, Clone, PartialEq)]
pub struct CornerLimit {
    /// Lateral acceleration limit, m/s².
    pub lateral_accel_mps2: f64,
    /// Deceleration of the planned braking, m/s².
    pub brake_decel_mps2: f64,
    /// Speed envelope by distance, m/s: the limit itself and the braking curves before it. Its
    /// axis is the track's profile nodes.
    pub envelope_mps: Table1,
}

/// A closed-loop track.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Lap length, m.
    pub length_m: f64,
    /// Elevation by distance (nodes include the closing node at `length_m`).
    elevation: Table1,
    /// Grade and elevation of each segment (the elevation as `elevation` interpolates it).
    segments: Vec<Segment>,
    /// Optional cornering limit.
    pub corner_limit: Option<CornerLimit>,
    /// Named corners (may be empty).
    pub corners: Vec<Corner>,
    /// Unit vector (east, north) of each segment's heading (empty without a centre line).
    headings: Vec<[f64; 2]>,
    /// What the cornering limit was built from (the line and the lateral bounds), when known.
    pub corner_basis: Option<super::cornering::CornerBasis>,
}

/// What the road is on one profile segment, side by side for one read per step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    /// sin θ.
    sin: f64,
    /// cos θ.
    cos: f64,
    /// Elevation at the start, m.
    elevation_m: f64,
    /// Rise to the end, m (`elevation_m + t · rise_m` is the profile's interpolation).
    rise_m: f64,
}

/// Why a track could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// A table problem in the profile.
    #[error(transparent)]
    Table(#[from] TableError),
    /// The profile is not a valid road.
    #[error("{0}")]
    Invalid(String),
}

impl Track {
    /// Builds a closed loop from profile nodes `distance_m` (increasing, starting at the line)
    /// and elevations `elevation_m`; the loop closes from the last node back to the first at
    /// `length_m` (> last node).
    pub fn closed_loop(
        distance_m: Vec<f64>,
        elevation_m: Vec<f64>,
        length_m: f64,
    ) -> Result<Self, TrackError> {
        let (mut s, mut z) = (distance_m, elevation_m);
        let last = *s
            .last()
            .ok_or_else(|| TrackError::Invalid("empty profile".into()))?;
        if length_m.is_nan() || length_m <= last {
            return Err(TrackError::Invalid(format!(
                "lap length {length_m} m must exceed the last profile distance {last} m"
            )));
        }
        s.push(length_m);
        z.push(z[0]);
        let elevation = Table1::new("distance_m", s, z)?;
        let mut segments = Vec::new();
        let (xs, zs) = (elevation.axis().points(), elevation.values());
        for i in 0..xs.len() - 1 {
            let sin = (zs[i + 1] - zs[i]) / (xs[i + 1] - xs[i]);
            if sin.abs() >= 1.0 {
                return Err(TrackError::Invalid(format!(
                    "grade between {} m and {} m is steeper than vertical",
                    xs[i],
                    xs[i + 1]
                )));
            }
            segments.push(Segment {
                sin,
                cos: (1.0 - sin * sin).sqrt(),
                elevation_m: zs[i],
                rise_m: zs[i + 1] - zs[i],
            });
        }
        Ok(Self {
            length_m,
            elevation,
            segments,
            corner_limit: None,
            corners: Vec::new(),
            headings: Vec::new(),
            corner_basis: None,
        })
    }

    /// A flat loop of `length_m` (for tests and calibration).
    pub fn flat(length_m: f64) -> Self {
        Self::closed_loop(vec![0.0], vec![0.0], length_m).expect("a flat loop is valid")
    }

    /// Position wrapped onto the lap, m.
    #[inline(always)]
    pub fn wrap(&self, distance_m: f64) -> f64 {
        if distance_m >= 0.0 && distance_m < self.length_m {
            distance_m
        } else {
            self.wrap_cold(distance_m)
        }
    }

    /// The remainder behind [`Track::wrap`], out of line: inlined, LLVM would compute it (a
    /// call to `fmod`) on every step and select, although a car on its lap never needs it.
    #[cold]
    #[inline(never)]
    fn wrap_cold(&self, distance_m: f64) -> f64 {
        distance_m.rem_euclid(self.length_m)
    }

    /// The road at `distance_m` (wrapped onto the lap).
    #[inline]
    pub fn at(&self, distance_m: f64) -> TrackPoint {
        let (i, t) = self.elevation.axis().locate(self.wrap(distance_m));
        self.point(i, t)
    }

    /// The road at `distance_m`, searching from profile segment `hint` (the segment of the
    /// previous query): O(1) for a car moving along the lap. Returns the segment found, to pass
    /// as the next hint.
    #[inline(always)]
    pub fn at_from(&self, hint: usize, distance_m: f64) -> (TrackPoint, usize) {
        let (i, t) = self
            .elevation
            .axis()
            .locate_from(hint, self.wrap(distance_m));
        (self.point(i, t), i)
    }

    /// [`Track::at_from`] as the [`Piece`] of the profile segment found, for a lane's cache
    /// ([`crate::model::lookup::Cached`]): elevation, sin θ, cos θ and the cornering envelope
    /// (the [`TrackPoint`]'s fields in order), over the part of the segment on the lap. A
    /// distance off the lap gives its point only. Returns the piece and the segment.
    #[inline(always)]
    pub fn piece_from(&self, hint: usize, distance_m: f64) -> (Piece<4>, usize) {
        let x = self.wrap(distance_m);
        let axis = self.elevation.axis();
        let (i, t) = axis.locate_from(hint, x);
        if x != distance_m {
            let p = self.point(i, t);
            let values = [p.elevation_m, p.sin_grade, p.cos_grade, p.speed_limit_mps];
            return (Piece::once(values), i);
        }
        let seg = self.segments[i];
        let (limit, limit_rise) = match &self.corner_limit {
            None => (f64::INFINITY, -0.0),
            Some(c) => c.envelope_mps.span(i),
        };
        let mut piece = axis.piece(
            i,
            [seg.elevation_m, seg.sin, seg.cos, limit],
            [seg.rise_m, -0.0, -0.0, limit_rise],
        );
        piece.lo = piece.lo.max(0.0);
        piece.hi = piece.hi.min(self.length_m);
        (piece, i)
    }

    #[inline(always)]
    fn point(&self, i: usize, t: f64) -> TrackPoint {
        // The envelope shares the profile's nodes: one lookup serves both.
        let speed_limit_mps = match &self.corner_limit {
            None => f64::INFINITY,
            Some(c) => c.envelope_mps.interpolate(i, t),
        };
        let seg = self.segments[i];
        TrackPoint {
            elevation_m: seg.elevation_m + t * seg.rise_m,
            sin_grade: seg.sin,
            cos_grade: seg.cos,
            speed_limit_mps,
        }
    }

    /// Elevation at `distance_m`, m.
    pub fn elevation_m(&self, distance_m: f64) -> f64 {
        self.at(distance_m).elevation_m
    }

    /// Cornering speed envelope at `distance_m`, m/s (infinite without a corner limit).
    #[inline]
    pub fn speed_envelope_mps(&self, distance_m: f64) -> f64 {
        self.at(distance_m).speed_limit_mps
    }

    /// Profile nodes (distance, m) including the closing node.
    pub fn nodes_m(&self) -> &[f64] {
        self.elevation.axis().points()
    }

    /// Elevations at the nodes, m.
    pub fn node_elevations_m(&self) -> &[f64] {
        self.elevation.values()
    }

    /// Mean grade over the `window_m` metres that climb the most, as (sin θ, start m) — the
    /// sustained climb that the lowest gear must take.
    pub fn steepest_sustained_climb(&self, window_m: f64) -> (f64, f64) {
        let nodes = self.nodes_m();
        let mut best = (f64::NEG_INFINITY, 0.0);
        for &s0 in &nodes[..nodes.len() - 1] {
            let rise = self.elevation_m(s0 + window_m) - self.elevation_m(s0);
            let g = rise / window_m;
            if g > best.0 {
                best = (g, s0);
            }
        }
        best
    }

    /// The `count` steepest climbs of length `window_m` that do not overlap, as (start, end) in
    /// lap order, m.
    pub fn steepest_climbs(&self, window_m: f64, count: usize) -> Vec<(f64, f64)> {
        let nodes = self.nodes_m();
        let mut windows: Vec<(f64, f64)> = nodes[..nodes.len() - 1]
            .iter()
            .filter(|&&s0| s0 + window_m <= self.length_m)
            .map(|&s0| (s0, self.elevation_m(s0 + window_m) - self.elevation_m(s0)))
            .collect();
        windows.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut chosen: Vec<(f64, f64)> = Vec::new();
        for (s0, rise) in windows {
            if chosen.len() == count || rise <= 0.0 {
                break;
            }
            if chosen.iter().all(|&(a, b)| s0 + window_m <= a || s0 >= b) {
                chosen.push((s0, s0 + window_m));
            }
        }
        chosen.sort_by(|a, b| a.0.total_cmp(&b.0));
        chosen
    }

    /// Adds the headings of the centre line `x_m` (east), `y_m` (north), one point per profile
    /// node without the closing node: segment `i` points from point `i` to point `i + 1`.
    pub fn with_headings(mut self, x_m: &[f64], y_m: &[f64]) -> Result<Self, TrackError> {
        let n = self.nodes_m().len() - 1;
        if x_m.len() != n || y_m.len() != n {
            return Err(TrackError::Invalid(format!(
                "centre line has {} points, the profile {n}",
                x_m.len().min(y_m.len())
            )));
        }
        self.headings = (0..n)
            .map(|i| {
                let j = (i + 1) % n;
                let (dx, dy) = (x_m[j] - x_m[i], y_m[j] - y_m[i]);
                let l = dx.hypot(dy);
                if l > 0.0 {
                    [dx / l, dy / l]
                } else {
                    [0.0, 0.0]
                }
            })
            .collect();
        Ok(self)
    }

    /// Unit vector (east, north) of the heading on profile segment `segment` ([0, 0] without a
    /// centre line: no wind component).
    #[inline]
    pub fn heading(&self, segment: usize) -> [f64; 2] {
        self.headings.get(segment).copied().unwrap_or([0.0, 0.0])
    }

    /// Adds a cornering limit from the centre line `x_m`, `y_m` (one point per profile node,
    /// without the closing node), smoothing the curvature with a Gaussian of `smoothing_m`.
    pub fn with_corner_limit(
        self,
        x_m: &[f64],
        y_m: &[f64],
        lateral_accel_mps2: f64,
        brake_decel_mps2: f64,
        smoothing_m: f64,
    ) -> Result<Self, TrackError> {
        let nodes = self.nodes_m().to_vec();
        let n = nodes.len() - 1;
        if x_m.len() != n || y_m.len() != n {
            return Err(TrackError::Invalid(format!(
                "centre line has {} points, the profile {n}",
                x_m.len().min(y_m.len())
            )));
        }
        let curvature = smoothed_curvature(&nodes, x_m, y_m, smoothing_m);
        self.with_corner_envelope(&curvature, lateral_accel_mps2, brake_decel_mps2)
    }

    /// Adds a cornering limit from the curvature (1/m) of the driven line at each profile node
    /// (without the closing node): `v ≤ √(a_lat / |κ|)`, with braking curves ahead of it.
    pub fn with_corner_envelope(
        mut self,
        curvature: &[f64],
        lateral_accel_mps2: f64,
        brake_decel_mps2: f64,
    ) -> Result<Self, TrackError> {
        let nodes = self.nodes_m().to_vec();
        let n = nodes.len() - 1;
        if curvature.len() != n {
            return Err(TrackError::Invalid(format!(
                "curvature has {} points, the profile {n}",
                curvature.len()
            )));
        }
        let mut v: Vec<f64> = curvature
            .iter()
            .map(|k| (lateral_accel_mps2 / k.abs().max(1e-9)).sqrt())
            .collect();
        // Braking curves: v_i ≤ √(v_{i+1}² + 2 a Δs), around the loop twice so that the corner
        // just after the line brakes the end of the lap too.
        for _ in 0..2 {
            for i in (0..n).rev() {
                let next = v[(i + 1) % n];
                let ds = nodes[i + 1] - nodes[i];
                v[i] = v[i].min((next * next + 2.0 * brake_decel_mps2 * ds).sqrt());
            }
        }
        v.push(v[0]);
        self.corner_limit = Some(CornerLimit {
            lateral_accel_mps2,
            brake_decel_mps2,
            envelope_mps: Table1::new("distance_m", nodes, v)?,
        });
        Ok(self)
    }
}

/// Signed curvature (1/m) at each node of a closed polyline, from the change of heading between
/// neighbouring segments, smoothed by a circular Gaussian of standard deviation `sigma_m`.
pub fn smoothed_curvature(nodes_m: &[f64], x: &[f64], y: &[f64], sigma_m: f64) -> Vec<f64> {
    let n = x.len();
    let heading: Vec<f64> = (0..n)
        .map(|i| {
            let j = (i + 1) % n;
            (y[j] - y[i]).atan2(x[j] - x[i])
        })
        .collect();
    let seg = |i: usize| nodes_m[i + 1] - nodes_m[i];
    let raw: Vec<f64> = (0..n)
        .map(|i| {
            let prev = (i + n - 1) % n;
            let mut d = heading[i] - heading[prev];
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            d / (0.5 * (seg(prev) + seg(i)))
        })
        .collect();
    if sigma_m <= 0.0 {
        return raw;
    }
    let mean_ds = nodes_m[n] / n as f64;
    let half = (3.0 * sigma_m / mean_ds).ceil() as isize;
    let weights: Vec<f64> = (-half..=half)
        .map(|k| {
            let d = k as f64 * mean_ds;
            (-0.5 * d * d / (sigma_m * sigma_m)).exp()
        })
        .collect();
    let wsum: f64 = weights.iter().sum();
    (0..n as isize)
        .map(|i| {
            (-half..=half)
                .zip(&weights)
                .map(|(k, w)| w * raw[(i + k).rem_euclid(n as isize) as usize])
                .sum::<f64>()
                / wsum
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grade_integrates_to_height_exactly() {
        let t = Track::closed_loop(vec![0.0, 100.0, 250.0], vec![10.0, 14.0, 11.0], 400.0).unwrap();
        let p = t.at(50.0);
        assert!((p.sin_grade - 0.04).abs() < 1e-15);
        assert!((p.elevation_m - 12.0).abs() < 1e-12);
        // closing segment 250 → 400 m goes back to 10 m
        assert!((t.at(399.0).sin_grade + 1.0 / 150.0).abs() < 1e-15);
        assert!((t.at(400.0 + 50.0).elevation_m - 12.0).abs() < 1e-12);
    }

    #[test]
    fn circle_has_curvature_one_over_r() {
        let r = 50.0;
        let n = 200;
        let (mut x, mut y, mut s) = (vec![], vec![], vec![]);
        let ds = 2.0 * std::f64::consts::PI * r / n as f64;
        for i in 0..n {
            let a = i as f64 / n as f64 * 2.0 * std::f64::consts::PI;
            x.push(r * a.cos());
            y.push(r * a.sin());
            s.push(i as f64 * ds);
        }
        s.push(n as f64 * ds);
        let k = smoothed_curvature(&s, &x, &y, 5.0);
        for v in k {
            assert!((v - 1.0 / r).abs() < 1e-3 / r);
        }
    }
}
