//! The sliding window of past inputs that forms a STORK-GP state.

/// `tau` slots of a `D`-dimensional input, newest first, initially all zeros.
///
/// The zeros at start count as real inputs (as in the paper and the reference implementation).
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    dim: usize,
    state: Vec<f64>,
}

impl Window {
    /// A window of `tau` slots of `dim` values, all zero.
    pub fn new(tau: usize, dim: usize) -> Self {
        Self {
            dim,
            state: vec![0.0; tau * dim],
        }
    }

    /// Shifts every slot one step older (dropping the oldest) and writes `u` as the newest.
    ///
    /// # Panics
    /// If `u.len()` is not the input dimension.
    pub fn push(&mut self, u: &[f64]) {
        assert_eq!(u.len(), self.dim, "window input has the wrong dimension");
        let len = self.state.len();
        self.state.copy_within(0..len - self.dim, self.dim);
        self.state[..self.dim].copy_from_slice(u);
    }

    /// Back to all zeros.
    pub fn reset(&mut self) {
        self.state.fill(0.0);
    }

    /// The window state `[u_t; u_{t-1}; ...; u_{t-tau+1}]`.
    pub fn state(&self) -> &[f64] {
        &self.state
    }

    /// Input dimension D of one slot.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of slots tau.
    pub fn tau(&self) -> usize {
        self.state.len() / self.dim
    }

    /// Restores a state previously read with [`Window::state`].
    pub(crate) fn set_state(&mut self, state: &[f64]) {
        self.state.copy_from_slice(state);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_shifts_newest_first() {
        let mut w = Window::new(3, 2);
        assert_eq!(w.state(), &[0.0; 6]);
        w.push(&[1.0, 2.0]);
        assert_eq!(w.state(), &[1.0, 2.0, 0.0, 0.0, 0.0, 0.0]);
        w.push(&[3.0, 4.0]);
        w.push(&[5.0, 6.0]);
        w.push(&[7.0, 8.0]);
        assert_eq!(w.state(), &[7.0, 8.0, 5.0, 6.0, 3.0, 4.0]);
        w.reset();
        assert_eq!(w.state(), &[0.0; 6]);
        assert_eq!((w.tau(), w.dim()), (3, 2));
    }
}
