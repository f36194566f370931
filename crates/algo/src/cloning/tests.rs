//! Whole-fit tests: each regressor learns what it should, memory where only memory helps, early
//! stopping keeps the best-validation weights, and a saved model predicts the same bits.

use super::*;
use crate::gbr::GbrParams;
use crate::nn::Nonlinearity;

/// A seeded stream of uniform numbers in [−1, 1).
fn uniform(seed: u64) -> impl FnMut() -> f32 {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f32 / (1u64 << 23) as f32) - 1.0
    }
}

fn config(kind: ModelKind) -> FitConfig {
    FitConfig {
        kind,
        gbr: GbrParams {
            iterations: 60,
            max_depth: 4,
            min_leaf_size: 5,
            ..GbrParams::default()
        },
        hidden: vec![32],
        activation: Nonlinearity::Relu,
        epochs: 40,
        batch_size: 32,
        learning_rate: 0.01,
        weight_decay: 0.0,
        bptt: 10,
        seed: 1,
        patience: 0,
    }
}

struct Data {
    x: Vec<f32>,
    y: Vec<f32>,
    width: usize,
    outputs: usize,
    lengths: Vec<usize>,
}

impl Data {
    fn rows(&self) -> Rows<'_> {
        Rows {
            x: &self.x,
            width: self.width,
            y: &self.y,
            outputs: self.outputs,
            lengths: &self.lengths,
        }
    }
}

/// y = A x + b on 3 inputs (scaled unevenly, so standardisation matters) and 2 outputs.
fn linear(rows: usize, seed: u64) -> Data {
    let mut u = uniform(seed);
    let mut d = Data {
        x: Vec::new(),
        y: Vec::new(),
        width: 3,
        outputs: 2,
        lengths: vec![rows],
    };
    for _ in 0..rows {
        let x = [u() * 10.0, u(), u() * 0.1 + 5.0];
        d.x.extend(x);
        d.y.push(0.1 * x[0] - 0.5 * x[1] + 2.0 * (x[2] - 5.0) + 0.3);
        d.y.push(-0.05 * x[0] + 0.8 * x[1] - 1.0);
    }
    d
}

fn mse(p: &[f32], y: &[f32]) -> f64 {
    p.iter().zip(y).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>() / y.len() as f64
}

#[test]
fn an_mlp_fits_a_linear_map_to_tiny_error() {
    let data = linear(400, 1);
    let mut cfg = config(ModelKind::Mlp);
    cfg.hidden = vec![16];
    let fitted = fit(&data.rows(), None, &cfg, &mut |_| {}).unwrap();
    let held_out = linear(200, 2);
    let p = fitted.model.predict(&held_out.rows()).unwrap();
    let var = mse(&vec![0.0; held_out.y.len()], &held_out.y);
    let err = mse(&p, &held_out.y);
    assert!(err < 2e-3 * var, "held-out MSE {err} against a target variance ~{var}");
    assert_eq!(fitted.curve.len(), cfg.epochs);
    assert!(fitted.curve.last().unwrap().train_loss < fitted.curve[0].train_loss);
}

/// Episodes of ±1 inputs whose target is the previous step's input (0 at an episode's start).
fn memory_task(episodes: usize, len: usize, seed: u64) -> Data {
    let mut u = uniform(seed);
    let mut d = Data {
        x: Vec::new(),
        y: Vec::new(),
        width: 1,
        outputs: 1,
        lengths: vec![len; episodes],
    };
    for _ in 0..episodes {
        let mut prev = 0.0;
        for _ in 0..len {
            let x = if u() > 0.0 { 1.0 } else { -1.0 };
            d.x.push(x);
            d.y.push(prev);
            prev = x;
        }
    }
    d
}

#[test]
fn an_lstm_remembers_what_an_mlp_without_history_cannot() {
    let train = memory_task(16, 40, 3);
    let test = memory_task(4, 40, 4);
    let mut cfg = config(ModelKind::Lstm);
    cfg.hidden = vec![12];
    cfg.batch_size = 4;
    cfg.epochs = 40;
    let lstm = fit(&train.rows(), None, &cfg, &mut |_| {}).unwrap();
    let lstm_mse = mse(&lstm.model.predict(&test.rows()).unwrap(), &test.y);
    let mlp = fit(&train.rows(), None, &config(ModelKind::Mlp), &mut |_| {}).unwrap();
    let mlp_mse = mse(&mlp.model.predict(&test.rows()).unwrap(), &test.y);
    // Without memory the best guess is 0: MSE ≈ Var(x_{t−1}) ≈ 1.
    assert!(mlp_mse > 0.8, "mlp {mlp_mse}");
    assert!(lstm_mse < 0.1, "lstm {lstm_mse} (mlp {mlp_mse})");
}

