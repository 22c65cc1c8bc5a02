//! Rigid-body dynamics (eq. (3)) and the fixed-step RK4 integrator; the mixer of eq. (5) and the allocation of a
//! command that does not fit are [`mix`], [`mix_inverse`] and [`mix_saturated`].

use nalgebra::{Matrix3, Vector3};

use super::{Actuators, Airframe, mix, mix_inverse, mix_saturated};

/// Where the landing gear's feet stand, as a fraction of the arm l either side of the rotors' centre
/// (`Plant::gear_torque`): the x500's legs stand about 12 cm out, half its 0.246 m arm.
pub const GEAR_SPAN_OF_ARM: f64 = 0.5;

/// The natural frequency of the landing gear's roll and pitch compliance (Hz), critically damped: stiff enough that
/// the x500 stands within half a degree of level under the 3 cm centre-of-gravity offset of the robustness campaign
/// (its thrust's moment, 0.6 N m just before it lifts, over I ω² = 86 N m/rad), soft enough for a 1 kHz RK4 step
/// (ω h = 0.06).
pub const GEAR_HZ: f64 = 10.0;

/// The plant's state. Positions and velocities are inertial (NWU, z up); angular rates are in the body frame (FLU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// ξ = (x, y, z) (m).
    pub position: Vector3<f64>,
    /// ξ̇ (m/s).
    pub velocity: Vector3<f64>,
    /// η = (φ, θ, ψ), Z-Y-X Euler angles (rad). ψ is not wrapped: it is integrated continuously.
    pub euler: Vector3<f64>,
    /// Ω = (Ω_x, Ω_y, Ω_z), body angular rates (rad/s).
    pub body_rates: Vector3<f64>,
    /// Actual rotor speeds ω₁…ω₄ (rad/s), numbered as in the module documentation.
    pub rotor_speeds: [f64; 4],
}

impl State {
    /// At rest at `position` with yaw `yaw`, rotors at `rotor_speed`.
    pub fn at_rest(position: Vector3<f64>, yaw: f64, rotor_speed: f64) -> Self {
        State {
            position,
            velocity: Vector3::zeros(),
            euler: Vector3::new(0.0, 0.0, yaw),
            body_rates: Vector3::zeros(),
            rotor_speeds: [rotor_speed; 4],
        }
    }

    /// Euler angle rates η̇ = R_r⁻¹ Ω (rad/s), the inverse of the paper's eq. (2).
    pub fn euler_rates(&self) -> Vector3<f64> {
        euler_rates(&self.euler, &self.body_rates)
    }

    /// The paper's signed rotor speed sum ω̄ = −ω₁ + ω₂ − ω₃ + ω₄ (rad/s).
    pub fn omega_bar(&self) -> f64 {
        let w = &self.rotor_speeds;
        -w[0] + w[1] - w[2] + w[3]
    }

    /// Angle between the body z axis and the vertical (rad).
    pub fn tilt(&self) -> f64 {
        (self.euler.x.cos() * self.euler.y.cos()).clamp(-1.0, 1.0).acos()
    }

    /// True when every component is a finite number.
    ///
    /// Asked of every plant step, so without a branch per component: `v · 0` is ±0 for a finite `v` and NaN for an
    /// infinite or NaN one, and a sum of zeros is zero.
    pub fn is_finite(&self) -> bool {
        let zeros = |v: &[f64]| v.iter().fold(0.0, |acc, v| acc + v * 0.0);
        zeros(self.position.as_slice())
            + zeros(self.velocity.as_slice())
            + zeros(self.euler.as_slice())
            + zeros(self.body_rates.as_slice())
            + zeros(&self.rotor_speeds)
            == 0.0
    }

    fn to_array(self) -> [f64; N] {
        let p = &self.position;
        let v = &self.velocity;
        let e = &self.euler;
        let o = &self.body_rates;
        let w = &self.rotor_speeds;
        [p.x, p.y, p.z, v.x, v.y, v.z, e.x, e.y, e.z, o.x, o.y, o.z, w[0], w[1], w[2], w[3]]
    }

