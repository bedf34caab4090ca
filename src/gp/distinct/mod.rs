//! The distinct inputs of a basis, for predictions that reuse their distances from one step to
//! the next.
//!
//! A basis vector is a window of `tau` inputs, and basis vectors taken from consecutive windows
//! of a stream share all but one of them: a basis of `n` such vectors holds about `n` distinct
//! inputs, not `tau n`. [`DistinctInputs`] keeps each distinct input once, in a table laid out
//! like the basis (a [`BasisSet`] of `D` values per row), and for each slot of each basis vector
//! the row it holds. A slot's half distance depends on two inputs only, the window's and the
//! basis vector's, so the half distances from an input of the window to every row are kept
//! while that input stays in the window: when the window moves on by one step, one input is
//! new and only its distances are computed. A training step that writes a basis vector
//! changes a few entries of the table ([`DistinctInputs::update`]), so the distances are kept
//! across training steps too (the one-step protocol trains between every two predictions).
//! The arithmetic lives with the kernel
//! ([`RecursiveArdKernel::vector_into_distinct`](super::kernel::RecursiveArdKernel) for the
//! single-precision kernel vector, `vector_into_exact_distinct` for the double-precision one);
//! this module only keeps the table and the distances.

use super::basis::{BasisSet, LANES};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

#[cfg(test)]
mod tests;

/// Marks a slot of the window whose input has no distances yet.
const NONE: usize = usize::MAX;

/// Marks a block of basis vectors whose rows in a slot are not consecutive.
pub(crate) const NO_RUN: u32 = u32::MAX;

/// A hasher for keys that are already hashes ([`BasisSet::hash`]): it passes them through.
#[derive(Debug, Clone, Copy, Default)]
struct Premixed(u64);

impl Hasher for Premixed {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = self.0.rotate_left(8) ^ u64::from(*b);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = v;
    }
}

/// Changes a [`BasisChanges`] lists before it loses count.
const MAX_CHANGES: usize = 4;

/// The basis vectors written since [`DistinctInputs::update`] last looked (a training step
/// writes one or two), or that it lost count.
#[derive(Debug, Clone)]
pub(crate) struct BasisChanges {
    list: [usize; MAX_CHANGES],
    len: usize,
    all: bool,
}

impl BasisChanges {
    /// Every basis vector changed (the table must be rebuilt).
    pub(crate) fn all() -> Self {
        Self {
            list: [0; MAX_CHANGES],
            len: 0,
            all: true,
        }
    }

    /// Basis vector `b` was written.
    pub(crate) fn mark(&mut self, b: usize) {
        if self.all || self.list[..self.len].contains(&b) {
            return;
        }
        if self.len == MAX_CHANGES {
            self.all = true;
        } else {
            self.list[self.len] = b;
            self.len += 1;
        }
    }

    /// Every basis vector may have changed.
    pub(crate) fn mark_all(&mut self) {
        self.all = true;
    }

    /// Nothing changed.
    pub(crate) fn clear(&mut self) {
        self.len = 0;
        self.all = false;
    }
}

/// The distinct inputs of a basis and the half distances of the window's inputs to them; see
/// the module docs. Sized once for a basis capacity; rebuilding, updating and predicting allocate
/// nothing.
#[derive(Debug, Clone)]
pub(crate) struct DistinctInputs {
    dim: usize,
    tau: usize,
    /// Basis-vector capacity.
    slots: usize,
    /// One row per distinct input, `rows` of them.
    table: BasisSet,
    rows: usize,
    /// Basis vectors the table holds.
    n: usize,
    /// `index[j * slots + b]`: the row that slot `j` of basis vector `b` holds.
    index: Vec<u32>,
    /// `runs[j * blocks + c]`: for a whole block `c` of [`LANES`] basis vectors whose slot `j`
    /// holds consecutive rows (as consecutive windows of a stream do), the first of them;
    /// [`NO_RUN`] otherwise.
    runs: Vec<u32>,
    /// Blocks of the capacity.
    blocks: usize,
    /// Rows at the last rebuild or compaction: [`update`](Self::update) compacts when the table
    /// has doubled them.
    rebuilt_rows: usize,
    /// The newest input of the last window [`keep_newest`](Self::keep_newest) saw (`dim`
    /// values), if any: a window whose second input is that one slides on from it.
    last_newest: Vec<f64>,
    last_seen: bool,
    /// Row of each input's hash, for rebuilds and updates (an input whose hash collides with another
    /// input's is not found there and gets a row at each occurrence: harmless).
    lookup: HashMap<u64, u32, BuildHasherDefault<Premixed>>,
    /// `tau` inputs of windows (`keys[r * dim..]`) and, for those `filled`, their half
    /// distances to every row of the table (`dist[r * stride..][..rows]`).
    keys: Vec<f64>,
    filled: Vec<bool>,
    dist: Vec<f64>,
    stride: usize,
    /// Entry of `keys` each slot of the window reads, set by [`assign`](Self::assign).
    slot_key: Vec<usize>,
    /// Entries of `keys` the window uses, for [`assign`](Self::assign).
    used: Vec<bool>,
    /// For [`compact`](Self::compact): the new row of each row, [`DEAD`] for one no basis
    /// vector holds.
    remap: Vec<u32>,
}

