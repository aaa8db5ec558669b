//! `[uncertainty]`: the car's uncertainty as written, and its validation into
//! [`crate::model::uncertainty::Uncertainty`]. Every key is optional; a parameter without a key
//! stays at its nominal value. Unknown keys (an uncertainty on a field that does not exist) are
//! denied by serde.

use serde::{Deserialize, Serialize};

use super::Checker;
use crate::io::error::InputError;
use crate::model::plant::TemperatureModel;
use crate::model::uncertainty::{Dist, Param, Uncertainty};

/// One distribution as written: `{ dist = "normal", sd = 0.05 }` (mean: the nominal value),
/// `{ dist = "uniform", min = 1.0, max = 1.4 }`, `{ dist = "triangular", min, mode, max }`
/// (mode: the nominal value). `min`/`max` truncate a normal (default: the physical range).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistSpec {
    /// `normal`, `uniform` or `triangular`.
    pub dist: String,
    /// Mean of a normal (default: the nominal value).
    #[serde(default)]
    pub mean: Option<f64>,
    /// Standard deviation of a normal.
    #[serde(default)]
    pub sd: Option<f64>,
    /// Lower end.
    #[serde(default)]
    pub min: Option<f64>,
    /// Peak of a triangular (default: the nominal value).
    #[serde(default)]
    pub mode: Option<f64>,
    /// Upper end.
    #[serde(default)]
    pub max: Option<f64>,
}

/// `[uncertainty]` as written.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UncertaintySpec {
    /// The breaker's ultimate trip multiple at the reference temperature.
    #[serde(default)]
    pub breaker_ultimate_trip_multiple: Option<DistSpec>,
    /// The breaker's fast time constant, s.
    #[serde(default)]
    pub breaker_fast_time_constant_s: Option<DistSpec>,
    /// The breaker's slow time constant, s.
    #[serde(default)]
    pub breaker_slow_time_constant_s: Option<DistSpec>,
    /// Factor on every cell's capacity (nominal 1).
    #[serde(default)]
    pub cell_capacity_scale: Option<DistSpec>,
    /// Factor on every cell's resistance (nominal 1).
    #[serde(default)]
    pub cell_resistance_scale: Option<DistSpec>,
    /// Relative σ of one cell's capacity about the pack's (the weakest sets the capacity).
    #[serde(default)]
    pub cell_to_cell_capacity_sd: f64,
    /// Relative σ of one cell's resistance about the pack's (the string has their sum).
    #[serde(default)]
    pub cell_to_cell_resistance_sd: f64,
    /// SOC at the start of the race.
    #[serde(default)]
    pub initial_soc: Option<DistSpec>,
    /// Ambient temperature, °C (nominal: the reference temperature).
    #[serde(default)]
    pub ambient_temperature_c: Option<DistSpec>,
    /// Temperature at which the nominal breaker and cells are specified, °C.
    #[serde(default = "default_reference_c")]
    pub reference_temperature_c: f64,
    /// Element temperature at which the breaker opens, °C.
    #[serde(default = "default_element_c")]
    pub breaker_element_temperature_c: f64,
    /// Relative change of the cells' resistance per kelvin, 1/K.
    #[serde(default = "default_cell_per_k")]
    pub cell_resistance_per_k: f64,
    /// Mass with driver, kg.
    #[serde(default)]
    pub mass_kg: Option<DistSpec>,
    /// Rolling-resistance coefficient.
    #[serde(default)]
    pub rolling_resistance: Option<DistSpec>,
    /// Drag area C_d·A, m².
    #[serde(default)]
    pub drag_area_m2: Option<DistSpec>,
    /// Wind speed, m/s, drawn for each attack.
    #[serde(default)]
    pub wind_speed_mps: Option<DistSpec>,
    /// Direction the wind blows from, degrees (0 north, 90 east), drawn for each attack.
    #[serde(default)]
    pub wind_from_deg: Option<DistSpec>,
    /// Relative offset of the speed the driver holds from the target.
    #[serde(default)]
    pub driver_speed_offset: Option<DistSpec>,
    /// The driver's reaction delay, s.
    #[serde(default)]
    pub driver_reaction_delay_s: Option<DistSpec>,
}

fn default_reference_c() -> f64 {
    25.0
}
fn default_element_c() -> f64 {
    105.0
}
fn default_cell_per_k() -> f64 {
    -0.005
}

impl UncertaintySpec {
    /// The distribution written for `p`, if any.
    pub fn get(&self, p: Param) -> Option<&DistSpec> {
        match p {
            Param::BreakerTripMultiple => self.breaker_ultimate_trip_multiple.as_ref(),
            Param::BreakerFastTau => self.breaker_fast_time_constant_s.as_ref(),
            Param::BreakerSlowTau => self.breaker_slow_time_constant_s.as_ref(),
            Param::CellCapacityScale => self.cell_capacity_scale.as_ref(),
            Param::CellResistanceScale => self.cell_resistance_scale.as_ref(),
            Param::InitialSoc => self.initial_soc.as_ref(),
            Param::AmbientC => self.ambient_temperature_c.as_ref(),
            Param::MassKg => self.mass_kg.as_ref(),
            Param::RollingResistance => self.rolling_resistance.as_ref(),
            Param::DragAreaM2 => self.drag_area_m2.as_ref(),
            Param::WindSpeedMps => self.wind_speed_mps.as_ref(),
            Param::WindFromDeg => self.wind_from_deg.as_ref(),
            Param::DriverSpeedOffset => self.driver_speed_offset.as_ref(),
            Param::DriverDelayS => self.driver_reaction_delay_s.as_ref(),
        }
    }
}

