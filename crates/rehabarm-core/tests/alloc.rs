//! The field query is real-time safe: it never allocates (a counting global allocator).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic
#![allow(unsafe_code)] // the counting allocator of this test only

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::TestRobot;
use rehabarm_core::admittance::step;
use rehabarm_core::{
    repulsive, AxisParams, AxisState, DeviceSample, FieldParams, HandleSample, Polygon, Supervisor,
};

struct Counting;

thread_local! {
    // per thread, so that tests running in parallel do not count each other's allocations
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn field_queries_do_not_allocate() {
    let v = common::star(1000, |i| 0.3 + 0.05 * ((i * 7) as f64).sin());
    let poly = Polygon::new(&v, [0.0, 0.0]).expect("valid");
    let params = FieldParams::new(530.0, 0.1, 1.0).expect("params");
    let before = allocations();
    let mut total = 0.0;
    for k in 0..10_000 {
        let a = k as f64 * 0.001;
        let r = 0.2 + 0.2 * ((k % 100) as f64 / 100.0);
        if let Ok(s) = repulsive(&poly, &params, [r * a.cos(), r * a.sin()]) {
            total += s.force_n[0];
        }
        let _ = repulsive(&poly, &params, [f64::NAN, 0.0]);
    }
    let after = allocations();
    assert_eq!(after - before, 0, "a field query allocated");
    assert!(total.is_finite());
}

#[test]
fn supervisor_and_admittance_ticks_do_not_allocate() {
    let limits = common::limits();
    let sample = |t: f64, fx: f64| DeviceSample {
        time_s: t,
        handles: [
            HandleSample {
                position_m: [-0.4, 0.1, 0.0],
                force_n: [fx, 0.0, 0.0],
                ..HandleSample::default()
            },
            HandleSample {
                position_m: [0.4, 0.1, 0.0],
                ..HandleSample::default()
            },
        ],
        estop: false,
    };
    let mut s = Supervisor::new(limits).expect("limits");
    s.tick(0.0, Some(sample(0.0, 0.0)));
    s.arm().expect("arm");
    s.start().expect("start");
    let axis = AxisParams::velocity_admittance(0.05, 0.5).expect("params");
    let mut state = AxisState::default();
    let before = allocations();
    let mut t = 0.0;
    for k in 0..10_000 {
        t += 0.001;
        s.heartbeat(t);
        let fx = if k == 9_000 { 100.0 } else { 2.0 }; // a fault near the end, too
        let v = s.tick(t, Some(sample(t, fx)));
        state = step(&axis, state, fx * v.output_scale, 0.001).expect("step");
    }
    let after = allocations();
    assert_eq!(after - before, 0, "a tick allocated");
    assert!(state.position_m.is_finite());
}

#[test]
fn controller_ticks_do_not_allocate() {
    let mut c = common::controller(common::limits(), 0.5, 0.05);
    let mut robot = TestRobot::new();
    c.tick(&mut robot, 0.0);
    c.supervisor().arm().expect("arm");
    c.supervisor().start().expect("start");
    robot.force[0] = [2.0, 1.0, 0.0];
    let before = allocations();
    let mut t = 0.0;
    for k in 0..10_000 {
        t += 0.001;
        c.supervisor().heartbeat(t);
        if k == 5_000 {
            c.set_levels(0, 0.02, 530.0).expect("levels");
        }
        c.tick(&mut robot, t);
    }
    assert_eq!(allocations() - before, 0, "a controller tick allocated");
}