    fn from_array(a: &[f64; N]) -> Self {
        State {
            position: Vector3::new(a[0], a[1], a[2]),
            velocity: Vector3::new(a[3], a[4], a[5]),
            euler: Vector3::new(a[6], a[7], a[8]),
            body_rates: Vector3::new(a[9], a[10], a[11]),
            rotor_speeds: [a[12], a[13], a[14], a[15]],
        }
    }
}

const N: usize = 16;

/// Rotation from body to inertial frame, the paper's eq. (1).
pub fn rotation_body_to_inertial(euler: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = euler.x.sin_cos();
    let (st, ct) = euler.y.sin_cos();
    let (sp, cp) = euler.z.sin_cos();
    Matrix3::new(
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
        ct * sp,
        sf * st * sp + cf * cp,
        cf * st * sp - sf * cp,
        -st,
        sf * ct,
        cf * ct,
    )
}

/// Euler angle rates from body rates, η̇ = R_r⁻¹ Ω, with R_r of eq. (2) (rad/s). Singular at θ = ±90°, which the
/// simulation treats as divergence.
pub fn euler_rates(euler: &Vector3<f64>, body_rates: &Vector3<f64>) -> Vector3<f64> {
    let (sf, cf) = euler.x.sin_cos();
    let (st, ct) = euler.y.sin_cos();
    let (p, q, r) = (body_rates.x, body_rates.y, body_rates.z);
    let a = q * sf + r * cf;
    Vector3::new(p + a * st / ct, q * cf - r * sf, a / ct)
}

/// What the world imposes on the plant over one step, beyond the commanded inputs. [`Env::NEUTRAL`] is the ideal
/// world: with it every formula below reduces, bit for bit, to the plant without a world (a factor of exactly 1 is
/// exact in IEEE arithmetic, and the additive terms are skipped rather than added as zeros, so no −0 turns into +0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Env {
    /// Velocity of the air at the vehicle, inertial NWU (m/s). Drag acts on the air-relative velocity ξ̇ − w.
    pub wind: Vector3<f64>,
    /// Each rotor's efficiency (1 = nominal, 0 = off): its thrust is e_i k_F ω_i² and its reaction torque
    /// e_i k_M ω_i² (a failed or damaged motor / propeller).
    pub motor_efficiency: [f64; 4],
    /// Factor on the highest rotor speed (≤ 1): the sagging battery voltage limits how fast the motors can spin.
    pub omega_max_factor: f64,
    /// Centre of gravity relative to the rotors' geometric centre, body FLU (m). The thrust then has a moment about
    /// the centre of gravity, τ = −r × (0, 0, U_z) = (−r_y U_z, r_x U_z, 0).
    pub cg_offset: Vector3<f64>,
    /// The mass flown when it differs from the airframe's (a payload picked up or dropped) (kg).
    pub mass_kg: Option<f64>,
    /// A matched disturbance in the input channel, (force along body z (N), torques about body x, y, z (N m)),
    /// added to what the rotors apply after the mixer and the actuator limits, at the centre of gravity (so the
    /// centre-of-gravity moment is the rotors' thrust's alone); the thrust part counts in the ground's lift test.
    /// Default zeros: none.
    pub input_disturbance: [f64; 4],
}

impl Env {
    /// The ideal world: no wind, every motor nominal, no voltage limit, the centre of gravity at the centre, no
    /// input disturbance.
    pub const NEUTRAL: Env = Env {
        wind: Vector3::new(0.0, 0.0, 0.0),
        motor_efficiency: [1.0; 4],
        omega_max_factor: 1.0,
        cg_offset: Vector3::new(0.0, 0.0, 0.0),
        mass_kg: None,
        input_disturbance: [0.0; 4],
    };
}

impl Default for Env {
    fn default() -> Self {
        Env::NEUTRAL
    }
}

