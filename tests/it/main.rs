//! The integration tests, one binary: the CLI, the paper's figures, invariants, the golden
//! regression suite, scenes, sweeps, studies and the spectral design.

mod axisym;
mod cli;
mod common;
mod constraints;
mod fill;
mod folders;
mod fuzz;
mod hardware;
mod house;
mod invariants;
mod io;
mod limits;
mod memory;
mod methods;
mod paper_fig3;
mod paper_fig5;
mod regression;
mod robust;
mod scene;
mod scene_time;
mod spectral;
mod stability;
mod sweep;
mod targets;
mod time;
