//! The super-twisting law on its own, against the claims of Seeber & Andritsch (Automatica 173, 2025,
//! arXiv:2406.16094) for ẋ = u + w under zero-order hold: written here as ṡ = −v + δ, flown exactly (δ averaged
//! over each period, s_{k+1} = s_k + h(−v_k + δ̄_k)).

use crate::control::gains::AxisSt;
use crate::control::smc::*;

fn law(c1: f64, c2: f64, c: f64, discretization: Discretization) -> SuperTwist {
    let g = AxisSt { lambda: 1.0, c1, c2, perturbation_bound: c, w_max: 1e9, period_s: 0.0 };
    SuperTwist::new(&g, discretization)
}

/// Flies ṡ = −sat(v) + δ̄ exactly for `n` periods of `h`; `delta_bar(k)` is δ averaged over period k and `limit`
/// bounds the applied v. `conditioned` feeds the applied value back to the law (as the controllers do); otherwise
/// the law is told its own output was applied. Returns the (s, W, v applied) of every period.
fn fly(
    st: &mut SuperTwist,
    s0: f64,
    h: f64,
    n: usize,
    delta_bar: impl Fn(usize) -> f64,
    limit: f64,
    conditioned: bool,
) -> Vec<(f64, f64, f64)> {
    let mut s = s0;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let v = st.control(s, h);
        let applied = v.clamp(-limit, limit);
        st.commit(h, 0.0, if conditioned { applied } else { v });
        s += h * (-applied + delta_bar(k));
        out.push((s, st.w, applied));
    }
    out
}

/// Without a disturbance the implicit law puts s exactly on zero in finite time and keeps it there, with no input;
/// explicit Euler never gets there and keeps switching.
#[test]
fn implicit_law_arrives_at_exactly_zero_without_disturbance() {
    let (h, c): (f64, f64) = (0.01, 2.0);
    let (c1, c2) = (1.05 * (2.2 * c).sqrt(), 1.1 * c);
    let run = fly(&mut law(c1, c2, c, Discretization::Implicit), 1.0, h, 2000, |_| 0.0, f64::INFINITY, true);
    let first = run.iter().position(|&(s, _, _)| s == 0.0).expect("never exactly zero");
    assert!(first < 500, "exact zero only at step {first}");
    // (s after the period, W, the input applied during it): the period that lands on zero still has an input.
    assert!(run[first..].iter().all(|&(s, w, _)| s == 0.0 && w == 0.0), "left zero after step {first}");
    assert!(run[first + 1..].iter().all(|&(_, _, v)| v == 0.0), "an input after step {first}");
    let explicit = fly(&mut law(c1, c2, c, Discretization::Explicit), 1.0, h, 2000, |_| 0.0, f64::INFINITY, true);
    assert!(explicit[1000..].iter().all(|&(s, _, _)| s != 0.0));
    let tv: f64 = explicit[1000..].windows(2).map(|w| (w[1].2 - w[0].2).abs()).sum();
    assert!(tv > 1.0, "explicit Euler's input should keep switching, TV {tv}");
}

/// A constant disturbance is rejected exactly: s → 0 (to rounding) and W → δ. The earlier implicit form of
/// Brogliato, Polyakov & Efimov (IEEE TAC 2020) settles at s = h δ instead.
#[test]
fn implicit_law_rejects_a_constant_disturbance_exactly() {
    let (h, c, d) = (0.01, 2.0, 0.7);
    let mut st = law(1.05 * (4.2f64).sqrt(), 2.2, c, Discretization::Implicit);
    let run = fly(&mut st, 1.0, h, 3000, |_| d, f64::INFINITY, true);
    let (s, w, _) = run[2999];
    assert!(s.abs() < 1e-12, "s = {s}, the earlier implicit form would sit at h δ = {}", h * d);
    assert!((w - d).abs() < 1e-12, "W = {w}, δ = {d}");
}

