//! Builders for the settings structs. They are `#[non_exhaustive]` (a field added later
//! breaks no caller), so outside the crate a setting is built from its `Default` and then
//! either assigned field by field or chained:
//! `DesignSettings::default().grid(PatchGrid::square(16)).lambda(1.0)`.
//! Every setter takes the field's own type and sets that field alone; validation stays
//! where the settings are used.

macro_rules! setters {
    ($ty:ident { $($field:ident : $t:ty),* $(,)? }) => {
        impl crate::$ty {
            $(
                #[doc = concat!("These settings with `", stringify!($field), "` set to `value` (the field says what it means).")]
                #[must_use]
                pub fn $field(mut self, value: $t) -> Self {
                    self.$field = value;
                    self
                }
            )*
        }
    };
}

use crate::{Forcing, Membrane, Method, Modes, PatchGrid, RouteChoice, Weight};

setters!(DesignSettings {
    grid: PatchGrid,
    modes: Modes,
    lambda: f64,
    time: Option<f64>,
    method: Method,
    membrane: Membrane,
    render_points: Option<usize>,
    ridge: Option<f64>,
    constraints: crate::Constraints,
    weight: Option<Weight>,
    qp: crate::BoundedSettings,
});

setters!(ForwardSettings {
    lambda: f64,
    time: Option<f64>,
    modes: Option<usize>,
    grid: usize,
    membrane: Membrane,
});

setters!(TargetOptions {
    invert: bool,
    flip_y: bool,
});

setters!(BoundedSettings {
    active_set: bool,
    gap_rel: f64,
    route: RouteChoice,
    time_budget_s: f64,
});

setters!(SequenceSettings {
    grid: PatchGrid,
    modes: Modes,
    lambda: f64,
    membrane: Membrane,
    frame_times: Vec<f64>,
    weights: Option<Vec<f64>>,
    periodic: bool,
    render_points: Option<usize>,
});

setters!(SweepSettings {
    resolutions: Vec<usize>,
    modes: Vec<Modes>,
    lambdas: Vec<f64>,
    methods: Vec<Method>,
    time: Option<f64>,
    membrane: Membrane,
    fill: crate::Fill,
});

setters!(StabilitySettings {
    resolutions: Vec<usize>,
    lambdas: Vec<f64>,
    methods: Vec<Method>,
    excess_threshold: f64,
});

setters!(AxisymSettings {
    alpha: f64,
    beta: f64,
    nu: f64,
    radius: f64,
    forcing: Forcing,
    time: Option<f64>,
    tolerance: f64,
});

setters!(Limits {
    memory_bytes: Option<f64>,
    seconds: Option<f64>,
});

setters!(Constraints {
    amplitude_min: Option<f64>,
    amplitude_max: Option<f64>,
    neighbour_max: Option<f64>,
    neighbour_diagonal: bool,
    budget_l1: Option<f64>,
    budget_l2: Option<f64>,
    stuck: Vec<(usize, usize, f64)>,
    tied: Vec<Vec<[usize; 2]>>,
});
