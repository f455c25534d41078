//! The objectives the routes solve: the spectral one and a weighted one, behind one
//! trait.

use faer::Mat;

use crate::error::Result;
use crate::problem::operator::SpectralQuadratic;

/// An objective $\tfrac12x^\top Px + q^\top x + 1$ the routes can solve: the spectral one,
/// or a weighted one ([`crate::problem::weights`]).
pub(crate) trait Quadratic {
    fn len(&self) -> usize;
    /// $q$.
    fn linear(&self) -> Vec<f64>;
    /// The dense $P$.
    fn dense(&self) -> Mat<f64>;
    fn objective(&self, x: &[f64]) -> f64;
    /// The unconstrained minimiser (of least norm where $P$ is singular).
    fn minimiser(&self) -> Result<Vec<f64>>;
    /// The spectral operator, when the objective is one (the splitting route needs it).
    fn spectral(&self) -> Option<&SpectralQuadratic> {
        None
    }
    /// The weighted objective, when the objective is one (the weighted active-set route
    /// needs it).
    fn weighted(&self) -> Option<&crate::problem::weights::WeightedObjective<'_, '_>> {
        None
    }
}

impl Quadratic for SpectralQuadratic {
    fn len(&self) -> usize {
        SpectralQuadratic::len(self)
    }
    fn linear(&self) -> Vec<f64> {
        self.q.clone()
    }
    fn dense(&self) -> Mat<f64> {
        SpectralQuadratic::dense(self)
    }
    fn objective(&self, x: &[f64]) -> f64 {
        SpectralQuadratic::objective(self, x)
    }
    fn minimiser(&self) -> Result<Vec<f64>> {
        Ok(SpectralQuadratic::minimiser(self))
    }
    fn spectral(&self) -> Option<&SpectralQuadratic> {
        Some(self)
    }
}

impl Quadratic for crate::problem::weights::WeightedObjective<'_, '_> {
    fn len(&self) -> usize {
        self.patches()
    }
    fn linear(&self) -> Vec<f64> {
        let k = self.kappa;
        self.linear_term().iter().map(|v| k * v).collect()
    }
    fn dense(&self) -> Mat<f64> {
        let mut p = crate::problem::weights::WeightedObjective::dense(self);
        p *= faer::Scale(self.kappa * self.kappa);
        p
    }
    fn objective(&self, x: &[f64]) -> f64 {
        let a: Vec<f64> = x.iter().map(|v| self.kappa * v).collect();
        crate::problem::weights::WeightedObjective::objective(self, &a)
    }
    fn minimiser(&self) -> Result<Vec<f64>> {
        let a = self.solve(None)?.x;
        Ok(a.iter().map(|v| v / self.kappa).collect())
    }
    fn weighted(&self) -> Option<&crate::problem::weights::WeightedObjective<'_, '_>> {
        Some(self)
    }
}
