//! What the pictures contain: panels, axis labels with units, legends, corner labels, and the
//! series themselves (read back through the axes' tick labels), for every figure; and the files
//! the commands write, as SVG, as PNG, or not at all.

mod common;

use common::evlap;
mod svg;

use evlap::l7::sim::Trace as CycleTrace;
use evlap::plot::compare::{GearRow, plot_gear_comparison, plot_pareto};
use evlap::plot::convergence::{
    ConvergencePoint, convergence_csv, plot_convergence, read_convergence_csv,
};
use evlap::plot::cycle::CyclePlot;
use evlap::plot::lap::LapPlot;
use evlap::plot::palette;
use evlap::plot::{PlotError, svg_string};
use evlap::sim::LapRun;
use svg::{circles, has_text, hex, polylines, rects, series, text, texts, x_axis, y_axis};

fn kv40_lap(kmh: f64) -> (evlap::io::Scenario, LapRun) {
    let sc = common::shipped("kv40-race.toml");
    let strategy = sc.strategy_at_kmh(kmh);
    let start = sc.start_with(1.0, Default::default(), &strategy.target_speed_mps);
    let run = common::run(&sc, &strategy, &start);
    (sc, run)
}

fn lap_svg(sc: &evlap::io::Scenario, run: &LapRun) -> String {
    svg_string(&LapPlot {
        title: "test lap".into(),
        trace: &run.trace,
        track: &sc.track,
        rated_current_a: Some(5.0),
    })
    .unwrap()
}

#[test]
fn lap_figure_has_every_panel_with_units_legends_and_corners() {
    let (sc, run) = kv40_lap(45.0);
    let s = lap_svg(&sc, &run);
    for label in [
        "elevation, m",
        "speed, km/h",
        "current, A",
        "battery voltage, V",
        "SOC, %",
        "gear",
        "motor speed, rpm",
        "distance from the line, m",
        "actual",
        "target (after the cornering limit)",
        "battery",
        "motor",
        "breaker rating 5 A",
        "test lap",
    ] {
        assert!(has_text(&s, label), "{label:?} missing");
    }
    assert_eq!(sc.track.corners.len(), 17);
    // Each label stands over its apex.
    let px = x_axis(&s, 0.0, 5000.0);
    for c in &sc.track.corners {
        let t = text(&s, &format!("T{}", c.turn));
        let expect = px(c.apex_m);
        assert!(
            (t.x - expect).abs() <= 2.0,
            "T{} at {} px, expected {expect}",
            c.turn,
            t.x
        );
    }
}

#[test]
fn lap_series_read_back_through_the_axes() {
    let (sc, run) = kv40_lap(45.0);
    let s = lap_svg(&sc, &run);
    let tr = &run.trace;
    // The speed panel lies between its title and the next panel's title.
    let (top, bottom) = (text(&s, "speed").y, text(&s, "current").y);
    let speed_of = y_axis(&s, 100.0, top, bottom);
    let speed = series(&s, &hex(palette::ACTUAL));
    assert_eq!(speed.len(), 1, "one actual-speed line");
    let line = &speed[0];
    assert!(line.len() <= 2 * 1200 + 2, "decimated: {}", line.len());
    let px_max = line.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let max_kmh = tr.speed_mps.iter().fold(0.0_f64, |a, v| a.max(*v)) * 3.6;
    let px_per_kmh = (speed_of(0.0) - speed_of(1.0)).abs().recip();
    assert!(
        (speed_of(px_max) - max_kmh).abs() <= 1.5 / px_per_kmh.max(1e-9) + 0.3,
        "top of the speed line {} km/h, trace max {max_kmh} km/h",
        speed_of(px_max)
    );
    // The line starts at rest and spans the lap.
    assert!(speed_of(line[0].1).abs() < 1.0, "{}", speed_of(line[0].1));
    // SOC: first and last points are the lap's SOC at start and end.
    let (top, bottom) = (
        text(&s, "state of charge").y,
        text(&s, "gear and motor speed").y,
    );
    let soc_of = y_axis(&s, 100.0, top, bottom);
    let soc = &series(&s, &hex(palette::SOC))[0];
    let first = soc_of(soc[0].1);
    let last = soc_of(soc[soc.len() - 1].1);
    assert!((first - 100.0 * tr.soc[0]).abs() < 0.3, "SOC start {first}");
    assert!(
        (last - 100.0 * run.summary.soc_end).abs() < 0.3,
        "SOC end {last} vs {}",
        run.summary.soc_end
    );
    // Gear: a step line with one level per gear used.
    let gears = &series(&s, &hex(palette::GEAR));
    let line = gears.iter().max_by_key(|l| l.len()).unwrap();
    let mut levels: Vec<i64> = line.iter().map(|p| p.1.round() as i64).collect();
    levels.sort();
    levels.dedup();
    let mut used: Vec<u32> = tr.gear.clone();
    used.sort();
    used.dedup();
    assert_eq!(
        levels.len(),
        used.len(),
        "levels {levels:?}, gears {used:?}"
    );
    // Both currents and the voltage are drawn.
    for c in [
        palette::BATTERY,
        palette::MOTOR,
        palette::VOLTAGE,
        palette::RPM,
    ] {
        assert_eq!(series(&s, &hex(c)).len(), 1, "{}", hex(c));
    }
}

