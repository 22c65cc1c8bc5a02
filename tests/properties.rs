//! Property tests of the plant and of the control conventions, through the public API only.
//!
//! Frames as in `crates/supertwist-core/src/model/mod.rs`: inertial NWU (z up), body FLU, rotors 1 nose, 2 right, 3 tail, 4 left.

use std::path::Path;

use nalgebra::Vector3;
use proptest::prelude::*;
use supertwist::config::{AirframeFile, load_airframe};
use supertwist::control::{AxisSt, ControllerKind, Discretization, SuperTwist, Switching};
use supertwist::model::{Plant, State, mix, mix_inverse, mix_saturated};
use supertwist::reference::Sample;

fn airframe_file(name: &str) -> AirframeFile {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).join("sitl").join(name);
    load_airframe(&path).unwrap_or_else(|e| panic!("loading {}: {e}", path.display()))
}

fn paper() -> AirframeFile {
    airframe_file("paper.toml")
}

fn x500() -> AirframeFile {
    airframe_file("x500.toml")
}

/// Level, at rest at `position`, yaw 0, rotors at hover speed.
fn hover_state(plant: &Plant, position: Vector3<f64>) -> State {
    State::at_rest(position, 0.0, plant.airframe().hover_rotor_speed())
}

fn weight(plant: &Plant) -> f64 {
    plant.airframe().mass_kg * plant.airframe().gravity_m_s2
}

/// The 12 rigid-body components of a state (rotor speeds left out).
fn rigid(s: &State) -> [f64; 12] {
    let (p, v, e, o) = (&s.position, &s.velocity, &s.euler, &s.body_rates);
    [p.x, p.y, p.z, v.x, v.y, v.z, e.x, e.y, e.z, o.x, o.y, o.z]
}

fn bits(s: &State) -> Vec<u64> {
    rigid(s).iter().chain(s.rotor_speeds.iter()).map(|v| v.to_bits()).collect()
}

// ---------------------------------------------------------------------------------------------------------------
// 1. Hover
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn hover_thrust_at_level_attitude_gives_zero_acceleration() {
    let dt = 1e-3;
    for file in [paper(), x500()] {
        let plant = Plant::new(file.airframe);
        let mut state = hover_state(&plant, Vector3::new(0.0, 0.0, 2.0));
        let before = state;
        let u = [weight(&plant), 0.0, 0.0, 0.0];
        plant.step(&mut state, &u, dt);
        let acc = (state.velocity - before.velocity).norm() / dt;
        assert!(acc < 1e-9, "{}: |Δv|/dt = {acc:e} m/s² at hover", plant.airframe().name);
        let ang = state.body_rates.norm() / dt;
        assert!(ang < 1e-9, "{}: |ΔΩ|/dt = {ang:e} rad/s² at hover", plant.airframe().name);
    }
}

// ---------------------------------------------------------------------------------------------------------------
// 2. Mixer, eq. (5)
// ---------------------------------------------------------------------------------------------------------------

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-9 * scale
}

/// Squared rotor speed limit of the x500.
fn x500_w2_max(file: &AirframeFile) -> f64 {
    file.airframe.omega_max().expect("x500 has rotor limits").powi(2)
}

fn feasible(w2: &[f64; 4], w2_max: f64) -> bool {
    w2.iter().all(|&w| (0.0..=w2_max).contains(&w))
}