/// Under a disturbance with |δ̇| ≤ C the law keeps |s| ≤ C h² once it has converged (eq. (15)'s gains), the best
/// worst case a sampled controller can have; a ramp of slope r ≤ C leaves exactly s = r h².
#[test]
fn implicit_law_meets_the_accuracy_bound_under_a_lipschitz_disturbance() {
    let (h, c): (f64, f64) = (0.01, 2.0);
    let (c1, c2) = (1.05 * (2.1 * c + c).sqrt(), 1.05 * c);
    // δ = A sin(ωt) with A ω = C, averaged exactly over each period.
    let (a, w) = (0.5, 4.0);
    let avg = |k: usize| {
        let (t0, t1) = (k as f64 * h, (k + 1) as f64 * h);
        a * ((w * t0).cos() - (w * t1).cos()) / (w * h)
    };
    let run = fly(&mut law(c1, c2, c, Discretization::Implicit), 1.0, h, 4000, avg, f64::INFINITY, true);
    let worst = run[2000..].iter().map(|r| r.0.abs()).fold(0.0, f64::max);
    assert!(worst <= c * h * h * (1.0 + 1e-9), "max |s| = {worst:e} > C h² = {:e}", c * h * h);
    assert!(worst > 0.5 * c * h * h, "the bound is tight: max |s| = {worst:e}");
    // The ramp δ = r t (average over period k: r (k + ½) h).
    let r = 1.5;
    let ramp =
        fly(&mut law(c1, c2, c, Discretization::Implicit), 1.0, h, 3000, |k| r * (k as f64 + 0.5) * h, 1e9, true);
    let s = ramp[2999].0;
    assert!((s - r * h * h).abs() < 1e-9, "s = {s:e}, r h² = {:e}", r * h * h);
}

/// Behind an actuator limit |v| ≤ U the conditioned update keeps W within the limit and the overshoot small; the
/// same law told that its unsaturated output was applied winds W far past the limit and overshoots by far more.
#[test]
fn the_conditioned_implicit_law_does_not_wind_up() {
    let (h, c, d, limit) = (0.01, 2.0, 0.7, 1.0);
    let (c1, c2) = (1.05 * (4.2f64).sqrt(), 2.2);
    let conditioned = fly(&mut law(c1, c2, c, Discretization::Implicit), -5.0, h, 3000, |_| d, limit, true);
    let naive = fly(&mut law(c1, c2, c, Discretization::Implicit), -5.0, h, 3000, |_| d, limit, false);
    let overshoot = |run: &[(f64, f64, f64)]| run.iter().map(|r| r.0).fold(0.0, f64::max);
    let w_peak = |run: &[(f64, f64, f64)]| run.iter().map(|r| r.1.abs()).fold(0.0, f64::max);
    assert!(w_peak(&conditioned) <= limit + 1e-12, "W reached {}", w_peak(&conditioned));
    assert!(overshoot(&conditioned) < 0.3, "conditioned overshoot {}", overshoot(&conditioned));
    assert!(
        overshoot(&naive) > 4.0 * overshoot(&conditioned),
        "naive {} vs {}",
        overshoot(&naive),
        overshoot(&conditioned)
    );
    assert!(w_peak(&naive) > 5.0 * limit);
    let (s, w, _) = conditioned[2999];
    assert!(s.abs() < 1e-9 && (w - d).abs() < 1e-9, "s {s}, W {w}");
}

/// A double integrator ë = u + d through the surface s = ė + λe, with U_eq = λė held over each period (as the
/// controllers hold theirs): the held term turns into a disturbance of bounded slope, and the law still keeps s
/// within C h² of zero and the error within C h²/λ.
#[test]
fn implicit_law_on_a_double_integrator() {
    let (h, lam, d) = (1e-3, 4.0, 0.3);
    let c: f64 = 5.0; // |d/dt of the held λė| ≤ λ |ë| ≤ 4 × ~1 near the surface: C = 5 covers it
    let mut st = law(1.05 * (2.1 * c + c).sqrt(), 1.05 * c, c, Discretization::Implicit);
    let (mut e, mut de) = (0.5, 0.0);
    let sub = 100;
    let mut worst = (0.0f64, 0.0f64);
    for k in 0..20_000 {
        let s = de + lam * e;
        let v = st.control(s, h);
        st.commit(h, 0.0, v);
        // ë = −(λė_k + v) + d: U_eq cancels λė at the sample only.
        let u = -(lam * de + v);
        for _ in 0..sub {
            let dd = u + d;
            e += h / sub as f64 * de + 0.5 * (h / sub as f64).powi(2) * dd;
            de += h / sub as f64 * dd;
        }
        if k > 10_000 {
            worst.0 = worst.0.max((de + lam * e).abs());
            worst.1 = worst.1.max(e.abs());
        }
    }
    assert!(worst.0 <= c * h * h, "max |s| {:e} > C h² {:e}", worst.0, c * h * h);
    assert!(worst.1 <= c * h * h / lam, "max |e| {:e} > C h²/λ {:e}", worst.1, c * h * h / lam);
}

