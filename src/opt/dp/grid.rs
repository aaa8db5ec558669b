//! Stages by distance and the speed grid.

/// The stage boundaries of a lap: `n = ⌈L / h⌉` equal stages no longer than `h`.
pub fn stage_nodes_m(lap_m: f64, stage_m: f64) -> Vec<f64> {
    let n = (lap_m / stage_m).ceil().max(1.0) as usize;
    (0..=n).map(|k| lap_m * k as f64 / n as f64).collect()
}

/// A uniform speed grid `v_j = j Δv`, `j = 0..len`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedGrid {
    /// Step Δv, m/s.
    pub step_mps: f64,
    /// Number of points.
    pub len: usize,
}

impl SpeedGrid {
    /// The grid from 0 to at least `top_mps`.
    pub fn new(step_mps: f64, top_mps: f64) -> Self {
        let len = (top_mps / step_mps).ceil() as usize + 2;
        Self { step_mps, len }
    }

    /// Speed of point `j`, m/s.
    #[inline]
    pub fn speed_mps(&self, j: usize) -> f64 {
        j as f64 * self.step_mps
    }

    /// Linear interpolation of `values` (one per point) at `v` (clamped to the grid); an infinite
    /// neighbour makes the value infinite.
    #[inline]
    pub fn interpolate(&self, values: &[f64], v: f64) -> f64 {
        let x = (v / self.step_mps).max(0.0);
        // `x ≥ 0`, so the cast truncates to the floor (no call to libm's `floor`).
        let j = (x as usize).min(self.len - 2);
        let t = (x - j as f64).min(1.0);
        let (a, b) = (values[j], values[j + 1]);
        if t == 0.0 { a } else { a + t * (b - a) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_cover_the_lap_in_equal_steps() {
        let s = stage_nodes_m(10.0, 3.0);
        assert_eq!(s.len(), 5);
        assert_eq!(s[4], 10.0);
        assert!((s[1] - 2.5).abs() < 1e-12);
    }

    #[test]
    fn interpolation_is_linear_and_exact_at_nodes() {
        let g = SpeedGrid::new(0.5, 2.0);
        let vals: Vec<f64> = (0..g.len).map(|j| 3.0 * g.speed_mps(j) + 1.0).collect();
        assert_eq!(g.interpolate(&vals, 1.0), 4.0);
        assert!((g.interpolate(&vals, 1.3) - 4.9).abs() < 1e-12);
    }
}
