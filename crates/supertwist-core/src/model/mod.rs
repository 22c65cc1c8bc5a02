//! The quadcopter plant: airframe parameters with units, the Newton–Euler dynamics of the paper's eqs. (1)–(5) as
//! corrected in the project's errata, the rotor mixer of eq. (5), motor lag and limits, and a fixed-step RK4
//! integrator with ground contact.
//!
//! # Frames and rotor numbering
//!
//! The inertial frame is the paper's: x north, y west, z up (NWU). The body frame is x forward, y left, z up (FLU).
//! Euler angles are Z-Y-X (ψ about z, then θ about the new y, then φ about the new x), so the rotation from body to
//! inertial is the paper's eq. (1). A positive roll φ lowers the right side; a positive pitch θ tilts the thrust
//! towards +x (the nose goes down in this z-up frame, accelerating the vehicle forward, as eq. (4) shows); a positive
//! yaw ψ turns the nose from north towards west (counter-clockwise seen from above).
//!
//! The rotors are numbered as eq. (5) implies (a "+" layout): rotor 1 on the nose (+x), rotor 2 on the right (−y),
//! rotor 3 at the tail (−x), rotor 4 on the left (+y), each at distance `arm_m` from the centre of gravity. The
//! reaction torques in eq. (5), `U_ψ = k_M (−ω₁² + ω₂² − ω₃² + ω₄²)`, mean rotors 1 and 3 spin counter-clockwise seen
//! from above (angular momentum +z) and rotors 2 and 4 clockwise (−z). The rotors' total angular momentum is therefore
//! `h = I_r (ω₁ − ω₂ + ω₃ − ω₄) e_z = −I_r ω̄ e_z` with the paper's `ω̄ = −ω₁ + ω₂ − ω₃ + ω₄`.

mod airframe;
mod allocation;
pub mod atmosphere;
mod dynamics;
pub mod measure;

pub use airframe::{Actuators, Airframe};
pub use allocation::{mix, mix_inverse, mix_saturated};
pub use dynamics::{Env, GEAR_HZ, GEAR_SPAN_OF_ARM, Plant, State, euler_rates, rotation_body_to_inertial};
