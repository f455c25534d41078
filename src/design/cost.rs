//! The design's cost model: the bytes and seconds a design will need, checked against
//! the machine before anything is allocated.

use super::settings::{seed_nodes, DesignSettings, Modes};

use crate::error::Result;
use crate::model::patches::PatchGrid;
use crate::solvers::solve::Method;
use crate::target::Target;

/// Peak bytes a design of `target` needs at grid `grid` (an estimate that errs high):
/// the modal arrays, the route's matrices, the image transform and the render grid.
pub(crate) fn design_bytes(target: &Target, settings: &DesignSettings, grid: PatchGrid) -> f64 {
    let dmax = grid.nx.max(grid.ny);
    let m = match settings.modes {
        Modes::Fixed(m) => m,
        Modes::Auto { .. } => 2 * dmax,
    } as f64;
    let render = {
        let mut s = settings.clone();
        s.grid = grid;
        let n = s.render_nodes().max(seed_nodes(grid)) as f64;
        8.0 * 3.0 * n * n
    };
    let (w, h) = match target {
        Target::Image(img) => (img.width() as f64, img.height() as f64),
        Target::Bump => (0.0, 0.0),
    };
    // the target's pixels stay held the whole design (and while its folder is written)
    let held = target_bytes(target);
    let n = grid.len() as f64;
    let nr = grid.gauge_free_dim() as f64;
    let (dx, dy) = (grid.nx as f64, grid.ny as f64);
    let modal = 8.0 * (4.0 * m * m + 2.0 * m * (dx + dy));
    match settings.method {
        Method::Spectral => {
            let table = if w > 0.0 {
                let cap = table_modes(&grid, settings.modes);
                crate::target::CoefficientTable::bytes_for(w as usize, h as usize, cap)
            } else {
                0.0
            };
            // a weighted design transforms w t once more, on the target's pixels (the
            // weight's for the bump); its node buffers are checked where they are made
            let weighted = match &settings.weight {
                None => 0.0,
                Some(wt) => {
                    let (pw, ph) = if w > 0.0 {
                        (w as usize, h as usize)
                    } else {
                        (wt.width, wt.height)
                    };
                    let cap = table_modes(&grid, settings.modes);
                    crate::target::CoefficientTable::bytes_for(pw, ph, cap)
                }
            };
            crate::problem::spectral::bytes_for(&grid, m as usize)
                + table
                + weighted
                + render
                + held
        }
        method => {
            // the dense image coefficients: V S^x (h x M) from strips of V
            let pixels = 8.0 * ((w * h).min(f64::from(1u32 << 18)) + h * m + w * m);
            // measured peaks (getrusage, D = 32 and 48): the eigen-decomposition of the
            // threshold and ridge routes holds about seven n x n arrays at once (A, its
            // eigenvectors and faer's workspace), the QR of the orthogonal route 2.3 times
            // its M^2 x n responses (2.7 taken: two of them side by side in a study)
            let system = match method {
                Method::Gauge => 8.0 * (nr * nr + 2.0 * m * dy * dy + m * m * nr / dy.max(1.0)),
                Method::Orthogonal => 8.0 * 2.7 * m * m * nr,
                Method::EigThreshold | Method::Tikhonov => 8.0 * 7.0 * n * n,
                _ => 8.0 * 3.0 * n * n,
            };
            modal + pixels + system + render + held
        }
    }
}

/// Bytes the target's pixels are held in (0 for the bump).
pub(crate) fn target_bytes(target: &Target) -> f64 {
    match target {
        Target::Image(img) => img.bytes() as f64,
        Target::Bump => 0.0,
    }
}