/// Marks a row [`DistinctInputs::compact`] drops.
const DEAD: u32 = u32::MAX;

impl DistinctInputs {
    /// Bytes of its buffers (the hash table counted at its capacity, 16 bytes an entry).
    pub(crate) fn bytes(&self) -> usize {
        use std::mem::size_of;
        self.table.bytes()
            + (self.index.len() + self.runs.len() + self.remap.len()) * size_of::<u32>()
            + (self.last_newest.len() + self.keys.len() + self.dist.len()) * size_of::<f64>()
            + self.filled.len()
            + self.used.len()
            + self.slot_key.len() * size_of::<usize>()
            + self.lookup.capacity() * 16
    }

    /// Gives back the room kept for a basis that changes: the table sized to its rows (whole
    /// blocks), its lookup and compaction map freed, the kept distances forgotten (computed
    /// again when next read, to the same values). For the distinct inputs of a model that no
    /// longer trains: [`update`](Self::update) and [`rebuild`](Self::rebuild) must not follow.
    pub(crate) fn shrink_to_rows(&mut self) {
        let mut table = BasisSet::new(self.rows.max(1).next_multiple_of(LANES), self.dim);
        for r in 0..self.rows {
            table.copy_part(r, &self.table, r, 0);
        }
        self.table = table;
        self.stride = self.table.slots().next_multiple_of(LANES);
        self.dist = vec![0.0; self.tau * self.stride];
        self.filled.fill(false);
        self.last_seen = false;
        self.lookup = HashMap::default();
        self.remap = Vec::new();
    }

    /// Its distinct inputs (one row of `dim` values each, row-major) and, for each slot `j`, the
    /// row of each of the first `n` basis vectors' input there: what
    /// [`from_parts`](Self::from_parts) builds it back from.
    pub(crate) fn parts(&self) -> (Vec<f64>, Vec<u32>) {
        let d = self.dim;
        let rows = (0..self.rows).flat_map(|r| (0..d).map(move |c| (r, c)));
        let index = (0..self.tau).flat_map(|j| {
            let at = j * self.slots;
            self.index[at..at + self.n].iter().copied()
        });
        (
            rows.map(|(r, c)| self.table.get(r, c)).collect(),
            index.collect(),
        )
    }

    /// The distinct inputs of `n` basis vectors (of up to `slots`, `tau` inputs of `dim`
    /// values each) from their [`parts`](Self::parts) (every row of `index` below the rows of
    /// `inputs`), as [`shrink_to_rows`](Self::shrink_to_rows) leaves them: for predictions only.
    pub(crate) fn from_parts(
        slots: usize,
        dim: usize,
        tau: usize,
        inputs: &[f64],
        index: &[u32],
        n: usize,
    ) -> Self {
        let rows = inputs.len() / dim.max(1);
        debug_assert!(n <= slots && index.len() == n * tau && rows <= slots * (tau + 1));
        let mut table = Self::new(slots, dim, tau);
        for (r, row) in inputs.chunks(dim.max(1)).enumerate().take(rows) {
            table.table.set(r, row);
        }
        for (j, rows_j) in index.chunks(n.max(1)).enumerate().take(tau) {
            table.index[j * slots..j * slots + n].copy_from_slice(&rows_j[..n]);
        }
        (table.rows, table.n, table.rebuilt_rows) = (rows, n, rows);
        for c in 0..table.blocks {
            table.set_runs(c);
        }
        table.shrink_to_rows();
        table
    }

