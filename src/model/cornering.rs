//! The cornering limit's physical basis and the line it is driven on.
//!
//! A car on a curve of radius R at speed v needs the lateral acceleration a = v²/R. Two things
//! bound it on a light, narrow three-wheeler:
//!
//! - **tyre grip**: the tyres' side force is at most μ times the load, so a ≤ μ g;
//! - **roll-over**: the car tips about the line joining the outer wheels' contact points when the
//!   moment of the centrifugal force about that line, m a h, exceeds the moment of the weight,
//!   m g d (h the height of the centre of gravity, d the horizontal distance from the centre of
//!   gravity to the tipping line, both measured across the direction of travel). For a rigid
//!   four-wheeler of track width t, d = t/2 and a ≤ g (t/2)/h. On a three-wheeler the tipping line
//!   runs from the outer wheel of the twin axle to the single wheel: at the centre of gravity it is
//!   only (t/2)·(ℓ/L) from the middle, where ℓ is the distance from the centre of gravity to the
//!   single wheel's axle and L the wheelbase. By the moment balance of the static axle loads,
//!   ℓ/L is the share of the weight that the twin axle carries; the lateral force's lever about the
//!   slanted line shrinks by the same cosine as the weight's, so a ≤ g·share·(t/2)/h.
//!
//! The smaller of the two binds. The limit is applied to the curvature of the line the car drives:
//! the centre line, or a racing line mapped onto the centre line's distance (so that the elevation,
//! the corner table and the distances stay those of the centre line).

/// The line whose curvature sets the cornering limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CornerLine {
    /// The track's centre line (the profile's x, y).
    #[default]
    Centre,
    /// A racing line, projected onto the centre line.
    Racing,
}

impl CornerLine {
    /// Lower-case name, as in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Centre => "centre",
            Self::Racing => "racing",
        }
    }
}

/// Which bound sets the lateral limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LateralBinding {
    /// A lateral acceleration given directly.
    Given,
    /// Tyre grip, μ g.
    Grip,
    /// Roll-over, g·share·(t/2)/h.
    RollOver,
}

impl LateralBinding {
    /// Short description.
    pub fn name(self) -> &'static str {
        match self {
            Self::Given => "the given lateral_accel_mps2",
            Self::Grip => "tyre grip",
            Self::RollOver => "roll-over",
        }
    }
}

/// The candidate lateral limits, m/s²; those not given are `None`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralLimit {
    /// A limit given directly.
    pub given_mps2: Option<f64>,
    /// Tyre grip μ g.
    pub grip_mps2: Option<f64>,
    /// Roll-over g·share·(t/2)/h.
    pub rollover_mps2: Option<f64>,
}