/// The plant: an airframe and its integrator. Pure: `step` maps (state, input, dt) to the next state.
#[derive(Debug, Clone)]
pub struct Plant {
    airframe: Airframe,
    inertia: Vector3<f64>,
    inv_inertia: Vector3<f64>,
    inv_mass: f64,
}

/// What the integrator holds constant over one step.
#[derive(Clone, Copy)]
enum Drive {
    /// Forces and torques applied directly; rotor speeds (for the gyroscopic term) fixed.
    Direct { u: [f64; 4], omega_bar: f64 },
    /// Rotor speed commands (rad/s) and the motor time constants (up, down) (s).
    Rotors { cmd: [f64; 4], tau_up: f64, tau_down: f64 },
}

impl Plant {
    /// A plant for a validated airframe.
    pub fn new(airframe: Airframe) -> Self {
        let i = airframe.inertia_kg_m2;
        Plant {
            inertia: Vector3::new(i[0], i[1], i[2]),
            inv_inertia: Vector3::new(1.0 / i[0], 1.0 / i[1], 1.0 / i[2]),
            inv_mass: 1.0 / airframe.mass_kg,
            airframe,
        }
    }

    /// The airframe flown.
    pub fn airframe(&self) -> &Airframe {
        &self.airframe
    }

    /// Rotor speed commands (rad/s) for the control inputs `u`: with rotors, the inverse of eq. (5) desaturated
    /// into [0, ω_max] by [`mix_saturated`]; with ideal actuators, the speeds eq. (5) implies, clamped at 0 (they
    /// only feed the gyroscopic term).
    pub fn rotor_commands(&self, u: &[f64; 4]) -> [f64; 4] {
        self.rotor_commands_in(u, 1.0)
    }

    /// [`Plant::rotor_commands`] with the highest rotor speed scaled by `omega_max_factor` (a sagging battery).
    pub fn rotor_commands_in(&self, u: &[f64; 4], omega_max_factor: f64) -> [f64; 4] {
        match self.airframe.omega_max() {
            Some(w) => {
                let w = w * omega_max_factor;
                mix_saturated(&self.airframe, u, w * w).map(f64::sqrt)
            }
            None => mix_inverse(&self.airframe, u).map(|v| v.max(0.0).sqrt()),
        }
    }

    /// The control inputs the airframe actually applies in `state` for the command `u`: `u` itself with ideal
    /// actuators, eq. (5) of the current rotor speeds otherwise.
    pub fn applied_inputs(&self, state: &State, u: &[f64; 4]) -> [f64; 4] {
        self.applied_inputs_in(state, u, &Env::NEUTRAL)
    }

    /// [`Plant::applied_inputs`] in the world `env` (motor efficiencies applied).
    pub fn applied_inputs_in(&self, state: &State, u: &[f64; 4], env: &Env) -> [f64; 4] {
        let eff = &env.motor_efficiency;
        match self.airframe.actuators {
            Actuators::Ideal { .. } if *eff == [1.0; 4] => *u,
            Actuators::Ideal { .. } => {
                let w2 = mix_inverse(&self.airframe, u).map(|v| v.max(0.0));
                mix(&self.airframe, &[eff[0] * w2[0], eff[1] * w2[1], eff[2] * w2[2], eff[3] * w2[3]])
            }
            Actuators::Rotors { .. } => {
                let w2 = state.rotor_speeds.map(|w| w * w);
                mix(&self.airframe, &[eff[0] * w2[0], eff[1] * w2[1], eff[2] * w2[2], eff[3] * w2[3]])
            }
        }
    }

    /// The mass flown in `env` (kg).
    pub fn mass_in(&self, env: &Env) -> f64 {
        env.mass_kg.unwrap_or(self.airframe.mass_kg)
    }

