//! The vehicle's state and a reference sample as Python sees them: SI units, positions and velocities in the
//! inertial NWU frame (z up, z = 0 the ground), angular rates in the body FLU frame, the attitude a unit quaternion
//! (w, x, y, z) rotating body into inertial, the paper's Z-Y-X Euler angles beside it.

use numpy::PyArray1;
use pyo3::prelude::*;

use supertwist::model::State;
use supertwist::reference::Sample;

/// The 17 columns of a state row (`Batch.states`): position (m), velocity (m/s), the attitude quaternion, body
/// rates (rad/s) and rotor speeds (rad/s).
pub const STATE_COLUMNS: [&str; 17] = [
    "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "qw", "qx", "qy", "qz", "p_rad_s", "q_rad_s", "r_rad_s",
    "w1_rad_s", "w2_rad_s", "w3_rad_s", "w4_rad_s",
];

/// A state as its row of [`STATE_COLUMNS`].
pub fn row(s: &State) -> [f64; 17] {
    let q = crate::quaternion(s);
    [
        s.position.x,
        s.position.y,
        s.position.z,
        s.velocity.x,
        s.velocity.y,
        s.velocity.z,
        q[0],
        q[1],
        q[2],
        q[3],
        s.body_rates.x,
        s.body_rates.y,
        s.body_rates.z,
        s.rotor_speeds[0],
        s.rotor_speeds[1],
        s.rotor_speeds[2],
        s.rotor_speeds[3],
    ]
}

/// A vehicle's state at one instant (SI units; inertial NWU frame, z up; body FLU rates).
#[pyclass(name = "State", module = "supertwist", frozen)]
#[derive(Clone)]
pub struct PyState {
    pub(crate) state: State,
}

#[pymethods]
impl PyState {
    /// Position (x, y, z) in m, inertial NWU (z up, z = 0 the ground).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.state.position.as_slice())
    }

    /// Velocity in m/s, inertial NWU.
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.state.velocity.as_slice())
    }

    /// Attitude as the unit quaternion (w, x, y, z) rotating the body (FLU) frame into the inertial (NWU) one.
    #[getter]
    fn attitude<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &crate::quaternion(&self.state))
    }

    /// Attitude as the paper's Z-Y-X Euler angles (roll φ, pitch θ, yaw ψ) in rad; ψ is not wrapped.
    #[getter]
    fn euler<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.state.euler.as_slice())
    }

    /// Body angular rates (p, q, r) in rad/s, body FLU.
    #[getter]
    fn rates<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.state.body_rates.as_slice())
    }

    /// Rotor speeds ω1..ω4 in rad/s (the airframe's rotor numbering).
    #[getter]
    fn rotor_speeds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.state.rotor_speeds)
    }

    /// The state as one row of `supertwist.STATE_COLUMNS` (17 values).
    fn to_array<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &row(&self.state))
    }

    fn __repr__(&self) -> String {
        let s = &self.state;
        format!(
            "State(position=[{:.4}, {:.4}, {:.4}] m, velocity=[{:.4}, {:.4}, {:.4}] m/s, euler=[{:.4}, {:.4}, {:.4}] rad)",
            s.position.x,
            s.position.y,
            s.position.z,
            s.velocity.x,
            s.velocity.y,
            s.velocity.z,
            s.euler.x,
            s.euler.y,
            s.euler.z
        )
    }
}

/// What the vehicle is asked to do at one instant: position, velocity and acceleration (inertial NWU, SI) and yaw
/// with its rates.
#[pyclass(name = "Reference", module = "supertwist", frozen)]
#[derive(Clone)]
pub struct PyReference {
    pub(crate) sample: Sample,
}

#[pymethods]
impl PyReference {
    /// Desired position (m).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.sample.position.as_slice())
    }

    /// Desired velocity (m/s).
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.sample.velocity.as_slice())
    }

    /// Desired acceleration (m/s²).
    #[getter]
    fn acceleration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.sample.acceleration.as_slice())
    }

    /// Desired yaw ψ (rad), not wrapped.
    #[getter]
    fn yaw(&self) -> f64 {
        self.sample.yaw
    }

    /// Desired yaw rate (rad/s).
    #[getter]
    fn yaw_rate(&self) -> f64 {
        self.sample.yaw_rate
    }

    fn __repr__(&self) -> String {
        let p = &self.sample.position;
        format!("Reference(position=[{:.4}, {:.4}, {:.4}] m, yaw={:.4} rad)", p.x, p.y, p.z, self.sample.yaw)
    }
}
