//! The soft maximum of many states at once: V(s) = log Σ_a exp Q(s,a), π(a|s) = exp(Q(s,a) − V(s)).
//!
//! One `exp` per state-action pair per step is a third of a soft value iteration on the
//! thesis-sized MDP (113 M calls an IRLF iteration). glibc's `exp` takes ~5 ns a call on this
//! VM and cannot be vectorised by the compiler, and one state's nine actions are too few for
//! vectors anyway. Here the maxima are subtracted state by state, then one flat loop takes the
//! `exp` of the whole batch with a branch-free polynomial the compiler vectorises (4 lanes with
//! AVX2, 8 with AVX-512, chosen at run time), then the sums, logs and divisions are per state.
//! With one reward per state (state features, the IRLF case) and V_{t+1} spread narrowly
//! enough, [`soft_max_shared_shift`] skips the per-state maxima and Q values altogether.
//!
//! The polynomial is evaluated with fused multiply-adds, which are rounded once by definition,
//! so every code path returns the same bits on every machine.

/// exp(x) for x ≤ 709 (−∞ gives 0), within 2.3e-16 relative of the correctly rounded value for
/// x ≥ −708; results below e^−708 ≈ 3e−308 (subnormal) are flushed to 0.
///
/// x = k·ln 2 + r with |r| ≤ ln 2 / 2, exp(x) = 2^k · exp(r), exp(r) by its Taylor series to
/// degree 13 (truncation error < 1.2e-17 on that interval), in Horner's form with fused
/// multiply-adds: half the polynomial's operations (the `exp`s are operation-bound), and
/// the same bits on every machine, since a fused multiply-add is rounded once by definition
/// (in hardware on every x86-64 CPU with AVX2, in software on older ones).
#[inline(always)]
fn exp_lane(x: f64) -> f64 {
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    // ln 2 split (Cody and Waite's reduction): LN2_HI has its low 21 mantissa bits zero, so
    // k·LN2_HI is exact for every k here; LN2_HI + LN2_LO is ln 2 to ~2⁻⁸⁵.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // Adding 1.5·2⁵² rounds to an integer held in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    const LOWEST: f64 = -708.0;
    let xc = x.clamp(LOWEST, 709.0);
    let kr = xc * LOG2_E + ROUND;
    let k = kr - ROUND;
    let k_bits = kr.to_bits().wrapping_sub(ROUND.to_bits()) as i64;
    let r = (xc - k * LN2_HI) - k * LN2_LO;
    let mut p: f64 = 1.0 / 6_227_020_800.0;
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p.mul_add(r, c);
    }
    // 2^k built from its exponent bits; k ∈ [−1022, 1023] after the clamp.
    let scale = f64::from_bits(((k_bits + 1023) as u64) << 52);
    if x < LOWEST {
        0.0
    } else {
        p * scale
    }
}

