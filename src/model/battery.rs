//! Battery pack: a steady-state equivalent circuit per cell (paper A, eqs. 8–11).
//!
//! `V_batt = V_oc(SOC) − I R(SOC)` with `V_oc = N_s v_oc,cell`, `R = N_s r_cell / N_p + R_extra`,
//! and the coulomb count `SOC = SOC₀ − ∫ I dt / (3600 · N_p · Ah_cell)`. Positive current is
//! discharge.

use super::lookup::Piece;
use super::real::Real;
use super::table::Table1;

/// A pack of identical cells, `cells_in_series` × `strings_in_parallel`.
#[derive(Debug, Clone, PartialEq)]
pub struct Battery {
    /// Cell open-circuit voltage against SOC, V.
    pub cell_ocv_v: Table1,
    /// Cell internal resistance against SOC, Ω. Must share the SOC axis of `cell_ocv_v` (one
    /// lookup serves both; the scenario loader builds both from the same CSV column).
    pub cell_resistance_ohm: Table1,
    /// Cells in series per string.
    pub cells_in_series: u32,
    /// Strings in parallel.
    pub strings_in_parallel: u32,
    /// Resistance outside the cells (holders, wiring, breaker), Ω, in series with the pack.
    pub extra_resistance_ohm: f64,
    /// Terminal voltage below which the lap ends as `BatteryCutoff`, V.
    pub cutoff_voltage_v: f64,
}

/// Open-circuit voltage and resistance of the pack at one SOC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackState {
    /// Open-circuit voltage, V.
    pub ocv_v: f64,
    /// Total series resistance, Ω.
    pub resistance_ohm: f64,
}

impl Battery {
    /// Pack open-circuit voltage and resistance at `soc` (0–1).
    #[inline]
    pub fn pack_at(&self, soc: f64) -> PackState {
        let (i, t) = self.cell_ocv_v.axis().locate(soc);
        self.pack_in(i, t)
    }

    /// [`Battery::pack_at`], trying the table's SOC segment `hint` first (the segment of the
    /// previous step: SOC moves slowly, so it is nearly always the same). Returns the state and
    /// the segment found, the next hint. The state equals `pack_at(soc)` bit for bit whatever the
    /// hint ([`super::table::Axis::locate_near`]).
    #[inline(always)]
    pub fn pack_near(&self, hint: usize, soc: f64) -> (PackState, usize) {
        let (i, t) = self.cell_ocv_v.axis().locate_near(hint, soc);
        (self.pack_in(i, t), i)
    }

    #[inline(always)]
    fn pack_in(&self, i: usize, t: f64) -> PackState {
        let (ocv_v, resistance_ohm) = self.pack_of(self.cell_in(i, t));
        PackState {
            ocv_v,
            resistance_ohm,
        }
    }

    /// The cell's open-circuit voltage, V, and resistance, Ω, at `soc`, trying the table's SOC
    /// segment `hint` first (as [`Battery::pack_near`]); returns them and the segment found.
    #[inline(always)]
    pub fn cell_near(&self, hint: usize, soc: f64) -> ((f64, f64), usize) {
        let (i, t) = self.cell_ocv_v.axis().locate_near(hint, soc);
        (self.cell_in(i, t), i)
    }

    /// [`Battery::cell_near`] as the [`Piece`] of the table's segment (the cell's OCV and
    /// resistance), for a lane's cache ([`crate::model::lookup::Cached`]); returns it and the
    /// segment found.
    #[inline(always)]
    pub fn cell_piece_near(&self, hint: usize, soc: f64) -> (Piece<2>, usize) {
        let (i, _) = self.cell_ocv_v.axis().locate_near(hint, soc);
        let ((ocv, ocv_rise), (r, r_rise)) =
            (self.cell_ocv_v.span(i), self.cell_resistance_ohm.span(i));
        (
            self.cell_ocv_v
                .axis()
                .piece(i, [ocv, r], [ocv_rise, r_rise]),
            i,
        )
    }

    #[inline(always)]
    fn cell_in(&self, i: usize, t: f64) -> (f64, f64) {
        debug_assert!(self.cell_ocv_v.axis() == self.cell_resistance_ohm.axis());
        (
            self.cell_ocv_v.interpolate(i, t),
            self.cell_resistance_ohm.interpolate(i, t),
        )
    }

