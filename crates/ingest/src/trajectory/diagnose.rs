//! Clock diagnostics: why an episode gave no frames, or few. Each stream's time range (ISO 8601
//! UTC and seconds), the one whose range does not overlap the others (header stamps of a
//! simulation clock near 1970 against log times: "simulation time? use clock = \"log_time\""),
//! and which stream made most frames stale.

use super::map::Clock;

/// One unit's samples in an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitRange {
    pub name: String,
    /// First and last sample time (None: no samples).
    pub first_last: Option<(i64, i64)>,
    pub count: usize,
    pub header_times: bool,
}

/// Nanoseconds since the epoch as ISO 8601 UTC with milliseconds.
pub fn iso(ns: i64) -> String {
    lfdpipe_fsx::iso8601_utc_millis(ns)
}

fn year(ns: i64) -> i64 {
    lfdpipe_fsx::utc_year(ns)
}

/// The diagnosis, as lines to append to a warning (each starting with a newline).
/// `stale`: per stream (or link), the frames it made stale; `kept` of `grid` frames.
pub fn diagnose(units: &[UnitRange], stale: &[(String, u64)], clock: Clock, kept: usize, grid: usize) -> String {
    let clock_name = match clock {
        Clock::LogTime => "log_time",
        Clock::Header => "header",
    };
    let mut out = format!("\n  time ranges (clock = \"{clock_name}\"):");
    let width = units.iter().map(|u| u.name.chars().count()).max().unwrap_or(0);
    for u in units {
        match u.first_last {
            Some((a, b)) => out.push_str(&format!(
                "\n    {:<width$}  {} … {}  ({:.3} … {:.3} s, {} sample(s){})",
                u.name,
                iso(a),
                iso(b),
                a as f64 / 1e9,
                b as f64 / 1e9,
                u.count,
                match (clock, u.header_times) {
                    (Clock::Header, true) => ", header stamps",
                    (Clock::Header, false) => ", log times",
                    _ => "",
                }
            )),
            None => out.push_str(&format!("\n    {:<width$}  no samples", u.name)),
        }
    }
    let with: Vec<(&UnitRange, i64, i64)> = units
        .iter()
        .filter_map(|u| u.first_last.map(|(a, b)| (u, a, b)))
        .collect();
    let alone: Vec<&(&UnitRange, i64, i64)> = with
        .iter()
        .filter(|&&(u, a, b)| {
            with.len() >= 2
                && !with
                    .iter()
                    .filter(|(o, ..)| o.name != u.name)
                    .any(|&(_, c, d)| a <= d && c <= b)
        })
        .collect();
    if alone.len() == 2 && with.len() == 2 {
        let ((u, a, _), (v, c, _)) = (alone[0], alone[1]);
        out.push_str(&format!(
            "\n  `{}` (in {}) and `{}` (in {}) do not overlap in time",
            u.name,
            year(*a),
            v.name,
            year(*c)
        ));
    } else {
        for &&(u, a, _) in &alone {
            let mut years: Vec<i64> = with
                .iter()
                .filter(|(o, ..)| o.name != u.name)
                .map(|&(_, c, _)| year(c))
                .collect();
            years.sort_unstable();
            years.dedup();
            let years: Vec<String> = years.iter().map(i64::to_string).collect();
            out.push_str(&format!(
                "\n  `{}` overlaps none of the others in time (its samples are in {}, the others' in {})",
                u.name,
                year(a),
                years.join(", ")
            ));
        }
    }
    // Header stamps of a simulation clock start near 1970.
    let old = |t: i64| t < 946_684_800_000_000_000;
    let sim: Vec<&str> = with
        .iter()
        .filter(|&&(u, a, _)| u.header_times && old(a))
        .map(|(u, ..)| u.name.as_str())
        .collect();
    if clock == Clock::Header && !alone.is_empty() && !sim.is_empty() && with.iter().any(|&(_, a, _)| !old(a)) {
        out.push_str(&format!(
            "\n  the header stamps of {} are near 1970 while other times are not: simulation time? use clock = \"log_time\"",
            sim.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
        ));
    }
    if let Some((name, n)) = stale.iter().max_by_key(|(_, n)| *n).filter(|(_, n)| *n > 0) {
        out.push_str(&format!(
            "\n  `{name}` made most frames stale ({n} of {grid}; {kept} kept): raise its max_staleness, e.g. \"{}\" = {{ fields = […], max_staleness = … }}, if its rate is that low",
            name.split(" (").next().unwrap_or(name)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_dates() {
        assert_eq!(iso(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(iso(1_700_000_000_123_456_789), "2023-11-14T22:13:20.123Z");
        assert_eq!(iso(951_782_400_000_000_000), "2000-02-29T00:00:00.000Z");
        assert_eq!(iso(-1_000_000), "1969-12-31T23:59:59.999Z");
        assert_eq!(iso(1_767_225_600_000_000_000), "2026-01-01T00:00:00.000Z");
    }

    #[test]
    fn names_the_stream_off_the_clock_and_the_stalest() {
        let u = |name: &str, a: i64, b: i64, header| UnitRange {
            name: name.into(),
            first_last: Some((a, b)),
            count: 10,
            header_times: header,
        };
        let units = [
            u("/odom", 12_000_000_000, 40_000_000_000, true),
            u("/cmd_vel", 1_714_557_600_000_000_000, 1_714_557_630_000_000_000, false),
        ];
        let d = diagnose(&units, &[], Clock::Header, 0, 0);
        assert!(
            d.contains("1970-01-01T00:00:12.000Z") && d.contains("2024-05-01T10:00:00.000Z"),
            "{d}"
        );
        assert!(
            d.contains("`/odom` (in 1970) and `/cmd_vel` (in 2024) do not overlap in time"),
            "{d}"
        );
        assert!(d.contains("the header stamps of `/odom` are near 1970"), "{d}");
        assert!(d.contains("simulation time? use clock = \"log_time\""), "{d}");
        let d = diagnose(
            &units[..1],
            &[("/amcl_pose".into(), 614), ("/odom".into(), 3)],
            Clock::LogTime,
            336,
            950,
        );
        assert!(d.contains("`/amcl_pose` made most frames stale (614 of 950"), "{d}");
        assert!(!d.contains("simulation"), "{d}");
    }
}
