//! The paper's plant and its four controllers as FMI 2.0 co-simulation FMUs, built from this
//! project's own code (`common`): [`vars`] (the variables, one table per model), [`model`] (the
//! models, stepped as `supervisor simulate` steps them), [`api`] (the FMI 2.0 C API, the
//! cdylib's exported symbols) and [`describe`] (modelDescription.xml). `supervisor fmu export`
//! packages the .fmu (docs/fmu.md). Knows `common` only.

pub mod api;
pub mod describe;
pub mod model;
pub mod vars;

#[cfg(test)]
mod tests;
