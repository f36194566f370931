//! The transition table regrouped into tiles, for the passes over large MDPs.
//!
//! Soft value iteration reads V(s') and the forward pass adds into d(s') for every transition
//! entry, in the order of the rows, i.e. at random states. On the thesis-sized MDP V is 6.7 MB,
//! three times a core's L2, so each entry was an L2 miss (~5 ns; the passes were 80 % of an
//! IRLF iteration at 4.1 s). Here the entries are cut into tiles: a chunk of rows (at most
//! `CHUNK_ROWS`, whole states) × a block of `BLOCK_STATES` target states, each tile's entries
//! in row order. A backup takes one chunk at a time and its tiles block by block: one block of
//! V stays in L2 while the tile's entries stream past and the chunk's expected values (512 KB)
//! are summed in increasing row order. A forward step takes one target block per task and its
//! tiles chunk by chunk: that block of d (512 KB for two distributions) stays in L2 and the
//! row side (d, π) is read in increasing order.
//!
//! Rows and targets are stored as `u16` offsets from the tile's corner, 12 bytes an entry with
//! the `f64` probability. Measured on that MDP, two threads (benches/irlf_iteration.rs):
//! tiling took the iteration from 4.1 to 2.2–2.4 s. Reading the entries is about half a backup
//! (18 ms of 36–40 a pass at 22 GB/s, measured in a C model); the rest, and most of a forward
//! step, is the L2 accesses of each entry (its row's sum, its target's value or visitations), so
//! what keeps those in L2 decides the sizes. Measured on a second VM of the same kind (Ice Lake, 1.25 MB L2 a
//! core), with a C model of both loops and then in the bench: chunks of 64 K rows and blocks
//! of 32 K states took a backup from 47 to 38 ms and a forward step from 64 to 57 ms against
//! the earlier 128 K rows × 20 K states (u32 rows, 14 bytes an entry), the iteration from 1.76
//! to 1.58 s. Chunks of 128 K or 256 K rows leave too little of L2 beside their expected values
//! (48 and 57 ms a backup); 32 K rows or fewer fetch V into L2 too often (41 ms, 16 K: 52 ms);
//! blocks of 16 K, 24 K or 64 K states were the same or slower (37–43 ms). `f32`
//! probabilities (8 bytes an entry) would save ~15 % more of a backup but change the model
//! by up to 6e-8 per entry; they are not used.
//!
//! Within a row the entries are still visited in increasing target order (rows are sorted by
//! successor and a chunk's tiles are taken in block order), so a row's sum is the same, to
//! the bit, as over the row-ordered table. Costs 12 bytes an entry on top of the table (0.41 GB
//! on the thesis-sized MDP); only built for MDPs with at least `MIN_BLOCKS` blocks.

/// Target states per block: 256 KB of f64 V. At most 65,536, so a target is stored as a `u16`
/// offset into its block.
pub(crate) const BLOCK_STATES: usize = 32_768;
/// Rows (state-action pairs) per chunk, whole states: the chunk's expected values (512 KB) stay
/// in L2 beside a block of V. At most 2¹⁶, so a row is stored as a `u16` offset into its chunk.
/// With 9 actions 7,281 states, 116 chunks on the thesis-sized MDP.
pub(crate) const CHUNK_ROWS: usize = 1 << 16;
/// The most actions a state may have for the tiles: a row offset r < 2¹⁶ times the action
/// count d must stay below 2³² for [`RowToState`]'s exact division.
const MAX_ACTIONS: usize = 1 << 16;
/// Fewer blocks than this (up to 131,072 states, 1 MB of V) and V fits in L2 as it is: keep
/// the row-ordered passes.
pub(crate) const MIN_BLOCKS: usize = 5;

#[derive(Debug, Clone)]
pub(crate) struct Tiles {
    /// A row offset's state offset, for the forward pass.
    to_state: RowToState,
    chunk: usize,
    block: usize,
    n_chunks: usize,
    n_blocks: usize,
    /// Tile (c, b)'s entries are `starts[c·n_blocks + b]..starts[c·n_blocks + b + 1]`.
    starts: Vec<usize>,
    /// Per entry: its (s, a) row as an offset from the chunk's first row, its target as an
    /// offset from the block's first state, and the probability.
    row: Vec<u16>,
    next: Vec<u16>,
    prob: Vec<f64>,
}

/// One tile's entries: parallel slices, rows and targets relative to the tile's corner.
pub(crate) struct Entries<'a> {
    pub row: &'a [u16],
    pub next: &'a [u16],
    pub prob: &'a [f64],
}