fn convergence_rows(bound: Option<f64>) -> Vec<ConvergencePoint> {
    let mut rows = vec![
        ConvergencePoint {
            evaluations: 32,
            best_cost_s: 9000.0,
            best_feasible: false,
            bound_s: bound,
            phase: "baseline".into(),
            elapsed_s: None,
        },
        ConvergencePoint {
            evaluations: 64,
            best_cost_s: 1752.9,
            best_feasible: true,
            bound_s: bound,
            phase: "baseline".into(),
            elapsed_s: None,
        },
    ];
    for (k, c) in [1728.6, 1600.0, 1500.0, 1487.0].iter().enumerate() {
        rows.push(ConvergencePoint {
            evaluations: 141 + 500 * k as u64,
            best_cost_s: *c,
            best_feasible: true,
            bound_s: bound,
            phase: if k < 3 { "swarm" } else { "polish" }.into(),
            elapsed_s: None,
        });
    }
    rows
}

#[test]
fn convergence_without_and_with_a_bound() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("convergence.svg");
    plot_convergence("kv40-race — race", &convergence_rows(None), &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    for label in [
        "race time, s",
        "candidates evaluated",
        "best race that counts",
        "swarm",
        "polish",
    ] {
        assert!(has_text(&s, label), "{label:?}");
    }
    assert!(has_text(&s, "best so far, does not count (penalised)"));
    assert!(!has_text(&s, "lower bound"), "no bound, no bound legend");
    assert!(polylines(&s, &hex(palette::BOUND)).is_empty());
    let head = texts(&s)
        .into_iter()
        .find(|t| t.text.starts_with("kv40-race"))
        .unwrap();
    assert!(
        head.text.contains("best 24:47.0 (1487.0 s)"),
        "{}",
        head.text
    );
    assert!(
        head.text.contains("after 1641 evaluations"),
        "{}",
        head.text
    );
    // The penalised start is drawn at the top edge, not off the axis.
    let cost_of = y_axis(&s, 100.0, 0.0, 1e9);
    let best = series(&s, &hex(palette::SEARCH));
    let lowest = best
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (cost_of(lowest) - 1487.0).abs() < 3.0,
        "{}",
        cost_of(lowest)
    );

    plot_convergence("kv40-race — race", &convergence_rows(Some(1450.0)), &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    assert!(has_text(&s, "lower bound"));
    let dashes = series(&s, &hex(palette::BOUND));
    assert!(dashes.len() > 3, "a dashed bound line");
    let cost_of = y_axis(&s, 100.0, 0.0, 1e9);
    assert!(
        dashes
            .iter()
            .flatten()
            .all(|p| (cost_of(p.1) - 1450.0).abs() < 3.0)
    );
    let head = texts(&s)
        .into_iter()
        .find(|t| t.text.starts_with("kv40-race"))
        .unwrap();
    assert!(head.text.contains("gap 2.55 %"), "{}", head.text);
}

