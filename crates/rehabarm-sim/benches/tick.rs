//! One controller tick for both handles on the simulated robot (read, safety, field,
//! admittance, write, telemetry; the virtual subject included), and a 40-round session as fast
//! as possible (the median of 5 runs, with a checksum of its samples: an optimisation must
//! leave it unchanged). Prints one JSON object; `bench/bench_tick.py` runs it beside its peers.
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic, missing_docs)]

use std::time::Instant;

use rehabarm_core::{
    spawn, AxisParams, Controller, ControllerConfig, LevelMapping, LoopConfig, Polygon,
    SafetyLimits, Supervisor,
};
use rehabarm_sim::{run_rounds, RoundSpec, Row, SimDevice, SubjectParams, Task, VirtualSubject};

fn ring(cx: f64, cy: f64, r: f64, n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            [cx + r * a.cos(), cy + r * a.sin()]
        })
        .collect()
}

fn setup() -> (Controller, SimDevice) {
    let travel = [
        [[-0.7, -0.02], [-0.3, 0.28], [-0.1, 0.1]],
        [[0.02, 0.7], [-0.3, 0.28], [-0.1, 0.1]],
    ];
    let poly = |cx: f64, r: f64| Polygon::new(&ring(cx, 0.1, r, 90), [cx, 0.1]).unwrap();
    let limits = SafetyLimits {
        max_force_n: 80.0,
        max_speed_m_s: 1.0,
        sensor_range_n: 200.0,
        max_sample_age_s: 0.005,
        clock_tolerance_s: 0.005,
        max_clock_drift: 2e-4,
        device_timeout_s: 0.02,
        session_timeout_s: 1.0,
        small_force_n: 3.0,
        ramp_s: SafetyLimits::DEFAULT_RAMP_S,
        walls: [Some(poly(-0.33, 0.33)), Some(poly(0.33, 0.33))],
        travel_m: travel,
    };
    let config = ControllerConfig {
        boundaries: [poly(-0.33, 0.3), poly(0.33, 0.3)],
        base: AxisParams::new(0.5, 1.0, 0.0, 0.0).unwrap(),
        mapping: LevelMapping::Compliance,
        d0_m: 0.1,
        gain_nm: 1.0,
        ramp_s: 0.1,
        k0: [0.05, 0.05],
        eta0: [530.0, 530.0],
    };
    let subjects = [
        VirtualSubject::new(SubjectParams::healthy(), 1),
        VirtualSubject::new(SubjectParams::healthy(), 2),
    ];
    let device = SimDevice::new(
        subjects,
        [[-0.4, 0.2, 0.0], [0.4, 0.2, 0.0]],
        travel,
        SimDevice::DEFAULT_LAG_S,
    )
    .unwrap();
    (
        Controller::new(config, Supervisor::new(limits).unwrap()).unwrap(),
        device,
    )
}

fn rounds(n: usize) -> Vec<RoundSpec> {
    (0..n)
        .map(|r| {
            let (a, b) = if r % 2 == 0 {
                ([-0.4, 0.2], [-0.23, 0.05])
            } else {
                ([-0.23, 0.05], [-0.4, 0.2])
            };
            RoundSpec {
                left: Task::Reach {
                    from: a,
                    to: b,
                    duration_s: 2.5,
                    start_s: 0.0,
                },
                right: Task::Reach {
                    from: [-a[0], a[1]],
                    to: [-b[0], b[1]],
                    duration_s: 2.5,
                    start_s: 0.0,
                },
                duration_s: 3.0,
            }
        })
        .collect()
}

