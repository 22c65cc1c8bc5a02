//! The tick of [`super::Sim`]: flights through the world and the estimator together.

mod gps_loss;
mod gyro_filter;
mod supply;

/// The tilt test without cosines decides as `cos φ cos θ <= 0` does, at the edges (π/2 and the doubles beside it,
/// π, 0, signs) and on a sweep of angles well past ±2π.
#[test]
fn the_tilt_test_decides_as_the_product_of_cosines() {
    use std::f64::consts::{FRAC_PI_2, PI};
    let mut angles = vec![0.0, -0.0, PI, -PI, FRAC_PI_2, -FRAC_PI_2, 3.0 * FRAC_PI_2, 1e6, -1e6];
    for a in [FRAC_PI_2, PI, 3.0 * FRAC_PI_2] {
        angles.extend([a.next_up(), a.next_down(), -a.next_up(), -a.next_down()]);
    }
    angles.extend((-20_000..=20_000).map(|k| f64::from(k) * 7.0e-4));
    for &phi in &angles {
        assert_eq!(super::cos_nonpositive(phi), phi.cos() <= 0.0, "cos {phi}");
    }
    let edges: Vec<f64> = angles.iter().copied().filter(|a| a.abs() < 7.0).step_by(97).collect();
    for &phi in &edges {
        for &theta in &edges {
            let mut s = crate::model::State::at_rest(nalgebra::Vector3::zeros(), 0.0, 0.0);
            s.euler = nalgebra::Vector3::new(phi, theta, 0.3);
            let tilted = super::divergence(&s, 1e9) == Some(super::Divergence::Tilt);
            assert_eq!(tilted, phi.cos() * theta.cos() <= 0.0, "φ {phi}, θ {theta}");
        }
    }
}
