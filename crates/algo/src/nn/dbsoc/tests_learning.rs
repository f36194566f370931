//! Whole-network tests: a task only memory solves, determinism, inference paths, save/load.

use super::stream::{predict, Predictor};
use super::train::{train, Episodes, TrainConfig};
use super::{Dbsoc, DbsocConfig, Variant};
use crate::nn::store::{load_safetensors, to_safetensors};
use crate::nn::{cpu, cpu_autodiff, seeded};
use burn::module::Module;

const LAG: usize = 3;
const SIDE: usize = 8;

/// A toy task only memory can solve: step t shows a level x_t ∈ {0, 1, 2} (the whole image, or
/// the first of 4 vector features); the targets are v_t = x_{t−3} / 2 (0 before step 3) and
/// ω_t = x_t / 2 − 0.5. A memoryless model can get ω but not v: its MSE stays near
/// Var(x/2) / 2 ≈ 0.08.
struct Toy {
    image: Vec<f32>,
    vector: Vec<f32>,
    targets: Vec<f32>,
    lengths: Vec<usize>,
}

fn toy(episodes: usize, len: usize, seed: u64) -> Toy {
    let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    let mut level = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 33) % 3) as f32
    };
    let mut toy = Toy {
        image: Vec::new(),
        vector: Vec::new(),
        targets: Vec::new(),
        lengths: vec![len; episodes],
    };
    for _ in 0..episodes {
        let x: Vec<f32> = (0..len).map(|_| level()).collect();
        for t in 0..len {
            toy.image.extend(std::iter::repeat_n(x[t], SIDE * SIDE));
            toy.vector.extend([x[t], 0.0, 0.0, 0.0]);
            let v = if t >= LAG { x[t - LAG] / 2.0 } else { 0.0 };
            toy.targets.extend([v, x[t] / 2.0 - 0.5]);
        }
    }
    toy
}

impl Toy {
    fn episodes(&self, variant: Variant) -> Episodes<'_> {
        let (inputs, input_len) = match variant {
            Variant::Lstm => (&self.vector, 4),
            _ => (&self.image, SIDE * SIDE),
        };
        Episodes {
            inputs,
            input_len,
            targets: &self.targets,
            lengths: &self.lengths,
        }
    }
}

fn small(variant: Variant) -> DbsocConfig {
    DbsocConfig {
        variant,
        image: [SIDE, SIDE],
        vector: 4,
        conv_layers: 3,
        filters: 4,
        hidden: vec![16, 8],
    }
}

fn quick(epochs: usize, seed: u64) -> TrainConfig {
    TrainConfig {
        epochs,
        batch_size: 4,
        // Shorter than the lag's reach across a boundary: v at a chunk's first steps needs the
        // state carried from the chunk before.
        chunk: 5,
        learning_rate: 0.01,
        weight_decay: 0.0,
        seed,
    }
}

fn fit(variant: Variant, data: &Toy, epochs: usize, seed: u64) -> Dbsoc {
    let device = cpu_autodiff();
    let model = seeded(&device, seed, || small(variant).init(&device).unwrap());
    train(
        model,
        &data.episodes(variant),
        &quick(epochs, seed),
        &device,
        &mut |_, _, _| {},
    )
    .unwrap()
    .model
}

fn mse(pred: &[f32], targets: &[f32]) -> f64 {
    pred.iter()
        .zip(targets)
        .map(|(p, y)| f64::from(p - y).powi(2))
        .sum::<f64>()
        / pred.len() as f64
}

#[test]
fn memory_learns_a_delayed_value_that_the_memoryless_network_cannot() {
    let train_data = toy(8, 40, 1);
    let test_data = toy(4, 40, 2);
    let mut errors = Vec::new();
    for variant in [Variant::Dbsoc, Variant::Lstm, Variant::Conv] {
        let model = fit(variant, &train_data, 120, 3);
        let pred = predict(&model, &test_data.episodes(variant)).unwrap();
        errors.push((variant, mse(&pred, &test_data.targets)));
    }
    for &(variant, e) in &errors {
        match variant {
            Variant::Conv => assert!(e > 0.05, "CONV-only cannot know x(t−3): test MSE {e}, {errors:?}"),
            _ => assert!(e < 0.01, "{variant:?} test MSE {e}, {errors:?}"),
        }
    }
}

