//! The mirror coupling: its closed form, the steady lag of a follower, blending without a step,
//! and the rule that a new leader waits until the old coupling has ramped out.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic

mod common;

use common::TestRobot;
use proptest::prelude::*;
use rehabarm_core::{
    coupling_force, AxisParams, Controller, ControllerConfig, CoreError, CouplingParams,
    LevelMapping, MirrorCoupling, Supervisor, TickSample,
};

const DT: f64 = 0.001;

/// The coupling force written out per component from the module's formula, without `mirror`:
/// `F = K (M p_l - p_f) + B (M v_l - v_f)`, `M = diag(-1, 1)`, scaled down to `cap` if longer.
fn oracle(
    k: f64,
    b: f64,
    cap: f64,
    p_l: [f64; 2],
    v_l: [f64; 2],
    p_f: [f64; 2],
    v_f: [f64; 2],
) -> [f64; 2] {
    let fx = k * (-p_l[0] - p_f[0]) + b * (-v_l[0] - v_f[0]);
    let fy = k * (p_l[1] - p_f[1]) + b * (v_l[1] - v_f[1]);
    let n = fx.hypot(fy);
    if n > cap {
        [fx * cap / n, fy * cap / n]
    } else {
        [fx, fy]
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(29), ..ProptestConfig::default() })]

    #[test]
    fn coupling_force_is_the_capped_spring_damper_on_the_mirror_image(
        k in 0.0f64..2000.0, b in 0.0f64..200.0, cap in 0.1f64..50.0,
        plx in -0.8f64..0.0, ply in -0.4f64..0.4, pfx in 0.0f64..0.8, pfy in -0.4f64..0.4,
        vlx in -1.0f64..1.0, vly in -1.0f64..1.0, vfx in -1.0f64..1.0, vfy in -1.0f64..1.0,
    ) {
        let params = CouplingParams::new(k, b, cap).unwrap();
        let (p_l, v_l, p_f, v_f) = ([plx, ply], [vlx, vly], [pfx, pfy], [vfx, vfy]);
        let got = coupling_force(&params, (p_l, v_l), (p_f, v_f));
        let want = oracle(k, b, cap, p_l, v_l, p_f, v_f);
        let scale = want[0].hypot(want[1]).max(1e-9);
        for axis in 0..2 {
            prop_assert!((got[axis] - want[axis]).abs() <= 1e-12 * scale + 1e-15,
                "axis {axis}: {got:?} != {want:?}");
        }
        // the cap keeps the direction: |F| <= cap, and F is parallel to the uncapped force
        let raw = oracle(k, b, f64::INFINITY, p_l, v_l, p_f, v_f);
        let n = got[0].hypot(got[1]);
        prop_assert!(n <= cap * (1.0 + 1e-12));
        let cross = got[0] * raw[1] - got[1] * raw[0];
        let dot = got[0] * raw[0] + got[1] * raw[1];
        prop_assert!(cross.abs() <= 1e-9 * n * raw[0].hypot(raw[1]) + 1e-15);
        prop_assert!(dot >= 0.0);
    }

    #[test]
    fn blended_in_the_follower_gets_the_force_and_the_leader_nothing(
        leader in 0usize..2, plx in -0.8f64..0.0, ply in -0.4f64..0.4, pfx in 0.0f64..0.8,
        pfy in -0.4f64..0.4, vx in -0.5f64..0.5, vy in -0.5f64..0.5,
    ) {
        let params = CouplingParams::default();
        let mut c = MirrorCoupling::new(params, 0.1);
        c.set_leader(Some(leader)).unwrap();
        let left = ([plx, ply], [vx, vy]);
        let right = ([pfx, pfy], [0.0, 0.0]);
        let state = [left, right];
        let mut forces = [[0.0; 2]; 2];
        for _ in 0..101 {
            forces = c.forces(DT, state);
        }
        let follower = 1 - leader;
        let want = coupling_force(&params, state[leader], state[follower]);
        prop_assert_eq!(forces[leader], [0.0, 0.0]);
        for axis in 0..2 {
            prop_assert!((forces[follower][axis] - want[axis]).abs() <= 1e-12 * params.max_force_n);
        }
    }
}