    /// Advances `state` by `dt` seconds under the command `u` = (U_z, U_φ, U_θ, U_ψ) with one RK4 step, then applies
    /// ground contact (the ground is the plane z = 0).
    pub fn step(&self, state: &mut State, u: &[f64; 4], dt: f64) {
        self.step_in(state, u, dt, &Env::NEUTRAL);
    }

    /// [`Plant::step`] in the world `env`, held constant over the step.
    pub fn step_in(&self, state: &mut State, u: &[f64; 4], dt: f64, env: &Env) {
        let drive = match self.airframe.actuators {
            Actuators::Ideal { .. } => {
                let w = self.rotor_commands(u);
                state.rotor_speeds = w;
                let u = if env.motor_efficiency == [1.0; 4] { *u } else { self.applied_inputs_in(state, u, env) };
                Drive::Direct { u, omega_bar: -w[0] + w[1] - w[2] + w[3] }
            }
            Actuators::Rotors { tau_up_s, tau_down_s, .. } => Drive::Rotors {
                cmd: self.rotor_commands_in(u, env.omega_max_factor),
                tau_up: tau_up_s,
                tau_down: tau_down_s,
            },
        };
        let x0 = state.to_array();
        let k1 = self.derivative(&x0, drive, env);
        let k2 = self.derivative(&axpy(&x0, 0.5 * dt, &k1), drive, env);
        let k3 = self.derivative(&axpy(&x0, 0.5 * dt, &k2), drive, env);
        let k4 = self.derivative(&axpy(&x0, dt, &k3), drive, env);
        let mut x1 = [0.0; N];
        for i in 0..N {
            x1[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        *state = State::from_array(&x1);
        self.ground_contact(state, u, env);
    }

    /// Advances a crashed vehicle by `dt`: the motors are cut (the rotors stop), the body falls under gravity and
    /// drag (on the air-relative velocity) keeping its attitude, without rotating: a tumbling body's Euler angles
    /// would pass the Z-Y-X singularity at θ = ±90°, and how it tumbles does not matter to anyone listening. On the
    /// ground it comes to rest level, keeping its heading.
    pub fn fall(&self, state: &mut State, dt: f64, env: &Env) {
        let af = &self.airframe;
        state.rotor_speeds = [0.0; 4];
        state.body_rates = Vector3::zeros();
        let air = state.velocity - env.wind;
        let drag = Vector3::new(af.drag_kg_s[0] * air.x, af.drag_kg_s[1] * air.y, af.drag_kg_s[2] * air.z);
        let acc = -drag / self.mass_in(env) - Vector3::new(0.0, 0.0, af.gravity_m_s2);
        state.velocity += acc * dt;
        state.position += state.velocity * dt;
        if state.position.z <= 0.0 {
            state.position.z = 0.0;
            state.velocity = Vector3::zeros();
            state.euler.x = 0.0;
            state.euler.y = 0.0;
        }
    }

    /// The vehicle cannot sink through the ground. Touching it, it stops falling; resting on it (thrust not enough
    /// to lift), it is held still, keeping its heading, and its landing gear ([`Plant::gear_torque`], in the
    /// derivative) holds it level.
    fn ground_contact(&self, state: &mut State, u: &[f64; 4], env: &Env) {
        if state.position.z > 0.0 {
            return;
        }
        state.position.z = 0.0;
        if state.velocity.z < 0.0 {
            state.velocity.z = 0.0;
        }
        let mut thrust = self.applied_inputs_in(state, u, env)[0];
        if env.input_disturbance[0] != 0.0 {
            thrust += env.input_disturbance[0];
        }
        let lift = thrust * state.euler.x.cos() * state.euler.y.cos();
        if lift <= self.mass_in(env) * self.airframe.gravity_m_s2 {
            // Friction holds it in place and holds its heading; roll and pitch are the landing gear's
            // ([`Plant::gear_torque`]), so that a vehicle that tipped comes back level by turning, which its gyro
            // sees, rather than by a jump no sensor could.
            state.velocity = Vector3::zeros();
            state.body_rates.z = 0.0;
        }
    }

    /// The landing gear's torque on the body (N m) while the vehicle is on the ground (z ≤ 0): its feet hold it
    /// level with whatever part of the weight the rotors' lift `lift` (N) leaves them, and no more.
    ///
    /// The feet span ±[`GEAR_SPAN_OF_ARM`] × l about the rotors' centre, so about the centre of gravity (offset r)
    /// the ground's reaction N = m g − lift can act at body x in [−a − r_x, a − r_x] and y in [−a − r_y, a − r_y],
    /// and its torque τ = p × (0, 0, N) = (p_y N, −p_x N, 0) is bounded by those lever arms. Inside the bounds the
    /// gear is a stiff, critically damped spring on roll and pitch (natural frequency [`GEAR_HZ`]), standing for
    /// the legs' compliance; at a bound the vehicle tips about the feet on that side: with the centre of gravity
    /// off by r, once lift > m g (a − r)/a. With the rotors carrying the whole weight the gear does nothing.
    fn gear_torque(&self, euler: &Vector3<f64>, omega: &Vector3<f64>, lift: f64, env: &Env) -> Vector3<f64> {
        let af = &self.airframe;
        let n = self.mass_in(env) * af.gravity_m_s2 - lift;
        if n <= 0.0 {
            return Vector3::zeros();
        }
        let a = GEAR_SPAN_OF_ARM * af.arm_m;
        let r = &env.cg_offset;
        let w = std::f64::consts::TAU * GEAR_HZ;
        let spring = |i: f64, angle: f64, rate: f64| -i * w * (w * angle + 2.0 * rate);
        let tx = spring(self.inertia.x, euler.x, omega.x).clamp((-a - r.y) * n, (a - r.y) * n);
        let ty = spring(self.inertia.y, euler.y, omega.y).clamp((-a + r.x) * n, (a + r.x) * n);
        Vector3::new(tx, ty, 0.0)
    }

    /// The right-hand side of eq. (3) with the errata's corrections, plus the motor lag.
    fn derivative(&self, x: &[f64; N], drive: Drive, env: &Env) -> [f64; N] {
        let af = &self.airframe;
        let vel = Vector3::new(x[3], x[4], x[5]);
        let euler = Vector3::new(x[6], x[7], x[8]);
        let omega = Vector3::new(x[9], x[10], x[11]);
        let rotors = [x[12], x[13], x[14], x[15]];

        let (rotor_u, omega_bar, rotor_rates) = match drive {
            Drive::Direct { u, omega_bar } => (u, omega_bar, [0.0; 4]),
            Drive::Rotors { cmd, tau_up, tau_down } => {
                let mut rates = [0.0; 4];
                for i in 0..4 {
                    let err = cmd[i] - rotors[i];
                    rates[i] = err / if err >= 0.0 { tau_up } else { tau_down };
                }
                let e = &env.motor_efficiency;
                let w2 = [
                    e[0] * rotors[0] * rotors[0],
                    e[1] * rotors[1] * rotors[1],
                    e[2] * rotors[2] * rotors[2],
                    e[3] * rotors[3] * rotors[3],
                ];
                (mix(af, &w2), -rotors[0] + rotors[1] - rotors[2] + rotors[3], rates)
            }
        };

        // The matched input disturbance adds to the rotors' thrust and torques: it enters ṡ through the same gain
        // as U (the paper's eqs. (13)–(14)).
        let mut u = rotor_u;
        if env.input_disturbance != [0.0; 4] {
            for (u, d) in u.iter_mut().zip(env.input_disturbance) {
                *u += d;
            }
        }

        // Translation, eq. (3)/(4): m ξ̈ = R_t (0, 0, U_z) − m g e_z − k_d ⊙ ξ̇ (drag per inertial axis, errata 3).
        let [(sf, cf), (st, ct), (sp, cp)] = sin_cos3(&euler);
        // Third column of eq. (1); the y row is cφ sθ sψ − sφ cψ (errata 1; the paper prints sφ sψ).
        let thrust_dir = Vector3::new(cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct);
        // Drag acts on the velocity relative to the air (the wind's velocity w).
        let air = vel - env.wind;
        let drag = Vector3::new(af.drag_kg_s[0] * air.x, af.drag_kg_s[1] * air.y, af.drag_kg_s[2] * air.z);
        let inv_mass = env.mass_kg.map_or(self.inv_mass, |m| 1.0 / m);
        let acc = (thrust_dir * u[0] - drag) * inv_mass - Vector3::new(0.0, 0.0, af.gravity_m_s2);

        // Kinematics: η̇ = R_r⁻¹ Ω, eq. (2) inverted (not the small-angle approximation of Remark 2.2).
        let a = omega.y * sf + omega.z * cf;
        let eta_dot = Vector3::new(omega.x + a * st / ct, omega.y * cf - omega.z * sf, a / ct);

        // Rotation: I Ω̇ = τ − Ω × IΩ − Ω × h_r + τ_a, with the rotors' momentum h_r = −I_r ω̄ e_z (module docs) and
        // the friction torque τ_a = −k_a Ω|Ω| that opposes rates of either sign (errata 2).
        let i_omega = self.inertia.component_mul(&omega);
        let h_r = -af.rotor_inertia_kg_m2 * omega_bar;
        let gyro_rotor = Vector3::new(-omega.y * h_r, omega.x * h_r, 0.0);
        let friction = Vector3::new(
            -af.angular_drag[0] * omega.x * omega.x.abs(),
            -af.angular_drag[1] * omega.y * omega.y.abs(),
            -af.angular_drag[2] * omega.z * omega.z.abs(),
        );
        let mut torque = Vector3::new(u[1], u[2], u[3]) - omega.cross(&i_omega) + gyro_rotor + friction;
        if env.cg_offset != Vector3::zeros() {
            let r = &env.cg_offset;
            torque += Vector3::new(-r.y * rotor_u[0], r.x * rotor_u[0], 0.0);
        }
        if x[2] <= 0.0 {
            torque += self.gear_torque(&euler, &omega, u[0] * cf * ct, env);
        }
        let omega_dot = torque.component_mul(&self.inv_inertia);

        [
            vel.x,
            vel.y,
            vel.z,
            acc.x,
            acc.y,
            acc.z,
            eta_dot.x,
            eta_dot.y,
            eta_dot.z,
            omega_dot.x,
            omega_dot.y,
            omega_dot.z,
            rotor_rates[0],
            rotor_rates[1],
            rotor_rates[2],
            rotor_rates[3],
        ]
    }
}

/// (sin, cos) of each of the three angles, out of line so that each pair is one call of libm's `sincos`. Inlined into
/// [`Plant::derivative`], the compiler took one of the pairs as a `sin` and a `cos` call: about 50 instructions
/// more per derivative, eight derivatives a tick. `sincos` gives `sin`'s and `cos`'s bits (glibc computes both the
/// same way), so the flights are the same bytes.
#[inline(never)]
fn sin_cos3(e: &Vector3<f64>) -> [(f64, f64); 3] {
    [e.x.sin_cos(), e.y.sin_cos(), e.z.sin_cos()]
}

#[inline]
fn axpy(x: &[f64; N], h: f64, k: &[f64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    for i in 0..N {
        out[i] = x[i] + h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_is_finite_unless_one_component_is_infinite_or_nan() {
        let mut a = [1.0; N];
        a[4] = -3.5e307;
        a[7] = -0.0;
        a[13] = f64::MAX;
        assert!(State::from_array(&a).is_finite(), "large and negative-zero components are finite");
        for i in 0..N {
            for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
                let mut b = a;
                b[i] = bad;
                assert!(!State::from_array(&b).is_finite(), "component {i} = {bad}");
            }
        }
    }
}
