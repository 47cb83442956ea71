//! Shapes shared by the integration tests and the benchmark.
#![allow(dead_code)]

use rehabarm_core::{
    AxisParams, Controller, ControllerConfig, CoreError, Device, DeviceCommand, DeviceSample,
    HandleSample, LevelMapping, Point2, Polygon, SafetyLimits, Supervisor,
};

/// A star-shaped polygon around the origin: `n` vertices at equal angles, radii from `radius`.
pub fn star(n: usize, radius: impl Fn(usize) -> f64) -> Vec<Point2> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let r = radius(i);
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// A C-shaped (non-convex, not star-shaped) region opening to +x, about 0.4 m across, whose
/// area centroid lies in the gap: an interior reference point must be chosen.
pub fn c_shape() -> Vec<Point2> {
    vec![
        [0.2, 0.2],
        [-0.2, 0.2],
        [-0.2, -0.2],
        [0.2, -0.2],
        [0.2, -0.12],
        [-0.1, -0.12],
        [-0.1, 0.12],
        [0.2, 0.12],
    ]
}

/// An ideal robot: each handle moves exactly at the commanded velocity; the person pushes with
/// a scripted force.
pub struct TestRobot {
    pub position: [[f64; 3]; 2],
    pub velocity: [[f64; 3]; 2],
    pub force: [[f64; 3]; 2],
    pub time_s: f64,
    pub writes: usize,
    pub last_hold: bool,
}

impl TestRobot {
    pub fn new() -> Self {
        TestRobot {
            position: [[-0.4, 0.1, 0.0], [0.4, 0.1, 0.0]],
            velocity: [[0.0; 3]; 2],
            force: [[0.0; 3]; 2],
            time_s: 0.0,
            writes: 0,
            last_hold: true,
        }
    }
}

impl Device for TestRobot {
    fn read(&mut self, now_s: f64) -> Result<Option<DeviceSample>, CoreError> {
        let dt = now_s - self.time_s;
        for h in 0..2 {
            for a in 0..3 {
                self.position[h][a] += self.velocity[h][a] * dt;
            }
        }
        self.time_s = now_s;
        let handle = |h: usize| HandleSample {
            position_m: self.position[h],
            velocity_m_s: self.velocity[h],
            force_n: self.force[h],
        };
        Ok(Some(DeviceSample {
            time_s: now_s,
            handles: [handle(0), handle(1)],
            estop: false,
        }))
    }

    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError> {
        self.writes += 1;
        self.last_hold = command.hold;
        for h in 0..2 {
            self.velocity[h] = if command.hold {
                [0.0; 3]
            } else {
                command.handles[h].velocity_m_s
            };
        }
        Ok(())
    }
}

/// An axis-aligned square of half-width `half` centred at (`cx`, 0), referenced at its centre.
pub fn square(cx: f64, half: f64) -> Polygon {
    Polygon::new(
        &[
            [cx - half, -half],
            [cx + half, -half],
            [cx + half, half],
            [cx - half, half],
        ],
        [cx, 0.0],
    )
    .expect("a square")
}

/// Limits for a test bench: walls 0.35 m around each handle's field of 0.3 m.
pub fn limits() -> SafetyLimits {
    SafetyLimits {
        max_force_n: 60.0,
        max_speed_m_s: 0.8,
        sensor_range_n: 200.0,
        max_sample_age_s: 0.005,
        clock_tolerance_s: 0.005,
        max_clock_drift: 2e-4,
        device_timeout_s: 0.01,
        session_timeout_s: 0.5,
        small_force_n: 3.0,
        ramp_s: 0.2,
        walls: [Some(square(-0.4, 0.35)), Some(square(0.4, 0.35))],
        travel_m: [
            [[-0.8, -0.02], [-0.4, 0.4], [-0.1, 0.1]],
            [[0.02, 0.8], [-0.4, 0.4], [-0.1, 0.1]],
        ],
    }
}

/// A controller on square fields of 0.3 m with `limits`, virtual mass `mass_kg` and level `k`.
pub fn controller(limits: SafetyLimits, mass_kg: f64, k: f64) -> Controller {
    let config = ControllerConfig {
        boundaries: [square(-0.4, 0.3), square(0.4, 0.3)],
        base: AxisParams::new(mass_kg, 1.0, 0.0, 0.0).expect("base"),
        mapping: LevelMapping::Compliance,
        d0_m: 0.1,
        gain_nm: 1.0,
        ramp_s: 0.1,
        k0: [k, k],
        eta0: [400.0, 400.0],
    };
    Controller::new(config, Supervisor::new(limits).expect("limits")).expect("config")
}

/// A campaign's size: the environment variable `name` (`make fuzz` sets the long runs'), else
/// `default` (the test suite's bounded run).
pub fn size<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// SplitMix64 (Steele, Lea and Flood 2014): a seeded stream for the campaigns, its sequence a
/// fixed function of the seed (the figures in docs/safety.md are reproducible from it).
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 bits.
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// An index below `n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    /// A byte.
    pub fn byte(&mut self) -> u8 {
        self.next() as u8
    }

    /// True one time in `one_in`.
    pub fn chance(&mut self, one_in: usize) -> bool {
        self.below(one_in) == 0
    }
}