fn same_seed_same_weights(variant: Variant) -> (bool, bool) {
    let data = toy(4, 20, 5);
    let bytes = |seed| to_safetensors(&fit(variant, &data, 2, seed).valid(), &[]).unwrap();
    let a = bytes(9);
    (a == bytes(9), a != bytes(10))
}

/// Two trainings with one seed in one process end with the same bytes. (They once seemed not
/// to: the weights always agreed, but the SafeTensors header listed its metadata in hash-map
/// order; see `store::with_sorted_metadata`.)
#[test]
// Run alone (.ci/run does: `cargo test --lib -- --ignored --test-threads=1`): burn draws a
// parameter's initial value lazily, when it is first read, and a test elsewhere in this binary
// that runs a fresh model outside `seeded()` draws from the shared stream without the lock, which
// shifts a training running beside it. Production code reads parameters only inside seeded
// trainings or after loading weights; the test harness's other threads do not.
#[ignore = "needs no other test beside it: run with --ignored --test-threads=1 (.ci/run does)"]
fn the_same_seed_gives_the_same_weights_and_another_seed_others() {
    for variant in [Variant::Lstm, Variant::Conv, Variant::Dbsoc] {
        assert_eq!(same_seed_same_weights(variant), (true, true), "{variant:?}");
    }
}

#[test]
fn streaming_one_frame_at_a_time_predicts_what_whole_episodes_predict() {
    let data = toy(3, 130, 6);
    for variant in [Variant::Dbsoc, Variant::Lstm, Variant::Conv] {
        let model = fit(variant, &data, 1, 4);
        let episodes = data.episodes(variant);
        let whole = predict(&model, &episodes).unwrap();
        let mut robot = Predictor::new(&model);
        let d = episodes.input_len;
        let mut streamed = Vec::new();
        let mut row = 0;
        for &len in &data.lengths {
            robot.reset();
            for _ in 0..len {
                streamed.extend(robot.step(&episodes.inputs[row * d..(row + 1) * d]).unwrap());
                row += 1;
            }
        }
        assert_eq!(whole.len(), streamed.len());
        for (k, (a, b)) in whole.iter().zip(&streamed).enumerate() {
            assert!((a - b).abs() < 1e-4, "{variant:?} value {k}: {a} vs {b}");
        }
        assert!(robot.step(&[0.0; 3]).unwrap_err().to_string().contains("values"));
    }
}

#[test]
fn saved_weights_load_back_to_identical_predictions() {
    let data = toy(2, 30, 7);
    for variant in [Variant::Dbsoc, Variant::Lstm, Variant::Conv] {
        let model = fit(variant, &data, 1, 8).valid();
        let bytes = to_safetensors(&model, &[("lfdpipe.variant".into(), variant.name().into())]).unwrap();
        let device = cpu();
        let mut loaded = seeded(&device, 1, || small(variant).init(&device).unwrap());
        load_safetensors(&mut loaded, bytes.clone()).unwrap();
        let episodes = data.episodes(variant);
        assert_eq!(
            predict(&model, &episodes).unwrap(),
            predict(&loaded, &episodes).unwrap()
        );
        let other_shape = DbsocConfig {
            hidden: vec![16, 9],
            filters: 5,
            ..small(variant)
        };
        let mut other = seeded(&device, 1, || other_shape.init(&device).unwrap());
        assert!(
            load_safetensors(&mut other, bytes).is_err(),
            "{variant:?}: other shapes are refused"
        );
    }
}