proptest! {
    #![proptest_config(ProptestConfig { failure_persistence: None, ..ProptestConfig::with_cases(64) })]

    #[test]
    fn mix_inverse_round_trips(
        uz in 0.5f64..40.0,
        tr in -2.0f64..2.0,
        tp in -2.0f64..2.0,
        ty in -0.5f64..0.5,
    ) {
        let u = [uz, tr, tp, ty];
        for file in [paper(), x500()] {
            let back = mix(&file.airframe, &mix_inverse(&file.airframe, &u));
            let scale = 1.0 + u.iter().map(|v| v.abs()).fold(0.0, f64::max);
            for i in 0..4 {
                prop_assert!(close(back[i], u[i], scale), "{}: u = {u:?}, mix(mix⁻¹(u)) = {back:?}", file.airframe.name);
            }
        }
    }

    #[test]
    fn mix_saturated_stays_within_limits(
        uz in -10.0f64..60.0,
        tr in -20.0f64..20.0,
        tp in -20.0f64..20.0,
        ty in -5.0f64..5.0,
    ) {
        let file = x500();
        let w2_max = x500_w2_max(&file);
        let w2 = mix_saturated(&file.airframe, &[uz, tr, tp, ty], w2_max);
        prop_assert!(feasible(&w2, w2_max), "u = {:?} gave ω² = {w2:?}", [uz, tr, tp, ty]);
    }

    /// A feasible command without yaw torque passes the desaturation unchanged.
    #[test]
    fn mix_saturated_keeps_feasible_roll_pitch_commands(
        uz in 5.0f64..30.0,
        tr in -1.5f64..1.5,
        tp in -1.5f64..1.5,
    ) {
        let file = x500();
        let w2_max = x500_w2_max(&file);
        let u = [uz, tr, tp, 0.0];
        let exact = mix_inverse(&file.airframe, &u);
        prop_assume!(feasible(&exact, w2_max));
        let sat = mix_saturated(&file.airframe, &u, w2_max);
        for i in 0..4 {
            prop_assert!(close(sat[i], exact[i], w2_max), "u = {u:?}: {sat:?} ≠ {exact:?}");
        }
    }

    /// Any feasible command passes the desaturation unchanged. (The thrust range is where the cut shows: above
    /// hover, with the most loaded rotor near ω_max.)
    #[test]
    fn mix_saturated_keeps_feasible_commands(
        uz in 22.0f64..32.0,
        tr in -1.0f64..1.0,
        tp in -1.0f64..1.0,
        ty in -0.05f64..0.05,
    ) {
        let file = x500();
        let w2_max = x500_w2_max(&file);
        let u = [uz, tr, tp, ty];
        let exact = mix_inverse(&file.airframe, &u);
        prop_assume!(feasible(&exact, w2_max));
        let sat = mix_saturated(&file.airframe, &u, w2_max);
        for i in 0..4 {
            prop_assert!(close(sat[i], exact[i], w2_max), "u = {u:?}: {sat:?} ≠ {exact:?}");
        }
    }

    /// The desaturation never raises the collective thrust to make room (PX4's airmode off): what the rotors give
    /// is at most what was asked, and at most what they can give.
    #[test]
    fn mix_saturated_never_raises_thrust(
        uz in 0.0f64..34.0,
        tr in -20.0f64..20.0,
        tp in -20.0f64..20.0,
        ty in -5.0f64..5.0,
    ) {
        let file = x500();
        let af = &file.airframe;
        let w2_max = x500_w2_max(&file);
        let u = [uz, tr, tp, ty];
        let sat = mix_saturated(af, &u, w2_max);
        let thrust = mix(af, &sat)[0];
        prop_assert!(thrust <= uz.min(af.thrust_max()) + 1e-9 * af.thrust_max(), "u = {u:?}: thrust {thrust} > {uz}");
    }
}

// ---------------------------------------------------------------------------------------------------------------
// 3. Signs of the torques
// ---------------------------------------------------------------------------------------------------------------

/// From hover (paper airframe, z = 5 m), applies the torque `torque` for 0.1 s, then holds hover thrust with no
/// torque for `coast` s. Returns the state after the torque and at the end.
fn torque_response(torque: [f64; 3], coast: f64) -> (State, State) {
    let plant = Plant::new(paper().airframe);
    let dt = 1e-3;
    let mg = weight(&plant);
    let mut state = hover_state(&plant, Vector3::new(0.0, 0.0, 5.0));
    let u = [mg, torque[0], torque[1], torque[2]];
    for _ in 0..100 {
        plant.step(&mut state, &u, dt);
    }
    let after_torque = state;
    for _ in 0..(coast / dt).round() as usize {
        plant.step(&mut state, &[mg, 0.0, 0.0, 0.0], dt);
    }
    (after_torque, state)
}

#[test]
fn positive_roll_torque_rolls_right_and_moves_towards_minus_y() {
    // FLU: a positive rotation about body x lowers the right (−y) side; the thrust then leans to −y.
    let (a, end) = torque_response([0.1, 0.0, 0.0], 1.0);
    assert!(a.body_rates.x > 0.0 && a.euler.x > 0.0, "after U_φ > 0: Ω_x = {}, φ = {}", a.body_rates.x, a.euler.x);
    assert!(a.body_rates.x.abs() > 100.0 * a.body_rates.y.abs().max(a.body_rates.z.abs()));
    assert!(end.euler.x > 0.0);
    assert!(end.velocity.y < 0.0 && end.position.y < 0.0, "rolled right but v_y = {}", end.velocity.y);
    assert!(end.velocity.y.abs() > 100.0 * end.velocity.x.abs());
}