/// Seconds a design of `target` at grid `grid` is estimated to take
/// ([`crate::resources::cost`]): the target's transforms, the route's assembly and
/// factorisation, the weighted iterations and the constrained route.
pub(crate) fn design_seconds(target: &Target, settings: &DesignSettings, grid: PatchGrid) -> f64 {
    use crate::resources::cost;
    let dmax = grid.nx.max(grid.ny) as f64;
    let m = match settings.modes {
        Modes::Fixed(m) => m as f64,
        Modes::Auto { .. } => 2.0 * dmax,
    };
    let n = grid.len() as f64;
    let nr = grid.gauge_free_dim() as f64;
    let (w, h) = match target {
        Target::Image(img) => (img.width() as f64, img.height() as f64),
        Target::Bump => (0.0, 0.0),
    };
    let core = match settings.method {
        Method::Spectral => {
            let cap = table_modes(&grid, settings.modes) as f64;
            let table = if w > 0.0 {
                cost::transforms(w, h) + cost::transforms(h, w.min(cap) + 1.0)
            } else {
                0.0
            };
            // the mode choice's problems: a few passes over at most (32 D)^2 modes
            let modes = match settings.modes {
                Modes::Fixed(m) => m as f64,
                Modes::Auto { .. } => (32.0 * dmax).min(cap),
            };
            let weighted = if settings.weight.is_none() {
                0.0
            } else {
                // CG on the 4 D-mode model, two products on all modes (about 16 D of
                // them for an image): four passes of row transforms on nodes about 1.1
                // times the modes, per product
                let gm = 1.1 * modes.min(4.0 * dmax);
                let gf = 1.1 * modes.min(16.0 * dmax);
                60.0 * cost::transforms(gm, 4.0 * gm) + 2.0 * cost::transforms(gf, 4.0 * gf)
            };
            table + 8e-9 * modes * modes + weighted
        }
        method => {
            let coefficients = (h * w * m + h * m * m) / 8e9;
            coefficients
                + match method {
                    Method::Gauge => cost::gram(nr, m) + cost::cholesky(nr),
                    Method::Normal => cost::gram(n, m) + cost::cholesky(n),
                    Method::Orthogonal => cost::qr(m * m, nr),
                    _ => cost::gram(n, m) + cost::eigen(n),
                }
        }
    };
    let box_only = settings.constraints.neighbour_max.is_none()
        && settings.constraints.budget_l1.is_none()
        && settings.constraints.budget_l2.is_none();
    let constrained = if settings.constraints.is_empty() {
        0.0
    } else if settings.weight.is_some() {
        // one product on the model: four passes of row transforms on its nodes, as above
        let modes = match settings.modes {
            Modes::Fixed(m) => m as f64,
            Modes::Auto { .. } => (32.0 * dmax).min(table_modes(&grid, settings.modes) as f64),
        };
        let gm = 1.1 * modes.min(4.0 * dmax);
        let product = cost::transforms(gm, 4.0 * gm);
        crate::solvers::constrained::weighted_route_seconds(
            grid.len(),
            box_only,
            settings.constraints.budget_l1.is_some() || settings.constraints.budget_l2.is_some(),
            product,
        )
    } else {
        crate::solvers::constrained::route_seconds(
            grid.len(),
            box_only,
            settings.constraints.budget_l1.is_none() || settings.constraints.budget_l2.is_none(),
            settings.constraints.budget_l1.is_some() || settings.constraints.budget_l2.is_some(),
        )
    };
    core + constrained
}

/// The estimate of a design: [`design_bytes`] and [`design_seconds`].
pub(crate) fn design_estimate(
    target: &Target,
    settings: &DesignSettings,
    grid: PatchGrid,
) -> crate::resources::Estimate {
    crate::resources::Estimate {
        bytes: design_bytes(target, settings, grid),
        seconds: design_seconds(target, settings, grid),
    }
}

/// The most modes a spectral design with this mode choice reads of its target: what its
/// coefficient table is built for.
pub(crate) fn table_modes(grid: &PatchGrid, modes: Modes) -> usize {
    match modes {
        Modes::Fixed(m) => m,
        Modes::Auto { .. } => crate::problem::spectral::max_auto_modes(grid),
    }
}

/// Refuses a design whose memory or time estimate passes what the machine has or the
/// time limit allows; returns the estimate.
pub(crate) fn check_resources(
    target: &Target,
    settings: &DesignSettings,
) -> Result<crate::resources::Estimate> {
    let route = format!("a {} design", settings.method.name());
    if let Modes::Fixed(m) = settings.modes {
        // the mode count alone may be what does not fit: name it
        crate::resources::ensure_within(
            "modes",
            m,
            &|mm| {
                let mut s = settings.clone();
                s.modes = Modes::Fixed(mm);
                design_estimate(target, &s, settings.grid)
            },
            &route,
        )?;
    }
    let (nx, ny) = (settings.grid.nx, settings.grid.ny);
    let scaled =
        |d: usize| PatchGrid::new(d, (d * ny).div_ceil(nx).max(1)).with_fill(settings.grid.fill);
    crate::resources::ensure_within(
        "resolution",
        nx,
        &|d| design_estimate(target, settings, scaled(d)),
        &route,
    )?;
    Ok(design_estimate(target, settings, settings.grid))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::constraints::Constraints;
    use crate::solvers::solve::Method;

    /// The refusals bisect on the estimates for the largest resolution that fits: each
    /// must grow with the resolution, for every method and target kind.
    #[test]
    fn estimates_grow_with_the_resolution() {
        let image = Target::from_pixels(
            300,
            200,
            (0..60_000).map(|i| (i % 7) as f64 / 7.0).collect(),
        )
        .unwrap();
        for target in [Target::Bump, image] {
            for method in Method::ALL {
                for (weighted, budget) in [(false, false), (true, false), (false, true)] {
                    let settings = DesignSettings {
                        method,
                        weight: weighted.then(|| {
                            crate::problem::weights::Weight::from_pixels(4, 4, vec![1.0; 16])
                                .unwrap()
                        }),
                        constraints: Constraints {
                            neighbour_max: weighted.then_some(1.0),
                            budget_l2: budget.then_some(10.0),
                            ..Constraints::default()
                        },
                        ..DesignSettings::default()
                    };
                    let mut last = crate::resources::Estimate::default();
                    for d in 2..160 {
                        let e = design_estimate(&target, &settings, PatchGrid::square(d));
                        assert!(e.bytes.is_finite() && e.seconds.is_finite());
                        assert!(
                            e.bytes >= last.bytes && e.seconds >= last.seconds,
                            "{method:?} weighted {weighted} at D = {d}: {e:?} after {last:?}"
                        );
                        last = e;
                    }
                }
            }
        }
    }
}
