//! What runs in a tick is real-time safe: it never allocates nor frees (a counting global
//! allocator).
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // tests may panic
#![allow(unsafe_code)] // the counting allocator of this test only

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::TestRobot;
use rehabarm_core::admittance::step;
use rehabarm_core::{
    repulsive, spawn, AxisParams, AxisState, CoreError, CouplingParams, Device, DeviceCommand,
    DeviceSample, FieldParams, HandleSample, LoopCommand, LoopConfig, Mode, Polygon, Supervisor,
};

struct Counting;

thread_local! {
    // per thread, so that tests running in parallel do not count each other's allocations
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    static FREES: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

fn frees() -> usize {
    FREES.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let _ = FREES.try_with(|c| c.set(c.get() + 1));
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        let _ = FREES.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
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
    let before = (allocations(), frees());
    let mut t = 0.0;
    for k in 0..10_000 {
        t += 0.001;
        c.supervisor().heartbeat(t);
        if k == 5_000 {
            c.set_levels(0, 0.02, 530.0).expect("levels");
        }
        c.tick(&mut robot, t);
    }
    assert_eq!(allocations() - before.0, 0, "a controller tick allocated");
    assert_eq!(frees() - before.1, 0, "a controller tick freed");
}

#[test]
fn coupled_controller_ticks_neither_allocate_nor_free() {
    let mut c =
        common::controller(common::limits(), 0.5, 0.05).with_coupling(CouplingParams::default());
    let mut robot = TestRobot::new();
    c.tick(&mut robot, 0.0);
    c.supervisor().arm().expect("arm");
    c.supervisor().start().expect("start");
    robot.force[0] = [2.0, 1.0, 0.0];
    let before = (allocations(), frees());
    let mut t = 0.0;
    let mut coupled = 0;
    for k in 0..10_000 {
        t += 0.001;
        c.supervisor().heartbeat(t);
        match k {
            100 => c.set_coupling(Some(0)).expect("on"),
            4_000 => c.set_coupling(None).expect("off"),
            4_050 => assert!(c.set_coupling(Some(1)).is_err(), "refused while in force"),
            6_000 => c.set_coupling(Some(1)).expect("the other leader"),
            _ => {}
        }
        let (s, _) = c.tick(&mut robot, t);
        if s.force_coupling_n != [[0.0; 2]; 2] {
            coupled += 1;
        }
    }
    assert_eq!(allocations() - before.0, 0, "a coupled tick allocated");
    assert_eq!(frees() - before.1, 0, "a coupled tick freed");
    assert!(coupled > 7_000, "coupled in {coupled} ticks");
}

/// The test robot, publishing the loop thread's allocation and free counts at every read.
struct Probe {
    robot: TestRobot,
    reads: Arc<AtomicUsize>,
    allocs: Arc<AtomicUsize>,
    frees: Arc<AtomicUsize>,
}

impl Device for Probe {
    fn read(&mut self, now_s: f64) -> Result<Option<DeviceSample>, CoreError> {
        self.allocs.store(allocations(), Ordering::SeqCst);
        self.frees.store(frees(), Ordering::SeqCst);
        self.reads.fetch_add(1, Ordering::SeqCst);
        self.robot.read(now_s)
    }

    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError> {
        self.robot.write(command)
    }
}

#[test]
fn the_loop_thread_neither_allocates_nor_frees_between_ticks() {
    // stepped, so that every tick is one the test granted; commands of every answered kind,
    // telemetry and replies all pass through the rings meanwhile
    let (reads, allocs, fr) = (
        Arc::new(AtomicUsize::new(0)),
        Arc::new(AtomicUsize::new(0)),
        Arc::new(AtomicUsize::new(0)),
    );
    let mut robot = TestRobot::new();
    robot.force[0] = [2.0, 1.0, 0.0];
    let probe = Probe {
        robot,
        reads: Arc::clone(&reads),
        allocs: Arc::clone(&allocs),
        frees: Arc::clone(&fr),
    };
    let config = LoopConfig {
        mode: Mode::Stepped,
        telemetry_capacity: 1024,
        ..LoopConfig::default()
    };
    let controller =
        common::controller(common::limits(), 0.5, 0.05).with_coupling(CouplingParams::default());
    let mut handle = spawn(controller, probe, config).expect("spawn");
    let grant = |handle: &mut rehabarm_core::LoopHandle, ticks: u64, total: usize| {
        handle
            .commands
            .push(LoopCommand::Grant { ticks })
            .expect("room");
        handle.wake();
        let deadline = Instant::now() + Duration::from_secs(10);
        while reads.load(Ordering::SeqCst) < total {
            while handle.telemetry.pop().is_ok() {}
            assert!(Instant::now() < deadline, "the loop stalled");
            std::thread::yield_now();
        }
        while handle.telemetry.pop().is_ok() {}
    };
    grant(&mut handle, 10, 10);
    for command in [LoopCommand::Arm, LoopCommand::Start] {
        handle.commands.push(command).expect("room");
    }
    grant(&mut handle, 10, 20);
    let before = (allocs.load(Ordering::SeqCst), fr.load(Ordering::SeqCst));
    let mut total = 20;
    for (i, command) in [
        LoopCommand::SetCoupling { leader: Some(0) },
        LoopCommand::SetLevels {
            handle: 1,
            k: 0.03,
            eta: 500.0,
        },
        LoopCommand::Heartbeat,
        LoopCommand::Pause,
        LoopCommand::Resume,
        LoopCommand::BeginRound { round: 3 },
        LoopCommand::Start, // refused: the refusal is allocation-free too
        LoopCommand::SetCoupling { leader: None },
    ]
    .into_iter()
    .enumerate()
    {
        handle.commands.push(command).expect("room");
        total += 500 + i;
        grant(&mut handle, 500 + i as u64, total);
        while handle.replies.pop().is_ok() {}
    }
    let after = (allocs.load(Ordering::SeqCst), fr.load(Ordering::SeqCst));
    assert_eq!(after.0 - before.0, 0, "the loop thread allocated");
    assert_eq!(after.1 - before.1, 0, "the loop thread freed");
    handle.commands.push(LoopCommand::Shutdown).expect("room");
    handle.wake();
    let report = handle.join().expect("report");
    assert_eq!(report.ticks as usize, total);
    assert!(matches!(
        report.refused,
        Some(CoreError::Refused {
            command: "start",
            ..
        })
    ));
}
