//! The parameter table: every parameter the vehicle exposes, with its default, range and meaning.

use std::sync::OnceLock;

use crate::control::{CONTROLLERS, ControllerKind, Gains, table};

use super::params::{ParamKind, ParamValue};

/// The parameter table: name, default, range, kind, doc. Gains are read from and written to [`Gains`].
pub(super) fn base_params() -> Vec<ParamValue> {
    let p = |name, value, min, max, doc| ParamValue { name, value, min, max, kind: ParamKind::Real32, doc };
    let i = |name, value, min, max, doc| ParamValue { name, value, min, max, kind: ParamKind::Int32, doc };
    let (lo, hi) = table::ctrl_type_range();
    vec![
        i("CTRL_TYPE", controller_code(CONTROLLERS[0].kind), f32::from(lo), f32::from(hi), ctrl_type_doc()),
        p("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0, "take-off altitude above home (m)"),
        p("RTL_RETURN_ALT", 10.0, 1.0, 150.0, "return altitude above home (m)"),
        p("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "OFFBOARD setpoint loss timeout (s, simulated)"),
        i("COM_OBL_RC_ACT", 0.0, 0.0, 5.0, "OFFBOARD loss action: 0/5 hold, 3 return, 4 land"),
        p("COM_DL_LOSS_T", 10.0, 5.0, 300.0, "data link loss timeout: no GCS HEARTBEAT for this long (s, simulated)"),
        i("NAV_DLL_ACT", 0.0, 0.0, 3.0, "data link loss action: 0 none, 1 hold, 2 return, 3 land"),
        p("COM_DISARM_LAND", 2.0, 0.0, 20.0, "auto-disarm this long after landing (s); 0 disables"),
        p("COM_DISARM_PRFLT", 10.0, 0.0, 60.0, "auto-disarm this long after arming without take-off (s); 0 disables"),
        p("COM_SPOOLUP_TIME", 1.0, 0.0, 30.0, "motor spool-up after arming: no take-off before it ends (s)"),
        p(
            "MPC_TKO_RAMP_T",
            3.0,
            0.0,
            10.0,
            "take-off: the climb-rate limit ramps from 0 to MPC_Z_VEL_MAX_UP over this long (s)",
        ),
        p("MOT_SPIN_ARM", 0.1, 0.0, 0.3, "rotor speed while armed and landed, a fraction of the maximum (ArduPilot's)"),
        p("MPC_XY_VEL_MAX", 12.0, 0.5, 20.0, "largest horizontal speed of shaped setpoints (m/s)"),
        p("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "largest climb rate of shaped setpoints (m/s)"),
        p("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "largest descent rate of shaped setpoints (m/s)"),
        p("MPC_ACC_HOR", 3.0, 0.5, 15.0, "largest horizontal acceleration of shaped setpoints (m/s^2)"),
        p("MPC_ACC_UP_MAX", 4.0, 0.5, 15.0, "largest vertical acceleration of shaped setpoints (m/s^2)"),
        p("MPC_JERK_AUTO", 8.0, 1.0, 80.0, "largest jerk of shaped setpoints (m/s^3)"),
        p("MPC_LAND_SPEED", 0.7, 0.2, 3.0, "landing descent rate (m/s)"),
        p("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0, "largest yaw rate of shaped setpoints (deg/s)"),
        p("MPC_TILTMAX_AIR", 35.0, 5.0, 80.0, "largest tilt the controllers may ask for (deg)"),
        p(
            "MPC_THR_XY_MARG",
            crate::control::DEFAULT_THRUST_XY_MARGIN as f32,
            0.0,
            0.5,
            "at the thrust limit, the share of it kept for horizontal control (the x500's; PX4's default is 0.3)",
        ),
        p("MPC_VEL_MANUAL", 10.0, 1.0, 20.0, "POSCTL: horizontal speed at full pitch or roll stick (m/s)"),
        p("MPC_HOLD_DZ", 0.1, 0.0, 1.0, "stick dead zone of the manual modes (fraction of full stick)"),
        p("MPC_MAN_Y_MAX", 150.0, 0.0, 400.0, "manual modes: yaw rate at full yaw stick (deg/s)"),
        p("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "manual control (MANUAL_CONTROL) counts as lost after this long (s)"),
        i(
            "NAV_RCL_ACT",
            2.0,
            0.0,
            3.0,
            "manual control lost in ALTCTL or STABILIZED: 0 none, 1 hold, 2 return, 3 land",
        ),
        p("MPC_MAN_TILT_MAX", 35.0, 5.0, 60.0, "ALTCTL and STABILIZED: tilt at full roll or pitch stick (deg)"),
        p("MPC_MANTHR_MIN", 0.08, 0.0, 1.0, "STABILIZED: collective thrust at the bottom of the throttle stick"),
        i(
            "GF_ACTION",
            2.0,
            0.0,
            5.0,
            "geofence breach action: 0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land",
        ),
        p("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "largest horizontal distance from home (m); 0 disables"),
        p("GF_MAX_VER_DIST", 0.0, 0.0, 1000.0, "largest height above home (m); 0 disables"),
        i("RTL_TYPE", 0.0, 0.0, 0.0, "return type: 0 the closest of home and the rally points"),
        // PX4 `mavlink_receiver.cpp`: MAV_CMD_INJECT_FAILURE is DENIED unless SYS_FAILURE_EN is 1.
        i("SYS_FAILURE_EN", 0.0, 0.0, 1.0, "failure injection (MAV_CMD_INJECT_FAILURE): 0 refused, 1 allowed"),
        // PX4 `lib/battery` parameters, with their ranges.
        p("BAT_LOW_THR", 0.15, 0.12, 0.5, "battery low warning below this state of charge (fraction)"),
        p("BAT_CRIT_THR", 0.07, 0.05, 0.25, "battery critical below this state of charge (fraction)"),
        p("BAT_EMERGEN_THR", 0.05, 0.03, 0.1, "battery emergency below this state of charge (fraction)"),
        i(
            "COM_LOW_BAT_ACT",
            0.0,
            0.0,
            3.0,
            "battery failsafe: 0 warning, 1 return, 2 land, 3 return at critical then land at emergency",
        ),
        // EKF2_NOAID_TOUT and EKF2_NOAID_NOISE are the estimator's: world_params.rs.
        // PX4 `failure_detector_params.c` (releases with separate roll and pitch limits).
        i("FD_FAIL_R", 60.0, 0.0, 180.0, "failure detector: largest roll before a critical failure (deg); 0 off"),
        i("FD_FAIL_P", 60.0, 0.0, 180.0, "failure detector: largest pitch before a critical failure (deg); 0 off"),
        p("FD_FAIL_R_TTRI", 0.3, 0.02, 5.0, "time the roll must exceed FD_FAIL_R to be a failure (s, simulated)"),
        p("FD_FAIL_P_TTRI", 0.3, 0.02, 5.0, "time the pitch must exceed FD_FAIL_P to be a failure (s, simulated)"),
        // PX4 `mc_pos_control_params`: the speed of a go-to (DO_REPOSITION without one) and of an orbit's approach.
        p("MPC_XY_CRUISE", 5.0, 3.0, 20.0, "horizontal cruise speed of a go-to and an orbit's approach (m/s)"),
        // PX4 `mc_pos_control_params` (PositionSmoothing): how far a mission's trajectory runs ahead of the vehicle.
        p("MPC_XY_ERR_MAX", 2.0, 0.1, 10.0, "horizontal lag at which a mission's trajectory waits for the vehicle (m)"),
        // PX4 `flight_task_orbit_params.yaml`.
        p("MC_ORBIT_RAD_MAX", 1000.0, 1.0, 10000.0, "largest orbit radius (m)"),
        i("MC_ORBIT_YAW_MOD", 0.0, 0.0, 4.0, "orbit yaw: 0 to centre, 1 initial heading, 2 free, 3 tangent, 4 sticks"),
        // PX4 `follow_target_params.yaml` (AUTO.FOLLOW_TARGET).
        p("FLW_TGT_HT", 8.0, 8.0, 150.0, "follow-me height above home or the target (m)"),
        p("FLW_TGT_DST", 8.0, 1.0, 100.0, "follow-me horizontal distance to the target (m)"),
        p("FLW_TGT_FA", 180.0, -180.0, 180.0, "follow-me angle from the target's course, clockwise (deg; 180 behind)"),
        i("FLW_TGT_ALT_M", 0.0, 0.0, 2.0, "follow-me altitude: 0 above home, 1 above terrain (as 0), 2 the target's"),
        p("FLW_TGT_MAX_VEL", 5.0, 0.0, 20.0, "follow-me largest tangential speed around the target (m/s)"),
        p("FLW_TGT_RS", 0.1, 0.0, 1.0, "follow-me target filter responsiveness: 0 responsive, 1 smooth"),
    ]
}

pub(super) type GainRef = fn(&mut Gains) -> &mut f64;

/// Controller gains exposed as parameters: (name, accessor, min, max, doc).
pub(super) fn gain_params() -> Vec<(&'static str, GainRef, f32, f32, &'static str)> {
    macro_rules! st {
        ($pre:literal, $axis:ident) => {
            [
                (
                    concat!("ST_", $pre, "_LAM"),
                    (|g: &mut Gains| &mut g.st_smc.$axis.lambda) as GainRef,
                    0.01,
                    100.0,
                    "st-smc surface slope lambda (1/s)",
                ),
                (concat!("ST_", $pre, "_C1"), |g: &mut Gains| &mut g.st_smc.$axis.c1, 0.001, 1e4, "st-smc c1"),
                (concat!("ST_", $pre, "_C2"), |g: &mut Gains| &mut g.st_smc.$axis.c2, 0.001, 1e5, "st-smc c2"),
                (
                    concat!("ST_", $pre, "_CB"),
                    |g: &mut Gains| &mut g.st_smc.$axis.perturbation_bound,
                    0.001,
                    1e5,
                    "st-smc design bound C (eq. 17)",
                ),
                (
                    concat!("ST_", $pre, "_WMAX"),
                    |g: &mut Gains| &mut g.st_smc.$axis.w_max,
                    0.001,
                    1e5,
                    "st-smc anti-windup bound on W",
                ),
                (
                    concat!("ST_", $pre, "_TD"),
                    |g: &mut Gains| &mut g.st_smc.$axis.period_s,
                    0.0,
                    10.0,
                    "st-smc implicit law design period T (s); 0 = the control period",
                ),
            ]
        };
    }
    macro_rules! smc {
        ($pre:literal, $axis:ident) => {
            [
                (
                    concat!("SMC_", $pre, "_LAM"),
                    (|g: &mut Gains| &mut g.smc.$axis.lambda) as GainRef,
                    0.01,
                    100.0,
                    "smc surface slope lambda (1/s)",
                ),
                (concat!("SMC_", $pre, "_K"), |g: &mut Gains| &mut g.smc.$axis.k, 0.0001, 1e5, "smc switching gain k"),
                (
                    concat!("SMC_", $pre, "_BL"),
                    |g: &mut Gains| &mut g.smc.$axis.boundary,
                    0.0,
                    1e4,
                    "smc boundary layer phi, in units of s; 0 = the hard sign",
                ),
            ]
        };
    }
    macro_rules! fz {
        ($pre:literal, $axis:ident) => {
            [
                (
                    concat!("FZ_", $pre, "_KE"),
                    (|g: &mut Gains| &mut g.it2_fuzzy.$axis.k_e) as GainRef,
                    0.0001,
                    1e4,
                    "it2-fuzzy error scaling",
                ),
                (
                    concat!("FZ_", $pre, "_KDE"),
                    |g: &mut Gains| &mut g.it2_fuzzy.$axis.k_de,
                    0.0001,
                    1e4,
                    "it2-fuzzy error-rate scaling",
                ),
                (
                    concat!("FZ_", $pre, "_KU"),
                    |g: &mut Gains| &mut g.it2_fuzzy.$axis.k_u,
                    0.0001,
                    1e5,
                    "it2-fuzzy output scaling",
                ),
            ]
        };
    }
    macro_rules! ast {
        ($pre:literal, $axis:ident) => {
            [
                (
                    concat!("AST_", $pre, "_LAM"),
                    (|g: &mut Gains| &mut g.ast_smc.$axis.lambda) as GainRef,
                    0.01,
                    100.0,
                    "ast-smc surface slope lambda (1/s)",
                ),
                (
                    concat!("AST_", $pre, "_C1"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.c1,
                    0.001,
                    1e4,
                    "ast-smc starting alpha",
                ),
                (
                    concat!("AST_", $pre, "_C2"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.c2,
                    0.001,
                    1e5,
                    "ast-smc starting beta",
                ),
                (
                    concat!("AST_", $pre, "_WMAX"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.w_max,
                    0.001,
                    1e5,
                    "ast-smc anti-windup bound on W",
                ),
                (
                    concat!("AST_", $pre, "_TD"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.period_s,
                    0.0,
                    10.0,
                    "ast-smc implicit law design period T (s); 0 = the control period",
                ),
                (
                    concat!("AST_", $pre, "_ALPHA_M"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.alpha_min,
                    0.001,
                    1e4,
                    "ast-smc floor alpha_m of the adapted alpha",
                ),
                (
                    concat!("AST_", $pre, "_ALPHA_X"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.alpha_max,
                    0.001,
                    1e5,
                    "ast-smc ceiling alpha_max of the adapted alpha",
                ),
                (
                    concat!("AST_", $pre, "_OMEGA1"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.omega1,
                    0.0001,
                    1e5,
                    "ast-smc adaptation rate omega1 (alpha per s)",
                ),
                (
                    concat!("AST_", $pre, "_ETA"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.eta,
                    0.0001,
                    1e5,
                    "ast-smc rate eta of alpha at alpha_m (alpha per s)",
                ),
                (
                    concat!("AST_", $pre, "_MU_MIN"),
                    |g: &mut Gains| &mut g.ast_smc.$axis.mu_min,
                    1e-6,
                    100.0,
                    "ast-smc floor of the band mu (units of s)",
                ),
            ]
        };
    }
    let mut v = Vec::new();
    for a in [st!("X", x), st!("Y", y), st!("Z", z), st!("ROLL", roll), st!("PITCH", pitch), st!("YAW", yaw)] {
        v.extend(a);
    }
    for a in [smc!("X", x), smc!("Y", y), smc!("Z", z), smc!("ROLL", roll), smc!("PITCH", pitch), smc!("YAW", yaw)] {
        v.extend(a);
    }
    for a in [fz!("X", x), fz!("Y", y), fz!("Z", z), fz!("ROLL", roll), fz!("PITCH", pitch), fz!("YAW", yaw)] {
        v.extend(a);
    }
    for a in [ast!("X", x), ast!("Y", y), ast!("Z", z), ast!("R", roll), ast!("P", pitch), ast!("YAW", yaw)] {
        v.extend(a);
    }
    v.extend([
        (
            "AST_GAMMA1",
            (|g: &mut Gains| &mut g.ast_smc.gamma1) as GainRef,
            0.0001,
            1e4,
            "ast-smc gamma1 (2: omega1 is the rate)",
        ),
        ("AST_MU_FACTOR", |g: &mut Gains| &mut g.ast_smc.mu_factor, 0.01, 100.0, "ast-smc mu over the RMS noise of s"),
        (
            "AST_NOISE_T",
            |g: &mut Gains| &mut g.ast_smc.noise_time_s,
            0.001,
            100.0,
            "ast-smc noise RMS averaging time (s)",
        ),
    ]);
    v.extend([
        ("PID_XY_P", (|g: &mut Gains| &mut g.pid.xy_p) as GainRef, 0.01, 100.0, "pid horizontal position P (1/s)"),
        ("PID_Z_P", |g: &mut Gains| &mut g.pid.z_p, 0.01, 100.0, "pid vertical position P (1/s)"),
        ("PID_XYV_P", |g: &mut Gains| &mut g.pid.xy_vel.p, 0.01, 100.0, "pid horizontal velocity P"),
        ("PID_XYV_I", |g: &mut Gains| &mut g.pid.xy_vel.i, 0.0, 100.0, "pid horizontal velocity I"),
        ("PID_XYV_D", |g: &mut Gains| &mut g.pid.xy_vel.d, 0.0, 10.0, "pid horizontal velocity D"),
        ("PID_ZV_P", |g: &mut Gains| &mut g.pid.z_vel.p, 0.01, 100.0, "pid vertical velocity P"),
        ("PID_ZV_I", |g: &mut Gains| &mut g.pid.z_vel.i, 0.0, 100.0, "pid vertical velocity I"),
        ("PID_ZV_D", |g: &mut Gains| &mut g.pid.z_vel.d, 0.0, 10.0, "pid vertical velocity D"),
        ("PID_ATT_P", |g: &mut Gains| &mut g.pid.attitude_p, 0.01, 100.0, "pid roll/pitch attitude P (1/s)"),
        ("PID_YAW_P", |g: &mut Gains| &mut g.pid.yaw_p, 0.01, 100.0, "pid yaw attitude P (1/s)"),
        ("PID_RATE_P", |g: &mut Gains| &mut g.pid.rate.p, 0.01, 1e4, "pid roll/pitch rate P"),
        ("PID_RATE_I", |g: &mut Gains| &mut g.pid.rate.i, 0.0, 1e4, "pid roll/pitch rate I"),
        ("PID_RATE_D", |g: &mut Gains| &mut g.pid.rate.d, 0.0, 100.0, "pid roll/pitch rate D"),
        ("PID_YAWR_P", |g: &mut Gains| &mut g.pid.yaw_rate.p, 0.01, 1e4, "pid yaw rate P"),
        ("PID_YAWR_I", |g: &mut Gains| &mut g.pid.yaw_rate.i, 0.0, 1e4, "pid yaw rate I"),
    ]);
    v
}

/// `CTRL_TYPE`'s value for `kind`: its code in the controller table.
pub(super) fn controller_code(kind: ControllerKind) -> f32 {
    f32::from(kind.ctrl_type())
}

/// `CTRL_TYPE`'s description, listing the table's codes: "flying controller: 0 st-smc, 1 smc, 2 it2-fuzzy, 3 pid".
fn ctrl_type_doc() -> &'static str {
    static DOC: OnceLock<String> = OnceLock::new();
    DOC.get_or_init(|| {
        let codes: Vec<String> = CONTROLLERS.iter().map(|c| format!("{} {}", c.ctrl_type, c.name)).collect();
        format!("flying controller: {}", codes.join(", "))
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_table_names_each_parameter_once() {
        let table = super::base_params();
        let mut names: Vec<&str> = table.iter().map(|p| p.name).collect();
        names.sort_unstable();
        let before = names.len();
        names.dedup();
        assert_eq!(names.len(), before, "a parameter name appears twice: the store finds only its first");
    }
}