/// The loop every variant compiles (inlined, so that each gets its own vector width).
#[inline(always)]
fn exp_portable(xs: &mut [f64], shift: f64, scale: f64) {
    for x in xs {
        *x = exp_lane((*x - shift) * scale);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn exp_avx2(xs: &mut [f64], shift: f64, scale: f64) {
    exp_portable(xs, shift, scale)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
fn exp_avx512(xs: &mut [f64], shift: f64, scale: f64) {
    exp_portable(xs, shift, scale)
}

/// xs[i] = exp((xs[i] − shift)·scale) (see [`exp_lane`] for the domain and accuracy), with the
/// widest vectors this CPU has. With shift 0 and scale 1 the argument is xs[i] exactly.
fn exp_shifted_in_place(xs: &mut [f64], shift: f64, scale: f64) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has the features the function is compiled for (checked above).
            unsafe { exp_avx512(xs, shift, scale) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: as above, for AVX2.
            unsafe { exp_avx2(xs, shift, scale) };
            return;
        }
    }
    exp_portable(xs, shift, scale)
}

/// xs[i] = exp(xs[i]), with the widest vectors this CPU has.
pub(crate) fn exp_in_place(xs: &mut [f64]) {
    exp_shifted_in_place(xs, 0.0, 1.0)
}

/// For each state i (entries `q[i·na..(i+1)·na]`, its Q values; −∞ forbids an action):
/// `v[i]` = log Σ_a exp q, `pi[i·na + a]` = exp(q_a − v[i]). `q` is overwritten (with
/// exp(q − max)). A state whose actions are all −∞ gets V = −∞ and the uniform policy.
pub(crate) fn soft_max_states(q: &mut [f64], na: usize, pi: &mut [f32], v: &mut [f64]) {
    debug_assert!(q.len() == v.len() * na && pi.len() == q.len());
    for (qs, m) in q.chunks_exact_mut(na).zip(v.iter_mut()) {
        *m = qs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if *m != f64::NEG_INFINITY {
            for x in qs.iter_mut() {
                *x -= *m; // ≤ 0; −∞ stays −∞ and its exp is 0: a forbidden action.
            }
        }
    }
    exp_in_place(q);
    for ((e, p), v) in q.chunks_exact(na).zip(pi.chunks_exact_mut(na)).zip(v.iter_mut()) {
        *v = normalise(e, p, *v);
    }
}

/// π = e / Σ e and V = offset + ln Σ e for one state, its e = exp(Q − offset) already taken.
/// Where the offset is −∞ or every e is 0, every action is infinitely bad: V = −∞ and the
/// uniform policy (which keeps the forward pass a distribution).
#[inline]
fn normalise(e: &[f64], p: &mut [f32], offset: f64) -> f64 {
    let sum: f64 = e.iter().sum();
    if sum == 0.0 || offset == f64::NEG_INFINITY {
        p.fill(1.0 / p.len() as f32);
        return f64::NEG_INFINITY;
    }
    let inv = 1.0 / sum;
    for (p, &e) in p.iter_mut().zip(e) {
        *p = (e * inv) as f32;
    }
    offset + sum.ln()
}

/// How far apart (after the discount) the finite values of V_{t+1} may be for
/// [`soft_max_shared_shift`]: its exponents then stay in [−700, 0], where `exp` is normal
/// (above e^−708) and exact to the last bit or so.
pub(crate) const MAX_SHARED_SPREAD: f64 = 700.0;

/// The soft maximum of states with one reward per state, Q(s,a) = r(s) + γ·ev(s,a), where each
/// `ev` (the expected next value) is −∞ or lies in [hi − spread, hi] with γ·spread ≤
/// [`MAX_SHARED_SPREAD`] (the caller checks this on V_{t+1}, of which each ev is an average).
///
/// Shifting every exponent by the same r(s) + γ·hi instead of each state's maximum gives the
/// same softmax (the shift cancels) and the same V up to rounding, but needs neither a maximum
/// per state nor the Q values: exp(γ·(ev − hi)) is one flat, vectorised loop over the batch.
/// That takes a third off the soft maximum's time on the thesis-sized MDP (29 → 19 ms a step on
/// one core), where the per-state passes (nine values each, too few for vectors) had cost more
/// than the `exp`s.
///
/// `ev` is overwritten with the exponentials; `v[i]` = r(s) + γ·hi + ln Σ_a exp(γ·(ev − hi)),
/// `pi` as in [`soft_max_states`]. A state whose reward is −∞, or whose actions all have
/// ev = −∞, gets V = −∞ and the uniform policy.
pub(crate) fn soft_max_shared_shift(
    ev: &mut [f64],
    na: usize,
    (discount, hi): (f64, f64),
    reward: &[f64],
    pi: &mut [f32],
    v: &mut [f64],
) {
    debug_assert!(ev.len() == v.len() * na && pi.len() == ev.len() && reward.len() >= v.len());
    // −∞ gives −∞·γ = −∞ (γ > 0 wherever there is a future), whose exp is 0.
    exp_shifted_in_place(ev, hi, discount);
    let base = discount * hi;
    let states = ev
        .chunks_exact(na)
        .zip(pi.chunks_exact_mut(na))
        .zip(v.iter_mut())
        .zip(reward);
    for (((e, p), v), &r) in states {
        *v = normalise(e, p, r + base);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::random_vec;

    fn relative(a: f64, b: f64) -> f64 {
        if b == 0.0 {
            a.abs()
        } else {
            ((a - b) / b).abs()
        }
    }

    #[test]
    fn exp_matches_libm_on_its_domain() {
        let mut xs: Vec<f64> = (0..200_001).map(|i| -708.0 + 717.0 * i as f64 / 200_000.0).collect();
        xs.extend([0.0, -0.0, 1e-300, -1e-300, 0.5 * std::f64::consts::LN_2, -708.0, 709.0]);
        let mut got = xs.clone();
        exp_in_place(&mut got);
        let mut portable = xs.clone();
        exp_portable(&mut portable, 0.0, 1.0);
        for (i, &x) in xs.iter().enumerate() {
            let want = x.exp();
            assert!(relative(got[i], want) < 2.5e-16, "exp({x}) = {} vs libm {want}", got[i]);
            // The vector paths and the portable one agree to the bit.
            assert_eq!(got[i].to_bits(), portable[i].to_bits(), "exp({x})");
        }
        let mut edge = vec![f64::NEG_INFINITY, -709.0, -1e6, 0.0];
        exp_in_place(&mut edge);
        assert_eq!(edge, vec![0.0, 0.0, 0.0, 1.0]);
    }

    /// One shift for every state gives the softmax of Q = r + γ·ev to rounding: V within 1e-14
    /// of the per-state maximum's, π within a unit in f32's last place; −∞ rewards and
    /// expected values as there.
    #[test]
    fn a_shared_shift_gives_the_same_soft_maximum() {
        let (n, na, discount) = (400, 5, 0.9);
        // Expected values in [hi − 700/γ, hi], as averages of a V_{t+1} of that spread would be.
        let hi = 35.0;
        let spread = |u: f64| hi - 700.0 / discount * ((u + 1.0) / 2.0).powi(6);
        let mut ev: Vec<f64> = random_vec(41, n * na, 1.0).into_iter().map(spread).collect();
        let mut reward = random_vec(42, n, 15.0);
        reward[7] = f64::NEG_INFINITY;
        ev[3 * na + 1] = f64::NEG_INFINITY; // one forbidden action
        ev[11 * na..12 * na].fill(f64::NEG_INFINITY); // every action of state 11
        let mut q: Vec<f64> = ev
            .iter()
            .enumerate()
            .map(|(i, &e)| {
                let r = reward[i / na];
                if r == f64::NEG_INFINITY {
                    r
                } else {
                    r + discount * e
                }
            })
            .collect();
        let (mut pi_ref, mut v_ref) = (vec![0f32; n * na], vec![0f64; n]);
        soft_max_states(&mut q, na, &mut pi_ref, &mut v_ref);
        let (mut pi, mut v) = (vec![0f32; n * na], vec![0f64; n]);
        soft_max_shared_shift(&mut ev, na, (discount, hi), &reward, &mut pi, &mut v);
        for s in 0..n {
            let (x, y) = (v[s], v_ref[s]);
            assert!(
                x == y || (x - y).abs() <= 1e-14 * y.abs().max(1.0),
                "V({s}): {x} vs {y}"
            );
            for a in 0..na {
                let (x, y) = (pi[s * na + a], pi_ref[s * na + a]);
                assert!((x - y).abs() <= 1.2e-7 * y.abs(), "π({a}|{s}): {x} vs {y}");
            }
        }
        assert_eq!((v[7], v[11]), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        assert_eq!(&pi[7 * na..8 * na], &[0.2; 5]);
        assert_eq!(pi[3 * na + 1], 0.0);
    }

    #[test]
    fn soft_max_matches_the_definition() {
        let na = 3;
        let q0 = vec![
            0.0,
            1.0,
            -2.0, // an ordinary state
            f64::NEG_INFINITY,
            5.0,
            5.0, // one forbidden action
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY, // all forbidden
            800.0,
            -800.0,
            799.0, // large magnitudes: no overflow
        ];
        let mut q = q0.clone();
        let (mut pi, mut v) = (vec![0f32; q.len()], vec![0f64; 4]);
        soft_max_states(&mut q, na, &mut pi, &mut v);
        for s in 0..4 {
            let qs = &q0[s * na..(s + 1) * na];
            let m = qs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if m == f64::NEG_INFINITY {
                assert_eq!(v[s], f64::NEG_INFINITY);
                assert!(pi[s * na..(s + 1) * na].iter().all(|&p| p == 1.0 / 3.0));
                continue;
            }
            let want = m + qs.iter().map(|x| (x - m).exp()).sum::<f64>().ln();
            assert!(relative(v[s], want) < 1e-15, "V({s}) = {} vs {want}", v[s]);
            for a in 0..na {
                let p = (qs[a] - want).exp();
                assert!((pi[s * na + a] as f64 - p).abs() <= 1e-7 * p.max(1e-30), "π({a}|{s})");
            }
        }
        assert_eq!(pi[3], 0.0);
    }
}