/// The design period: behind a first-order lag τ (ṡ = −y + δ, τẏ = −y + v), the law at T = h settles into the
/// lag-driven cycle the describing function predicts; with T = 2τ the cycle is inside the linear band and dies,
/// and a constant disturbance is still rejected exactly.
#[test]
fn a_design_period_of_two_lags_removes_the_lag_driven_cycle() {
    let (h, tau, d) = (1e-3, 0.0125, 0.5);
    let (c1, c2) = (6.32, 5.0);
    let run = |period: f64| {
        let g = AxisSt { lambda: 1.0, c1, c2, perturbation_bound: 2.5, w_max: 1e9, period_s: period };
        let mut st = SuperTwist::new(&g, Discretization::Implicit);
        let (mut s, mut y) = (0.2, 0.0);
        let mut tail = Vec::new();
        for k in 0..20_000 {
            let v = st.control(s, h);
            st.commit(h, 0.0, v);
            // Exact over the period for the lag with v held; s by the trapezoid of y (fine at h ≪ τ).
            let y1 = v + (y - v) * (-h / tau).exp();
            s += h * (-0.5 * (y + y1) + d);
            y = y1;
            if k >= 15_000 {
                tail.push((s, v));
            }
        }
        let s_amp = tail.iter().map(|r| r.0.abs()).fold(0.0, f64::max);
        let v_tv: f64 = tail.windows(2).map(|w| (w[1].1 - w[0].1).abs()).sum::<f64>() / 5.0;
        (s_amp, v_tv)
    };
    let (s_h, tv_h) = run(0.0);
    let (s_2tau, tv_2tau) = run(2.0 * tau);
    let predicted = crate::control::chattering::cycle(c1, c2, tau).unwrap();
    // The sampled law at T = h: a cycle of the predicted size (the describing function is within ~30 % once the
    // 1 ms sampling adds its half-period of delay).
    assert!(s_h > 0.5 * predicted.s_amplitude, "cycle {s_h:e} vs predicted {:e}", predicted.s_amplitude);
    assert!(tv_h > 0.3 * predicted.v_total_variation_per_s(), "TV {tv_h} vs {}", predicted.v_total_variation_per_s());
    assert!(s_2tau < 1e-9 && tv_2tau < 1e-6, "T = 2τ: |s| {s_2tau:e}, TV {tv_2tau:e}");
}

/// The classical law with a boundary layer is the hard sign outside |s| ≤ φ and linear (gain k/φ) inside; with
/// φ = 0 it is the hard sign everywhere.
#[test]
fn the_boundary_layer_makes_the_sign_linear_within_it() {
    let mut hard = HardSign { k: 40.0, boundary: 0.0 };
    let mut layer = HardSign { k: 40.0, boundary: 0.5 };
    for s in [-3.0, -0.5, -0.2, -1e-9, 0.0, 1e-9, 0.25, 0.5, 2.0] {
        assert_eq!(hard.control(s, 1e-3), 40.0 * super::super::sign(s), "hard sign at {s}");
        let expect = if s.abs() >= 0.5 { 40.0 * s.signum() } else { 80.0 * s };
        assert!((layer.control(s, 1e-3) - expect).abs() < 1e-12, "layer at {s}: {}", layer.control(s, 1e-3));
    }
}