#[test]
fn training_refuses_bad_data_and_settings() {
    let data = toy(2, 10, 1);
    let device = cpu_autodiff();
    let model = seeded(&device, 1, || small(Variant::Dbsoc).init(&device).unwrap());
    let mut episodes = data.episodes(Variant::Dbsoc);
    let bad = TrainConfig {
        chunk: 0,
        ..quick(1, 1)
    };
    let err = train(model.clone(), &episodes, &bad, &device, &mut |_, _, _| {}).unwrap_err();
    assert!(err.to_string().contains("chunk"), "{err}");
    episodes.input_len = 4;
    let err = train(model.clone(), &episodes, &quick(1, 1), &device, &mut |_, _, _| {}).unwrap_err();
    assert!(err.to_string().contains("input values"), "{err}");
    let err = train(
        model,
        &data.episodes(Variant::Dbsoc),
        &quick(1, 1),
        &cpu(),
        &mut |_, _, _| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("autodiff"), "{err}");
}

#[test]
fn progress_is_reported_once_per_epoch_with_the_epoch_loss() {
    let data = toy(2, 10, 1);
    let device = cpu_autodiff();
    let model = seeded(&device, 1, || small(Variant::Conv).init(&device).unwrap());
    let mut seen = Vec::new();
    let trained = train(
        model,
        &data.episodes(Variant::Conv),
        &quick(3, 1),
        &device,
        &mut |e, l, _| seen.push((e, l)),
    )
    .unwrap();
    let expected: Vec<(usize, f64)> = trained.epoch_loss.iter().copied().enumerate().collect();
    assert_eq!(seen, expected);
}

/// Trainings in parallel threads (pipeline stages under `--jobs`) end as each would alone:
/// each draws its numbers while it holds the seeded stream (see `crate::nn::seeded`).
#[test]
// Run alone (.ci/run does: `cargo test --lib -- --ignored --test-threads=1`): burn draws a
// parameter's initial value lazily, when it is first read, and a test elsewhere in this binary
// that runs a fresh model outside `seeded()` draws from the shared stream without the lock, which
// shifts a training running beside it. Production code reads parameters only inside seeded
// trainings or after loading weights; the test harness's other threads do not.
#[ignore = "needs no other test beside it: run with --ignored --test-threads=1 (.ci/run does)"]
fn trainings_in_parallel_threads_give_the_weights_they_give_alone() {
    let data = toy(4, 20, 5);
    let bytes = |variant, seed| to_safetensors(&fit(variant, &data, 2, seed).valid(), &[]).unwrap();
    let runs = [(Variant::Lstm, 3), (Variant::Dbsoc, 4), (Variant::Lstm, 5)];
    let alone: Vec<Vec<u8>> = runs.iter().map(|&(v, s)| bytes(v, s)).collect();
    let together: Vec<Vec<u8>> = std::thread::scope(|scope| {
        let handles: Vec<_> = runs.iter().map(|&(v, s)| scope.spawn(move || bytes(v, s))).collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (k, (a, b)) in alone.iter().zip(&together).enumerate() {
        assert!(a == b, "run {k} {:?} differs when run beside the others", runs[k]);
    }
}

/// `weight_decay` > 0 (AdamW) pulls the weights towards zero: after the same training, the
/// dense head's weights are smaller than without it.
#[test]
fn weight_decay_shrinks_the_weights() {
    let data = toy(2, 10, 1);
    let head_norm = |weight_decay: f64| {
        let device = cpu_autodiff();
        let model = seeded(&device, 1, || small(Variant::Conv).init(&device).unwrap());
        let config = TrainConfig {
            weight_decay,
            ..quick(20, 1)
        };
        let trained = train(
            model,
            &data.episodes(Variant::Conv),
            &config,
            &device,
            &mut |_, _, _| {},
        )
        .unwrap();
        let w = trained.model.head.weight.val();
        f64::from(crate::nn::policy::to_vec((w.clone() * w).sum())[0])
    };
    let (plain, decayed) = (head_norm(0.0), head_norm(5.0));
    assert!(
        decayed < 0.8 * plain,
        "‖w‖² {decayed} with decay against {plain} without"
    );
}
