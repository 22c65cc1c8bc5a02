//! Placeholder until the real controller lands: holds thrust at hover.

use crate::model::{Airframe, State};
use crate::reference::Sample;

use super::common::Limits;
use super::gains::PidGains;
use super::{ControlOutput, Controller, ControllerKind};

/// (being written)
#[derive(Debug, Clone)]
pub struct Pid {
    hover: f64,
}

impl Pid {
    /// (being written)
    pub fn new(airframe: &Airframe, _g: &PidGains, _limits: &Limits) -> Self {
        Pid { hover: airframe.mass_kg * airframe.gravity_m_s2 }
    }
}

impl Controller for Pid {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pid
    }
    fn reset(&mut self) {}
    fn update(&mut self, _x: &State, r: &Sample, _dt: f64) -> ControlOutput {
        ControlOutput { u: [self.hover, 0.0, 0.0, 0.0], sliding: [f64::NAN; 6], attitude_target: nalgebra::Vector3::new(0.0, 0.0, r.yaw) }
    }
}
