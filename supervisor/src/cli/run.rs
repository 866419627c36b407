//! `supervisor run`: one run of the rig (`crate::run::execute`), its report printed as text or
//! JSON; the exit code is the report's.

use crate::exit::{self, Outcome, WithCode};
use crate::run::execute;
pub use crate::run::launch::Args;

pub fn run(a: Args) -> Outcome {
    let json = a.json;
    let (rep, _, out_dir) = execute(&a)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rep).code(exit::INTERNAL)?);
    } else {
        print!("{}", crate::output::present::text(&serde_json::to_value(&rep).code(exit::INTERNAL)?));
        println!("run folder: {}", out_dir.display());
    }
    Ok(rep.exit_code)
}