    /// Whether `other` holds the same distinct inputs, bit for bit, for the same basis vectors
    /// (whatever room either keeps and whichever distances it kept).
    pub(crate) fn same_as(&self, other: &Self) -> bool {
        let (n, tau, slots, d) = (self.n, self.tau, self.slots, self.dim);
        let same_row = |r: usize| {
            (0..d).all(|c| self.table.get(r, c).to_bits() == other.table.get(r, c).to_bits())
        };
        (n, tau, slots, d, self.rows) == (other.n, other.tau, other.slots, other.dim, other.rows)
            && (0..self.rows).all(same_row)
            && (0..tau).all(|j| {
                let at = j * slots..j * slots + n;
                self.index[at.clone()] == other.index[at]
            })
    }

    /// Room for the distinct inputs of up to `slots` basis vectors of `tau` inputs of `dim`
    /// values; empty.
    pub(crate) fn new(slots: usize, dim: usize, tau: usize) -> Self {
        assert!(
            u32::try_from(slots * (tau + 1)).is_ok(),
            "table rows must fit u32"
        );
        // Room for every input of every basis vector, and as many more rows again as there are
        // basis vectors, so that rows no basis vector holds any more (a training step leaves
        // at most `tau`) can stay a while even in a table of distinct inputs only.
        let table = BasisSet::new(slots * (tau + 1), dim);
        let stride = table.slots().next_multiple_of(LANES);
        let blocks = slots.div_ceil(LANES);
        let mut lookup = HashMap::default();
        lookup.reserve(slots * (tau + 1));
        Self {
            dim,
            tau,
            slots,
            table,
            rows: 0,
            n: 0,
            index: vec![0; slots * tau],
            runs: vec![NO_RUN; tau * blocks],
            blocks,
            rebuilt_rows: 0,
            last_newest: vec![0.0; dim],
            last_seen: false,
            lookup,
            keys: vec![0.0; tau * dim],
            filled: vec![false; tau],
            dist: vec![0.0; tau * stride],
            stride,
            slot_key: vec![NONE; tau],
            used: vec![false; tau],
            remap: vec![DEAD; slots * (tau + 1)],
        }
    }

    /// Takes the distinct inputs of the first `n` vectors of `basis` (window states of `tau`
    /// inputs of `dim` values), forgetting every kept distance.
    pub(crate) fn rebuild(&mut self, basis: &BasisSet, n: usize) {
        debug_assert!(n <= self.slots && basis.len() == self.tau * self.dim);
        self.lookup.clear();
        self.rows = 0;
        for b in 0..n {
            // The oldest input first, so that over consecutive windows of a stream (newest
            // first) the rows follow the stream and each slot's rows run on by one from one
            // basis vector to the next.
            for j in (0..self.tau).rev() {
                self.index[j * self.slots + b] = self.row_of(basis, b, j).0;
            }
        }
        self.n = n;
        for c in 0..self.blocks {
            self.set_runs(c);
        }
        self.filled.fill(false);
        self.rebuilt_rows = self.rows;
    }

    /// Brings the table up to date with `basis`, of which the first `n` vectors are the basis
    /// now, where only the vectors `changes` lists differ from what the table holds (vectors
    /// past `n` are left out): their inputs are looked up, the new ones added as rows, and the
    /// kept distances of the window's inputs to each new row computed by `distance` (the
    /// window's input, the table, the row). Rows no basis vector holds any more stay until the
    /// table has grown to twice its rows at the last rebuild or compaction (or to `2 tau
    /// LANES`, if that is more), or has no room left for the changes' inputs: it then drops
    /// them ([`compact`](Self::compact), which keeps the distances). It rebuilds (forgetting
    /// the kept distances) when `changes` lost count, or if no room is left even so. Clears
    /// `changes`. Allocates nothing.
    pub(crate) fn update(
        &mut self,
        basis: &BasisSet,
        n: usize,
        changes: &mut BasisChanges,
        distance: impl Fn(&[f64], &BasisSet, usize) -> f64,
    ) {
        debug_assert!(n <= self.slots && basis.len() == self.tau * self.dim);
        let (tau, d) = (self.tau, self.dim);
        let need = (changes.len + 1) * tau;
        let room = |s: &Self| s.table.slots() - s.rows;
        let garbage = self.rows > 2 * self.rebuilt_rows.max(tau * LANES);
        if !changes.all && (garbage || room(self) < need) {
            self.compact();
        }
        if changes.all || room(self) < need {
            self.rebuild(basis, n);
            changes.clear();
            return;
        }
        let changed = &changes.list[..changes.len];
        for &b in changed.iter().filter(|&&b| b < n) {
            for j in (0..tau).rev() {
                let (row, new) = self.row_of(basis, b, j);
                self.index[j * self.slots + b] = row;
                if new {
                    let row = row as usize;
                    for r in (0..tau).filter(|&r| self.filled[r]) {
                        let key = &self.keys[r * d..(r + 1) * d];
                        self.dist[r * self.stride + row] = distance(key, &self.table, row);
                    }
                }
            }
        }
        let (lo, hi) = (self.n.min(n), self.n.max(n));
        self.n = n;
        let touched = changed.iter().map(|b| b / LANES);
        for c in touched.chain(lo / LANES..hi.div_ceil(LANES)) {
            if c < self.blocks {
                self.set_runs(c);
            }
        }
        changes.clear();
    }

