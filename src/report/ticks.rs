//! Axis labels people read at a glance: every label of an axis with the same decimals, as many
//! as its step needs (none for whole steps: `10`, not `10.0`), never `-0`; an axis of whole
//! numbers (iterations, epochs) never steps by less than 1. Plotters still picks the ticks
//! (steps of 1, 2 or 5 × 10^k); this decides how many it may pick and how they read.

use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;

/// Labels on an axis unless fewer are asked for (plotters' own default).
pub const LABELS: usize = 11;

/// How a linear f64 axis from `lo` to `hi` is labelled: how many labels to ask plotters for
/// (it picks steps of 1, 2 or 5 × 10^k giving at most that many), and the decimals of every
/// label, from the step it then takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    pub labels: usize,
    pub decimals: usize,
}

impl Axis {
    /// With `whole` (the values on the axis are whole numbers: iterations, epochs, counts), a
    /// step of at least 1.
    pub fn new(lo: f64, hi: f64, whole: bool) -> Axis {
        let mut labels = LABELS;
        if whole && hi.is_finite() && lo.is_finite() && hi > lo {
            // As many labels as whole numbers in the range: plotters takes the finest step with at
            // most that many, and a step under 1 would give more.
            let count = (hi.floor() - lo.ceil() + 1.0).max(2.0);
            labels = labels.min(count as usize);
        }
        let ticks = Self::ticks(lo, hi, labels);
        let step = ticks.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
        let decimals = if !step.is_finite() || step >= 1.0 - 1e-9 {
            0
        } else {
            (-step.log10() - 1e-6).ceil().max(0.0) as usize
        };
        Axis { labels, decimals }
    }

    /// The values plotters labels on `lo..hi` when asked for `labels` labels.
    pub fn ticks(lo: f64, hi: f64, labels: usize) -> Vec<f64> {
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return vec![];
        }
        RangedCoordf64::from(lo..hi).key_points(labels)
    }

    /// `v` with this axis' decimals.
    pub fn label(&self, v: f64) -> String {
        fixed(v, self.decimals)
    }
}

/// `v` with `decimals` decimals and no sign on a zero (`-0.0` is `0.0`).
pub fn fixed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// A label for a value on an axis whose ticks are not ours (a log axis): a whole number without
/// decimals, anything else in up to 4 significant digits, trailing zeros dropped.
pub fn shortest(v: f64) -> String {
    if v.is_finite() && (v - v.round()).abs() <= 1e-9 * v.abs().max(1.0) && v.abs() < 1e15 {
        return fixed(v.round(), 0);
    }
    let digits = if v == 0.0 || !v.is_finite() {
        0
    } else {
        (3 - v.abs().log10().floor() as i64).max(0) as usize
    };
    let s = fixed(v, digits);
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Whether every value is a whole number (an axis of iterations, epochs, counts).
pub fn all_whole(values: impl IntoIterator<Item = f64>) -> bool {
    let mut any = false;
    for v in values {
        if v.is_finite() {
            if v.fract() != 0.0 {
                return false;
            }
            any = true;
        }
    }
    any
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The labels plotters draws on the axis.
    fn labels(lo: f64, hi: f64, whole: bool) -> Vec<String> {
        let a = Axis::new(lo, hi, whole);
        Axis::ticks(lo, hi, a.labels).iter().map(|&v| a.label(v)).collect()
    }

    #[test]
    fn whole_steps_are_labelled_as_whole_numbers_and_zero_has_no_sign() {
        assert_eq!(labels(0.0, 60.0, true), ["0", "10", "20", "30", "40", "50", "60"]);
        // An axis padded just below zero: its zero is `0`, not `-0.0`, and 10 is `10`.
        let l = labels(-0.3, 10.3, false);
        assert_eq!(l.first().map(String::as_str), Some("0"), "{l:?}");
        assert!(
            l.contains(&"10".to_string()) && l.iter().all(|s| !s.contains('.')),
            "{l:?}"
        );
        assert_eq!(fixed(-0.0, 1), "0.0");
        assert_eq!(fixed(-0.04, 1), "0.0");
        assert_eq!(fixed(-0.06, 1), "-0.1");
        assert_eq!(fixed(-1e-17, 0), "0");
    }

    #[test]
    fn fractional_steps_keep_one_number_of_decimals() {
        let l = labels(0.0, 1.0, false);
        assert!(
            l.contains(&"0.0".to_string()) && l.contains(&"0.5".to_string()),
            "{l:?}"
        );
        assert!(l.iter().all(|s| s.len() == 3), "{l:?}");
        let l = labels(-0.05, 0.3, false);
        assert!(
            l.contains(&"0.00".to_string()) && l.contains(&"0.10".to_string()),
            "{l:?}"
        );
        // A few iterations: whole steps, never half an iteration.
        assert_eq!(labels(-0.1, 3.1, true), ["0", "1", "2", "3"]);
        let l = labels(-0.1, 3.1, false);
        assert!(
            l.contains(&"0.5".to_string()) && l.contains(&"3.0".to_string()),
            "{l:?}"
        );
    }

    #[test]
    fn other_labels() {
        assert_eq!(Axis::new(5.0, 5.0, true).decimals, 0);
        assert_eq!(shortest(10.0), "10");
        assert_eq!(shortest(-0.0), "0");
        assert_eq!(shortest(0.05), "0.05");
        assert_eq!(shortest(2.5), "2.5");
        assert_eq!(shortest(1234.5678), "1235");
        assert!(all_whole([0.0, 1.0, f64::NAN]));
        assert!(!all_whole([0.0, 1.5]));
        assert!(!all_whole([]));
    }
}
