//! The admittance law: closed forms, passivity on random parameters, ramps, bad input.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

use proptest::prelude::*;
use rehabarm_core::admittance::step;
use rehabarm_core::{AxisParams, AxisState, CoreError, LevelMapping, Ramp};

#[test]
fn velocity_admittance_is_exact_without_mass() {
    let p = AxisParams::velocity_admittance(0.016, 0.0).expect("params");
    let s = step(&p, AxisState::default(), 6.0, 0.001).expect("step");
    // the paper notes: about 6 N at k = 0.016 gives 96 mm/s
    assert!((s.velocity_m_s - 0.096).abs() < 1e-15);
    assert!((s.position_m - 0.096e-3).abs() < 1e-18);
}

#[test]
fn with_a_mass_the_velocity_rises_to_k_f_with_time_constant_m_k() {
    let (k, m, f, dt) = (0.05, 0.5, 4.0, 0.001);
    let p = AxisParams::velocity_admittance(k, m).expect("params");
    let tau = m * k; // m / b
    let mut s = AxisState::default();
    for i in 1..=2000 {
        s = step(&p, s, f, dt).expect("step");
        let t = i as f64 * dt;
        let exact = k * f * (1.0 - (-t / tau).exp());
        // backward Euler lags the exponential by O(dt / tau)
        assert!((s.velocity_m_s - exact).abs() < 0.03 * k * f, "t = {t}");
    }
    assert!((s.velocity_m_s - k * f).abs() < 1e-9);
}

#[test]
fn a_spring_settles_at_rest_plus_f_over_c() {
    let p = AxisParams::new(1.0, 20.0, 100.0, 0.05).expect("params");
    let mut s = AxisState::default();
    for _ in 0..20_000 {
        s = step(&p, s, 3.0, 0.001).expect("step");
    }
    assert!((s.position_m - (0.05 + 3.0 / 100.0)).abs() < 1e-9);
    assert!(s.velocity_m_s.abs() < 1e-9);
}

#[test]
fn level_zero_holds_the_handle() {
    let p = AxisParams::velocity_admittance(0.0, 0.5).expect("params");
    let s = step(
        &p,
        AxisState {
            position_m: 0.1,
            velocity_m_s: 0.3,
        },
        50.0,
        0.001,
    )
    .unwrap();
    assert_eq!(
        s,
        AxisState {
            position_m: 0.1,
            velocity_m_s: 0.0
        }
    );
}

#[test]
fn level_mappings() {
    let base = AxisParams::new(0.5, 10.0, 0.0, 0.0).unwrap();
    let c = base.with_level(0.08, LevelMapping::Compliance).unwrap();
    assert!((c.damping_ns_m() - 12.5).abs() < 1e-12 && c.mass_kg() == 0.5);
    let s = base.with_level(0.08, LevelMapping::Stiffness).unwrap();
    assert!(s.stiffness_n_m() == 0.08 && s.damping_ns_m() == 10.0);
    assert_eq!(LevelMapping::default(), LevelMapping::Compliance);
}

#[test]
fn bad_parameters_and_inputs() {
    for (m, b, c) in [
        (-1.0, 1.0, 0.0),
        (0.0, f64::NAN, 0.0),
        (0.0, 1.0, -1.0),
        (0.0, 0.0, 0.0),
    ] {
        assert!(matches!(
            AxisParams::new(m, b, c, 0.0),
            Err(CoreError::InvalidParameter { .. })
        ));
    }
    assert!(AxisParams::velocity_admittance(-0.1, 0.5).is_err());
    assert!(AxisParams::velocity_admittance(f64::NAN, 0.5).is_err());
    let p = AxisParams::velocity_admittance(0.05, 0.5).unwrap();
    for dt in [0.0, -0.001, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            step(&p, AxisState::default(), 1.0, dt),
            Err(CoreError::InvalidParameter { .. })
        ));
    }
    assert!(matches!(
        step(&p, AxisState::default(), f64::NAN, 0.001),
        Err(CoreError::NonFiniteValue {
            name: "force_n",
            ..
        })
    ));
}

#[test]
fn ramps_blend_linearly_and_settle() {
    let mut r = Ramp::steady(0.1);
    assert_eq!(r.value(), 0.1);
    r.retarget(0.05, 0.5);
    assert_eq!(r.value(), 0.1);
    for _ in 0..250 {
        r.advance(0.001);
    }
    assert!((r.value() - 0.075).abs() < 1e-12 && !r.settled());
    // a new target mid-ramp starts from where the blend is, never steps
    r.retarget(0.02, 0.1);
    assert!((r.value() - 0.075).abs() < 1e-12);
    for _ in 0..200 {
        r.advance(0.001);
    }
    assert!(r.settled() && r.value() == 0.02 && r.target() == 0.02);
    r.advance(f64::NAN);
    assert_eq!(r.value(), 0.02);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 500, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

    #[test]
    fn passive_for_positive_parameters(m in 0.0f64..5.0, b in 0.0f64..200.0, c in 0.0f64..2000.0,
                                       dt in 1e-5f64..0.05, q in -0.5f64..0.5, v in -2.0f64..2.0,
                                       f in -50.0f64..50.0) {
        prop_assume!(m > 1e-3 || b > 1e-3 || c > 1e-3);
        let p = AxisParams::new(m, b, c, 0.0).unwrap();
        let s0 = AxisState { position_m: q, velocity_m_s: v };
        // no input: the stored energy never grows
        let free = step(&p, s0, 0.0, dt).unwrap();
        prop_assert!(p.energy_j(free) <= p.energy_j(s0) * (1.0 + 1e-12) + 1e-15);
        // with input: it grows by at most the work done on it
        let forced = step(&p, s0, f, dt).unwrap();
        let work = f * (forced.position_m - s0.position_m);
        let scale = 1.0 + p.energy_j(s0).abs() + work.abs();
        prop_assert!(p.energy_j(forced) - p.energy_j(s0) <= work + 1e-12 * scale);
    }

    #[test]
    fn the_free_response_decays_for_any_step(m in 0.01f64..5.0, b in 0.1f64..200.0,
                                             c in 0.0f64..2000.0, dt in 1e-4f64..0.5) {
        let p = AxisParams::new(m, b, c, 0.0).unwrap();
        let mut s = AxisState { position_m: 0.1, velocity_m_s: 0.5 };
        let e0 = p.energy_j(s);
        for _ in 0..200 {
            s = step(&p, s, 0.0, dt).unwrap();
        }
        prop_assert!(s.position_m.is_finite() && s.velocity_m_s.is_finite());
        prop_assert!(p.energy_j(s) <= e0);
    }
}