#[test]
fn gbr_fits_one_ensemble_per_action_element() {
    // Element 0 is a step in input 0, element 1 a step in input 1: each ensemble finds its own.
    let mut u = uniform(5);
    let n = 300;
    let x: Vec<f32> = (0..2 * n).map(|_| u()).collect();
    let y: Vec<f32> = x
        .chunks(2)
        .flat_map(|r| [if r[0] > 0.2 { 1.0 } else { -1.0 }, if r[1] < -0.3 { 2.0 } else { 0.0 }])
        .collect();
    let lengths = [n];
    let rows = Rows {
        x: &x,
        width: 2,
        y: &y,
        outputs: 2,
        lengths: &lengths,
    };
    let fitted = fit(&rows, None, &config(ModelKind::Gbr), &mut |_| {}).unwrap();
    let p = fitted.model.predict(&rows).unwrap();
    for j in 0..2 {
        let (pj, yj): (Vec<f32>, Vec<f32>) = (0..n).map(|i| (p[2 * i + j], y[2 * i + j])).unzip();
        assert!(mse(&pj, &yj) < 1e-3, "element {j}: {}", mse(&pj, &yj));
    }
    let (header, files) = fitted.model.to_parts().unwrap();
    assert_eq!(header["trees"], serde_json::json!([60, 60]));
    assert_eq!(
        files.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
        ["gbr_0.json", "gbr_1.json"]
    );
    // The curve's last training loss is the model's own training MSE.
    let last = fitted.curve.last().unwrap().train_loss;
    assert!((last - mse(&p, &y)).abs() < 1e-9, "{last} vs {}", mse(&p, &y));
}

#[test]
fn every_kind_saved_and_loaded_predicts_the_same_bits() {
    let data = memory_task(6, 30, 7);
    for kind in [ModelKind::Gbr, ModelKind::Mlp, ModelKind::Lstm] {
        let mut cfg = config(kind);
        cfg.epochs = 2;
        cfg.gbr.iterations = 5;
        let fitted = fit(&data.rows(), None, &cfg, &mut |_| {}).unwrap();
        let (header, files) = fitted.model.to_parts().unwrap();
        let header: serde_json::Value = serde_json::from_str(&header.to_string()).unwrap();
        let mut read = |name: &str| {
            files
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, b)| b.clone())
                .ok_or_else(|| crate::AlgoError::weights(format!("no {name}")))
        };
        let loaded = Model::from_parts(&header, &mut read).unwrap();
        let a = fitted.model.predict(&data.rows()).unwrap();
        let b = loaded.predict(&data.rows()).unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "{kind:?}");
        assert_eq!(loaded.standardizer(), fitted.model.standardizer(), "{kind:?}");
        let mut none = |_: &str| Err(crate::AlgoError::weights("missing"));
        assert!(Model::from_parts(&header, &mut none).is_err(), "{kind:?}");
    }
}

#[test]
fn early_stopping_keeps_the_best_validation_weights() {
    // A wide MLP on few noisy rows over-fits: the validation loss turns up, training stops
    // `patience` epochs after its minimum, and the model kept scores that minimum.
    let mut u = uniform(9);
    let make = |n: usize, u: &mut dyn FnMut() -> f32| {
        let x: Vec<f32> = (0..n).map(|_| u()).collect();
        let y: Vec<f32> = x.iter().map(|&v| v + 0.5 * u()).collect();
        (x, y)
    };
    let (x, y) = make(40, &mut u);
    let (xv, yv) = make(200, &mut u);
    let (l, lv) = ([40], [200]);
    let train = Rows {
        x: &x,
        width: 1,
        y: &y,
        outputs: 1,
        lengths: &l,
    };
    let val = Rows {
        x: &xv,
        width: 1,
        y: &yv,
        outputs: 1,
        lengths: &lv,
    };
    for kind in [ModelKind::Mlp, ModelKind::Gbr] {
        let mut cfg = config(kind);
        cfg.hidden = vec![128, 128];
        cfg.epochs = 300;
        cfg.batch_size = 8;
        cfg.gbr = GbrParams {
            iterations: 300,
            max_depth: 6,
            min_leaf_size: 1,
            learning_rate: 0.3,
            ..GbrParams::default()
        };
        cfg.patience = 5;
        let fitted = fit(&train, Some(&val), &cfg, &mut |_| {}).unwrap();
        let best = fitted
            .curve
            .iter()
            .min_by(|a, b| a.validation_loss.partial_cmp(&b.validation_loss).unwrap())
            .unwrap();
        assert_eq!(fitted.kept, best.epoch, "{kind:?}");
        assert_eq!(
            fitted.curve.len(),
            best.epoch + 5,
            "{kind:?}: stops 5 epochs after the best"
        );
        let p = fitted.model.predict(&val).unwrap();
        let got = mse(&p, &yv);
        assert!(
            (got - best.validation_loss.unwrap()).abs() < 1e-9,
            "{kind:?}: {got} vs {best:?}"
        );
    }
    let mut cfg = config(ModelKind::Mlp);
    cfg.patience = 3;
    let e = fit(&train, None, &cfg, &mut |_| {}).unwrap_err().to_string();
    assert!(e.contains("early_stopping_patience"), "{e}");
}
