//! Placeholder until the real controller lands: holds thrust at hover.

use crate::model::{Airframe, State};
use crate::reference::Sample;

use super::common::Limits;
use super::gains::FuzzyGains;
use super::{ControlOutput, Controller, ControllerKind};

/// (being written)
#[derive(Debug, Clone)]
pub struct It2Fuzzy {
    hover: f64,
}

impl It2Fuzzy {
    /// (being written)
    pub fn new(airframe: &Airframe, _g: &FuzzyGains, _limits: &Limits) -> Self {
        It2Fuzzy { hover: airframe.mass_kg * airframe.gravity_m_s2 }
    }
}

impl Controller for It2Fuzzy {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pid
    }
    fn reset(&mut self) {}
    fn update(&mut self, _x: &State, r: &Sample, _dt: f64) -> ControlOutput {
        ControlOutput { u: [self.hover, 0.0, 0.0, 0.0], sliding: [f64::NAN; 6], attitude_target: nalgebra::Vector3::new(0.0, 0.0, r.yaw) }
    }
}