impl LateralLimit {
    /// The binding (smallest) limit and which one it is; `None` if none is given.
    pub fn binding(&self) -> Option<(f64, LateralBinding)> {
        [
            (self.given_mps2, LateralBinding::Given),
            (self.grip_mps2, LateralBinding::Grip),
            (self.rollover_mps2, LateralBinding::RollOver),
        ]
        .into_iter()
        .filter_map(|(a, b)| a.map(|a| (a, b)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
    }
}

/// What the cornering limit was built from (for reports).
#[derive(Debug, Clone, PartialEq)]
pub struct CornerBasis {
    /// The line driven.
    pub line: CornerLine,
    /// The candidate limits.
    pub lateral: LateralLimit,
}

/// Roll-over limit of a three-wheeler, m/s²: `g · share · (t/2) / h`, with `share` the fraction
/// of the weight on the twin axle (1 gives the rigid four-wheeler's `g (t/2)/h`).
pub fn rollover_accel_mps2(
    gravity_mps2: f64,
    track_width_m: f64,
    cg_height_m: f64,
    twin_axle_load_share: f64,
) -> f64 {
    gravity_mps2 * twin_axle_load_share * 0.5 * track_width_m / cg_height_m
}

/// Curvature of a racing line (closed polyline `rx`, `ry`) at the centre line's nodes.
///
/// Each racing-line point is projected onto the closed centre line (`cx`, `cy` at distances
/// `nodes_m`, which include the closing node): the first point onto the nearest segment of the
/// whole loop, every later one onto the nearest segment within a window ahead of the previous
/// projection, so that a point never jumps to another road where the track crosses itself. The
/// racing line's curvature, from its own arc length and smoothed by a Gaussian of `sigma_m`, is
/// then interpolated (periodically, linearly in the projected distance) at every centre-line node.
pub fn racing_line_curvature(
    nodes_m: &[f64],
    cx: &[f64],
    cy: &[f64],
    rx: &[f64],
    ry: &[f64],
    sigma_m: f64,
) -> Vec<f64> {
    let n = cx.len();
    let lap = nodes_m[n];
    // The racing line's own arc length and curvature.
    let m = rx.len();
    let mut rs = vec![0.0; m + 1];
    for i in 0..m {
        let j = (i + 1) % m;
        rs[i + 1] = rs[i] + (rx[j] - rx[i]).hypot(ry[j] - ry[i]);
    }
    let kr = super::track::smoothed_curvature(&rs, rx, ry, sigma_m);

    // Projection of point (px, py) onto centre segment i: (distance², s along the centre line).
    let project = |i: usize, px: f64, py: f64| {
        let j = (i + 1) % n;
        let (dx, dy) = (cx[j] - cx[i], cy[j] - cy[i]);
        let len2 = dx * dx + dy * dy;
        let t = (((px - cx[i]) * dx + (py - cy[i]) * dy) / len2).clamp(0.0, 1.0);
        let (ex, ey) = (cx[i] + t * dx - px, cy[i] + t * dy - py);
        (
            ex * ex + ey * ey,
            nodes_m[i] + t * (nodes_m[i + 1] - nodes_m[i]),
        )
    };
    let nearest = |segs: &mut dyn Iterator<Item = usize>, px: f64, py: f64| {
        segs.map(|i| project(i, px, py))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|p| p.1)
            .unwrap_or(0.0)
    };
    let mean_ds = lap / n as f64;
    let (back, ahead) = (
        (20.0 / mean_ds).ceil() as usize,
        (80.0 / mean_ds).ceil() as usize,
    );
    let mut s_proj = Vec::with_capacity(m);
    let mut s_prev = nearest(&mut (0..n), rx[0], ry[0]);
    let mut turns = 0.0;
    for k in 0..m {
        if k > 0 {
            let i0 = ((s_prev.rem_euclid(lap)) / mean_ds) as usize;
            let mut window = (0..back + ahead).map(|d| (i0 + n + d - back) % n);
            let s = nearest(&mut window, rx[k], ry[k]) + turns;
            // Unwrap across the line: a projection far behind the previous one has passed it.
            let s = if s < s_prev - 0.5 * lap {
                turns += lap;
                s + lap
            } else {
                s
            };
            s_prev = s;
        }
        s_proj.push(s_prev);
    }
    // Keep a strictly increasing axis (a racing-line point that projects behind its predecessor
    // adds nothing that its neighbours do not already say).
    let (mut axis, mut val) = (Vec::with_capacity(m + 2), Vec::with_capacity(m + 2));
    for (&s, &k) in s_proj.iter().zip(&kr) {
        if axis.last().is_none_or(|&l| s > l + 1e-9) {
            axis.push(s);
            val.push(k);
        }
    }
    // Periodic interpolation: bracket the loop with the neighbours one lap away. `axis` is not
    // empty: io::tables reads a racing line of at least three points, and the first projection
    // is always pushed.
    let (first, last) = (axis[0], *axis.last().expect("racing line has points"));
    let (k_first, k_last) = (val[0], *val.last().expect("racing line has points"));
    axis.insert(0, last - lap);
    val.insert(0, k_last);
    axis.push(first + lap);
    val.push(k_first);
    nodes_m[..n]
        .iter()
        .map(|&s| {
            let s = if s < axis[0] {
                s + lap
            } else if s > axis[axis.len() - 1] {
                s - lap
            } else {
                s
            };
            let j = axis.partition_point(|&a| a <= s).clamp(1, axis.len() - 1);
            let t = (s - axis[j - 1]) / (axis[j] - axis[j - 1]);
            val[j - 1] + t * (val[j] - val[j - 1])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(r: f64, n: usize, phase: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let (mut x, mut y, mut s) = (vec![], vec![], vec![]);
        let ds = 2.0 * std::f64::consts::PI * r / n as f64;
        for i in 0..n {
            let a = phase + i as f64 / n as f64 * 2.0 * std::f64::consts::PI;
            x.push(r * a.cos());
            y.push(r * a.sin());
            s.push(i as f64 * ds);
        }
        s.push(n as f64 * ds);
        (s, x, y)
    }

    #[test]
    fn rollover_is_the_moment_balance() {
        // Rigid car: m a h = m g t/2 at the limit.
        let a = rollover_accel_mps2(9.81, 0.8, 0.4, 1.0);
        assert!((a * 0.4 - 9.81 * 0.4).abs() < 1e-12);
        // Three-wheeler: the tipping line from (0, t/2) to (L, 0); centre of gravity at (x, 0)
        // with the twin axle carrying (L − x)/L. Distance from the CG to the line, and the
        // lateral force's lever about it, computed directly.
        let (t, h, l, x) = (0.8_f64, 0.4_f64, 1.6_f64, 0.5_f64);
        let norm = (l * l + 0.25 * t * t).sqrt();
        let d = 0.5 * t * (l - x) / norm; // weight's lever
        let lever_y = h * l / norm; // lateral force's lever per unit a (component across the line)
        let a_direct = 9.81 * d / lever_y;
        let a_model = rollover_accel_mps2(9.81, t, h, (l - x) / l);
        assert!(
            (a_direct - a_model).abs() < 1e-12,
            "{a_direct} vs {a_model}"
        );
    }

    #[test]
    fn binding_is_the_smallest() {
        let l = LateralLimit {
            given_mps2: None,
            grip_mps2: Some(7.0),
            rollover_mps2: Some(6.0),
        };
        assert_eq!(l.binding(), Some((6.0, LateralBinding::RollOver)));
        assert_eq!(LateralLimit::default().binding(), None);
    }

    #[test]
    fn concentric_circle_maps_its_curvature() {
        // A racing line on a circle of 60 m inside a centre line of 65 m, starting elsewhere:
        // every centre node reads 1/60.
        let (s, cx, cy) = circle(65.0, 400, 0.0);
        let (_, rx, ry) = circle(60.0, 333, 1.0);
        let k = racing_line_curvature(&s, &cx, &cy, &rx, &ry, 5.0);
        assert_eq!(k.len(), 400);
        for v in k {
            assert!((v - 1.0 / 60.0).abs() < 1e-3 / 60.0, "{v}");
        }
    }
}
