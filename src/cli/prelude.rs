//! What every file of the command line uses.

pub(crate) use super::args::*;
pub(crate) use super::output::*;
pub(crate) use anyhow::Result;
pub(crate) use eoshape::{
    ForwardSettings, Method, PatchGrid, PatchSet, ResolutionSpec, Scene, StabilitySettings,
    SweepSettings, Target,
};
pub(crate) use std::path::{Path, PathBuf};
pub(crate) use std::process::ExitCode;
