//! The shipped L7 data files: the cycle is the GTR 15 cycle, the efficiency map is what its
//! header says it is, the scenario loads.

mod common;

use evlap::io::l7_scenario::{L7Scenario, efficiency_map_csv, read_cycle, read_efficiency_map};
use evlap::l7::pmsm::{LossModel, RPM_TO_RAD_PER_S};

/// The loss model behind `pmsm_15kw_efficiency_representative.csv` (see its header).
const LOSS: LossModel = LossModel {
    copper_w_per_nm2: 1.0,
    iron_w_s_per_rad: 0.3,
    windage_w_s3_per_rad3: 5e-7,
    constant_w: 60.0,
};

const MAP_PROVENANCE: &str = "pmsm_15kw_efficiency_representative.csv - REPRESENTATIVE efficiency map (motor + inverter) of a 15 kW,
60 N m, 9000 rpm permanent-magnet synchronous machine, for scenarios/l7-wltp1.toml.
No measured map of such a drive was found in public data; the numbers come from the loss model below (the
copper/iron/windage/constant form of Larminie & Lowry, Electric Vehicle Technology Explained, Wiley), with
coefficients chosen so that the map peaks at 94.4 % and gives 87 % at 1 kW (5 N m, 2000 rpm), typical of small
PMSM drives. Evaluated at the nodes only; evlap interpolates the losses, not the efficiencies.
Regenerated and checked by tests/l7_data.rs (EVLAP_BLESS=1 cargo test --test l7_data rewrites it).";

fn map_axes() -> (Vec<f64>, Vec<f64>) {
    let mut torques = vec![2.0, 4.0, 6.0, 8.0];
    torques.extend((2..=12).map(|i| i as f64 * 5.0));
    let speeds = (1..=36).map(|i| i as f64 * 250.0).collect();
    (torques, speeds)
}

#[test]
fn shipped_efficiency_map_is_the_documented_loss_model() {
    let (t, n) = map_axes();
    let text = efficiency_map_csv(&LOSS, &t, &n, MAP_PROVENANCE).unwrap();
    let path = common::root().join("scenarios/data/pmsm_15kw_efficiency_representative.csv");
    if std::env::var_os("EVLAP_BLESS").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let shipped = std::fs::read_to_string(&path).unwrap();
    assert_eq!(shipped, text, "regenerate with EVLAP_BLESS=1");
    // The figures the header quotes.
    let map = read_efficiency_map(&path).unwrap();
    let mut peak: f64 = 0.0;
    for (i, ti) in t.iter().enumerate() {
        for (j, nj) in n.iter().enumerate() {
            if ti * nj * RPM_TO_RAD_PER_S <= 15_000.0 + 1e-9 {
                peak = peak.max(map.node(i, j));
            }
        }
    }
    assert!((peak - 0.944).abs() < 5e-4, "peak {peak}");
    let one_kw = LOSS.efficiency(5.0, 2000.0 * RPM_TO_RAD_PER_S);
    assert!((one_kw - 0.87).abs() < 5e-3, "{one_kw}");
}

#[test]
fn shipped_cycle_is_wltc_class_1() {
    let p = read_cycle(&common::root().join("scenarios/data/wltc_class1.csv")).unwrap();
    assert_eq!(p.start_s(), 0.0);
    assert_eq!(p.end_s(), 1022.0);
    // scenarios/data/README.md: 8.098 km by the trapezoid rule, 64.4 km/h top at 769 s.
    assert!((p.distance_m() - 8098.0).abs() < 1.0, "{}", p.distance_m());
    assert!((p.speed_mps(769.0) * 3.6 - 64.4).abs() < 1e-9);
}

#[test]
fn shipped_scenario_loads() {
    let sc = L7Scenario::load(&common::root().join("scenarios/l7-wltp1.toml")).unwrap();
    let car = &sc.car;
    assert_eq!(car.pack.cells_in_series, 50);
    assert_eq!(car.pack.strings_in_parallel, 10);
    assert!(car.body.mass_kg >= 600.0 && car.body.mass_kg <= 700.0);
    assert!(car.motor.max_power_w <= 15_000.0);
}