#[test]
fn convergence_csv_is_written_and_read_back_through_one_row_type() {
    let mut rows = convergence_rows(Some(1400.5));
    rows[0].bound_s = None;
    rows[1].elapsed_s = Some(0.12);
    rows[2].best_cost_s = 1440.0;
    let text = convergence_csv(&rows).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[..3],
        [
            "evaluations,best_cost_s,best_feasible,bound_s,phase,elapsed_s",
            "32,9000,false,,baseline,",
            "64,1752.9,true,1400.5,baseline,0.120",
        ]
    );
    assert_eq!(lines[3], "141,1440,true,1400.5,swarm,");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("convergence.csv");
    std::fs::write(&p, &text).unwrap();
    let back = read_convergence_csv(&p).unwrap();
    assert_eq!(back[1..], rows[1..]);
    assert_eq!(back[0].bound_s, None);
    assert_eq!(
        convergence_csv(&[]).unwrap(),
        "evaluations,best_cost_s,best_feasible,bound_s,phase,elapsed_s\n"
    );
}

#[test]
fn convergence_csv_is_read_by_its_column_names() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("convergence.csv");
    std::fs::write(
        &p,
        "evaluations,best_cost_s,best_feasible,bound_s,phase,elapsed_s\n32,1755.5,true,,baseline,0.06\n64,1752.9,true,1400.5,grid,0.12\n",
    )
    .unwrap();
    let rows = read_convergence_csv(&p).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0].bound_s, None);
    assert_eq!(rows[1].bound_s, Some(1400.5));
    assert_eq!(rows[1].phase, "grid");
    // Without a bound column at all, and with extra columns in another order.
    std::fs::write(
        &p,
        "phase,best_feasible,best_cost_s,evaluations\nswarm,false,9000,10\n",
    )
    .unwrap();
    let rows = read_convergence_csv(&p).unwrap();
    assert_eq!((rows[0].evaluations, rows[0].best_feasible), (10, false));
    std::fs::write(&p, "evaluations,best_cost_s,best_feasible\n10,abc,true\n").unwrap();
    let e = read_convergence_csv(&p).unwrap_err().to_string();
    assert!(e.contains("row 2") && e.contains("best_cost_s"), "{e}");
}

fn gear_rows(spread_s: f64) -> Vec<GearRow> {
    let row = |name: &str, race_time_s, energy_wh, shifts| GearRow {
        name: name.into(),
        race_time_s,
        energy_wh,
        shifts,
        spread_s,
    };
    vec![
        row("scenario thresholds 3000/1500 rpm", 1752.99, 69.87, 107),
        row(
            "best thresholds, one pair for all gears",
            1487.02,
            71.56,
            118,
        ),
        row("a low gear held on each climb", 1499.5, 70.1, 90),
    ]
}

