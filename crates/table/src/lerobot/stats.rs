//! Feature statistics as lerobot 0.4.4 computes them (`compute_stats.py`), so that a policy
//! normalised with our stats.json sees the numbers lerobot's own writer would have stored.
//!
//! Per episode, each element of a feature gets min, max, mean, std, count and the quantiles
//! q01, q10, q50, q90, q99, in the feature's own precision (float32 for float32 features, as
//! numpy computes them: a float32 mean of float32 data): numpy's summation order is followed
//! (pairwise along a single column, row after row across several; integers summed as float64
//! in buffers of 8192), std is √max(0, E[x²] − E[x]²), and the quantiles come from a 5000-bin
//! histogram between min − 1e-10 and max + 1e-10, interpolated within the bin. The dataset's
//! stats combine the episodes' one after another (counts weight means, variances and
//! quantiles), in float64 as numpy promotes them.

use std::ops::{Add, Div, Mul, Sub};

/// The quantiles lerobot stores, with their keys.
pub const QUANTILES: [(f64, &str); 5] = [
    (0.01, "q01"),
    (0.10, "q10"),
    (0.50, "q50"),
    (0.90, "q90"),
    (0.99, "q99"),
];
const HISTOGRAM_BINS: usize = 5000;
/// numpy's inner-loop buffer when a reduction casts (integers summed as float64).
const NUMPY_BUFFER: usize = 8192;
/// numpy's pairwise summation block.
const PAIRWISE_BLOCK: usize = 128;

/// One element's statistics. min and max keep the data's type (integers stay integers).
#[derive(Debug, Clone, PartialEq)]
pub struct ElementStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub std: f64,
    pub quantiles: [f64; 5],
}

/// A feature's statistics over some frames: one entry per element, and the frame count.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    pub elements: Vec<ElementStats>,
    pub count: u64,
    /// Whether the values were computed in float32 (so squaring a std rounds to float32 when
    /// the stats are combined, as numpy does).
    pub float32: bool,
    /// Whether the feature holds integers (min and max are written as integers).
    pub integer: bool,
}

/// A feature's values, frame-major (`len × width`), in the type the dataset stores.
pub enum Values<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
    I64(&'a [i64]),
}