impl Tiles {
    /// Regroup the row-ordered table (`ptr`, `next`, `prob` as in [`super::Mdp`]); `None` when
    /// the MDP has fewer than `MIN_BLOCKS` blocks of target states or more than `MAX_ACTIONS`
    /// actions.
    pub(crate) fn build(n_states: usize, n_actions: usize, ptr: &[usize], next: &[u32], prob: &[f64]) -> Option<Tiles> {
        let chunk = CHUNK_ROWS / n_actions;
        Self::with_sizes(n_states, n_actions, (chunk, BLOCK_STATES), ptr, next, prob)
            .filter(|t| t.n_blocks >= MIN_BLOCKS)
    }

    /// As [`Self::build`] with given (chunk, block) sizes in states and no minimum (tests use
    /// small ones); `None` where a chunk has more than `CHUNK_ROWS` rows, a block more than 2¹⁶
    /// states (its offsets are `u16`), or a state more than `MAX_ACTIONS` actions.
    pub(crate) fn with_sizes(
        n_states: usize,
        n_actions: usize,
        (chunk, block): (usize, usize),
        ptr: &[usize],
        next: &[u32],
        prob: &[f64],
    ) -> Option<Tiles> {
        let rows_fit = (1..=CHUNK_ROWS).contains(&(chunk * n_actions)) && n_actions <= MAX_ACTIONS;
        if !rows_fit || !(1..=1 << 16).contains(&block) {
            return None;
        }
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
        let (mut rows, mut nexts, mut probs) = (vec![0u16; e], vec![0u16; e], vec![0f64; e]);
        for (r, w) in ptr.windows(2).enumerate() {
            for j in w[0]..w[1] {
                let at = &mut fill[tile(r, next[j])];
                // Offsets below CHUNK_ROWS = 2¹⁶ and 2¹⁶: checked above.
                rows[*at] = (r % chunk_rows) as u16;
                nexts[*at] = (next[j] as usize % block) as u16;
                probs[*at] = prob[j];
                *at += 1;
            }
        }
        Some(Tiles {
            to_state: RowToState::new(n_actions),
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

    pub(crate) fn row_to_state(&self) -> RowToState {
        self.to_state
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

/// Exact division of a tile's row offset by the action count, as one multiplication:
/// ⌊r·m / 2³²⌋ with m = ⌈2³² / d⌉ equals ⌊r / d⌋ whenever r·d < 2³², which holds for the
/// offsets of a chunk (r < 2¹⁶, d ≤ 2¹⁶): with e = m·d − 2³² < d, the error r·e / (d·2³²)
/// stays below 1/d, the distance from r/d to the next integer above ⌊r/d⌋. The
/// forward pass needs the state of every entry's row, and a hardware division there cost more
/// than the entry's other work.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowToState {
    magic: u64,
}

impl RowToState {
    /// For `n_actions` in 1..=`MAX_ACTIONS` (the tiles exist only then).
    fn new(n_actions: usize) -> Self {
        RowToState {
            magic: (1u64 << 32).div_ceil(n_actions as u64),
        }
    }

    /// The state offset of row offset `row` within its chunk.
    #[inline]
    pub(crate) fn state(self, row: u16) -> usize {
        ((row as u64 * self.magic) >> 32) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_division_is_exact() {
        let divisors = (1..=100).chain([127, 1000, 4093, 9999, 32_749, 32_767, 65_521, MAX_ACTIONS]);
        for d in divisors {
            let div = RowToState::new(d);
            for r in 0..=u16::MAX {
                assert_eq!(div.state(r), r as usize / d, "row {r}, {d} actions");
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
        // Rows relative to the chunk's first row (0 or 4), targets to the block's (0 or 2).
        assert_eq!(t00.row, &[0, 1, 2, 3]);
        assert_eq!(t00.next, &[0, 1, 1, 0]);
        assert_eq!(t00.prob, &[0.5, 1.0, 0.25, 1.0]);
        let t01 = t.tile(0, 1);
        assert_eq!((t01.row, t01.next), (&[0, 2][..], &[0, 0][..]));
        let t10 = t.tile(1, 0);
        assert_eq!(
            (t10.row, t10.next, t10.prob),
            (&[0, 0][..], &[0, 1][..], &[0.5, 0.5][..])
        );
        let t11 = t.tile(1, 1);
        assert_eq!((t11.row, t11.next), (&[1][..], &[0][..]));
        // The offsets' limits: chunks of CHUNK_ROWS rows, blocks of 2¹⁶ states (u16 offsets).
        let half = CHUNK_ROWS / 2;
        assert!(Tiles::with_sizes(3, 2, (half + 1, 2), &ptr, &next, &prob).is_none());
        assert!(Tiles::with_sizes(3, 2, (2, (1 << 16) + 1), &ptr, &next, &prob).is_none());
        assert!(Tiles::with_sizes(3, 2, (half, 1 << 16), &ptr, &next, &prob).is_some());
    }
}
