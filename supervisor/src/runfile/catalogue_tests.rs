//! `verdict::catalogue` is what a suite may name; these check it against what this build
//! writes, so that the two cannot drift apart: every field of every MCAP message of ours, the
//! status beat's period.

use crate::output::mcap_msgs::{DriveMsg, StateMsg, StatusMsg, TimingMsg, TorqueMsg, TrackingMsg};
use crate::runfile::mcap::own;
use verdict::catalogue::{self, topic};
use verdict::Mode;

fn fields<T: foxglove::Encode>() -> Vec<String> {
    own::<T>().unwrap().desc.fields().map(|f| f.name().to_string()).collect()
}

#[test]
fn the_catalogue_has_every_field_of_every_message_the_rig_records_and_no_other() {
    let rig = [
        ("/wmr/state", fields::<StateMsg>()),
        ("/wmr/torque", fields::<TorqueMsg>()),
        ("/wmr/tracking", fields::<TrackingMsg>()),
        ("/wmr/timing", fields::<TimingMsg>()),
        ("/wmr/status/plant", fields::<StatusMsg>()),
        ("/wmr/status/controller", fields::<StatusMsg>()),
        ("/wmr/drive", fields::<DriveMsg>()),
    ];
    for mode in [Mode::Lockstep, Mode::Rt, Mode::Bench] {
        assert_eq!(catalogue::topics(mode).len(), rig.len());
        for (name, f) in &rig {
            let t = topic(mode, name).unwrap_or_else(|| panic!("{name} not in {mode:?}'s catalogue"));
            assert_eq!(t.fields, f.as_slice(), "{name}");
        }
    }
    // SIL's topics are the trace's, a subset of the rig's fields
    for t in catalogue::topics(Mode::Sil) {
        let rig_t = topic(Mode::Rt, t.name).unwrap();
        assert!(t.fields.iter().all(|f| rig_t.fields.contains(f)), "{}", t.name);
    }
}

#[test]
fn the_status_period_is_the_contracts_heartbeat() {
    let beat_s = contract::timing::HEARTBEAT_PERIOD_NS as f64 / 1e9;
    assert_eq!(catalogue::STATUS_PERIOD_S, beat_s);
}
