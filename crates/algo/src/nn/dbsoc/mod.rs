//! DBSoC (thesis §5.3): behavioural cloning of a social robot's (v, ω) from what it perceives
//! of the people around it, and the thesis' two ablations.
//!
//! - [`Variant::Dbsoc`]: the ternary image of each step through 3 convolutional layers (10
//!   filters of 3×3, ReLU, max-pool 2) → flatten → two LSTM layers (200, 100) → dense (v, ω).
//! - [`Variant::Lstm`]: the same LSTM stack on the fixed-length people vector of eq 5.1
//!   (K = 4 people × 6 features = 24 per step), no image.
//! - [`Variant::Conv`]: the same CNN → dense (v, ω), no memory.
//!
//! The convolutions pad to keep the size ("same"), so an `H × W` image leaves the CNN as
//! `filters × ⌊…⌊H/2⌋/2…⌋ × ⌊…⌊W/2⌋/2…⌋` features. Inputs are one flat row per step: the image
//! row-major (`H·W` values) or the vector.
//!
//! - [`lstm`]: the LSTM layer (fused gates).
//! - [`train`]: truncated BPTT with Adam on MSE over contiguous chunks, the LSTM state carried
//!   across the successive chunks of an episode.
//! - [`stream`]: whole-episode prediction and a one-frame-at-a-time predictor for the robot.

pub(crate) mod lstm;
mod pool;
pub(crate) mod stream;
#[cfg(test)]
mod tests_learning;
pub(crate) mod train;

pub use stream::{predict, Predictor};
pub use train::{train, Episodes, TrainConfig};

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::{AlgoError, Result};
use lstm::{LstmLayer, State};

/// Which network: DBSoC or one of its ablations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Image → CNN → LSTMs → dense.
    Dbsoc,
    /// People vector → LSTMs → dense.
    Lstm,
    /// Image → CNN → dense.
    Conv,
}

impl Variant {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "dbsoc" => Ok(Variant::Dbsoc),
            "lstm" => Ok(Variant::Lstm),
            "conv" => Ok(Variant::Conv),
            other => Err(AlgoError::config(format!(
                "variant must be \"dbsoc\", \"lstm\" or \"conv\", got {other:?}"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Variant::Dbsoc => "dbsoc",
            Variant::Lstm => "lstm",
            Variant::Conv => "conv",
        }
    }

    pub fn uses_image(self) -> bool {
        self != Variant::Lstm
    }

    pub fn has_memory(self) -> bool {
        self != Variant::Conv
    }
}

/// The network's shape.
#[derive(Debug, Clone, PartialEq)]
pub struct DbsocConfig {
    pub variant: Variant,
    /// Image height and width in pixels (image variants); each at least 2^conv_layers.
    pub image: [usize; 2],
    /// Features per step of the vector input (the LSTM variant; 24 for eq 5.1 with K = 4).
    pub vector: usize,
    /// Convolutional layers (3 in the thesis), each conv → ReLU → max-pool 2.
    pub conv_layers: usize,
    /// Filters per convolutional layer (10 in the thesis).
    pub filters: usize,
    /// LSTM layer sizes (200, 100 in the thesis); ignored by the CONV variant.
    pub hidden: Vec<usize>,
}

impl DbsocConfig {
    /// The thesis' network for `variant` on `image`-sized images (or 24-feature vectors).
    pub fn thesis(variant: Variant, image: [usize; 2]) -> Self {
        DbsocConfig {
            variant,
            image,
            vector: 24,
            conv_layers: 3,
            filters: 10,
            hidden: vec![200, 100],
        }
    }

    /// Values per step of the input rows.
    pub fn input_len(&self) -> usize {
        if self.variant.uses_image() {
            self.image[0] * self.image[1]
        } else {
            self.vector
        }
    }

    /// Features per step the CNN gives (image variants).
    fn cnn_features(&self) -> usize {
        let shrink = |n: usize| (0..self.conv_layers).fold(n, |n, _| n / 2);
        self.filters * shrink(self.image[0]) * shrink(self.image[1])
    }

    pub fn validate(&self) -> Result<()> {
        if self.variant.uses_image() {
            let min = 1usize << self.conv_layers.min(16);
            if self.conv_layers == 0 || self.conv_layers > 16 {
                return Err(AlgoError::config(format!(
                    "conv_layers must be in 1..=16, got {}",
                    self.conv_layers
                )));
            }
            if self.filters == 0 {
                return Err(AlgoError::config("filters must be positive"));
            }
            if self.image[0] < min || self.image[1] < min {
                return Err(AlgoError::config(format!(
                    "image must be at least {min} × {min} pixels for {} pooling layers, got {} × {}",
                    self.conv_layers, self.image[0], self.image[1]
                )));
            }
        } else if self.vector == 0 {
            return Err(AlgoError::config("vector (features per step) must be positive"));
        }
        if self.variant.has_memory() && (self.hidden.is_empty() || self.hidden.contains(&0)) {
            return Err(AlgoError::config(format!(
                "hidden (LSTM sizes) must be positive and not empty, got {:?}",
                self.hidden
            )));
        }
        Ok(())
    }

