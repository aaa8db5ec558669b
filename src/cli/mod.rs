//! Subcommands of the `evlap` binary.

// Every subcommand prints through these (see `stdout.rs`): a write error on stdout is recorded,
// never a panic. Defined before the modules so that they shadow std's macros in all of them.
macro_rules! println {
    () => {
        $crate::cli::stdout::write(format_args!(""), true)
    };
    ($($arg:tt)*) => {
        $crate::cli::stdout::write(format_args!($($arg)*), true)
    };
}

#[allow(unused_macros)]
macro_rules! print {
    ($($arg:tt)*) => {
        $crate::cli::stdout::write(format_args!($($arg)*), false)
    };
}

mod assess;
mod bench;
mod bound;
mod calibrate;
mod card;
mod check;
mod coastdown;
mod common;
mod compare_gears;
mod cycle;
mod dp;
mod motor_map;
mod optimise;
mod optimise_checkpoint;
mod optimise_report;
mod output;
mod pareto;
mod phases;
mod progress;
mod race;
mod robust;
mod sensitivity;
mod simulate;
pub mod stdout;

use clap::{Parser, Subcommand};

/// evlap — energy-strategy optimiser for electric eco-racing cars (Ene-1 SUZUKA KV-40).
///
/// Simulates a car lap after lap along Suzuka's elevation profile: motor map, chain and 8-speed
/// hub, PWM controller, NiMH pack with voltage sag and SOC, thermal breaker, PID driver.
/// Scenario files are TOML; see scenarios/ and README.md. Exit codes: 0 success, 1 failure,
/// 2 bad input (the message names the file and the field or row).
#[derive(Debug, Parser)]
#[command(name = "evlap", version, about, long_about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    Simulate(simulate::Args),
    Race(race::Args),
    Optimise(optimise::Args),
    CompareGears(compare_gears::Args),
    Pareto(pareto::Args),
    Bound(bound::Args),
    Check(check::Args),
    Bench(bench::Args),
    Cycle(cycle::Args),
    Dp(dp::Args),
    MotorMap(motor_map::Args),
    Card(card::Args),
    Assess(assess::Args),
    Sensitivity(sensitivity::Args),
    Calibrate(calibrate::Args),
    Coastdown(coastdown::Args),
}

/// Runs the chosen subcommand.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Simulate(a) => simulate::run(a),
        Command::Bound(a) => bound::run(a),
        Command::Check(a) => check::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Optimise(a) => optimise::run(a),
        Command::CompareGears(a) => compare_gears::run(a),
        Command::Pareto(a) => pareto::run(a),
        Command::Race(a) => race::run(a),
        Command::MotorMap(a) => motor_map::run(a),
        Command::Cycle(a) => cycle::run(a),
        Command::Dp(a) => dp::run(a),
        Command::Card(a) => card::run(a),
        Command::Assess(a) => assess::run(a),
        Command::Sensitivity(a) => sensitivity::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Coastdown(a) => coastdown::run(a),
    }
}