    /// The pack's open-circuit voltage, V, and resistance, Ω, from its cell's (over any
    /// [`Real`]; the one definition).
    #[inline(always)]
    pub fn pack_of<R: Real>(&self, cell: (R, R)) -> (R, R) {
        let ns = self.cells_in_series as f64;
        let np = self.strings_in_parallel as f64;
        let (ocv, r) = cell;
        (ocv * ns, r * ns / np + self.extra_resistance_ohm)
    }

    /// Pack capacity, A·h, for a cell capacity `cell_capacity_ah`.
    #[inline]
    pub fn pack_capacity_ah(&self, cell_capacity_ah: f64) -> f64 {
        cell_capacity_ah * self.strings_in_parallel as f64
    }

    /// Nominal energy, W·h: the OCV integrated over SOC times the capacity (no resistive loss).
    pub fn nominal_energy_wh(&self, cell_capacity_ah: f64) -> f64 {
        let n = 1000;
        let mut e = 0.0;
        for i in 0..n {
            let soc = (i as f64 + 0.5) / n as f64;
            e += self.pack_at(soc).ocv_v / n as f64;
        }
        e * self.pack_capacity_ah(cell_capacity_ah)
    }
}

impl PackState {
    /// Terminal voltage at discharge current `current_a`, V.
    #[inline]
    pub fn terminal_voltage_v(&self, current_a: f64) -> f64 {
        terminal_voltage_of(self.ocv_v, self.resistance_ohm, current_a)
    }

    /// Discharge current, A, that delivers terminal power `power_w` (the smaller root of
    /// `R I² − V_oc I + P = 0`). Above the pack's maximum power `V_oc²/(4R)` it returns the
    /// current at maximum power.
    #[inline]
    pub fn current_for_power_a(&self, power_w: f64) -> f64 {
        current_for_power_of(self.ocv_v, self.resistance_ohm, power_w)
    }

    /// Terminal power, W, at discharge current `current_a`.
    #[inline]
    pub fn power_at_current_w(&self, current_a: f64) -> f64 {
        power_at_current_of(self.ocv_v, self.resistance_ohm, current_a)
    }
}

/// [`PackState::terminal_voltage_v`] over any [`Real`], for a pack of open-circuit voltage
/// `ocv_v` and resistance `resistance_ohm`.
#[inline(always)]
pub fn terminal_voltage_of<R: Real>(ocv_v: R, resistance_ohm: R, current_a: R) -> R {
    ocv_v - current_a * resistance_ohm
}

/// [`PackState::current_for_power_a`] over any [`Real`].
#[inline(always)]
pub fn current_for_power_of<R: Real>(ocv_v: R, resistance_ohm: R, power_w: R) -> R {
    let (v, r) = (ocv_v, resistance_ohm);
    let disc = v * v - r * 4.0 * power_w;
    // Stable form of (v − √disc) / (2r).
    R::select(
        disc.le(R::splat(0.0)),
        v * 0.5 / r,
        power_w * 2.0 / (v + disc.sqrt()),
    )
}

/// [`PackState::power_at_current_w`] over any [`Real`].
#[inline(always)]
pub fn power_at_current_of<R: Real>(ocv_v: R, resistance_ohm: R, current_a: R) -> R {
    current_a * terminal_voltage_of(ocv_v, resistance_ohm, current_a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pack() -> PackState {
        PackState {
            ocv_v: 51.3,
            resistance_ohm: 1.5,
        }
    }

    #[test]
    fn current_for_power_inverts_power_at_current() {
        let p = pack();
        for &i in &[0.0, 0.5, 5.0, 12.0] {
            let w = p.power_at_current_w(i);
            assert!((p.current_for_power_a(w) - i).abs() < 1e-12);
        }
    }

    #[test]
    fn current_for_power_caps_at_max_power() {
        let p = pack();
        let i_max_power = p.ocv_v / (2.0 * p.resistance_ohm);
        assert!((p.current_for_power_a(1e6) - i_max_power).abs() < 1e-9);
    }
}