    /// The network with freshly initialised weights from the device's random stream (use
    /// [`super::seeded`] to make them reproducible).
    pub fn init(&self, device: &Device) -> Result<Dbsoc> {
        self.validate()?;
        let convs = if self.variant.uses_image() {
            (0..self.conv_layers)
                .map(|k| {
                    let channels_in = if k == 0 { 1 } else { self.filters };
                    Conv2dConfig::new([channels_in, self.filters], [3, 3])
                        .with_padding(PaddingConfig2d::Same)
                        .init(device)
                })
                .collect()
        } else {
            Vec::new()
        };
        let features = if self.variant.uses_image() {
            self.cnn_features()
        } else {
            self.vector
        };
        let mut lstms = Vec::new();
        let mut last = features;
        if self.variant.has_memory() {
            for &h in &self.hidden {
                lstms.push(LstmLayer::new(last, h, device));
                last = h;
            }
        }
        Ok(Dbsoc {
            convs,
            lstms,
            head: LinearConfig::new(last, 2).init(device),
            height: self.image[0],
            width: self.image[1],
            input_len: self.input_len(),
        })
    }
}

/// DBSoC or an ablation; see the module docs.
#[derive(Module, Debug)]
pub struct Dbsoc {
    convs: Vec<Conv2d>,
    lstms: Vec<LstmLayer>,
    head: Linear,
    #[module(skip)]
    height: usize,
    #[module(skip)]
    width: usize,
    #[module(skip)]
    input_len: usize,
}

impl Dbsoc {
    /// Values per step of the input rows.
    pub fn input_len(&self) -> usize {
        self.input_len
    }

    pub fn has_memory(&self) -> bool {
        !self.lstms.is_empty()
    }

    /// The LSTM state of a fresh episode for `batch` of them (empty without memory).
    pub fn initial_state(&self, batch: usize, device: &Device) -> Vec<State> {
        self.lstms
            .iter()
            .map(|l| State::zeros(batch, l.hidden(), device))
            .collect()
    }

    /// The CNN on every step at once: `[N, H·W]` → `[N, features]`. Batching all steps of all
    /// chunks through the CNN together is what makes each image pass through it once.
    fn encode(&self, rows: Tensor<2>) -> Tensor<2> {
        if self.convs.is_empty() {
            return rows;
        }
        let [n, _] = rows.dims();
        let mut x = rows.reshape([n, 1, self.height, self.width]);
        for conv in &self.convs {
            // relu(max(·)) = max(relu(·)) (ReLU is monotone), and pooling first leaves the
            // ReLU a quarter of the values.
            x = relu(pool::max_pool_2x2(conv.forward(x)));
        }
        let [n, c, h, w] = x.dims();
        x.reshape([n, c * h * w])
    }

    /// `[B, T, input_len]` from `state` (one per LSTM layer, zeros when `None`) → (v, ω) per
    /// step `[B, T, 2]` and the state after the last step.
    pub fn forward(&self, x: Tensor<3>, state: Option<Vec<State>>) -> (Tensor<3>, Vec<State>) {
        let [b, t, d] = x.dims();
        let features = self.encode(x.reshape([b * t, d]));
        let [_, f] = features.dims();
        let mut seq = features.reshape([b, t, f]);
        let mut starts: Vec<Option<State>> = match state {
            Some(s) => s.into_iter().map(Some).collect(),
            None => vec![None; self.lstms.len()],
        };
        starts.resize(self.lstms.len(), None);
        let mut ends = Vec::with_capacity(self.lstms.len());
        for (layer, start) in self.lstms.iter().zip(starts) {
            let (out, end) = layer.forward(seq, start);
            seq = out;
            ends.push(end);
        }
        (self.head.forward(seq), ends)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::cpu;
    use burn::tensor::TensorData;

    #[test]
    fn each_variant_maps_a_batch_of_sequences_to_two_outputs_per_step() {
        let device = cpu();
        for variant in [Variant::Dbsoc, Variant::Lstm, Variant::Conv] {
            let cfg = DbsocConfig::thesis(variant, [32, 24]);
            let d = cfg.input_len();
            assert_eq!(d, if variant == Variant::Lstm { 24 } else { 32 * 24 });
            let x = Tensor::<3>::from_data(TensorData::new(vec![0.5f32; 3 * 5 * d], [3, 5, d]), &device);
            // The forward pass is where burn draws the initial weights: inside the lock.
            let (y, state) = crate::nn::seeded(&device, 1, || cfg.init(&device).unwrap().forward(x, None));
            assert_eq!(y.dims(), [3, 5, 2]);
            let sizes: Vec<[usize; 2]> = state.iter().map(|s| s.hidden.dims()).collect();
            if variant == Variant::Conv {
                assert!(sizes.is_empty());
            } else {
                assert_eq!(sizes, vec![[3, 200], [3, 100]]);
            }
        }
        // 32 × 24 → 4 × 3 after three poolings, 10 filters: 120 features into the first LSTM.
        let net = crate::nn::seeded(&device, 1, || {
            DbsocConfig::thesis(Variant::Dbsoc, [32, 24]).init(&device).unwrap()
        });
        assert_eq!(net.lstms[0].input.weight.dims(), [120, 800]);
    }

    #[test]
    fn bad_shapes_are_refused_naming_the_parameter() {
        let device = cpu();
        let mut cfg = DbsocConfig::thesis(Variant::Dbsoc, [4, 32]);
        assert!(cfg.init(&device).unwrap_err().to_string().contains("image"));
        cfg.image = [8, 8];
        cfg.hidden = vec![200, 0];
        assert!(cfg.init(&device).unwrap_err().to_string().contains("hidden"));
        cfg.variant = Variant::Conv;
        assert!(cfg.validate().is_ok(), "the CONV variant has no LSTM sizes to check");
        cfg.filters = 0;
        assert!(cfg.init(&device).unwrap_err().to_string().contains("filters"));
        assert!(Variant::parse("cnn").unwrap_err().to_string().contains("variant"));
    }
}