#[test]
fn bad_parameters_are_refused_with_their_name() {
    for (k, b, cap, name) in [
        (-1.0, 0.0, 1.0, "stiffness_n_m"),
        (f64::NAN, 0.0, 1.0, "stiffness_n_m"),
        (1.0, -0.1, 1.0, "damping_ns_m"),
        (1.0, 0.0, 0.0, "max_force_n"),
        (1.0, 0.0, f64::INFINITY, "max_force_n"),
    ] {
        match CouplingParams::new(k, b, cap) {
            Err(CoreError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
            other => panic!("({k}, {b}, {cap}): {other:?}"),
        }
    }
    let mut c = MirrorCoupling::new(CouplingParams::default(), 0.1);
    assert!(matches!(
        c.set_leader(Some(2)),
        Err(CoreError::InvalidParameter { name: "leader", .. })
    ));
}

/// A controller on the test bench with level `k` per handle and coupling `params`.
fn controller(k: [f64; 2], params: CouplingParams) -> Controller {
    let config = ControllerConfig {
        boundaries: [common::square(-0.4, 0.3), common::square(0.4, 0.3)],
        base: AxisParams::new(0.5, 1.0, 0.0, 0.0).unwrap(),
        mapping: LevelMapping::Compliance,
        d0_m: 0.1,
        gain_nm: 1.0,
        ramp_s: 0.1,
        k0: k,
        eta0: [400.0, 400.0],
    };
    let supervisor = Supervisor::new(common::limits()).unwrap();
    Controller::new(config, supervisor)
        .unwrap()
        .with_coupling(params)
}

/// Tick `n` times from `*t`, with a heartbeat each tick, collecting the telemetry.
fn run(c: &mut Controller, robot: &mut TestRobot, t: &mut u64, n: u64) -> Vec<TickSample> {
    (0..n)
        .map(|_| {
            *t += 1;
            let now = *t as f64 * DT;
            c.supervisor().heartbeat(now);
            let (s, fault) = c.tick(robot, now);
            assert!(fault.is_none(), "fault at {now}: {fault:?}");
            s
        })
        .collect()
}

fn started(c: &mut Controller, robot: &mut TestRobot) -> u64 {
    c.tick(robot, 0.0);
    c.supervisor().arm().unwrap();
    c.supervisor().start().unwrap();
    0
}

#[test]
fn a_follower_moves_at_the_mirrored_speed_lagging_by_v_over_k_k() {
    // velocity admittance k; the leader (left) pushed steadily so that it moves at v = k F,
    // the follower (right) not pushed at all
    let (k, stiffness) = (0.05, 200.0);
    let params = CouplingParams::new(stiffness, 20.0, 15.0).unwrap();
    let mut c = controller([k, k], params);
    let mut robot = TestRobot::new();
    let mut t = started(&mut c, &mut robot);
    c.set_coupling(Some(0)).unwrap();
    let v = [0.02, -0.04];
    robot.force[0] = [v[0] / k, v[1] / k, 0.0];
    // 5 s: the follower's slowest pole is near -5.4 1/s (m s^2 + (1/k + B) s + K), so the
    // transient has decayed by e^-27; the handles stay > d0 from their field's edges
    let samples = run(&mut c, &mut robot, &mut t, 5_000);
    let last = samples.last().unwrap();
    let [left, right] = last.sample.handles;
    let mirrored_v = [-v[0], v[1]];
    for axis in 0..2 {
        assert!(
            (left.velocity_m_s[axis] - v[axis]).abs() < 1e-9,
            "leader {left:?}"
        );
        assert!(
            (right.velocity_m_s[axis] - mirrored_v[axis]).abs() < 1e-9,
            "follower {right:?}"
        );
    }
    // the lag behind the mirror image, along the motion: |v| / (k K), to 0.1 %
    let lag = [
        -left.position_m[0] - right.position_m[0],
        left.position_m[1] - right.position_m[1],
    ];
    let speed = v[0].hypot(v[1]);
    let want = speed / (k * stiffness);
    let along = (lag[0] * mirrored_v[0] + lag[1] * mirrored_v[1]) / speed;
    assert!(
        (along - want).abs() < 1e-3 * want,
        "lag {along} m, want {want} m"
    );
    let across = (lag[0] * mirrored_v[1] - lag[1] * mirrored_v[0]) / speed;
    assert!(
        across.abs() < 1e-3 * want,
        "lag across the motion {across} m"
    );
    // the leader feels nothing, ever; no repulsive force took part
    assert!(samples.iter().all(|s| s.force_coupling_n[0] == [0.0, 0.0]));
    assert!(samples.iter().all(|s| s.force_rep_n == [[0.0; 2]; 2]));
    // and the follower's steady coupling force is what its admittance needs: |v| / k
    let f = last.force_coupling_n[1];
    assert!((f[0].hypot(f[1]) - speed / k).abs() < 1e-3 * speed / k);
}

#[test]
fn switching_on_blends_the_force_in_over_the_ramp() {
    // the follower held (k = 0) 20 mm beside the leader's mirror image: a constant F_c of
    // K * 0.02 = 4 N, which the blend must scale by t / ramp_s
    let params = CouplingParams::default();
    let mut c = controller([0.05, 0.0], params);
    let mut robot = TestRobot::new();
    robot.position[1][0] += 0.02;
    let mut t = started(&mut c, &mut robot);
    run(&mut c, &mut robot, &mut t, 300); // the output ramp of the supervisor is over
    c.set_coupling(Some(0)).unwrap();
    let on = run(&mut c, &mut robot, &mut t, 200);
    let full = -params.stiffness_n_m * 0.02;
    for (i, s) in on.iter().enumerate() {
        let w = ((i + 1) as f64 * DT / 0.1).min(1.0);
        assert!(
            (s.force_coupling_n[1][0] - w * full).abs() < 1e-9,
            "tick {i}: {:?}, want {}",
            s.force_coupling_n[1],
            w * full
        );
        assert_eq!(s.force_coupling_n[1][1], 0.0);
        assert_eq!(s.force_coupling_n[0], [0.0, 0.0]);
    }
    c.set_coupling(None).unwrap();
    let off = run(&mut c, &mut robot, &mut t, 200);
    for (i, s) in off.iter().enumerate() {
        let w = (1.0 - (i + 1) as f64 * DT / 0.1).max(0.0);
        assert!(
            (s.force_coupling_n[1][0] - w * full).abs() < 1e-9,
            "tick {i}"
        );
    }
}

#[test]
fn a_free_follower_is_never_stepped() {
    // the follower free to move, starting 30 mm away: no tick-to-tick change of its coupling
    // force beyond what the blend allows (cap * dt / ramp) plus what its own motion changes
    // (K |v_f| dt + B |dv_f|, from the telemetry)
    let params = CouplingParams::default();
    let mut c = controller([0.05, 0.05], params);
    let mut robot = TestRobot::new();
    robot.position[1][1] += 0.03;
    let mut t = started(&mut c, &mut robot);
    run(&mut c, &mut robot, &mut t, 300);
    c.set_coupling(Some(0)).unwrap();
    let on = run(&mut c, &mut robot, &mut t, 1000);
    let first = on[0].force_coupling_n[1];
    assert!(
        first[0].hypot(first[1]) <= params.stiffness_n_m * 0.03 * DT / 0.1 + 1e-12,
        "first coupled tick {first:?}"
    );
    for pair in on.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let df = (b.force_coupling_n[1][0] - a.force_coupling_n[1][0])
            .hypot(b.force_coupling_n[1][1] - a.force_coupling_n[1][1]);
        let va = a.sample.handles[1].velocity_m_s;
        let vb = b.sample.handles[1].velocity_m_s;
        let motion = params.stiffness_n_m * vb[0].hypot(vb[1]) * DT
            + params.damping_ns_m * (vb[0] - va[0]).hypot(vb[1] - va[1]);
        let blend = params.max_force_n * DT / 0.1;
        assert!(
            df <= blend + motion + 1e-12,
            "a jump of {df} N at {}",
            b.time_s
        );
    }
    // and it does pull the follower to the mirror image
    let end = on.last().unwrap().sample.handles;
    assert!((end[1].position_m[1] - end[0].position_m[1]).abs() < 1e-3);
}