/// Validates `[uncertainty]`; `nominal(p)` gives each parameter's nominal value.
pub(super) fn build_uncertainty(
    c: &Checker,
    u: &UncertaintySpec,
    nominal: impl Fn(Param) -> f64,
) -> Result<Uncertainty, InputError> {
    let mut dists = Vec::new();
    for p in Param::ALL {
        if let Some(d) = u.get(p) {
            dists.push((p, build_dist(c, p, d, nominal(p))?));
        }
    }
    let field = |k: &str| format!("uncertainty.{k}");
    let sd = |k: &str, v: f64| {
        if v.is_finite() && (0.0..=0.3).contains(&v) {
            Ok(v)
        } else {
            Err(c.err(&field(k), format!("must be in [0, 0.3], got {v}")))
        }
    };
    let t_ref = u.reference_temperature_c;
    let t_el = u.breaker_element_temperature_c;
    if !(t_ref.is_finite() && (-30.0..=60.0).contains(&t_ref)) {
        return Err(c.err(
            &field("reference_temperature_c"),
            format!("must be in [-30, 60] °C, got {t_ref}"),
        ));
    }
    if !(t_el.is_finite() && t_el > 60.0 && t_el <= 300.0) {
        return Err(c.err(
            &field("breaker_element_temperature_c"),
            format!("must be in (60, 300] °C (above the ambient range), got {t_el}"),
        ));
    }
    let per_k = u.cell_resistance_per_k;
    if !(per_k.is_finite() && per_k.abs() <= 0.05) {
        return Err(c.err(
            &field("cell_resistance_per_k"),
            format!("must be within ±0.05 per K, got {per_k}"),
        ));
    }
    Ok(Uncertainty {
        dists,
        cell_to_cell_capacity_sd: sd("cell_to_cell_capacity_sd", u.cell_to_cell_capacity_sd)?,
        cell_to_cell_resistance_sd: sd("cell_to_cell_resistance_sd", u.cell_to_cell_resistance_sd)?,
        temperature: TemperatureModel {
            reference_c: t_ref,
            breaker_element_c: t_el,
            cell_resistance_per_k: per_k,
        },
    })
}

fn build_dist(c: &Checker, p: Param, d: &DistSpec, nominal: f64) -> Result<Dist, InputError> {
    let base = format!("uncertainty.{}", p.key());
    let f = |k: &str| format!("{base}.{k}");
    let (plo, phi) = p.physical_range();
    let num = |k: &str, v: f64| -> Result<f64, InputError> {
        if !v.is_finite() {
            return Err(c.err(&f(k), format!("must be a finite number, got {v}")));
        }
        if !(plo..=phi).contains(&v) {
            return Err(c.err(
                &f(k),
                format!("{v} is outside the physical range [{plo}, {phi}]"),
            ));
        }
        Ok(v)
    };
    let required = |k: &str, v: Option<f64>| {
        v.ok_or_else(|| c.err(&f(k), format!("a {} distribution needs `{k}`", d.dist)))
    };
    let unused = |k: &str, v: Option<f64>| match v {
        Some(_) => Err(c.err(&f(k), format!("a {} distribution has no `{k}`", d.dist))),
        None => Ok(()),
    };
    let lo = d.min.map(|v| num("min", v)).transpose()?;
    let hi = d.max.map(|v| num("max", v)).transpose()?;
    if let (Some(l), Some(h)) = (lo, hi)
        && l > h
    {
        return Err(c.err(
            &f("min"),
            format!("the lower bound {l} is above the upper {h}"),
        ));
    }
    let dist = match d.dist.as_str() {
        "normal" => {
            unused("mode", d.mode)?;
            let sd = required("sd", d.sd)?;
            if !(sd.is_finite() && sd >= 0.0) {
                return Err(c.err(&f("sd"), format!("must be ≥ 0, got {sd}")));
            }
            let mean = num("mean", d.mean.unwrap_or(nominal))?;
            let (lo, hi) = (lo.unwrap_or(plo), hi.unwrap_or(phi));
            if !(lo..=hi).contains(&mean) {
                return Err(c.err(
                    &f("mean"),
                    format!("the mean {mean} lies outside the truncation [{lo}, {hi}]"),
                ));
            }
            Dist::Normal { mean, sd, lo, hi }
        }
        "uniform" => {
            unused("mean", d.mean)?;
            unused("sd", d.sd)?;
            unused("mode", d.mode)?;
            Dist::Uniform {
                lo: required("min", lo)?,
                hi: required("max", hi)?,
            }
        }
        "triangular" => {
            unused("mean", d.mean)?;
            unused("sd", d.sd)?;
            let (lo, hi) = (required("min", lo)?, required("max", hi)?);
            let mode = num("mode", d.mode.unwrap_or(nominal))?;
            if !(lo..=hi).contains(&mode) {
                return Err(c.err(
                    &f("mode"),
                    format!("the mode {mode} lies outside [{lo}, {hi}]"),
                ));
            }
            Dist::Triangular { lo, mode, hi }
        }
        other => {
            return Err(c.err(
                &f("dist"),
                format!("unknown distribution `{other}` (normal, uniform or triangular)"),
            ));
        }
    };
    Ok(dist)
}