/// The arithmetic of one numpy dtype.
trait Lane: Copy + PartialOrd + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> {
    const ZERO: Self;
    fn from_f64(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
}

impl Lane for f32 {
    const ZERO: f32 = 0.0;
    fn from_f64(x: f64) -> f32 {
        x as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }
}

impl Lane for f64 {
    const ZERO: f64 = 0.0;
    fn from_f64(x: f64) -> f64 {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
}

/// numpy's pairwise sum of a contiguous run (`pairwise_sum` in its loops): sequential below 8
/// values, eight interleaved accumulators up to 128, halves (on a multiple of 8) above.
fn pairwise_sum<T: Lane>(a: &[T]) -> T {
    let n = a.len();
    if n < 8 {
        return a.iter().fold(T::ZERO, |s, &x| s + x);
    }
    if n <= PAIRWISE_BLOCK {
        let mut r = [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]];
        let whole = n - n % 8;
        let mut i = 8;
        while i < whole {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj = *rj + a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &x in &a[whole..] {
            res = res + x;
        }
        return res;
    }
    let mut half = n / 2;
    half -= half % 8;
    pairwise_sum(&a[..half]) + pairwise_sum(&a[half..])
}

/// The sum over frames of column `j` as numpy's `add.reduce(axis=0)` orders it: pairwise when
/// the feature has one element (the reduced axis is then the contiguous one), row by row when
/// it has several; `buffered` (a casting reduction) sums pairwise per 8192-value buffer.
fn column_sum<T: Lane>(column: &[T], width: usize, buffered: bool) -> T {
    if width > 1 {
        return column.iter().fold(T::ZERO, |s, &x| s + x);
    }
    if buffered {
        return column
            .chunks(NUMPY_BUFFER)
            .fold(T::ZERO, |s, chunk| s + pairwise_sum(chunk));
    }
    T::ZERO + pairwise_sum(column)
}

/// numpy's `linspace(start, stop, 5001)` in the lane's precision.
fn histogram_edges<T: Lane>(start: T, stop: T) -> Vec<T> {
    let step = (stop - start) / T::from_f64(HISTOGRAM_BINS as f64);
    let mut edges: Vec<T> = (0..=HISTOGRAM_BINS)
        .map(|k| T::from_f64(k as f64) * step + start)
        .collect();
    edges[HISTOGRAM_BINS] = stop;
    edges
}

/// `np.histogram(values, bins=edges)` with explicit edges, as its cumulative counts: bin i
/// counts edges[i] ≤ v < edges[i + 1], the last bin also v = its right edge; values outside
/// are not counted. One pass over the sorted values and the edges.
fn cumulative_histogram<T: Lane>(values: &[T], edges: &[T]) -> Vec<f64> {
    let mut sorted: Vec<T> = values.to_vec();
    // The export refuses non-finite values; an ordering that never fails all the same.
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    // below[i]: how many values are < edges[i] (searchsorted left), the last edge ≤ (right).
    let last = edges.len() - 1;
    let mut below = Vec::with_capacity(edges.len());
    let mut k = 0;
    for (i, &e) in edges.iter().enumerate() {
        if i == last {
            while k < sorted.len() && sorted[k] <= e {
                k += 1;
            }
        } else {
            while k < sorted.len() && sorted[k] < e {
                k += 1;
            }
        }
        below.push(k);
    }
    below[1..].iter().map(|&b| (b - below[0]) as f64).collect()
}

/// A quantile from the histogram's cumulative counts: the bin where they reach `target`,
/// interpolated linearly within it.
fn quantile<T: Lane>(cumsum: &[f64], edges: &[T], target: f64) -> f64 {
    let idx = cumsum.partition_point(|c| *c < target);
    if idx == 0 {
        return edges[0].to_f64();
    }
    if idx >= cumsum.len() {
        return edges[edges.len() - 1].to_f64();
    }
    let before = cumsum[idx - 1];
    let in_bin = cumsum[idx] - before;
    if in_bin == 0.0 {
        return edges[idx].to_f64();
    }
    let fraction = (target - before) / in_bin;
    edges[idx].to_f64() + fraction * (edges[idx + 1] - edges[idx]).to_f64()
}

/// One element's stats over `column` (its values, one per frame) in lane T. `min`/`max` are
/// the column's extremes as f64 (exact for float32 and for integers below 2⁵³).
fn element_stats<T: Lane>(column: &[T], squares: &[T], width: usize, buffered: bool, offset: T) -> ElementStats {
    let n = column.len();
    let count = T::from_f64(n as f64);
    let mut lo = column[0];
    let mut hi = column[0];
    for &v in column {
        if v < lo {
            lo = v;
        }
        if v > hi {
            hi = v;
        }
    }
    let mean = column_sum(column, width, buffered) / count;
    if n < 2 {
        // lerobot's basic stats for a single frame: std 0 (np.std), quantiles the mean.
        let m = mean.to_f64();
        return ElementStats {
            min: lo.to_f64(),
            max: hi.to_f64(),
            mean: m,
            std: 0.0,
            quantiles: [m; 5],
        };
    }
    let mean_sq = column_sum(squares, width, buffered) / count;
    let var = mean_sq - mean * mean;
    let std = if var > T::ZERO { var.sqrt() } else { T::ZERO };
    let edges = histogram_edges(lo - offset, hi + offset);
    let cumsum = cumulative_histogram(column, &edges);
    let mut quantiles = [0.0; 5];
    for (q, (p, _)) in quantiles.iter_mut().zip(QUANTILES) {
        *q = quantile(&cumsum, &edges, p * n as f64);
    }
    ElementStats {
        min: lo.to_f64(),
        max: hi.to_f64(),
        mean: mean.to_f64(),
        std: std.to_f64(),
        quantiles,
    }
}

/// Column j of frame-major values.
fn column<T: Copy>(values: &[T], width: usize, j: usize) -> Vec<T> {
    values.iter().skip(j).step_by(width).copied().collect()
}

/// One episode's stats of a feature of `width` elements (`values` frame-major, at least one
/// frame).
pub fn episode_stats(values: Values, width: usize) -> FeatureStats {
    let frames = match &values {
        Values::F32(v) => v.len(),
        Values::F64(v) => v.len(),
        Values::I64(v) => v.len(),
    } / width.max(1);
    let elements = (0..width)
        .map(|j| match &values {
            Values::F32(v) => {
                let c = column(v, width, j);
                let sq: Vec<f32> = c.iter().map(|x| x * x).collect();
                // `min - 1e-10` of a float32 subtracts 1e-10 rounded to float32 (NEP 50).
                element_stats(&c, &sq, width, false, 1e-10_f64 as f32)
            }
            Values::F64(v) => {
                let c = column(v, width, j);
                let sq: Vec<f64> = c.iter().map(|x| x * x).collect();
                element_stats(&c, &sq, width, false, 1e-10)
            }
            Values::I64(v) => {
                let ints = column(v, width, j);
                let c: Vec<f64> = ints.iter().map(|&x| x as f64).collect();
                let sq: Vec<f64> = ints.iter().map(|&x| x.wrapping_mul(x) as f64).collect();
                element_stats(&c, &sq, width, true, 1e-10)
            }
        })
        .collect();
    FeatureStats {
        elements,
        count: frames as u64,
        float32: matches!(values, Values::F32(_)),
        integer: matches!(values, Values::I64(_)),
    }
}

/// `aggregate_feature_stats([a, b])`: the stats of a's and b's frames together, in float64.
pub fn combine(a: &FeatureStats, b: &FeatureStats) -> FeatureStats {
    let (ca, cb) = (a.count as f64, b.count as f64);
    let total = ca + cb;
    // A float32 std is squared in float32 before numpy stacks it with float64 values.
    let variance = |s: &FeatureStats, e: &ElementStats| {
        if s.float32 {
            let std = e.std as f32;
            (std * std) as f64
        } else {
            e.std * e.std
        }
    };
    let elements = a
        .elements
        .iter()
        .zip(&b.elements)
        .map(|(x, y)| {
            let mean = (x.mean * ca + y.mean * cb) / total;
            let (dx, dy) = (x.mean - mean, y.mean - mean);
            let var = ((variance(a, x) + dx * dx) * ca + (variance(b, y) + dy * dy) * cb) / total;
            let mut quantiles = [0.0; 5];
            for (k, q) in quantiles.iter_mut().enumerate() {
                *q = (x.quantiles[k] * ca + y.quantiles[k] * cb) / total;
            }
            ElementStats {
                min: x.min.min(y.min),
                max: x.max.max(y.max),
                mean,
                std: var.sqrt(),
                quantiles,
            }
        })
        .collect();
    FeatureStats {
        elements,
        count: a.count + b.count,
        float32: false,
        integer: a.integer && b.integer,
    }
}

/// The dataset's stats from its episodes', combined in episode order as lerobot's writer does.
pub fn dataset_stats(episodes: &[FeatureStats]) -> Option<FeatureStats> {
    let mut it = episodes.iter();
    let first = it.next()?.clone();
    Some(it.fold(first, |acc, e| combine(&acc, e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_sum_agrees_with_the_plain_sum_where_rounding_cannot_differ() {
        // Small integers are exact in float32 whatever the order.
        for n in [1usize, 7, 8, 9, 127, 128, 129, 1000, 5000] {
            let a: Vec<f32> = (0..n).map(|i| (i % 17) as f32).collect();
            let want: usize = (0..n).map(|i| i % 17).sum();
            assert_eq!(pairwise_sum(&a), want as f32, "n = {n}");
        }
    }

    #[test]
    fn quantiles_of_a_uniform_ramp_land_where_they_should() {
        let v: Vec<f64> = (0..1001).map(|i| i as f64).collect();
        let s = episode_stats(Values::F64(&v), 1);
        let e = &s.elements[0];
        assert_eq!((e.min, e.max, e.mean), (0.0, 1000.0, 500.0));
        // A histogram quantile is within one bin (0.2) of the exact one.
        for (q, (p, _)) in e.quantiles.iter().zip(QUANTILES) {
            assert!((q - p * 1000.0).abs() <= 0.2 + 1e-9, "{p}: {q}");
        }
        let var: f64 = v.iter().map(|x| (x - 500.0).powi(2)).sum::<f64>() / 1001.0;
        assert!((e.std - var.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn combining_episodes_gives_the_stats_of_their_frames_together() {
        let a: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..80).map(|i| 2.0 + (i as f64 * 0.11).cos()).collect();
        let both: Vec<f64> = a.iter().chain(&b).copied().collect();
        let c = combine(&episode_stats(Values::F64(&a), 1), &episode_stats(Values::F64(&b), 1));
        let all = episode_stats(Values::F64(&both), 1);
        let (x, y) = (&c.elements[0], &all.elements[0]);
        assert_eq!(c.count, 130);
        assert_eq!((x.min, x.max), (y.min, y.max));
        assert!((x.mean - y.mean).abs() < 1e-12 && (x.std - y.std).abs() < 1e-12);
    }

    #[test]
    fn a_single_frame_has_zero_spread_and_its_value_as_every_quantile() {
        let s = episode_stats(Values::I64(&[4, 9]), 2);
        assert_eq!(s.count, 1);
        assert!(s.integer);
        assert_eq!(s.elements[1].quantiles, [9.0; 5]);
        assert_eq!(s.elements[1].std, 0.0);
    }
}
