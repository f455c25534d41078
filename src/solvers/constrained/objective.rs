//! The objectives the routes solve: the spectral one and a weighted one, a closed set (the
//! route policy asks which one it was handed).

use faer::Mat;

use crate::error::Result;
use crate::problem::operator::SpectralQuadratic;
use crate::problem::weights::WeightedObjective;

/// An objective $\tfrac12x^\top Px + q^\top x + 1$ the routes can solve: the spectral one,
/// or a weighted one ([`crate::problem::weights`]) in the unknowns $x = a/\kappa$.
#[derive(Clone, Copy)]
pub(crate) enum Objective<'o, 'p, 'a> {
    /// The spectral objective (the splitting route needs its operator).
    Spectral(&'o SpectralQuadratic),
    /// A weighted objective (the weighted active-set route needs it).
    Weighted(&'o WeightedObjective<'p, 'a>),
}

impl<'o> From<&'o SpectralQuadratic> for Objective<'o, '_, '_> {
    fn from(op: &'o SpectralQuadratic) -> Self {
        Objective::Spectral(op)
    }
}

impl<'o, 'p, 'a> From<&'o WeightedObjective<'p, 'a>> for Objective<'o, 'p, 'a> {
    fn from(op: &'o WeightedObjective<'p, 'a>) -> Self {
        Objective::Weighted(op)
    }
}

impl Objective<'_, '_, '_> {
    /// The unknowns.
    pub(crate) fn len(self) -> usize {
        match self {
            Objective::Spectral(op) => op.len(),
            Objective::Weighted(w) => w.patches(),
        }
    }

    /// $q$.
    pub(crate) fn linear(self) -> Vec<f64> {
        match self {
            Objective::Spectral(op) => op.q.clone(),
            Objective::Weighted(w) => {
                let k = w.kappa;
                w.linear_term().iter().map(|v| k * v).collect()
            }
        }
    }

    /// The dense $P$.
    pub(crate) fn dense(self) -> Mat<f64> {
        match self {
            Objective::Spectral(op) => op.dense(),
            Objective::Weighted(w) => {
                let mut p = w.dense();
                p *= faer::Scale(w.kappa * w.kappa);
                p
            }
        }
    }

    /// The objective at `x`.
    pub(crate) fn objective(self, x: &[f64]) -> f64 {
        match self {
            Objective::Spectral(op) => op.objective(x),
            Objective::Weighted(w) => {
                let a: Vec<f64> = x.iter().map(|v| w.kappa * v).collect();
                w.objective(&a)
            }
        }
    }

    /// The unconstrained minimiser (of least norm where $P$ is singular).
    pub(crate) fn minimiser(self) -> Result<Vec<f64>> {
        match self {
            Objective::Spectral(op) => Ok(op.minimiser()),
            Objective::Weighted(w) => {
                let a = crate::solvers::weighted::solve(w, None)?.x;
                Ok(a.iter().map(|v| v / w.kappa).collect())
            }
        }
    }
}
