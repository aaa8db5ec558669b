//! Where a point of the lap is, in a driver's words: against the corners of the track.

use crate::model::track::Corner;

/// Where `distance_m` is, in words: inside a corner (start to end) its name, else so many
/// metres before the next corner or after the last one, whichever is nearer.
pub fn place(corners: &[Corner], lap_m: f64, distance_m: f64) -> String {
    match where_is(corners, lap_m, distance_m) {
        Some((c, Near::In)) => format!("in T{} {}", c.turn, c.name),
        Some((c, Near::Before(b))) => format!("{:.0} m before T{} {}", b, c.turn, c.name),
        Some((c, Near::After(a))) => format!("{:.0} m after T{} {}", a, c.turn, c.name),
        None => String::new(),
    }
}

/// [`place`] in short: `T11`, `T8 −14` (14 m before it), `T7 +30` (30 m after it).
pub fn short_place(corners: &[Corner], lap_m: f64, distance_m: f64) -> String {
    match where_is(corners, lap_m, distance_m) {
        Some((c, Near::In)) => format!("T{}", c.turn),
        Some((c, Near::Before(b))) => format!("T{} −{:.0}", c.turn, b),
        Some((c, Near::After(a))) => format!("T{} +{:.0}", c.turn, a),
        None => String::new(),
    }
}

/// Where a point is against the nearest corner.
enum Near {
    In,
    Before(f64),
    After(f64),
}

fn where_is(corners: &[Corner], lap_m: f64, distance_m: f64) -> Option<(&Corner, Near)> {
    if let Some(c) = corners
        .iter()
        .find(|c| c.start_m <= distance_m && distance_m <= c.end_m)
    {
        return Some((c, Near::In));
    }
    let before = corners
        .iter()
        .map(|c| ((c.start_m - distance_m).rem_euclid(lap_m), c))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    let after = corners
        .iter()
        .map(|c| ((distance_m - c.end_m).rem_euclid(lap_m), c))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    match (before, after) {
        (Some((b, cb)), Some((a, ca))) => Some(if b <= a {
            (cb, Near::Before(b))
        } else {
            (ca, Near::After(a))
        }),
        _ => None,
    }
}

/// The nearest corner to `distance_m`, as `T11`.
pub fn nearest_corner(corners: &[Corner], lap_m: f64, distance_m: f64) -> String {
    corners
        .iter()
        .map(|c| {
            let d = (c.apex_m - distance_m).rem_euclid(lap_m);
            (d.min(lap_m - d), c.turn)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(String::new(), |(_, t)| format!("T{t}"))
}
