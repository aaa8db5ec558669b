//! The car's uncertainty: distributions of its parameters and the sampler that draws one car.
//!
//! Each parameter has a distribution truncated to its physical range: normal (mean, σ),
//! uniform (min, max) or triangular (min, mode, max). A sampled car ([`CarSample`]) is drawn
//! from its own random stream, seeded from `(seed, index)` alone, so that sample `i` is the same
//! car whatever thread draws it and however many samples are drawn.
//!
//! Cell-to-cell scatter: each of the `N_s` cells of a string gets its own capacity and
//! resistance factor (normal, relative σ, truncated at ±3σ). The cells carry the same current,
//! so the weakest cell empties first and sets the string's usable capacity (the pack's
//! capacity is the smallest cell's); the string's resistance is the sum of the cells', so its
//! factor is the cells' mean.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal, StandardNormal, Triangular};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::Car;
use super::plant::{Plant, TemperatureModel};
use super::vehicle::VehicleParams;

/// A distribution, truncated to `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dist {
    /// Normal with a mean and standard deviation, truncated (by rejection) to `[lo, hi]`.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (≥ 0).
        sd: f64,
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower end.
        lo: f64,
        /// Upper end.
        hi: f64,
    },
    /// Triangular on `[lo, hi]` with its peak at `mode`.
    Triangular {
        /// Lower end.
        lo: f64,
        /// Peak.
        mode: f64,
        /// Upper end.
        hi: f64,
    },
}

impl Dist {
    /// One draw.
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        match *self {
            Dist::Normal { mean, sd, lo, hi } => {
                if sd == 0.0 {
                    return mean.clamp(lo, hi);
                }
                // Unreachable: io::scenario::uncertainty checks sd finite and ≥ 0 (and here > 0).
                let n = Normal::new(mean, sd).expect("σ validated ≥ 0");
                // The mean lies in [lo, hi] (validated), so at least about a third of the draws
                // are accepted even for a range of ±0.5σ; the clamp is a guard only.
                for _ in 0..10_000 {
                    let x = n.sample(rng);
                    if (lo..=hi).contains(&x) {
                        return x;
                    }
                }
                mean.clamp(lo, hi)
            }
            Dist::Uniform { lo, hi } => {
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    lo
                }
            }
            Dist::Triangular { lo, mode, hi } => {
                if hi > lo {
                    // Unreachable: min ≤ mode ≤ max is checked on load (finite, inside the
                    // physical range), and hi > lo here.
                    Triangular::new(lo, hi, mode)
                        .expect("lo ≤ mode ≤ hi validated")
                        .sample(rng)
                } else {
                    lo
                }
            }
        }
    }
}

/// The parameters that can be uncertain, in the order they are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Param {
    /// The breaker's ultimate trip multiple at the reference temperature.
    BreakerTripMultiple,
    /// The breaker's fast time constant, s.
    BreakerFastTau,
    /// The breaker's slow time constant, s.
    BreakerSlowTau,
    /// Factor on every cell's capacity (pack level).
    CellCapacityScale,
    /// Factor on every cell's resistance (pack level).
    CellResistanceScale,
    /// SOC at the start of the race.
    InitialSoc,
    /// Ambient temperature, °C.
    AmbientC,
    /// Mass with driver, kg.
    MassKg,
    /// Rolling-resistance coefficient.
    RollingResistance,
    /// Drag area, m².
    DragAreaM2,
    /// Wind speed, m/s (drawn for each attack).
    WindSpeedMps,
    /// Direction the wind blows from, degrees (drawn for each attack).
    WindFromDeg,
    /// Relative offset of the speed the driver holds.
    DriverSpeedOffset,
    /// Driver's reaction delay, s.
    DriverDelayS,
}

impl Param {
    /// Every parameter, in draw order.
    pub const ALL: [Param; 14] = [
        Param::BreakerTripMultiple,
        Param::BreakerFastTau,
        Param::BreakerSlowTau,
        Param::CellCapacityScale,
        Param::CellResistanceScale,
        Param::InitialSoc,
        Param::AmbientC,
        Param::MassKg,
        Param::RollingResistance,
        Param::DragAreaM2,
        Param::WindSpeedMps,
        Param::WindFromDeg,
        Param::DriverSpeedOffset,
        Param::DriverDelayS,
    ];