#[test]
fn positive_pitch_torque_tilts_thrust_forward_and_moves_towards_plus_x() {
    // Positive θ is a positive rotation about body y (left). In this z-up FLU frame it tilts the thrust towards +x:
    // the nose goes down and the vehicle accelerates forward. The errata's "nose up" is the FRD (z-down) reading of
    // the same motion, mirrored; what the test pins is the rotation about body y and the resulting +x acceleration.
    let (a, end) = torque_response([0.0, 0.1, 0.0], 1.0);
    assert!(a.body_rates.y > 0.0 && a.euler.y > 0.0, "after U_θ > 0: Ω_y = {}, θ = {}", a.body_rates.y, a.euler.y);
    assert!(a.body_rates.y.abs() > 100.0 * a.body_rates.x.abs().max(a.body_rates.z.abs()));
    assert!(end.euler.y > 0.0);
    assert!(end.velocity.x > 0.0 && end.position.x > 0.0, "pitched but v_x = {}", end.velocity.x);
    assert!(end.velocity.x.abs() > 100.0 * end.velocity.y.abs());
}

#[test]
fn positive_yaw_torque_yaws_counter_clockwise_from_above() {
    let (a, end) = torque_response([0.0, 0.0, 0.1], 0.5);
    assert!(a.body_rates.z > 0.0 && a.euler_rates().z > 0.0, "after U_ψ > 0: Ω_z = {}", a.body_rates.z);
    assert!(end.euler.z > a.euler.z && a.euler.z > 0.0, "ψ: {} then {}", a.euler.z, end.euler.z);
    // Pure yaw leaves the vehicle level and in place.
    assert!(end.euler.x.abs() < 1e-9 && end.euler.y.abs() < 1e-9);
}

// ---------------------------------------------------------------------------------------------------------------
// 4. Free fall with linear drag
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn free_fall_matches_linear_drag_solution() {
    let plant = Plant::new(x500().airframe);
    let af = plant.airframe();
    let (m, g, k) = (af.mass_kg, af.gravity_m_s2, af.drag_kg_s[2]);
    let z0 = 100.0;
    let dt = 1e-3;
    let mut state = State::at_rest(Vector3::new(0.0, 0.0, z0), 0.0, 0.0);
    for _ in 0..1000 {
        plant.step(&mut state, &[0.0; 4], dt);
    }
    let t = 1.0;
    let v_terminal = m * g / k;
    let v = -v_terminal * (1.0 - (-k * t / m).exp());
    let z = z0 - v_terminal * (t - m / k * (1.0 - (-k * t / m).exp()));
    assert!((state.velocity.z - v).abs() < 1e-6, "v_z = {}, analytic {v}", state.velocity.z);
    assert!((state.position.z - z).abs() < 1e-6, "z = {}, analytic {z}", state.position.z);
    assert_eq!(state.velocity.x, 0.0);
    assert_eq!(state.velocity.y, 0.0);
    assert_eq!(state.rotor_speeds, [0.0; 4]);
}

// ---------------------------------------------------------------------------------------------------------------
// 5. Ground contact
// ---------------------------------------------------------------------------------------------------------------

#[test]
fn resting_on_the_ground_without_thrust_stays_put() {
    for file in [paper(), x500()] {
        let plant = Plant::new(file.airframe);
        let mut state = State::at_rest(Vector3::new(1.0, -2.0, 0.0), 0.3, 0.0);
        for _ in 0..1000 {
            plant.step(&mut state, &[0.0; 4], 1e-3);
            assert_eq!(state.position.z, 0.0, "{}", plant.airframe().name);
            assert_eq!(state.velocity, Vector3::zeros(), "{}", plant.airframe().name);
        }
        assert_eq!(state.position, Vector3::new(1.0, -2.0, 0.0));
        assert_eq!(state.euler, Vector3::new(0.0, 0.0, 0.3));
    }
}

#[test]
fn a_drop_never_goes_below_the_ground() {
    let plant = Plant::new(x500().airframe);
    let mut state = State::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0, 0.0);
    let mut landed = false;
    for _ in 0..2000 {
        plant.step(&mut state, &[0.0; 4], 1e-3);
        assert!(state.position.z >= 0.0, "z = {}", state.position.z);
        landed |= state.position.z == 0.0;
    }
    assert!(landed);
    assert_eq!(state.position.z, 0.0);
    assert_eq!(state.velocity, Vector3::zeros());
}

