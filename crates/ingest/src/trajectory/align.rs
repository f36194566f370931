//! Time alignment of sampled topics onto a fixed-rate frame grid: an as-of merge (the latest
//! sample at or before each frame) or linear interpolation, with a staleness limit. Pure
//! functions over sorted i64 nanosecond times; no Arrow, no files.
//!
//! This is the whole of what `polars`' `join_asof` would do for us here, in a linear merge
//! of two sorted sequences, without the build cost of polars.

use super::map::Align;

/// Frame times from `start` every `1/fps` seconds while at or before `end`. Times are
/// `start + round(k · 1e9 / fps)`, so a rate like 30 fps does not drift.
pub fn frame_grid(start: i64, end: i64, fps: f64) -> Vec<i64> {
    let mut out = Vec::new();
    if end < start {
        return out;
    }
    let period = 1e9 / fps;
    let mut k: u64 = 0;
    loop {
        let t = start.saturating_add((k as f64 * period + 0.5).floor() as i64);
        if t > end {
            break;
        }
        out.push(t);
        k += 1;
    }
    out
}

/// Where a frame takes its value from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pick {
    /// Sample `i` as it is.
    At(usize),
    /// `(1 − w)·sample[i] + w·sample[i+1]`, with `0 < w < 1`.
    Between(usize, f64),
}

impl Pick {
    /// The sample an as-of merge would take (the one at or before the frame).
    pub fn at_or_before(self) -> usize {
        match self {
            Pick::At(i) | Pick::Between(i, _) => i,
        }
    }

    /// The value at this pick in `values` (one per sample), computed in f64.
    pub fn value(self, values: &[f64]) -> f64 {
        match self {
            Pick::At(i) => values[i],
            Pick::Between(i, w) => values[i] + (values[i + 1] - values[i]) * w,
        }
    }
}

/// For each frame time, where its value comes from, or `None` if the topic's samples are too
/// old (or, for `Linear`, too far ahead) to stand for it. `times` must be sorted; of equal
/// times the last one wins, as in `pandas.merge_asof`.
///
/// As-of: the latest sample `s` with `s ≤ t`, kept if `t − s ≤ max_staleness_ns`.
/// Linear: exact hits are taken as-of; otherwise the samples `s0 < t < s1` around the frame,
/// kept if both are within `max_staleness_ns` of it.
pub fn pick(times: &[i64], frames: &[i64], align: Align, max_staleness_ns: i64) -> Vec<Option<Pick>> {
    debug_assert!(times.windows(2).all(|w| w[0] <= w[1]));
    debug_assert!(frames.windows(2).all(|w| w[0] <= w[1]));
    let mut out = Vec::with_capacity(frames.len());
    // `next` = number of samples at or before the current frame time.
    let mut next = 0usize;
    for &t in frames {
        while next < times.len() && times[next] <= t {
            next += 1;
        }
        let Some(i) = next.checked_sub(1) else {
            out.push(None);
            continue;
        };
        let age = t - times[i];
        let p = match align {
            _ if age == 0 => Some(Pick::At(i)),
            Align::AsOf => (age <= max_staleness_ns).then_some(Pick::At(i)),
            Align::Linear => match times.get(i + 1) {
                Some(&s1) if age <= max_staleness_ns && s1 - t <= max_staleness_ns => {
                    Some(Pick::Between(i, age as f64 / (s1 - times[i]) as f64))
                }
                _ => None,
            },
        };
        out.push(p);
    }
    out
}

/// Gaps in a topic over `[start, end]`: intervals between consecutive samples longer than
/// `max_staleness_ns`, counting the stretch from `start` to the first sample and from the
/// last sample to `end`. Returns (count, longest gap in ns, 0 when none).
pub fn gaps(times: &[i64], start: i64, end: i64, max_staleness_ns: i64) -> (u64, i64) {
    let inside = times.iter().copied().filter(|&t| t >= start && t <= end);
    let (mut count, mut longest, mut last) = (0, 0, start);
    for t in inside.chain(std::iter::once(end)) {
        let d = t - last;
        if d > max_staleness_ns {
            count += 1;
            longest = longest.max(d);
        }
        last = t;
    }
    (count, longest)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, by brute force: scan every sample for every frame.
    fn brute(times: &[i64], frames: &[i64], align: Align, tol: i64) -> Vec<Option<Pick>> {
        frames
            .iter()
            .map(|&t| {
                let before = (0..times.len()).rev().find(|&i| times[i] <= t)?;
                if times[before] == t {
                    return Some(Pick::At(before));
                }
                match align {
                    Align::AsOf => (t - times[before] <= tol).then_some(Pick::At(before)),
                    Align::Linear => {
                        let after = (0..times.len()).find(|&i| times[i] > t)?;
                        assert_eq!(after, before + 1);
                        let ok = t - times[before] <= tol && times[after] - t <= tol;
                        ok.then(|| {
                            Pick::Between(
                                before,
                                (t - times[before]) as f64 / (times[after] - times[before]) as f64,
                            )
                        })
                    }
                }
            })
            .collect()
    }

    /// A tiny deterministic generator, so the test needs no crate.
    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        *seed >> 33
    }

    #[test]
    fn merge_agrees_with_brute_force_on_random_series() {
        let mut seed = 7;
        for case in 0..400 {
            let n = (lcg(&mut seed) % 12) as usize;
            let mut times: Vec<i64> = (0..n).map(|_| (lcg(&mut seed) % 50) as i64).collect();
            times.sort();
            let start = (lcg(&mut seed) % 10) as i64;
            let frames = frame_grid(start, 55, [1e9 / 3.0, 1e9 / 7.0, 1e9][case % 3]);
            let tol = (lcg(&mut seed) % 8) as i64;
            for align in [Align::AsOf, Align::Linear] {
                assert_eq!(
                    pick(&times, &frames, align, tol),
                    brute(&times, &frames, align, tol),
                    "times {times:?} frames {frames:?} tol {tol}"
                );
            }
        }
    }

    #[test]
    fn equal_times_take_the_last_sample() {
        assert_eq!(
            pick(&[0, 5, 5, 9], &[5, 6], Align::AsOf, 10),
            vec![Some(Pick::At(2)), Some(Pick::At(2))]
        );
    }

    #[test]
    fn grid_is_exact_and_does_not_drift() {
        assert_eq!(frame_grid(100, 100 + 300_000_000, 10.0).len(), 4);
        let g = frame_grid(0, 10_000_000_000, 30.0);
        assert_eq!(g.len(), 301);
        assert_eq!(*g.last().unwrap(), 10_000_000_000);
        assert_eq!(g[1], 33_333_333);
        assert!(frame_grid(5, 4, 10.0).is_empty());
    }

    #[test]
    fn staleness_and_gaps() {
        let times = [0, 100, 200, 600, 700];
        let frames = frame_grid(0, 700, 1e7); // every 100 ns
        let p = pick(&times, &frames, Align::AsOf, 150);
        let dropped: Vec<usize> = p
            .iter()
            .enumerate()
            .filter(|(_, x)| x.is_none())
            .map(|(i, _)| i)
            .collect();
        assert_eq!(dropped, vec![4, 5]);
        assert_eq!(gaps(&times, 0, 700, 150), (1, 400));
        assert_eq!(gaps(&times, 0, 900, 150), (2, 400));
        let lin = pick(&times, &[650], Align::Linear, 60);
        assert_eq!(lin, vec![Some(Pick::Between(3, 0.5))]);
        assert_eq!(Pick::Between(0, 0.25).value(&[1.0, 3.0]), 1.5);
    }
}
