//! Tests, not just runs: the suite format ([`suite`]), what each mode records ([`catalogue`],
//! [`metrics`]), the evaluation of a case's criteria on what a run recorded ([`eval`]), and the
//! verdict as JUnit XML ([`junit`]). Pure: it reads the data handed to it, never iceoryx2, never
//! a clock. `supervisor test` and `supervisor check` are its shell; reading a run folder's
//! signals is the supervisor's `runfile`.

pub mod catalogue;
pub mod eval;
pub mod junit;
pub mod load;
pub mod metrics;
pub mod suite;

pub use eval::{evaluate, overall, Event, Judgement, Lost, Recording, Signal, Verdict};
pub use load::{load, load_with};
pub use suite::{Bound, Case, Criterion, Direction, Expect, Mode, Problem, Suite, SuiteError};

#[cfg(test)]
mod tests;