    /// Drops the rows no basis vector the table holds refers to, moving the others down in
    /// their order (so runs of consecutive rows stay runs) with their kept distances: the
    /// distances the window reads are the same values after it, and none is computed again.
    /// Allocates nothing.
    fn compact(&mut self) {
        let (n, slots) = (self.n, self.slots);
        let remap = &mut self.remap[..self.rows];
        remap.fill(DEAD);
        for j in 0..self.tau {
            for &row in &self.index[j * slots..j * slots + n] {
                remap[row as usize] = 0;
            }
        }
        let mut next = 0;
        for (row, to) in remap.iter_mut().enumerate() {
            if *to == DEAD {
                continue;
            }
            *to = next as u32;
            if row != next {
                self.table.copy_slot(row, next);
                for r in (0..self.tau).filter(|&r| self.filled[r]) {
                    self.dist[r * self.stride + next] = self.dist[r * self.stride + row];
                }
            }
            next += 1;
        }
        for j in 0..self.tau {
            for row in &mut self.index[j * slots..j * slots + n] {
                *row = remap[*row as usize];
            }
        }
        self.lookup.retain(|_, row| {
            *row = remap[*row as usize];
            *row != DEAD
        });
        self.rows = next;
        for c in 0..self.blocks {
            self.set_runs(c);
        }
        self.rebuilt_rows = next;
    }

    /// The row holding input `j` of basis vector `b`, added as a new row if no row holds it
    /// (then also `true`).
    fn row_of(&mut self, basis: &BasisSet, b: usize, j: usize) -> (u32, bool) {
        // The candidate goes into the next free row, which it keeps if it is new.
        let new = self.rows;
        self.table.copy_part(new, basis, b, j * self.dim);
        let hash = self.table.hash(new);
        match self.lookup.get(&hash) {
            Some(&r) if self.table.same(r as usize, new) => (r, false),
            found => {
                if found.is_none() {
                    self.lookup.insert(hash, new as u32);
                }
                self.rows += 1;
                (new as u32, true)
            }
        }
    }

    /// Sets the runs of block `c` of basis vectors in every slot.
    fn set_runs(&mut self, c: usize) {
        let n = self.n;
        for j in 0..self.tau {
            let index = &self.index[j * self.slots..(j + 1) * self.slots];
            let rows = index
                .get(c * LANES..(c + 1) * LANES)
                .filter(|_| (c + 1) * LANES <= n);
            let first = rows.map_or(NO_RUN, |r| r[0]);
            let consecutive =
                rows.is_some_and(|r| r.iter().zip(first..).all(|(row, want)| *row == want));
            self.runs[j * self.blocks + c] = if consecutive { first } else { NO_RUN };
        }
    }

    /// Basis vectors the table holds.
    pub(crate) fn basis_vectors(&self) -> usize {
        self.n
    }

    /// Number of distinct inputs.
    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    /// Kept entry holding the input `x` (`dim` values), bit for bit.
    fn find(&self, x: &[f64]) -> Option<usize> {
        (0..self.tau)
            .find(|&r| self.filled[r] && same_bits(&self.keys[r * self.dim..(r + 1) * self.dim], x))
    }