#[test]
fn a_new_leader_waits_until_the_old_coupling_has_ramped_out() {
    let mut c = controller([0.05, 0.05], CouplingParams::default());
    let mut robot = TestRobot::new();
    let mut t = started(&mut c, &mut robot);
    c.set_coupling(Some(0)).unwrap();
    run(&mut c, &mut robot, &mut t, 50); // half blended in
    let refused = c.set_coupling(Some(1));
    assert!(
        matches!(
            refused,
            Err(CoreError::Refused {
                command: "set_coupling",
                ..
            })
        ),
        "{refused:?}"
    );
    c.set_coupling(Some(0)).unwrap(); // the same leader is fine
    c.set_coupling(None).unwrap();
    run(&mut c, &mut robot, &mut t, 50); // ramping out: still in force
    assert!(matches!(
        c.set_coupling(Some(1)),
        Err(CoreError::Refused { .. })
    ));
    run(&mut c, &mut robot, &mut t, 60); // ramped out
    c.set_coupling(Some(1)).unwrap();
    let s = run(&mut c, &mut robot, &mut t, 200);
    // now the right handle leads: the left one follows and the right one feels nothing
    assert!(s.iter().all(|s| s.force_coupling_n[1] == [0.0, 0.0]));
    assert_eq!(MirrorCoupling::led_by_unaffected(0), 1);
    assert_eq!(MirrorCoupling::led_by_unaffected(1), 0);
}