    /// The key in the scenario's `[uncertainty]` table (and the column in samples.csv).
    pub fn key(&self) -> &'static str {
        match self {
            Param::BreakerTripMultiple => "breaker_ultimate_trip_multiple",
            Param::BreakerFastTau => "breaker_fast_time_constant_s",
            Param::BreakerSlowTau => "breaker_slow_time_constant_s",
            Param::CellCapacityScale => "cell_capacity_scale",
            Param::CellResistanceScale => "cell_resistance_scale",
            Param::InitialSoc => "initial_soc",
            Param::AmbientC => "ambient_temperature_c",
            Param::MassKg => "mass_kg",
            Param::RollingResistance => "rolling_resistance",
            Param::DragAreaM2 => "drag_area_m2",
            Param::WindSpeedMps => "wind_speed_mps",
            Param::WindFromDeg => "wind_from_deg",
            Param::DriverSpeedOffset => "driver_speed_offset",
            Param::DriverDelayS => "driver_reaction_delay_s",
        }
    }

    /// The physical range of the parameter.
    pub fn physical_range(&self) -> (f64, f64) {
        match self {
            Param::BreakerTripMultiple => (1.0, 3.0),
            Param::BreakerFastTau => (0.1, 1.0e4),
            Param::BreakerSlowTau => (1.0, 1.0e5),
            Param::CellCapacityScale => (0.1, 2.0),
            Param::CellResistanceScale => (0.1, 5.0),
            Param::InitialSoc => (0.0, 1.0),
            Param::AmbientC => (-30.0, 60.0),
            Param::MassKg => (1.0, 1.0e4),
            Param::RollingResistance => (0.0, 0.1),
            Param::DragAreaM2 => (0.001, 5.0),
            Param::WindSpeedMps => (0.0, 30.0),
            Param::WindFromDeg => (0.0, 360.0),
            Param::DriverSpeedOffset => (-0.5, 0.5),
            Param::DriverDelayS => (0.0, 5.0),
        }
    }

    /// True for the parameters drawn once per attack.
    pub fn per_attack(&self) -> bool {
        matches!(self, Param::WindSpeedMps | Param::WindFromDeg)
    }
}

/// The uncertainty of a car.
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    /// Distributions of the uncertain parameters, in [`Param::ALL`] order.
    pub dists: Vec<(Param, Dist)>,
    /// Relative σ of each cell's capacity about the pack's.
    pub cell_to_cell_capacity_sd: f64,
    /// Relative σ of each cell's resistance about the pack's.
    pub cell_to_cell_resistance_sd: f64,
    /// The temperature model.
    pub temperature: TemperatureModel,
}

/// One sampled car.
#[derive(Debug, Clone, PartialEq)]
pub struct CarSample {
    /// The value of every uncertain parameter (per-attack ones: attack 1's), in model order.
    pub values: Vec<(Param, f64)>,
    /// Wind (speed m/s, from-direction degrees) of each attack.
    pub wind: Vec<(f64, f64)>,
    /// The weakest cell's capacity relative to the pack's (1 without cell-to-cell scatter).
    pub weakest_cell: f64,
    /// The string's mean cell resistance relative to the pack's.
    pub mean_cell_resistance: f64,
}

/// The physical car of one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledCar {
    /// Mass, rolling resistance, drag area, cell capacity.
    pub params: VehicleParams,
    /// SOC at the start of the race.
    pub initial_soc: f64,
    /// The plant of each attack (they differ by the wind).
    pub plants: Vec<Plant>,
}

/// A random stream that depends on `(seed, index)` alone (SplitMix64 finaliser of both).
pub fn sample_rng(seed: u64, index: u64) -> Xoshiro256PlusPlus {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    Xoshiro256PlusPlus::seed_from_u64(mix(mix(seed) ^ index))
}

impl Uncertainty {
    /// True if nothing is uncertain.
    pub fn is_empty(&self) -> bool {
        self.dists.is_empty()
            && self.cell_to_cell_capacity_sd == 0.0
            && self.cell_to_cell_resistance_sd == 0.0
    }

