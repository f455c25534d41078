//! The flag groups several subcommands share, and the parsers of the global limits.

use eoshape::{Method, TargetOptions};
use std::path::PathBuf;

/// The values of `--method`: every method by its name, listed in `--help` and in the
/// one-line error for any other word.
pub(crate) fn method_parser() -> impl clap::builder::TypedValueParser<Value = Method> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(Method::ALL.map(|m| m.name()))
        .try_map(|s| s.parse::<Method>())
}

/// The values of `--qp-route`: `auto`, `dense` or `splitting`, listed in `--help`.
pub(crate) fn route_parser() -> impl clap::builder::TypedValueParser<Value = eoshape::RouteChoice> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(["auto", "dense", "splitting"])
        .try_map(|s| s.parse::<eoshape::RouteChoice>())
}

/// `4096`, `1.5e9`, `512M`, `8G`: bytes, with an optional power-of-1024 suffix.
pub(crate) fn parse_bytes(s: &str) -> std::result::Result<f64, String> {
    eoshape::parse_bytes(s).map_err(|e| e.to_string())
}

pub(crate) fn parse_seconds(s: &str) -> std::result::Result<f64, String> {
    eoshape::parse_seconds(s).map_err(|e| e.to_string())
}

/// A comma list of finite numbers (`0,1e-3,1,10`): one
/// flag's value, parsed by clap.
#[derive(Clone, Debug)]
pub(crate) struct Numbers(pub(crate) Vec<f64>);

impl std::str::FromStr for Numbers {
    type Err = eoshape::Error;
    fn from_str(s: &str) -> eoshape::Result<Numbers> {
        eoshape::parse_numbers(s, "number").map(Numbers)
    }
}

/// Resolutions `4,6,8`, `2..32` or `2..32:2` (`eoshape::parse_resolutions`): one flag's
/// value, parsed by clap.
#[derive(Clone, Debug)]
pub(crate) struct Resolutions(pub(crate) Vec<usize>);

impl std::str::FromStr for Resolutions {
    type Err = eoshape::Error;
    fn from_str(s: &str) -> eoshape::Result<Resolutions> {
        eoshape::parse_resolutions(s).map(Resolutions)
    }
}

/// How a target file is read.
#[derive(clap::Args, Clone, Copy)]
pub(crate) struct ReadArgs {
    /// Image targets: target = luminance instead of 1 - luminance.
    #[arg(long)]
    pub(crate) invert: bool,
    /// Array targets (.npy, .npz, .csv): row 0 is the top edge, as in an image (arrays are
    /// read with row 0 at y = 0).
    #[arg(long)]
    pub(crate) flip_y: bool,
}

impl ReadArgs {
    pub(crate) fn options(self) -> TargetOptions {
        TargetOptions::default()
            .invert(self.invert)
            .flip_y(self.flip_y)
    }
}

/// The hardware's limits on a plain (dimensionless) design.
#[derive(clap::Args)]
pub(crate) struct LimitArgs {
    /// Lower bound on every amplitude.
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) amplitude_min: Option<f64>,
    /// Upper bound on every amplitude; alone, |a_i| <= A.
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) amplitude_max: Option<f64>,
    /// |a_i - a_j| <= this over edge-adjacent patches (in x and in y).
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) neighbour_max: Option<f64>,
    /// The neighbour limit also binds diagonal pairs.
    #[arg(long)]
    pub(crate) neighbour_diagonal: bool,
    /// sum |a_i| <= P.
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) budget_l1: Option<f64>,
    /// sum a_i^2 <= P.
    #[arg(long, allow_negative_numbers = true)]
    pub(crate) budget_l2: Option<f64>,
    /// A patch stuck at a value: `row,col,value` (amplitudes.csv layout, row 0 at the top);
    /// repeatable.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) stuck: Vec<String>,
    /// Patches wired together: `row,col:row,col:...`; repeatable.
    #[arg(long)]
    pub(crate) tie: Vec<String>,
    /// Where the error counts: an image read like targets (black = weight 1, white =
    /// weight 0, don't care) or an array (.npy, .npz, .csv) of non-negative weights.
    #[arg(long)]
    pub(crate) weight: Option<PathBuf>,
    /// The weight where --weight is zero (an image's white) instead of 0: a scalar weight
    /// outside a mask.
    #[arg(long, requires = "weight", allow_hyphen_values = true)]
    pub(crate) weight_outside: Option<f64>,
}

impl LimitArgs {
    pub(crate) fn constraints(&self) -> eoshape::Result<eoshape::Constraints> {
        Ok(eoshape::Constraints::default()
            .amplitude_min(self.amplitude_min)
            .amplitude_max(self.amplitude_max)
            .neighbour_max(self.neighbour_max)
            .neighbour_diagonal(self.neighbour_diagonal)
            .budget_l1(self.budget_l1)
            .budget_l2(self.budget_l2)
            .stuck(
                self.stuck
                    .iter()
                    .map(|s| eoshape::parse_stuck(s))
                    .collect::<eoshape::Result<_>>()?,
            )
            .tied(
                self.tie
                    .iter()
                    .map(|s| eoshape::parse_tie(s))
                    .collect::<eoshape::Result<_>>()?,
            ))
    }
}

/// The flags of a design in time (`design --frames` / `--velocity`).
#[derive(clap::Args)]
pub(crate) struct TimeDesign {
    /// Design in time: one target per frame (a comma list of images or arrays, or a folder
    /// whose PNG or NPY files are taken in name order); writes drive.csv.
    #[arg(long)]
    pub(crate) frames: Option<String>,
    /// Design in time of TARGET moving at `vx,vy` (membrane units per unit time; m/s with
    /// --scene, whose own target moves when TARGET is absent), with --frame-count frames.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) velocity: Option<Numbers>,
    /// Number of frames of a moving target.
    #[arg(long)]
    pub(crate) frame_count: Option<usize>,
    /// Frames at dt, 2 dt, ... (or give --frame-times); seconds with --scene.
    #[arg(long)]
    pub(crate) frame_interval: Option<f64>,
    /// Frame times `t1,t2,...` (increasing, positive); seconds with --scene.
    #[arg(long)]
    pub(crate) frame_times: Option<Numbers>,
    /// One weight per frame, comma separated.
    #[arg(long)]
    pub(crate) frame_weights: Option<Numbers>,
    /// The drive repeats with the period of the last frame time; frames are read in
    /// the periodic steady state.
    #[arg(long)]
    pub(crate) periodic: bool,
}

impl TimeDesign {
    /// A design in time was asked for.
    pub(crate) fn starts(&self) -> bool {
        self.frames.is_some() || self.velocity.is_some()
    }

    /// Any of its flags was given.
    pub(crate) fn any(&self) -> bool {
        self.starts()
            || self.frame_count.is_some()
            || self.frame_interval.is_some()
            || self.frame_times.is_some()
            || self.frame_weights.is_some()
            || self.periodic
    }
}
