//! The data-link-loss failsafe, as PX4's Commander has it: while armed, no HEARTBEAT from a ground station
//! (MAV_TYPE_GCS, on any link) for COM_DL_LOSS_T seconds of simulated time is a lost link, and NAV_DLL_ACT says what
//! the vehicle does: 0 nothing (PX4's default), 1 hold (AUTO.LOITER), 2 return (AUTO.RTL), 3 land (AUTO.LAND).
//! PX4's 5 (terminate) and 6 (disarm) are not offered: the parameter refuses them.
//!
//! As in PX4 (`Commander::dataLinkCheck`): a vehicle that has never heard a ground station has no link to lose (a
//! headless mission flies on); the action is taken once per loss; a link that comes back is reported but does not
//! switch the mode back.

use super::{Event, FlightMode, Vehicle};

/// The data link's state: when a ground station was last heard, and whether the link counts as lost.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct DataLink {
    /// Simulated time of the last GCS HEARTBEAT (s); `None` until the first.
    last_gcs_s: Option<f64>,
    /// The link timed out and has not come back.
    lost: bool,
}

impl Vehicle {
    /// A ground station's HEARTBEAT arrived (on any link).
    pub fn gcs_heartbeat(&mut self) {
        self.datalink.last_gcs_s = Some(self.time_s());
        if self.datalink.lost {
            self.datalink.lost = false;
            self.events.push(Event::Failsafe("data link regained".into()));
        }
    }

    /// True while the data link counts as lost.
    pub fn datalink_lost(&self) -> bool {
        self.datalink.lost
    }

    /// Once per control tick: declares the link lost after COM_DL_LOSS_T of silence and acts per NAV_DLL_ACT.
    pub(super) fn datalink_logic(&mut self, t: f64) {
        let Some(last) = self.datalink.last_gcs_s else { return };
        let timeout = self.every_tick.dl_loss_s;
        if self.datalink.lost || t - last <= timeout {
            return;
        }
        self.datalink.lost = true;
        if !self.armed {
            return;
        }
        let action = self.params.get("NAV_DLL_ACT") as i32;
        let what = match action {
            1 => "hold",
            2 => "return",
            3 => "land",
            _ => {
                self.events.push(Event::Failsafe("data link lost (NAV_DLL_ACT 0: no action)".into()));
                return;
            }
        };
        let result = match action {
            1 if self.mode != FlightMode::Loiter => self.hold(),
            2 if self.mode != FlightMode::Rtl => self.rtl(),
            3 if self.mode != FlightMode::Land => self.land(),
            _ => Ok(()),
        };
        match result {
            Ok(()) => self.events.push(Event::Failsafe(format!("data link lost: {what}"))),
            Err(e) => self.events.push(Event::Failsafe(format!("data link lost: {what} refused ({e})"))),
        }
    }
}