    /// Draws car `index` of the stream `seed`, for a string of `cells` cells and `attacks`
    /// attacks.
    pub fn sample(&self, seed: u64, index: u64, cells: u32, attacks: usize) -> CarSample {
        let mut rng = sample_rng(seed, index);
        let mut values = Vec::with_capacity(self.dists.len());
        let mut wind = vec![(0.0, 0.0); attacks];
        for (p, d) in &self.dists {
            let v = d.sample(&mut rng);
            if p.per_attack() {
                for (a, w) in wind.iter_mut().enumerate() {
                    let x = if a == 0 { v } else { d.sample(&mut rng) };
                    match p {
                        Param::WindSpeedMps => w.0 = x,
                        _ => w.1 = x,
                    }
                }
            }
            values.push((*p, v));
        }
        let scatter = |rng: &mut Xoshiro256PlusPlus, sd: f64| -> Vec<f64> {
            if sd == 0.0 {
                return Vec::new();
            }
            (0..cells)
                .map(|_| {
                    let z: f64 = rng.sample(StandardNormal);
                    (1.0 + sd * z.clamp(-3.0, 3.0)).max(0.05)
                })
                .collect()
        };
        let caps = scatter(&mut rng, self.cell_to_cell_capacity_sd);
        let res = scatter(&mut rng, self.cell_to_cell_resistance_sd);
        CarSample {
            values,
            wind,
            weakest_cell: caps.iter().copied().reduce(f64::min).unwrap_or(1.0),
            mean_cell_resistance: if res.is_empty() {
                1.0
            } else {
                res.iter().sum::<f64>() / res.len() as f64
            },
        }
    }

    /// The names of [`CarSample::columns`], for `attacks` attacks.
    pub fn column_names(&self, attacks: usize) -> Vec<String> {
        let mut out = Vec::new();
        for (p, _) in &self.dists {
            if p.per_attack() {
                out.extend((1..=attacks).map(|a| format!("{}_attack{a}", p.key())));
            } else {
                out.push(p.key().to_string());
            }
        }
        if self.cell_to_cell_capacity_sd > 0.0 {
            out.push("weakest_cell_capacity".into());
        }
        if self.cell_to_cell_resistance_sd > 0.0 {
            out.push("mean_cell_resistance".into());
        }
        out
    }
}

impl CarSample {
    /// The sample as numbers in the order of [`Uncertainty::column_names`].
    pub fn columns(&self, u: &Uncertainty) -> Vec<f64> {
        let mut out = Vec::new();
        for (p, v) in &self.values {
            match p {
                Param::WindSpeedMps => out.extend(self.wind.iter().map(|w| w.0)),
                Param::WindFromDeg => out.extend(self.wind.iter().map(|w| w.1)),
                _ => out.push(*v),
            }
        }
        if u.cell_to_cell_capacity_sd > 0.0 {
            out.push(self.weakest_cell);
        }
        if u.cell_to_cell_resistance_sd > 0.0 {
            out.push(self.mean_cell_resistance);
        }
        out
    }

    fn get(&self, p: Param) -> Option<f64> {
        self.values.iter().find(|(q, _)| *q == p).map(|(_, v)| *v)
    }