#[test]
fn gear_comparison_lists_every_strategy_with_its_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gears.svg");
    let rows = gear_rows(3.0);
    plot_gear_comparison(&rows, Some(1450.0), &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    for label in [
        "scenario thresholds 3000/1500 rpm",
        "best thresholds, one pair for all gears",
        "a low gear held on each climb",
        "race time, s",
        "energy, W·h",
        "shifts over the race",
        "29:13.0 (1753.0 s, +20.9 %)",
        "24:47.0 (1487.0 s, +2.6 %)",
        "lower bound 24:10.0",
        "71.6 Wh",
        "118",
        "90",
    ] {
        assert!(has_text(&s, label), "{label:?}");
    }
    // No code identifiers.
    assert!(texts(&s).iter().all(|t| !t.text.contains('_')));
    // One dot per strategy and panel; 12.5 s ahead with a 3 s spread: the fastest's three in
    // green.
    let fastest = circles(&s, &hex(palette::BATTERY));
    let others = circles(&s, &hex(palette::SEARCH));
    assert_eq!((fastest.len(), others.len()), (3, 6));
    // The fastest is the second row from the top in every panel.
    let mut ys: Vec<f64> = others.iter().chain(&fastest).map(|c| c.1).collect();
    ys.sort_by(f64::total_cmp);
    ys.dedup();
    assert_eq!(ys.len(), 3);
    assert!(fastest.iter().all(|c| c.1 == ys[1]));
    // Each name once, on its row.
    for (r, y) in rows.iter().zip(&ys) {
        let named: Vec<_> = texts(&s).into_iter().filter(|t| t.text == r.name).collect();
        assert_eq!(named.len(), 1, "{:?}", r.name);
        assert!(
            (named[0].y - y).abs() <= 1.0,
            "{:?} at {} px, row at {y}",
            r.name,
            named[0].y
        );
    }
    // Every axis starts at zero: the dots of each panel sit at value/1.45·max of its width
    // from the zero tick, and each panel has a "0" tick.
    let zeros: Vec<f64> = texts(&s)
        .into_iter()
        .filter(|t| t.anchor == "middle" && t.text == "0")
        .map(|t| t.x)
        .collect();
    assert_eq!(zeros.len(), 3, "a zero tick per panel: {zeros:?}");
    // Race time: the dots' pixel positions are proportional to the times from that zero.
    let mut row_dots: Vec<(f64, f64)> = others
        .iter()
        .chain(&fastest)
        .filter(|c| c.0 < 780.0)
        .copied()
        .collect();
    row_dots.sort_by(|a, b| a.1.total_cmp(&b.1));
    let z = zeros.iter().copied().fold(f64::INFINITY, f64::min);
    let k = (row_dots[0].0 - z) / rows[0].race_time_s;
    for (d, r) in row_dots.iter().zip(&rows) {
        // Within a pixel and a half of where a zero-based axis puts it.
        let t = (d.0 - z) / k;
        assert!(
            (t - r.race_time_s).abs() < 1.5 / k,
            "{t} vs {}",
            r.race_time_s
        );
    }
    // The bound: a dashed line in the race-time panel at its time.
    let bound_x = z + k * 1450.0;
    let dashes: Vec<_> = polylines(&s, &hex(palette::BOUND))
        .into_iter()
        .filter(|l| l.iter().all(|p| (p.0 - bound_x).abs() < 1.5))
        .collect();
    assert!(
        dashes.len() >= 3,
        "bound dashes at {bound_x}: {}",
        dashes.len()
    );
    assert!(matches!(
        plot_gear_comparison(&[], None, &p),
        Err(PlotError::Data(_))
    ));
}

/// Rows closer than their seed spread are not ranked: no dot is green.
#[test]
fn gear_comparison_ranks_no_row_within_the_seed_spread() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gears.svg");
    // 12.5 s between the two fastest, 16 s spread.
    let rows = gear_rows(16.0);
    assert_eq!(evlap::plot::compare::ranked_fastest(&rows), None);
    assert_eq!(
        evlap::plot::compare::ranked_fastest(&gear_rows(3.0)),
        Some(1)
    );
    plot_gear_comparison(&rows, None, &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    assert!(circles(&s, &hex(palette::BATTERY)).is_empty());
    assert_eq!(circles(&s, &hex(palette::SEARCH)).len(), 9);
    assert!(texts(&s).iter().any(|t| {
        t.text
            .contains("no row is ahead of the others by more than the seed spread")
    }));
}

