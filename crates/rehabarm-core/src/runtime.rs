//! The loop thread: the controller ticked at a fixed rate, lock-free rings to the session layer.
//!
//! `spawn` moves a [`Controller`] and a [`Device`] into a thread that ticks at `rate_hz` with
//! absolute deadlines (sleep until shortly before the deadline, then spin), or back to back in
//! the as-fast-as-possible mode for simulation (the loop's clock then advances by the nominal
//! period each tick). It asks the OS for real-time (FIFO) priority and reports whether it got
//! it. The session layer talks to it through two single-producer single-consumer rings
//! (`rtrb`): commands in, telemetry out; and faults out on a third. The tick itself never
//! allocates, blocks or panics; a full telemetry ring drops samples and counts them.

use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer, RingBuffer};

use crate::controller::{Controller, TickSample};
use crate::device::Device;
use crate::error::CoreError;
use crate::safety::FaultEvent;

/// What the session layer can ask of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoopCommand {
    /// Supervisor: idle -> ready.
    Arm,
    /// Supervisor: ready -> running.
    Start,
    /// Supervisor: running -> paused.
    Pause,
    /// Supervisor: paused -> running.
    Resume,
    /// Supervisor: -> idle.
    Stop,
    /// Supervisor: fault -> idle, once the cause is gone.
    Reset,
    /// Supervisor: any -> fault, at once.
    EStop,
    /// The session layer is alive.
    Heartbeat,
    /// New levels for a handle, ramped in.
    SetLevels {
        /// 0 left, 1 right.
        handle: usize,
        /// Difficulty level k [(m/s)/N].
        k: f64,
        /// eta [1/m^2].
        eta: f64,
    },
    /// End the loop.
    Shutdown,
}

/// How the loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Tick rate [Hz] (default 1000).
    pub rate_hz: f64,
    /// Spin this long before each deadline instead of sleeping [s].
    pub spin_s: f64,
    /// Tick back to back, the clock advancing by the period each tick (simulation).
    pub as_fast_as_possible: bool,
    /// Ask the OS for real-time (FIFO) priority.
    pub realtime_priority: bool,
    /// Stop after this many ticks (0: run until Shutdown).
    pub max_ticks: u64,
    /// Capacity of the telemetry ring (samples).
    pub telemetry_capacity: usize,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            rate_hz: 1000.0,
            spin_s: 100e-6,
            as_fast_as_possible: false,
            realtime_priority: true,
            max_ticks: 0,
            telemetry_capacity: 1 << 16,
        }
    }
}

const BINS: usize = 20_000; // 1 us bins up to 20 ms

/// Tick-period statistics in a preallocated histogram (no allocation per tick).
#[derive(Debug, Clone)]
pub struct PeriodStats {
    bins: Box<[u32; BINS]>,
    count: u64,
    above: u64,
    overruns: u64,
    max_s: f64,
    nominal_s: f64,
}

impl PeriodStats {
    /// Empty statistics for a nominal period; a period over 1.5 times it is an overrun.
    pub fn new(nominal_s: f64) -> Self {
        PeriodStats {
            bins: Box::new([0; BINS]),
            count: 0,
            above: 0,
            overruns: 0,
            max_s: 0.0,
            nominal_s,
        }
    }

    /// Record one period [s].
    ///
    /// Real-time safe.
    pub fn record(&mut self, period_s: f64) {
        self.count += 1;
        self.max_s = self.max_s.max(period_s);
        if period_s > 1.5 * self.nominal_s {
            self.overruns += 1;
        }
        let bin = (period_s * 1e6).floor();
        if bin >= 0.0 && (bin as usize) < BINS {
            self.bins[bin as usize] += 1;
        } else {
            self.above += 1;
        }
    }

    /// Periods recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Periods over 1.5 times the nominal one.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// The longest period [s].
    pub fn max_s(&self) -> f64 {
        self.max_s
    }

    /// The `q` quantile of the periods (0..1) [s], to the microsecond; NaN when empty.
    pub fn quantile_s(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return (i as f64 + 0.5) * 1e-6;
            }
        }
        self.max_s
    }
}

/// What the loop thread returns when it ends.
#[derive(Debug, Clone)]
pub struct LoopReport {
    /// Ticks run.
    pub ticks: u64,
    /// Telemetry samples dropped because the ring was full.
    pub dropped: u64,
    /// Tick periods (real-time mode) or tick durations (as fast as possible).
    pub periods: PeriodStats,
    /// Whether the OS granted real-time priority (and why not, if not).
    pub realtime: Result<(), String>,
    /// The last command the supervisor refused, if any.
    pub refused: Option<CoreError>,
}

/// The session layer's end of a running loop.
pub struct LoopHandle {
    /// Commands to the loop.
    pub commands: Producer<LoopCommand>,
    /// Telemetry from the loop, one sample a tick.
    pub telemetry: Consumer<TickSample>,
    /// Faults raised by the supervisor.
    pub faults: Consumer<FaultEvent>,
    join: JoinHandle<LoopReport>,
}

impl LoopHandle {
    /// Wait for the loop to end (after Shutdown or max_ticks) and take its report.
    pub fn join(self) -> Option<LoopReport> {
        self.join.join().ok()
    }

