//! Vector kernels on slices, summed in order (so that every route that reduces the same
//! numbers gets the same bits): the dot product, the 2-norm and the max-norm.

/// $a \cdot b$, summed in index order.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// $\|a\|_2$.
pub(crate) fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// $\|a\|_\infty$ (0 for an empty slice).
pub(crate) fn inf_norm(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// A seeded generator of uniform values in $[-1, 1)$, for tests (Knuth's MMIX LCG).
#[cfg(test)]
pub(crate) struct Lcg(pub(crate) u64);

#[cfg(test)]
impl Lcg {
    /// The next value.
    pub(crate) fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64).mul_add(2.0, -1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_their_definitions() {
        let a = [3.0, -4.0, 0.5];
        let b = [1.0, 2.0, -2.0];
        assert_eq!(dot(&a, &b).to_bits(), (3.0f64 - 8.0 - 1.0).to_bits());
        assert!((norm(&a) - (9.0f64 + 16.0 + 0.25).sqrt()).abs() < 1e-15);
        assert_eq!(inf_norm(&a).to_bits(), 4.0f64.to_bits());
        assert_eq!(inf_norm(&[]).to_bits(), 0.0f64.to_bits());
    }
}
