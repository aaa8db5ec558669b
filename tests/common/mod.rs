//! Fixtures shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use evlap::io::Scenario;

/// The project's root folder.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped scenario by file name (`kv40-race.toml`).
pub fn shipped(name: &str) -> Scenario {
    Scenario::load(&root().join("scenarios").join(name)).expect("shipped scenario loads")
}

/// The bound's defaults for a lap of a scenario (its start, SOC, breaker, step and time limit).
pub fn lap_settings(sc: &Scenario) -> evlap::opt::bound::BoundSettings {
    let flying = sc.file.sim.start == evlap::io::scenario::StartKind::Flying;
    evlap::opt::bound::BoundSettings::for_lap(&sc.car, &sc.sim, &sc.start, flying)
}

/// The text of a shipped scenario with its data paths made absolute, so that it can be edited and
/// written anywhere.
pub fn shipped_text_absolute(name: &str) -> String {
    let text = std::fs::read_to_string(root().join("scenarios").join(name)).unwrap();
    let data = root().join("scenarios").join("data");
    text.replace("\"data/", &format!("\"{}/", data.display()))
}

/// Runs the `evlap` binary in the project's folder: exit code, stdout, stderr.
pub fn evlap(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_evlap"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// One lap of a scenario's car on its track, with a full trace.
pub fn run<L: evlap::sim::LapStrategy>(
    sc: &Scenario,
    strategy: &L,
    start: &evlap::sim::LapStart,
) -> evlap::sim::LapRun {
    evlap::sim::run_lap(
        &sc.car,
        &sc.track,
        &sc.kernel(),
        &sc.car.params,
        strategy,
        start,
    )
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

use evlap::model::breaker::{Breaker, TripAction};
use evlap::model::controller::{BatteryCurrentModel, Controller};
use evlap::model::driver::Pid;
use evlap::model::drivetrain::Drivetrain;
use evlap::model::motor::Motor;
use evlap::model::table::{Table1, Table2};
use evlap::model::vehicle::{Body, Environment, VehicleParams};
use evlap::model::{Brakes, Car, ShiftTiming};

/// A car with one gear, a motor whose torque is `torque_nm` at any current above zero, an ideal
/// controller and an ideal 48 V battery with no resistance: the tractive force is then a known
/// constant `torque_nm × reduction × efficiency / r_w` whenever the driver demands current.
pub fn constant_force_car(torque_nm: f64, params: VehicleParams) -> Car {
    let currents = vec![0.0, 1.0, 100.0];
    let rpm = vec![0.0, 10_000.0];
    let values = vec![0.0, 0.0, torque_nm, torque_nm, torque_nm, torque_nm];
    let motor = Motor {
        torque_map: Table2::new("current_a", currents, "speed_rpm", rpm, values).unwrap(),
        back_emf_vs_per_rad: 1e-4,
        armature_resistance_ohm: 1e-3,
    };
    let drivetrain = Drivetrain {
        driver_teeth: 1,
        driven_teeth: 4,
        chain_efficiency: 0.9,
        hub_ratios: vec![1.0],
        hub_efficiencies: vec![1.0],
    };
    let body = Body {
        wheel_radius_m: 0.25,
        rotating_inertia_kgm2: 0.0,
    };
    let gears = drivetrain.gear_table(body.wheel_radius_m);
    let flat = |v: f64| Table1::new("soc", vec![0.0, 1.0], vec![v, v]).unwrap();
    Car {
        env: Environment {
            air_density_kgpm3: 1.2,
            gravity_mps2: 9.81,
            wind_speed_mps: 0.0,
        },
        body,
        params,
        motor,
        drivetrain,
        gears,
        controller: Controller {
            motor_current_rating_a: 50.0,
            efficiency: 1.0,
            battery_current_limit_a: 1e3,
            model: BatteryCurrentModel::PowerBalance,
            undervoltage_limit_v: None,
            breaker_heat_limit: None,
        },
        battery: evlap::model::battery::Battery {
            cell_ocv_v: flat(1.2),
            cell_resistance_ohm: flat(0.0),
            cells_in_series: 40,
            strings_in_parallel: 1,
            extra_resistance_ohm: 0.0,
            cutoff_voltage_v: 1.0,
        },
        breaker: Breaker {
            rated_current_a: 1e3,
            ultimate_trip_multiple: 1.2,
            fast_share: 0.7,
            fast_time_constant_s: 20.0,
            slow_time_constant_s: 600.0,
            on_trip: TripAction::End,
            reset_heat_fraction: 0.7,
        },
        driver: Pid {
            kp_a_per_mps: 100.0,
            ki_a_per_m: 0.0,
            kd_a_per_mps2: 0.0,
            max_current_a: 20.0,
        },
        shift_timing: ShiftTiming {
            min_interval_s: 1.0,
            duration_s: 0.0,
            max_gears_per_shift: 1,
        },
        brakes: Brakes {
            max_decel_mps2: 0.0,
            response_time_s: 0.5,
        },
    }
}

/// The KV-40 car's lane parameters.
pub fn kv40_params() -> VehicleParams {
    VehicleParams {
        mass_kg: 85.0,
        rolling_resistance: 0.0035,
        drag_area_m2: 0.0455,
        cell_capacity_ah: 1.91,
    }
}

/// The shipped L7 scenario.
pub fn l7_shipped() -> evlap::io::l7_scenario::L7Scenario {
    evlap::io::l7_scenario::L7Scenario::load(&root().join("scenarios/l7-wltp1.toml"))
        .expect("shipped L7 scenario loads")
}

/// The kv40 car with a pack so large that its SOC (and so its voltage) stays at the start's.
pub fn stiff_pack_car() -> evlap::model::Car {
    let mut car = shipped("kv40-race.toml").car;
    car.params.cell_capacity_ah = 1e5;
    car
}

/// The best gear's wheel force at full demand under a 5 A cap at speed `v`, SOC 1, N.
pub fn full_force_n(car: &evlap::model::Car, v: f64) -> f64 {
    let pack = car.battery.pack_at(1.0);
    let cap = car.controller.cap_for_voltage_a(&pack, 5.0);
    (0..car.gears.rpm_per_mps.len())
        .map(|g| {
            let rpm = v * car.gears.rpm_per_mps[g];
            let demand = car.controller.motor_current_rating_a;
            let e = car.controller.deliver(
                &car.motor,
                &pack,
                demand,
                rpm * evlap::model::motor::RPM_TO_RAD_PER_S,
                cap,
            );
            car.motor.torque_nm(e.motor_current_a, rpm).max(0.0) * car.gears.force_per_nm[g]
        })
        .fold(0.0, f64::max)
}
