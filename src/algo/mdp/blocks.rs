//! The transition table regrouped into tiles, for the passes over large MDPs.
//!
//! Soft value iteration reads V(s') and the forward pass adds into d(s') for every transition
//! entry, in the order of the rows, i.e. at random states. On the thesis-sized MDP V is 6.7 MB,
//! three times a core's L2, so each entry was an L2 miss (~5 ns; the passes were 80 % of an
//! IRLF iteration at 4.1 s). Here the entries are cut into tiles: a chunk of `CHUNK_STATES`
//! source states (their rows) × a block of `BLOCK_STATES` target states, each tile's entries
//! in row order. A backup takes one chunk at a time and its tiles block by block: one block of
//! V (0.3 MB) stays in L2 while the tile's entries stream past and the chunk's expected values
//! are summed in increasing row order. A forward step takes one target block at a time and
//! its tiles chunk by chunk: the block of d (0.6 MB for two distributions) stays in L2 and the
//! row side (d, π) is read in increasing order. Measured on that MDP, two threads: the
//! soft-VI gather ~115 → ~55 ms a step, the forward step ~120 → ~60 ms, the iteration
//! 4.1 → 2.2–2.4 s (benches/irlf_iteration.rs). Chunks of 12 K to 213 K states measured the
//! same within the machine's noise; blocks of 82 K states were slower in the forward pass.
//!
//! Within a row the entries are still visited in increasing target order (rows are sorted by
//! successor and a chunk's tiles are taken in block order), so a row's sum is the same, to
//! the bit, as over the row-ordered table. Costs 16 bytes an entry on top of the table (0.54 GB
//! on the thesis-sized MDP); only built for MDPs with at least `MIN_BLOCKS` blocks.

/// Target states per block: 320 KB of f64 V, 640 KB of two interleaved visitations.
pub(crate) const BLOCK_STATES: usize = 40_960;
/// Source states per chunk: with 9 actions 221 K rows; 34 chunks on the thesis-sized MDP,
/// enough for the two threads to share evenly.
pub(crate) const CHUNK_STATES: usize = 24_576;
/// Fewer blocks than this and V fits in L2 as it is: keep the row-ordered passes.
pub(crate) const MIN_BLOCKS: usize = 4;

#[derive(Debug, Clone)]
pub(crate) struct Tiles {
    chunk: usize,
    block: usize,
    n_chunks: usize,
    n_blocks: usize,
    /// Tile (c, b)'s entries are `starts[c·n_blocks + b]..starts[c·n_blocks + b + 1]`.
    starts: Vec<usize>,
    /// Per entry: the (s, a) row, the target state and the probability.
    row: Vec<u32>,
    next: Vec<u32>,
    prob: Vec<f64>,
}

/// One tile's entries: parallel slices.
pub(crate) struct Entries<'a> {
    pub row: &'a [u32],
    pub next: &'a [u32],
    pub prob: &'a [f64],
}

impl Tiles {
    /// Regroup the row-ordered table (`ptr`, `next`, `prob` as in [`super::Mdp`]); `None` when
    /// the MDP has fewer than `MIN_BLOCKS` blocks of target states.
    pub(crate) fn build(n_states: usize, n_actions: usize, ptr: &[usize], next: &[u32], prob: &[f64]) -> Option<Tiles> {
        Self::with_sizes(n_states, n_actions, (CHUNK_STATES, BLOCK_STATES), ptr, next, prob)
            .filter(|t| t.n_blocks >= MIN_BLOCKS)
    }

    /// As [`Self::build`] with given (chunk, block) sizes in states and no minimum (tests use
    /// small ones).
    pub(crate) fn with_sizes(
        n_states: usize,
        n_actions: usize,
        (chunk, block): (usize, usize),
        ptr: &[usize],
        next: &[u32],
        prob: &[f64],
    ) -> Option<Tiles> {
        let (n_chunks, n_blocks) = (n_states.div_ceil(chunk), n_states.div_ceil(block));
        if n_chunks == 0 || n_blocks == 0 {
            return None;
        }
        let chunk_rows = chunk * n_actions;
        let tile = |r: usize, nx: u32| (r / chunk_rows) * n_blocks + nx as usize / block;
        // A counting sort by tile, stable, so each tile keeps the rows' order.
        let mut starts = vec![0usize; n_chunks * n_blocks + 1];
        for (r, w) in ptr.windows(2).enumerate() {
            for &nx in &next[w[0]..w[1]] {
                starts[tile(r, nx) + 1] += 1;
            }
        }
        for i in 0..n_chunks * n_blocks {
            starts[i + 1] += starts[i];
        }
        let mut fill = starts.clone();
        let e = next.len();
        let (mut rows, mut nexts, mut probs) = (vec![0u32; e], vec![0u32; e], vec![0f64; e]);
        for (r, w) in ptr.windows(2).enumerate() {
            for j in w[0]..w[1] {
                let at = &mut fill[tile(r, next[j])];
                rows[*at] = r as u32;
                nexts[*at] = next[j];
                probs[*at] = prob[j];
                *at += 1;
            }
        }
        Some(Tiles {
            chunk,
            block,
            n_chunks,
            n_blocks,
            starts,
            row: rows,
            next: nexts,
            prob: probs,
        })
    }

