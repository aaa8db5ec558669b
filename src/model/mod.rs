//! Physics only, no I/O: forces, motor map, drivetrain, controller, battery, breaker, driver,
//! shift strategy, track and lookup tables. All quantities are SI; names carry their unit.

pub mod battery;
pub mod breaker;
pub mod controller;
pub mod cornering;
pub mod design;
pub mod driver;
pub mod drivetrain;
pub mod log;
pub mod lookup;
pub mod motor;
pub mod num;
pub mod plant;
pub mod profile;
pub mod real;
#[cfg(target_arch = "x86_64")]
pub mod real_x86;
pub mod shift;
pub mod table;
pub mod track;
pub mod uncertainty;
pub mod vehicle;

use battery::Battery;
use breaker::Breaker;
use controller::Controller;
use driver::Pid;
use drivetrain::{Drivetrain, GearTable};
use motor::Motor;
use vehicle::{Body, Environment, VehicleParams};

/// Rules for when a proposed shift may happen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShiftTiming {
    /// Minimum time between two shifts, s.
    pub min_interval_s: f64,
    /// Time without drive during a shift, s (0 = instantaneous).
    pub duration_s: f64,
    /// Most gears one shift moves, with one pause (1: one gear at a time). A shifter that
    /// releases several gears in one stroke allows more; see docs/dp.md.
    pub max_gears_per_shift: usize,
}

/// The braking the driver does for a cornering limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Brakes {
    /// Largest deceleration the driver brakes with, m/s².
    pub max_decel_mps2: f64,
    /// Time in which the brake closes a speed excess, s (F = m · excess / τ, capped).
    pub response_time_s: f64,
}

/// Everything about the Ene-1 car that does not vary between candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct Car {
    /// Air and gravity.
    pub env: Environment,
    /// Wheel and inertia.
    pub body: Body,
    /// The default value of the lane-variable parameters.
    pub params: VehicleParams,
    /// Motor map and constants.
    pub motor: Motor,
    /// Chain and hub.
    pub drivetrain: Drivetrain,
    /// Per-gear factors derived from the drivetrain and wheel.
    pub gears: GearTable,
    /// PWM controller.
    pub controller: Controller,
    /// Battery pack.
    pub battery: Battery,
    /// Breaker on each string.
    pub breaker: Breaker,
    /// PID driver.
    pub driver: Pid,
    /// Shift timing.
    pub shift_timing: ShiftTiming,
    /// Brakes (used only with a cornering limit).
    pub brakes: Brakes,
}