#[test]
fn a_vehicle_set_down_tilted_comes_level_by_turning_not_by_a_jump() {
    // The landing gear holds roll and pitch with a stiff damped spring (model/dynamics.rs, `gear_torque`): set down
    // at 0.2 rad, the x500 rotates back level within 0.2 s, through rates its gyro would see, and stays there.
    let plant = Plant::new(x500().airframe);
    let mut state = State::at_rest(Vector3::zeros(), 0.5, 0.0);
    state.euler.x = 0.2;
    state.euler.y = -0.1;
    let (mut peak_rate, mut biggest_step): (f64, f64) = (0.0, 0.0);
    for _ in 0..200 {
        let before = state.euler;
        plant.step(&mut state, &[0.0; 4], 1e-3);
        peak_rate = peak_rate.max(state.body_rates.x.abs());
        biggest_step = biggest_step.max((state.euler - before).xy().norm());
    }
    assert!(state.euler.x.abs() < 1e-3 && state.euler.y.abs() < 1e-3, "still tilted: {:?}", state.euler);
    assert!(peak_rate > 1.0, "it came level without turning (peak roll rate {peak_rate} rad/s)");
    assert!(biggest_step < 0.02, "a jump of {biggest_step} rad in one step");
    // The ground holds the body's yaw rate at zero; while tilted, the roll and pitch rates still move the Z-Y-X
    // yaw a little (ψ̇ = (q sin φ + r cos φ)/cos θ).
    assert!((state.euler.z - 0.5).abs() < 0.02, "heading {} from 0.5", state.euler.z);
    assert_eq!(state.position, Vector3::zeros());
}

#[test]
fn with_the_centre_of_gravity_off_the_gear_holds_it_until_the_lift_tips_it() {
    use supertwist::model::Env;
    // Centre of gravity 3 cm forward of the rotors' centre on the x500, whose feet stand at half its 0.246 m arm:
    // the ground holds the thrust's moment until the lift passes m g (a − r)/a, a = 0.123 m, then it tips (nose
    // down, positive pitch in FLU) about the front feet.
    let file = x500();
    let plant = Plant::new(file.airframe.clone());
    let env = Env { cg_offset: Vector3::new(0.03, 0.0, 0.0), ..Env::NEUTRAL };
    let mg = file.airframe.mass_kg * file.airframe.gravity_m_s2;
    let a = supertwist::model::GEAR_SPAN_OF_ARM * file.airframe.arm_m;
    let tip = mg * (a - 0.03) / a;
    let pitch_after = |lift: f64| {
        let mut state = State::at_rest(Vector3::zeros(), 0.0, 0.0);
        // Ideal collective thrust through the rotors: hold each at the speed that gives `lift` in total.
        state.rotor_speeds = [(lift / (4.0 * file.airframe.k_f)).sqrt(); 4];
        let u = [lift, 0.0, 0.0, 0.0];
        for _ in 0..300 {
            plant.step_in(&mut state, &u, 1e-3, &env);
        }
        state.euler.y
    };
    let held = pitch_after(0.95 * tip);
    assert!(held.abs() < 0.5f64.to_radians(), "held at {held} rad below the tipping lift");
    let tipped = pitch_after(1.05 * tip);
    assert!(tipped > 0.1, "not tipped ({tipped} rad) above the tipping lift");
}

// ---------------------------------------------------------------------------------------------------------------
// 6. RK4 convergence order
// ---------------------------------------------------------------------------------------------------------------

fn smooth_flight(plant: &Plant, dt: f64) -> State {
    let mg = weight(plant);
    // Slightly more thrust than the weight and small torques whose signs agree with the initial rates, so no rate
    // crosses zero and the friction term Ω|Ω| stays smooth along the trajectory.
    let u = [1.05 * mg, 0.04, -0.06, 0.05];
    let mut state = State {
        position: Vector3::new(0.0, 0.0, 1.0),
        velocity: Vector3::new(0.8, -0.5, 0.6),
        euler: Vector3::new(0.15, -0.1, 0.4),
        body_rates: Vector3::new(0.6, -0.5, 0.7),
        rotor_speeds: [plant.airframe().hover_rotor_speed(); 4],
    };
    let n = (1.0 / dt).round() as usize;
    for _ in 0..n {
        plant.step(&mut state, &u, dt);
    }
    state
}