    /// Whether the loop has ended.
    pub fn finished(&self) -> bool {
        self.join.is_finished()
    }
}

fn realtime_priority() -> Result<(), String> {
    #[cfg(unix)]
    {
        use thread_priority::unix::{
            set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
            ThreadSchedulePolicy,
        };
        use thread_priority::ThreadPriority;
        let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
        set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Max, policy)
            .map_err(|e| format!("{e:?}"))
    }
    #[cfg(not(unix))]
    {
        Err("real-time priority is only asked for on Unix".to_string())
    }
}

fn apply(
    controller: &mut Controller,
    command: LoopCommand,
    now_s: f64,
) -> Result<Option<FaultEvent>, CoreError> {
    let s = controller.supervisor();
    match command {
        LoopCommand::Arm => s.arm().map(|_| None),
        LoopCommand::Start => s.start().map(|_| None),
        LoopCommand::Pause => s.pause().map(|_| None),
        LoopCommand::Resume => s.resume().map(|_| None),
        LoopCommand::Stop => s.stop().map(|_| None),
        LoopCommand::Reset => s.reset().map(|_| None),
        LoopCommand::EStop => Ok(s.estop().fault),
        LoopCommand::Heartbeat => {
            s.heartbeat(now_s);
            Ok(None)
        }
        LoopCommand::SetLevels { handle, k, eta } => {
            controller.set_levels(handle, k, eta).map(|_| None)
        }
        LoopCommand::Shutdown => Ok(None),
    }
}

/// Start the loop thread with `controller` and `device` (see the module docs).
pub fn spawn<D: Device + Send + 'static>(
    mut controller: Controller,
    mut device: D,
    config: LoopConfig,
) -> Result<LoopHandle, CoreError> {
    if !(config.rate_hz.is_finite() && config.rate_hz > 0.0 && config.rate_hz <= 100_000.0) {
        return Err(CoreError::InvalidParameter {
            name: "rate_hz",
            value: config.rate_hz,
            expected: "0 < rate_hz <= 100000 [Hz]",
        });
    }
    let (commands, mut inbox) = RingBuffer::<LoopCommand>::new(1024);
    let (mut outbox, telemetry) = RingBuffer::<TickSample>::new(config.telemetry_capacity.max(16));
    let (mut fault_out, faults) = RingBuffer::<FaultEvent>::new(256);
    let join = std::thread::Builder::new()
        .name("rehabarm-loop".into())
        .spawn(move || {
            let realtime = if config.realtime_priority && !config.as_fast_as_possible {
                realtime_priority()
            } else {
                Err("not asked for".to_string())
            };
            let period = Duration::from_secs_f64(1.0 / config.rate_hz);
            let spin = Duration::from_secs_f64(config.spin_s.max(0.0));
            let mut stats = PeriodStats::new(period.as_secs_f64());
            let start = Instant::now();
            let mut deadline = start;
            let mut last_tick = start;
            let mut ticks = 0u64;
            let mut dropped = 0u64;
            let mut refused = None;
            loop {
                let now_s = if config.as_fast_as_possible {
                    ticks as f64 * period.as_secs_f64()
                } else {
                    start.elapsed().as_secs_f64()
                };
                let began = Instant::now();
                let (sample, fault) = controller.tick(&mut device, now_s);
                if outbox.push(sample).is_err() {
                    dropped += 1;
                }
                if let Some(event) = fault {
                    let _ = fault_out.push(event);
                }
                // commands act after the tick, on the next one (an arm needs a sample first)
                let mut shutdown = false;
                while let Ok(command) = inbox.pop() {
                    match command {
                        LoopCommand::Shutdown => shutdown = true,
                        _ => match apply(&mut controller, command, now_s) {
                            Ok(Some(event)) => {
                                let _ = fault_out.push(event);
                            }
                            Ok(None) => {}
                            Err(e) => refused = Some(e),
                        },
                    }
                }
                ticks += 1;
                if shutdown {
                    break;
                }
                if config.as_fast_as_possible {
                    stats.record(began.elapsed().as_secs_f64());
                } else {
                    let tick_time = Instant::now();
                    if ticks > 1 {
                        stats.record((began - last_tick).as_secs_f64());
                    }
                    last_tick = began;
                    deadline += period;
                    if let Some(rest) = deadline.checked_duration_since(tick_time) {
                        if rest > spin {
                            std::thread::sleep(rest - spin);
                        }
                        while Instant::now() < deadline {
                            std::hint::spin_loop();
                        }
                    } else {
                        deadline = tick_time; // overrun: do not try to catch up in a burst
                    }
                }
                if config.max_ticks > 0 && ticks >= config.max_ticks {
                    break;
                }
            }
            LoopReport {
                ticks,
                dropped,
                periods: stats,
                realtime,
                refused,
            }
        })
        .map_err(|_| CoreError::InvalidParameter {
            name: "thread",
            value: 0.0,
            expected: "the OS to start the loop thread",
        })?;
    Ok(LoopHandle {
        commands,
        telemetry,
        faults,
        join,
    })
}