    /// The physical car of this sample, from the nominal `car` and race start SOC `initial_soc`.
    pub fn car(&self, u: &Uncertainty, car: &Car, initial_soc: f64) -> SampledCar {
        let nominal = car.params;
        let or = |p: Param, v: f64| self.get(p).unwrap_or(v);
        let ambient = or(Param::AmbientC, u.temperature.reference_c);
        let mut breaker = car.breaker;
        breaker.ultimate_trip_multiple =
            or(Param::BreakerTripMultiple, breaker.ultimate_trip_multiple)
                * u.temperature.breaker_trip_factor(ambient);
        breaker.fast_time_constant_s = or(Param::BreakerFastTau, breaker.fast_time_constant_s);
        breaker.slow_time_constant_s = or(Param::BreakerSlowTau, breaker.slow_time_constant_s);
        let params = VehicleParams {
            mass_kg: or(Param::MassKg, nominal.mass_kg),
            rolling_resistance: or(Param::RollingResistance, nominal.rolling_resistance),
            drag_area_m2: or(Param::DragAreaM2, nominal.drag_area_m2),
            cell_capacity_ah: nominal.cell_capacity_ah
                * or(Param::CellCapacityScale, 1.0)
                * self.weakest_cell,
        };
        let base = Plant {
            breaker,
            cell_resistance_scale: or(Param::CellResistanceScale, 1.0)
                * self.mean_cell_resistance
                * u.temperature.cell_resistance_factor(ambient),
            wind_east_mps: 0.0,
            wind_north_mps: 0.0,
            driver_speed_offset: or(Param::DriverSpeedOffset, 0.0),
            reaction_delay_s: or(Param::DriverDelayS, 0.0),
        };
        let plants = self
            .wind
            .iter()
            .map(|&(speed, from)| {
                let (e, n) = Plant::wind_components(speed, from);
                Plant {
                    wind_east_mps: e,
                    wind_north_mps: n,
                    ..base
                }
            })
            .collect();
        SampledCar {
            params,
            initial_soc: or(Param::InitialSoc, initial_soc),
            plants,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn moments(d: Dist, n: usize) -> (f64, f64, f64, f64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let xs: Vec<f64> = (0..n).map(|_| d.sample(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (mean, var.sqrt(), lo, hi)
    }

    #[test]
    fn the_sampler_reproduces_the_moments_of_each_distribution() {
        let n = 200_000;
        // Normal, truncation far out: mean and σ as given.
        let (m, s, _, _) = moments(
            Dist::Normal {
                mean: 2.0,
                sd: 0.5,
                lo: -10.0,
                hi: 10.0,
            },
            n,
        );
        assert!(
            (m - 2.0).abs() < 0.005 && (s - 0.5).abs() < 0.005,
            "{m} {s}"
        );
        // Normal truncated at ±1σ: mean unchanged, σ = √(1 − 2φ(1)/(Φ(1) − Φ(−1))) = 0.5380.
        let (m, s, lo, hi) = moments(
            Dist::Normal {
                mean: 0.0,
                sd: 1.0,
                lo: -1.0,
                hi: 1.0,
            },
            n,
        );
        assert!(m.abs() < 0.005 && (s - 0.5380).abs() < 0.004, "{m} {s}");
        assert!(lo >= -1.0 && hi <= 1.0);
        // Uniform: mean (a + b)/2, σ (b − a)/√12.
        let (m, s, _, _) = moments(Dist::Uniform { lo: 1.0, hi: 3.0 }, n);
        assert!((m - 2.0).abs() < 0.005 && (s - 2.0 / 12f64.sqrt()).abs() < 0.004);
        // Triangular: mean (a + b + c)/3, variance (a² + b² + c² − ab − ac − bc)/18.
        let (a, c, b) = (1.0, 1.2, 1.45);
        let (m, s, lo, hi) = moments(
            Dist::Triangular {
                lo: a,
                mode: c,
                hi: b,
            },
            n,
        );
        let var: f64 = (a * a + b * b + c * c - a * b - a * c - b * c) / 18.0;
        assert!((m - (a + b + c) / 3.0).abs() < 0.001, "{m}");
        assert!((s - var.sqrt()).abs() < 0.001, "{s}");
        assert!(lo >= a && hi <= b);
    }

    #[test]
    fn a_sample_depends_on_seed_and_index_alone() {
        let u = Uncertainty {
            dists: vec![(Param::MassKg, Dist::Uniform { lo: 80.0, hi: 90.0 })],
            cell_to_cell_capacity_sd: 0.02,
            cell_to_cell_resistance_sd: 0.0,
            temperature: TemperatureModel {
                reference_c: 25.0,
                breaker_element_c: 105.0,
                cell_resistance_per_k: 0.0,
            },
        };
        assert_eq!(u.sample(1, 5, 40, 3), u.sample(1, 5, 40, 3));
        assert_ne!(u.sample(1, 5, 40, 3), u.sample(1, 6, 40, 3));
        assert_ne!(u.sample(1, 5, 40, 3), u.sample(2, 5, 40, 3));
        // The weakest of 40 cells at σ 2 %: about 2.16σ below the mean (expected minimum of 40
        // standard normals, −2.161, Harter's 1961 tables of normal order statistics).
        let mean_min: f64 = (0..4000)
            .map(|i| u.sample(3, i, 40, 3).weakest_cell)
            .sum::<f64>()
            / 4000.0;
        assert!(
            (mean_min - (1.0 - 0.02 * 2.161)).abs() < 0.002,
            "{mean_min}"
        );
    }
}