#[test]
fn pareto_shows_bound_and_search_points() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("pareto.svg");
    let bound = [
        (60.0, 1600.0),
        (70.0, 1450.0),
        (80.0, 1380.0),
        (90.0, 1340.0),
    ];
    let search = [(70.0, 1490.0), (60.0, 1650.0), (80.0, 1420.0)];
    plot_pareto(&bound, &search, &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    for label in [
        "energy budget, W·h",
        "race time, s",
        "lower bound (convex relaxation)",
        "best found by the search",
    ] {
        assert!(has_text(&s, label), "{label:?}");
    }
    let dots = circles(&s, &hex(palette::SEARCH));
    assert_eq!(dots.len(), 3);
    // Markers of the bound (legend swatches are lines, not squares).
    assert_eq!(rects(&s, &hex(palette::BOUND)).len(), 4);
    // The search line runs in order of energy: x increases along it.
    let line = series(&s, &hex(palette::SEARCH))
        .into_iter()
        .find(|l| l.len() == 3)
        .expect("search line");
    assert!(line.windows(2).all(|w| w[0].0 < w[1].0));
    let t_of = y_axis(&s, 100.0, 0.0, 1e9);
    assert!((t_of(line[0].1) - 1650.0).abs() < 3.0);

    plot_pareto(&[], &search, &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    assert!(!has_text(&s, "lower bound (convex relaxation)"));
    assert!(matches!(plot_pareto(&[], &[], &p), Err(PlotError::Data(_))));
}

#[test]
fn cycle_figure_speed_soc_pitch_against_time() {
    let n = 200;
    let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let tr = CycleTrace {
        time_s: t.clone(),
        speed_target_mps: t.iter().map(|x| (x / 10.0).min(10.0)).collect(),
        speed_mps: t.iter().map(|x| (x / 10.0).min(10.0) * 0.98).collect(),
        soc: t.iter().map(|x| 0.9 - 1e-4 * x).collect(),
        pitch_rad: t.iter().map(|x| 0.01 * (x / 7.0).sin()).collect(),
        ..Default::default()
    };
    let s = svg_string(&CyclePlot {
        title: "cycle".into(),
        trace: &tr,
    })
    .unwrap();
    for label in [
        "speed, km/h",
        "SOC, %",
        "pitch, °",
        "time, s",
        "target (cycle)",
        "actual",
    ] {
        assert!(has_text(&s, label), "{label:?}");
    }
    let (top, bottom) = (text(&s, "speed").y, text(&s, "state of charge").y);
    let v_of = y_axis(&s, 100.0, top, bottom);
    let target = series(&s, &hex(palette::TARGET));
    let top_px = target
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min);
    assert!((v_of(top_px) - 36.0).abs() < 0.5, "{}", v_of(top_px));
    let pitch = series(&s, &hex(palette::PITCH));
    assert_eq!(pitch.len(), 1);
    let deg_of = y_axis(&s, 100.0, text(&s, "pitch (positive nose down)").y, 1e9);
    let hi = pitch[0]
        .iter()
        .map(|p| deg_of(p.1))
        .fold(f64::MIN, f64::max);
    assert!((hi - 0.01_f64.to_degrees()).abs() < 0.02, "{hi}");
}

fn png_pixels(path: &std::path::Path) -> (u32, u32, Vec<u8>, png::ColorType) {
    let dec = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf, info.color_type)
}

#[test]
fn commands_write_svg_png_or_no_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let out = |n: &str| dir.path().join(n);
    let s = |p: &std::path::PathBuf| p.to_str().unwrap().to_string();
    let (code, _, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--out",
        &s(&out("svg")),
    ]);
    assert_eq!(code, 0, "{err}");
    let svg = std::fs::read_to_string(out("svg").join("trace.svg")).unwrap();
    assert!(has_text(&svg, "speed, km/h"));
    assert!(!out("svg").join("trace.png").exists());

    let (code, _, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--png",
        "--out",
        &s(&out("png")),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(!out("png").join("trace.svg").exists());
    let (w, h, px, ct) = png_pixels(&out("png").join("trace.png"));
    assert_eq!((w, h), (1400, 1506));
    assert_eq!(ct, png::ColorType::Rgb);
    let c = palette::ACTUAL;
    let speed_px = px.chunks(3).filter(|p| p == &[c.0, c.1, c.2]).count();
    assert!(
        speed_px > 1000,
        "the speed line in the PNG: {speed_px} pixels"
    );

    let (code, _, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--no-plots",
        "--out",
        &s(&out("none")),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out("none").join("trace.csv").exists());
    assert!(!out("none").join("trace.svg").exists() && !out("none").join("trace.png").exists());

    let (code, _, err) = evlap(&[
        "simulate",
        "scenarios/kv40-race.toml",
        "--no-plots",
        "--png",
    ]);
    assert_eq!(code, 2, "--no-plots and --png conflict: {err}");
}