/// FNV-1a over every field of every row: equal checksums, bit-identical samples (to compare
/// builds: an optimisation must not change it).
fn checksum(rows: &[Row]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bits: u64| {
        for byte in bits.to_le_bytes() {
            h = (h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for r in rows {
        eat(u64::from(r.round));
        eat(r.t_s.to_bits());
        for side in 0..2 {
            for axis in 0..2 {
                eat(r.position_m[side][axis].to_bits());
                eat(r.force_human_n[side][axis].to_bits());
                eat(r.force_rep_n[side][axis].to_bits());
            }
            eat(u64::from(r.inside[side]));
        }
    }
    h
}

fn main() {
    // one tick at a time, timed one by one
    let (mut c, mut dev) = setup();
    let spec = rounds(40);
    let mut rows: Vec<Row> = Vec::with_capacity(130_000);
    run_rounds(&mut c, &mut dev, &spec[..1], 0.001, &mut rows).unwrap(); // warm up, armed
    let n = 120_000usize;
    let mut ticks_ns = Vec::with_capacity(n);
    dev.subject(0).set_task(spec[0].left.clone());
    let mut t = 3.0;
    for _ in 0..n {
        t += 0.001;
        c.supervisor().heartbeat(t);
        let began = Instant::now();
        let out = c.tick(&mut dev, t);
        ticks_ns.push(began.elapsed().as_nanos() as f64);
        std::hint::black_box(out);
    }
    ticks_ns.sort_by(f64::total_cmp);
    let q = |p: f64| ticks_ns[((p * n as f64) as usize).min(n - 1)];
    // a 40-round session, as fast as possible: the median of 5 runs (each from the same start)
    let mut walls = Vec::new();
    let (mut simulated, mut rows_checksum, mut ticks) = (0.0, 0, 0);
    for _ in 0..5 {
        let (mut c, mut dev) = setup();
        let mut rows: Vec<Row> = Vec::with_capacity(130_000);
        let began = Instant::now();
        simulated = run_rounds(&mut c, &mut dev, &spec, 0.001, &mut rows).unwrap();
        walls.push(began.elapsed().as_secs_f64());
        rows_checksum = checksum(&rows);
        ticks = rows.len();
    }
    walls.sort_by(f64::total_cmp);
    let (wall, wall_min) = (walls[walls.len() / 2], walls[0]);
    // the 1 kHz loop thread, 5,000 ticks: its periods
    let (c, dev) = setup();
    let report = spawn(
        c,
        dev,
        LoopConfig {
            max_ticks: 5_000,
            ..LoopConfig::default()
        },
    )
    .unwrap()
    .join()
    .unwrap();
    let periods = &report.periods;
    let period_us = |q: f64| periods.quantile_s(q) * 1e6;
    // how late each wake-up from clock_nanosleep came: what cyclictest measures
    let late_us = |q: f64| report.lateness.quantile_s(q) * 1e6;
    // the clock itself, to subtract mentally
    let began = Instant::now();
    for _ in 0..n {
        std::hint::black_box(Instant::now());
    }
    let clock_ns = began.elapsed().as_nanos() as f64 / n as f64;
    println!(
        "{{\"tick_median_ns\": {:.1}, \"tick_p99_ns\": {:.1}, \"tick_max_ns\": {:.1}, \"clock_ns\": {:.1}, \
         \"session_rounds\": 40, \"session_simulated_s\": {simulated:.3}, \"session_wall_s\": {wall:.6}, \"session_wall_min_s\": {wall_min:.6}, \
         \"session_realtime_factor\": {:.1}, \"session_ns_per_tick\": {:.1}, \
         \"session_rows_checksum\": \"{rows_checksum:016x}\", \
         \"loop_period_median_us\": {:.1}, \"loop_period_p99_us\": {:.1}, \"loop_overruns\": {}, \
         \"loop_lateness_median_us\": {:.1}, \"loop_lateness_p99_us\": {:.1}, \
         \"loop_realtime_priority\": {}}}",
        q(0.5),
        q(0.99),
        ticks_ns[n - 1],
        clock_ns,
        simulated / wall,
        wall * 1e9 / ticks as f64,
        period_us(0.5),
        period_us(0.99),
        periods.overruns(),
        late_us(0.5),
        late_us(0.99),
        report.realtime.is_ok(),
    );
}
