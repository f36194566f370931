//! A small, deterministic demonstration dataset (a point reaching a goal under a noisy
//! proportional controller) used as the fixture of the demo pipeline and by table tests.

use lfdpipe_table::{Episode, Frames, Label};

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub fn reaching(episodes: usize, seed: u64) -> (Frames, Vec<Episode>) {
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut frames = Frames {
        fps: 10.0,
        state_names: names(&["x", "y", "goal_x", "goal_y"]),
        action_names: names(&["vx", "vy"]),
        ..Default::default()
    };
    let mut rng = SplitMix(seed);
    let mut eps = Vec::new();
    for e in 0..episodes {
        let (mut x, mut y) = (rng.next(), rng.next());
        let (gx, gy) = (rng.next(), rng.next());
        let len = 30 + (rng.next() * 30.0) as i64;
        let from = frames.len() as i64;
        let t0 = 1_700_000_000_000_000_000 + e as i64 * 100_000_000_000;
        for f in 0..len {
            let vx = (0.3 * (gx - x) + 0.02 * (rng.next() - 0.5)) as f32;
            let vy = (0.3 * (gy - y) + 0.02 * (rng.next() - 0.5)) as f32;
            frames.push(
                e as i64,
                f,
                t0 + f * 100_000_000,
                &[x as f32, y as f32, gx as f32, gy as f32],
                &[vx, vy],
            );
            x += vx as f64;
            y += vy as f64;
        }
        let dist = ((gx - x).powi(2) + (gy - y).powi(2)).sqrt();
        eps.push(Episode {
            episode_index: e as i64,
            source: format!("sim/reaching/{e:03}"),
            source_blake3: String::new(),
            label: if dist < 0.02 { Label::Success } else { Label::Failure },
            sketch: vec!["reach".into()],
            length: len,
            dataset_from_index: from,
            dataset_to_index: frames.len() as i64,
            t_start_ns: t0,
            t_end_ns: t0 + (len - 1) * 100_000_000,
        });
    }
    (frames, eps)
}
