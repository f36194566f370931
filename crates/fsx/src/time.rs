//! Times for people: nanoseconds since the Unix epoch as ISO 8601 in UTC.

/// `ns` nanoseconds since 1970-01-01T00:00:00Z as ISO 8601 in UTC, with as many fractional
/// digits as it needs in groups of three: `2024-05-01T12:00:00Z`, `2024-05-01T12:00:00.250Z`,
/// `1970-01-01T00:00:00.000000001Z`. Times before 1970 work too.
pub fn iso8601_utc(ns: i64) -> String {
    let secs = ns.div_euclid(1_000_000_000);
    let frac = ns.rem_euclid(1_000_000_000);
    let (days, of_day) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    let (hh, mm, ss) = (of_day / 3600, of_day % 3600 / 60, of_day % 60);
    let fraction = match frac {
        0 => String::new(),
        f if f % 1_000_000 == 0 => format!(".{:03}", f / 1_000_000),
        f if f % 1_000 == 0 => format!(".{:06}", f / 1_000),
        f => format!(".{f:09}"),
    };
    format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}{fraction}Z")
}

/// `ns` as ISO 8601 in UTC to the millisecond, always with three digits (times in a column of
/// them line up): `2024-05-01T12:00:00.000Z`.
pub fn iso8601_utc_millis(ns: i64) -> String {
    let millis = ns - ns.rem_euclid(1_000_000);
    let text = iso8601_utc(millis);
    match text.strip_suffix('Z') {
        Some(whole) if !whole.contains('.') => format!("{whole}.000Z"),
        _ => text,
    }
}

/// The UTC year of `ns` nanoseconds since the epoch.
pub fn utc_year(ns: i64) -> i64 {
    civil_from_days(ns.div_euclid(1_000_000_000).div_euclid(86_400)).0
}

/// Year, month (1–12) and day (1–31) of the day `z` days after 1970-01-01, in the proleptic
/// Gregorian calendar (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_as_python_does() {
        // datetime.fromtimestamp(t, timezone.utc).isoformat() for each.
        assert_eq!(iso8601_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(iso8601_utc(1), "1970-01-01T00:00:00.000000001Z");
        assert_eq!(iso8601_utc(1_714_564_800_250_000_000), "2024-05-01T12:00:00.250Z");
        assert_eq!(iso8601_utc(951_782_400_000_001_000), "2000-02-29T00:00:00.000001Z");
        assert_eq!(iso8601_utc(-1_000_000_000), "1969-12-31T23:59:59Z");
        assert_eq!(iso8601_utc(-1), "1969-12-31T23:59:59.999999999Z");
        assert_eq!(iso8601_utc(4_102_444_799_000_000_000), "2099-12-31T23:59:59Z");
        assert_eq!(iso8601_utc(i64::MAX), "2262-04-11T23:47:16.854775807Z");
        assert_eq!(iso8601_utc(i64::MIN), "1677-09-21T00:12:43.145224192Z");
    }
}