fn max_error(a: &State, b: &State) -> f64 {
    rigid(a).iter().zip(rigid(b).iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn rk4_converges_at_fourth_order() {
    let plant = Plant::new(paper().airframe);
    let reference = smooth_flight(&plant, 1e-4);
    let errors: Vec<f64> =
        [0.01, 0.005, 0.0025].iter().map(|&dt| max_error(&smooth_flight(&plant, dt), &reference)).collect();
    let ratios = [errors[0] / errors[1], errors[1] / errors[2]];
    eprintln!("RK4 errors {errors:?}, ratios {ratios:?}");
    for r in ratios {
        assert!((12.0..20.0).contains(&r), "errors {errors:?}, ratios {ratios:?}: not fourth order");
    }
}

// ---------------------------------------------------------------------------------------------------------------
// 7. Bitwise repeatability
// ---------------------------------------------------------------------------------------------------------------

fn st_smc_flight() -> State {
    let file = x500();
    let plant = Plant::new(file.airframe.clone());
    let mut controller = ControllerKind::StSmc.build(&file.airframe, &file.gains);
    let target = Sample::hold(Vector3::new(1.0, -0.5, 3.0), 0.4);
    let mut state = hover_state(&plant, Vector3::new(0.0, 0.0, 2.0));
    let dt = 1e-3;
    for _ in 0..2000 {
        let out = controller.update(&state, &target, dt);
        plant.step(&mut state, &out.u, dt);
    }
    state
}

#[test]
fn st_smc_flight_is_bitwise_repeatable() {
    let a = st_smc_flight();
    let b = st_smc_flight();
    assert!(a.is_finite());
    assert_eq!(bits(&a), bits(&b), "{a:?}\n{b:?}");
    // The flight went somewhere: it is climbing towards the target, not sitting at the start.
    assert!(a.position.z > 2.1, "z = {}", a.position.z);
}

// ---------------------------------------------------------------------------------------------------------------
// 8. Scalar super-twisting: the sign convention
// ---------------------------------------------------------------------------------------------------------------

// The library's own super-twisting law (`Switching::control`, `Switching::commit`), explicit Euler, nothing
// saturated.

/// Flies ẋ = u + d(t), d = 0.5 sin t, s = x, u = `feedback`·v, by explicit Euler. Returns (t, s) samples every step.
fn scalar_super_twist(feedback: f64, t_end: f64) -> Vec<(f64, f64)> {
    let c: f64 = 0.5; // |ḋ| = |0.5 cos t| ≤ C
    let gains =
        AxisSt { lambda: 1.0, c1: 4.0 * c.sqrt(), c2: 2.0 * c, perturbation_bound: c, w_max: 1e6, period_s: 0.0 };
    let mut st = SuperTwist::new(&gains, Discretization::Explicit);
    let dt = 1e-4;
    let mut x = 1.0;
    let n = (t_end / dt).round() as usize;
    let mut out = Vec::with_capacity(n + 1);
    out.push((0.0, x));
    for k in 0..n {
        let t = k as f64 * dt;
        let s = x;
        let v = st.control(s, dt);
        st.commit(dt, 0.0, v);
        let u = feedback * v;
        x += dt * (u + 0.5 * t.sin());
        out.push(((k + 1) as f64 * dt, x));
        if !x.is_finite() {
            break;
        }
    }
    out
}

#[test]
fn super_twisting_with_the_errata_signs_reaches_and_keeps_the_surface() {
    // The gains satisfy eq. (17) with Γ_min = Γ_max = 1: c₂ = 2C needs c₁ ≥ 3.46√C; c₁ = 4√C.
    // s overshoots through zero once while reaching, so "reached" is the first time after which |s| < 1e-3 holds
    // to the end.
    let run = scalar_super_twist(-1.0, 10.0);
    assert!(run.iter().all(|(_, s)| s.is_finite()));
    let last_out = run.iter().rposition(|(_, s)| s.abs() >= 1e-3).expect("started on the surface");
    assert!(last_out + 1 < run.len(), "never settled within |s| < 1e-3; final s = {}", run.last().unwrap().1);
    let reach = run[last_out + 1].0;
    eprintln!("errata signs: |s| < 1e-3 from t = {reach} s on");
    assert!(reach < 5.0, "|s| < 1e-3 holds only from t = {reach} s on");
    let tail = run.iter().filter(|(t, _)| *t >= 9.0).map(|(_, s)| s.abs()).fold(0.0, f64::max);
    assert!(tail < 1e-3, "|s| up to {tail:e} over the last second");
}

#[test]
fn super_twisting_with_the_printed_signs_diverges() {
    // The paper's printed (15)/(24) with e = x_d − x amounts to u = +v: positive feedback. The documented negative
    // result: |s| never comes down and leaves every bound.
    let run = scalar_super_twist(1.0, 30.0);
    let escape = run.iter().find(|(_, s)| !s.is_finite() || s.abs() > 1e3).map(|&(t, _)| t);
    let escape = escape.expect("the printed signs did not diverge");
    eprintln!("printed signs: |s| > 1e3 at t = {escape} s");
    assert!(run.windows(2).all(|w| w[1].1 >= w[0].1), "|s| came down with the printed signs");
}