#[test]
fn cycle_command_draws_its_trace() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let (code, _, err) = evlap(&[
        "cycle",
        "scenarios/l7-wltp1.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let s = std::fs::read_to_string(out.join("trace.svg")).unwrap();
    assert!(has_text(&s, "time, s") && has_text(&s, "pitch, °"));
    let head = texts(&s)
        .into_iter()
        .find(|t| t.text.starts_with("l7-wltp1"))
        .unwrap();
    assert!(head.text.contains("8.098 km"), "{}", head.text);
}

/// The PNG of a lap paints the battery current where the SVG draws it: the same highest and
/// lowest pixel rows (within the line's half width and a pixel of rounding), and no pixel of
/// the series outside the current panel's plotting area. Plotters' mitred polygon for wide
/// lines painted spikes to twice the 5 A cap here.
#[test]
fn png_and_svg_of_one_trace_draw_the_same_series_extremes() {
    let (sc, run) = kv40_lap(45.0);
    let tr = &run.trace;
    let fig = LapPlot {
        title: "test lap".into(),
        trace: tr,
        track: &sc.track,
        rated_current_a: Some(5.0),
    };
    let s = svg_string(&fig).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("lap.png");
    evlap::plot::save(&fig, &png).unwrap();

    // The SVG: one battery line whose extremes, read back through the axis, are the trace's.
    let (top, bottom) = (
        text(&s, "current").y,
        text(&s, "battery terminal voltage").y,
    );
    let amps = y_axis(&s, 100.0, top, bottom);
    let lines = series(&s, &hex(palette::BATTERY));
    assert_eq!(lines.len(), 1, "one battery line inside its panel");
    let ys: Vec<f64> = lines[0].iter().map(|p| p.1).collect();
    let (svg_hi, svg_lo) = (
        ys.iter().copied().fold(f64::INFINITY, f64::min),
        ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let max_a = tr.battery_current_a.iter().copied().fold(0.0, f64::max);
    let min_a = tr
        .battery_current_a
        .iter()
        .copied()
        .fold(f64::MAX, f64::min);
    assert!(
        (amps(svg_hi) - max_a).abs() < 0.1,
        "{} vs {max_a}",
        amps(svg_hi)
    );
    assert!(
        (amps(svg_lo) - min_a).abs() < 0.1,
        "{} vs {min_a}",
        amps(svg_lo)
    );

    // The PNG: the rows the battery colour reaches, the legend swatch left out.
    let (w, _, px, _) = png_pixels(&png);
    let c = palette::BATTERY;
    let x_of = x_axis(&s, 0.0, 5000.0);
    let (x0, x1) = (x_of(0.0), x_of(sc.track.length_m));
    let (mut hi_row, mut lo_row, mut n) = (u32::MAX, 0, 0);
    for (i, p) in px.chunks(3).enumerate() {
        if p != [c.0, c.1, c.2] {
            continue;
        }
        let (x, y) = ((i as u32 % w) as f64, (i as u32 / w) as f64);
        if (y - top).abs() < 4.0 {
            continue;
        }
        n += 1;
        assert!(
            y > top && y < bottom && x >= x0 - 2.0 && x <= x1 + 2.0,
            "battery pixel outside its panel at ({x}, {y})"
        );
        hi_row = hi_row.min(y as u32);
        lo_row = lo_row.max(y as u32);
    }
    assert!(n > 1000, "the battery line in the PNG: {n} pixels");
    // Width 2: one pixel each side of the line, and a pixel of rounding.
    assert!(
        (hi_row as f64 - svg_hi).abs() <= 2.0,
        "PNG top row {hi_row} ({:.2} A), SVG {svg_hi:.1} ({max_a:.2} A)",
        amps(hi_row as f64)
    );
    assert!(
        (lo_row as f64 - svg_lo).abs() <= 2.0,
        "PNG bottom row {lo_row}, SVG {svg_lo:.1}"
    );
}

/// The phase names of a convergence figure do not overlap: a baseline of 64 evaluations in
/// 1641 is 42 px wide, less than its name, so "swarm" goes a line down.
#[test]
fn convergence_phase_labels_do_not_overlap() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("convergence.svg");
    plot_convergence("kv40-race — race", &convergence_rows(None), &p).unwrap();
    let s = std::fs::read_to_string(&p).unwrap();
    let boxes: Vec<(String, f64, f64, f64, f64)> = ["baseline", "swarm", "polish"]
        .iter()
        .map(|n| {
            let t = text(&s, n);
            assert_eq!(t.anchor, "start", "{n}");
            let (w, h) = evlap::plot::text_size_px(n, 13.0).unwrap();
            (n.to_string(), t.x, t.y, t.x + w as f64, t.y + h as f64)
        })
        .collect();
    // The first two start closer than the first is wide: the check below can fail.
    assert!(boxes[1].1 < boxes[0].3, "{boxes:?}");
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            let apart = a.3 <= b.1 || b.3 <= a.1 || a.4 <= b.2 || b.4 <= a.2;
            assert!(apart, "{} and {} overlap: {a:?} {b:?}", a.0, b.0);
        }
    }
}