    pub(crate) fn n_blocks(&self) -> usize {
        self.n_blocks
    }

    pub(crate) fn n_chunks(&self) -> usize {
        self.n_chunks
    }

    pub(crate) fn chunk_states(&self) -> usize {
        self.chunk
    }

    pub(crate) fn block_states(&self) -> usize {
        self.block
    }

    /// The entries from chunk `c`'s rows into block `b`'s targets.
    pub(crate) fn tile(&self, c: usize, b: usize) -> Entries<'_> {
        let i = c * self.n_blocks + b;
        let at = self.starts[i]..self.starts[i + 1];
        Entries {
            row: &self.row[at.clone()],
            next: &self.next[at.clone()],
            prob: &self.prob[at],
        }
    }
}

/// Exact division of a row index by the action count, as one multiplication: ⌊r·m / 2⁶⁴⌋ with
/// m = ⌈2⁶⁴ / d⌉ equals ⌊r / d⌋ for every r, d < 2³² (the error r·(m − 2⁶⁴/d)/2⁶⁴ < 2⁻³² never
/// reaches the distance 1/d from ⌊r/d⌋ + 1). The forward pass needs the state of every entry's
/// row, and a hardware division there cost more than the entry's other work.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowToState {
    magic: u128,
}

impl RowToState {
    pub(crate) fn new(n_actions: usize) -> Self {
        assert!(
            (1..(1usize << 32)).contains(&n_actions),
            "action counts are checked by Mdp::new"
        );
        let d = n_actions as u128;
        RowToState {
            magic: (1u128 << 64).div_ceil(d),
        }
    }

    #[inline]
    pub(crate) fn state(self, row: u32) -> usize {
        ((row as u128 * self.magic) >> 64) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_division_is_exact() {
        for d in [
            1usize,
            2,
            3,
            5,
            7,
            9,
            10,
            25,
            1000,
            65_537,
            (1 << 31) + 11,
            u32::MAX as usize,
        ] {
            let div = RowToState::new(d);
            let probe = (0..2000u64)
                .chain((0..2000).map(|k| u32::MAX as u64 - k))
                .chain((1..5000u64).map(|k| (k * d as u64).min(u32::MAX as u64)))
                .chain((1..5000u64).map(|k| (k * d as u64 - 1).min(u32::MAX as u64)));
            for r in probe {
                assert_eq!(div.state(r as u32), r as usize / d, "row {r}, {d} actions");
            }
        }
    }

    #[test]
    fn tiles_hold_every_entry_once_in_row_order() {
        // 3 states × 2 actions; chunks of 2 source states (4 rows), blocks of 2 target states.
        let ptr = vec![0, 2, 3, 5, 6, 8, 9];
        let next = vec![0, 2, 1, 1, 2, 0, 0, 1, 2];
        let prob = vec![0.5, 0.5, 1.0, 0.25, 0.75, 1.0, 0.5, 0.5, 1.0];
        let t = Tiles::with_sizes(3, 2, (2, 2), &ptr, &next, &prob).unwrap();
        assert_eq!((t.n_chunks(), t.n_blocks()), (2, 2));
        let t00 = t.tile(0, 0);
        assert_eq!(t00.row, &[0, 1, 2, 3]);
        assert_eq!(t00.next, &[0, 1, 1, 0]);
        assert_eq!(t00.prob, &[0.5, 1.0, 0.25, 1.0]);
        let t01 = t.tile(0, 1);
        assert_eq!((t01.row, t01.next), (&[0, 2][..], &[2, 2][..]));
        let t10 = t.tile(1, 0);
        assert_eq!(
            (t10.row, t10.next, t10.prob),
            (&[4, 4][..], &[0, 1][..], &[0.5, 0.5][..])
        );
        let t11 = t.tile(1, 1);
        assert_eq!((t11.row, t11.next), (&[5][..], &[2][..]));
    }
}
