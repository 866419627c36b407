//! What a run leaves: the report ([`report`]) and its terminal text ([`present`]), the result
//! records and trace CSV ([`results`]), the contract violations ([`violations`]), plots
//! ([`plots`]), the run folder ([`folder`]) and run.mcap, written while the run goes ([`mcap`]).

pub mod folder;
pub mod font;
pub mod html;
pub mod mcap;
pub mod mcap_msgs;
pub mod partial;
pub mod plots;
pub mod present;
pub mod report;
pub mod results;
pub mod verdict;
pub mod violations;
