//! The hover-thrust estimator in the vehicle ([`super::super::hover_thrust`]): its parameters, what it is fed every
//! tick, and the estimate handed to the controller's thrust feed-forward.
//!
//! | name | unit | meaning | source of the name |
//! |---|---|---|---|
//! | MPC_THR_HOVER | normalised | hover thrust the estimator starts from, and the feed-forward with MPC_USE_HTE 0 | PX4 `mc_pos_control_params.c` |
//! | MPC_USE_HTE | bool | 1: the feed-forward flies the estimate once it is valid | PX4 `mc_pos_control_params.c` |
//! | HTE_HT_NOISE | normalised/s | process noise | PX4 `hover_thrust_estimator_params.yaml` |
//! | HTE_ACC_GATE | σ | innovation gate | PX4 `hover_thrust_estimator_params.yaml` |
//! | HTE_HT_ERR_INIT | normalised | initial 1σ | PX4 `hover_thrust_estimator_params.yaml` |
//!
//! Thrust is normalised by the airframe's largest collective thrust. MPC_THR_HOVER's default is the model's own
//! hover thrust (m g over the largest thrust, 0.59 on the x500; PX4's default is 0.5 for a generic airframe); while
//! it keeps that value and no estimate is valid, the controllers fly the model's mass exactly. PX4 clamps
//! MPC_THR_HOVER to [0.1, 0.8]; so does this table.

use super::super::hover_thrust::HoverThrustParams;
use super::super::params::{ParamKind, ParamStore, ParamValue};
use super::{LandedState, Vehicle};
use crate::model::Airframe;

/// The hover thrust of the model, normalised: m g / T_max.
pub(super) fn model_hover_fraction(airframe: &Airframe) -> f64 {
    airframe.mass_kg * airframe.gravity_m_s2 / airframe.thrust_max()
}

/// The estimator's parameters with their defaults for `airframe`.
pub(super) fn hover_params(airframe: &Airframe) -> Vec<ParamValue> {
    let p = |name, value: f64, min, max, doc| ParamValue {
        name,
        value: value as f32,
        min,
        max,
        kind: ParamKind::Real32,
        doc,
    };
    vec![
        p(
            "MPC_THR_HOVER",
            model_hover_fraction(airframe).clamp(0.1, 0.8),
            0.1,
            0.8,
            "hover thrust (fraction of the largest): the estimator's start, and the feed-forward without it",
        ),
        ParamValue {
            name: "MPC_USE_HTE",
            value: 1.0,
            min: 0.0,
            max: 1.0,
            kind: ParamKind::Int32,
            doc: "1: the thrust feed-forward flies the hover-thrust estimate once valid; 0: MPC_THR_HOVER",
        },
        p("HTE_HT_NOISE", 0.0036, 0.0001, 1.0, "hover-thrust estimator: process noise (normalised thrust/s)"),
        p("HTE_ACC_GATE", 3.0, 1.0, 10.0, "hover-thrust estimator: innovation gate (SD)"),
        p("HTE_HT_ERR_INIT", 0.1, 0.0, 1.0, "hover-thrust estimator: initial 1-sigma (normalised thrust)"),
    ]
}

/// The estimator's parameters as the store has them.
pub(super) fn read_hover_params(params: &ParamStore) -> HoverThrustParams {
    HoverThrustParams {
        hover: f64::from(params.get("MPC_THR_HOVER")),
        sigma_init: f64::from(params.get("HTE_HT_ERR_INIT")),
        process_noise: f64::from(params.get("HTE_HT_NOISE")),
        gate: f64::from(params.get("HTE_ACC_GATE")),
    }
}

/// How far above home the vehicle must be for the estimator to count it in the air (m; PX4's `dist_bottom > 1`).
const IN_AIR_HEIGHT_M: f64 = 1.0;

impl Vehicle {
    /// A parameter of the estimator was set: it takes the new values (MPC_THR_HOVER at its next reset, and in the
    /// feed-forward at once when MPC_USE_HTE is 0).
    pub(super) fn hover_params_changed(&mut self) {
        let p = read_hover_params(&self.params);
        self.hte.set_params(p);
    }

    /// After the plant moved: feeds the estimator and hands the controller the hover thrust to fly, when it
    /// changed.
    pub(super) fn hover_thrust_logic(&mut self, t: f64) {
        let thrust_max = self.airframe.airframe.thrust_max();
        let e = self.sim.estimate();
        let vertical = || self.sim.output().u[0] * e.euler.x.cos() * e.euler.y.cos() / thrust_max;
        let in_air = matches!(self.landed, LandedState::InAir | LandedState::Landing)
            && e.position.z - self.home.z > IN_AIR_HEIGHT_M;
        let vz = e.velocity.z;
        self.hte.update_with(t, self.armed, in_air, vz, vertical);
        let use_hte = self.every_tick.use_hte;
        let param = self.every_tick.thr_hover;
        let model = (model_hover_fraction(&self.airframe.airframe).clamp(0.1, 0.8) as f32) as f64;
        // With MPC_USE_HTE the last valid estimate stays in the feed-forward until a new one is valid, as PX4's
        // position controller keeps the last `hover_thrust_estimate` it was given; otherwise MPC_THR_HOVER, once it
        // differs from the model's or something else was flown.
        let wanted = match (use_hte, self.hte.estimate()) {
            (true, Some(h)) => Some(h),
            (true, None) if self.hover_applied.is_some() => self.hover_applied,
            _ if param != model || self.hover_applied.is_some() => Some(param),
            _ => None,
        };
        if let Some(h) = wanted
            && self.hover_applied != Some(h)
        {
            self.sim.controller_mut().set_hover_thrust(h * thrust_max);
            self.hover_applied = Some(h);
        }
    }

    /// The hover-thrust estimator.
    pub fn hover_thrust_estimator(&self) -> &super::super::hover_thrust::HoverThrustEstimator {
        &self.hte
    }

    /// The hover thrust the controller's feed-forward flies (normalised), and whether the estimator has a valid
    /// estimate (which the feed-forward flies when MPC_USE_HTE is 1).
    pub fn hover_thrust_in_force(&self) -> (f64, bool) {
        let model = model_hover_fraction(&self.airframe.airframe);
        (self.hover_applied.unwrap_or(model), self.hte.estimate().is_some())
    }
}
