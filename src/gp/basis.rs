//! Storage of the basis vectors, laid out for the kernel vector.
//!
//! The kernel vector compares one window state with every basis vector, coordinate by
//! coordinate. The basis vectors are kept in blocks of [`LANES`]: within a block, coordinate `c`
//! of its `LANES` basis vectors is contiguous (`block[c * LANES + lane]`), and a block is one
//! contiguous run of memory. So the kernel vector reads the basis as one sequential stream and
//! its inner loop works on `LANES` independent basis vectors at once, which the compiler turns
//! into SIMD on any x86-64 (two SSE2 or AVX lanes, or one AVX-512 register) with the same
//! arithmetic per basis vector.

/// Basis vectors per block.
pub const LANES: usize = 8;

/// Up to `slots` vectors of `len` values, in blocks of [`LANES`] (see the module docs).
///
/// Slots that were never written hold zeros.
#[derive(Debug, Clone, PartialEq)]
pub struct BasisSet {
    len: usize,
    slots: usize,
    data: Vec<f64>,
}

impl BasisSet {
    /// Room for `slots` vectors of `len` values, all zero; the only allocation.
    pub fn new(slots: usize, len: usize) -> Self {
        Self {
            len,
            slots,
            data: vec![0.0; slots.div_ceil(LANES) * LANES * len],
        }
    }

    /// Values per vector.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Bytes of its values.
    pub fn bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<f64>()
    }

    /// Whether the vectors have no values.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of slots.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Block `b`: `len * LANES` values, coordinate-major.
    pub(crate) fn block(&self, b: usize) -> &[f64] {
        let size = self.len * LANES;
        &self.data[b * size..(b + 1) * size]
    }

    fn index(&self, slot: usize, c: usize) -> usize {
        debug_assert!(slot < self.slots && c < self.len);
        (slot / LANES * self.len + c) * LANES + slot % LANES
    }

    /// Coordinate `c` of vector `slot`.
    pub fn get(&self, slot: usize, c: usize) -> f64 {
        self.data[self.index(slot, c)]
    }

    /// Writes vector `slot`.
    ///
    /// # Panics
    /// If `x` does not have `len` values or `slot` is out of range.
    pub fn set(&mut self, slot: usize, x: &[f64]) {
        assert!(x.len() == self.len && slot < self.slots);
        for (c, v) in x.iter().enumerate() {
            let at = self.index(slot, c);
            self.data[at] = *v;
        }
    }

    /// Copies vector `from` into slot `to`.
    pub fn copy_slot(&mut self, from: usize, to: usize) {
        for c in 0..self.len {
            let v = self.data[self.index(from, c)];
            let at = self.index(to, c);
            self.data[at] = v;
        }
    }

    /// Writes vector `to` from `len` consecutive values of vector `from` of `src`, starting at
    /// its value `offset` (one slot of a window state, for a set of single inputs).
    pub(crate) fn copy_part(&mut self, to: usize, src: &BasisSet, from: usize, offset: usize) {
        debug_assert!(offset + self.len <= src.len);
        for c in 0..self.len {
            let at = self.index(to, c);
            self.data[at] = src.data[src.index(from, c + offset)];
        }
    }

    /// Whether vectors `a` and `b` hold the same bits.
    pub(crate) fn same(&self, a: usize, b: usize) -> bool {
        (0..self.len)
            .all(|c| self.data[self.index(a, c)].to_bits() == self.data[self.index(b, c)].to_bits())
    }

    /// A hash of the bits of vector `slot`, mixed over all 64 bits of the result.
    pub(crate) fn hash(&self, slot: usize) -> u64 {
        let mut h = 0u64;
        for c in 0..self.len {
            h = (h ^ self.data[self.index(slot, c)].to_bits()).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            h ^= h >> 29;
        }
        h ^ (h >> 32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_round_trip() {
        let mut b = BasisSet::new(11, 3);
        assert_eq!((b.slots(), b.len(), b.is_empty()), (11, 3, false));
        for s in 0..11 {
            b.set(s, &[s as f64, 10.0 + s as f64, 20.0 + s as f64]);
        }
        b.copy_slot(10, 2);
        for s in 0..11 {
            let w = if s == 2 { 10.0 } else { s as f64 };
            assert_eq!(
                [b.get(s, 0), b.get(s, 1), b.get(s, 2)],
                [w, 10.0 + w, 20.0 + w]
            );
        }
        // Slot 9 is lane 1 of the second block, coordinate 2 at 2 * LANES + 1 in it.
        assert_eq!(b.block(1)[2 * LANES + 1], 29.0);
    }
}