    /// Points each slot of window state `x` at a kept entry holding its input, giving the
    /// inputs without one entries no other slot uses (marked not `filled`: the caller computes
    /// their distances, see [`next_pending`](Self::next_pending)), and returns how many inputs
    /// that is. Unless `accept` refuses that number: then it returns `None` and changes no kept
    /// entry.
    pub(crate) fn assign(
        &mut self,
        x: &[f64],
        accept: impl FnOnce(usize) -> bool,
    ) -> Option<usize> {
        let d = self.dim;
        self.used.fill(false);
        for j in 0..self.tau {
            self.slot_key[j] = self.find(&x[j * d..(j + 1) * d]).unwrap_or(NONE);
            if self.slot_key[j] != NONE {
                self.used[self.slot_key[j]] = true;
            }
        }
        let first_of_its_input = |j: usize| {
            let xj = &x[j * d..(j + 1) * d];
            !(0..j).any(|i| self.slot_key[i] == NONE && same_bits(&x[i * d..(i + 1) * d], xj))
        };
        let new = (0..self.tau)
            .filter(|&j| self.slot_key[j] == NONE && first_of_its_input(j))
            .count();
        if !accept(new) {
            return None;
        }
        for j in 0..self.tau {
            if self.slot_key[j] != NONE {
                continue;
            }
            let xj = &x[j * d..(j + 1) * d];
            let earlier = (0..j)
                .find(|&i| !self.filled[self.slot_key[i]] && same_bits(&x[i * d..(i + 1) * d], xj));
            self.slot_key[j] = match earlier {
                Some(i) => self.slot_key[i],
                None => {
                    // At most `tau` distinct inputs, so an unused entry is left.
                    let r = (0..self.tau).find(|&r| !self.used[r]).expect("tau entries");
                    self.used[r] = true;
                    self.filled[r] = false;
                    self.keys[r * d..(r + 1) * d].copy_from_slice(xj);
                    r
                }
            };
        }
        Some(new)
    }

    /// After [`assign`](Self::assign) refused window state `x`, gives its newest input (slot 0)
    /// an entry of its own, its distances left to compute ([`next_pending`](Self::next_pending)),
    /// if the window slides on from the last one refused (its second input is that one's
    /// newest) and no kept entry holds the input. A stream whose inputs are all new to the
    /// table (after a rebuild, or a jump) so fills the window's entries one step at a time: its
    /// first window refused keeps nothing, each after it keeps its newest input, and `tau` steps
    /// after the first only its newest input is new. States that do not slide cost nothing
    /// more.
    pub(crate) fn keep_newest(&mut self, x: &[f64]) {
        let d = self.dim;
        if self.tau < 2 {
            return;
        }
        let sliding = self.last_seen && same_bits(&x[d..2 * d], &self.last_newest);
        self.last_newest.copy_from_slice(&x[..d]);
        self.last_seen = true;
        let x0 = &x[..d];
        if !sliding || self.find(x0).is_some() {
            return;
        }
        // The refused assignment marked the entries the window's other inputs hold: at most
        // `tau - 1` of them, so an unused entry is left.
        let r = (0..self.tau).find(|&r| !self.used[r]).expect("tau entries");
        self.used[r] = true;
        self.filled[r] = false;
        self.keys[r * self.dim..(r + 1) * self.dim].copy_from_slice(x0);
    }

    /// An entry [`assign`](Self::assign) left without distances, now marked filled: the caller
    /// writes them. Gives the table, its number of rows, the entry's input (`dim` values) and
    /// the entry's distances, room for one per row of the table's capacity (the caller writes
    /// the first [`rows`](Self::rows), rounded up to whole blocks).
    pub(crate) fn next_pending(&mut self) -> Option<(&BasisSet, usize, &[f64], &mut [f64])> {
        let r = (0..self.tau).find(|&r| self.used[r] && !self.filled[r])?;
        self.filled[r] = true;
        Some((
            &self.table,
            self.rows,
            &self.keys[r * self.dim..(r + 1) * self.dim],
            &mut self.dist[r * self.stride..(r + 1) * self.stride],
        ))
    }

    /// The half distances slot `j` of the window reads (one per row of the table, padded to
    /// whole blocks), the row of each basis vector's slot `j` (one per basis vector of the
    /// capacity) and, per block of basis vectors, the first of its consecutive rows there or
    /// [`NO_RUN`].
    pub(crate) fn slot(&self, j: usize) -> (&[f64], &[u32], &[u32]) {
        let r = self.slot_key[j];
        (
            &self.dist[r * self.stride..(r + 1) * self.stride],
            &self.index[j * self.slots..(j + 1) * self.slots],
            &self.runs[j * self.blocks..(j + 1) * self.blocks],
        )
    }
}

/// Whether two inputs hold the same bits.
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits())
}
