//! `rehabarm._core.ControlLoop`: the loop thread of the core under Python's control.
//!
//! The command side (commands in, answers out) and the telemetry side (samples and faults out)
//! sit behind separate locks, so an e-stop never waits behind a telemetry poll. Every wait (an
//! answer, a grant's samples, the thread's end) releases the GIL.

use std::net::SocketAddr;
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rehabarm_core::{
    spawn, Answer, CoreError, FaultEvent, Latest, LatestOutput, LoopCommand, LoopConfig, LoopReply,
    LoopReport, Mode, TickSample, UdpDevice,
};
use rtrb::{Consumer, Producer};

use crate::args::{loop_mode, BenchArg, ControllerArg, DeviceArg, RunArg, TaskArg};
use crate::convert::{fault_dict, latest_dict, report_dict, Columns};
use crate::sim::Bench;
use crate::{core_error, raise};

const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

struct CommandSide {
    commands: Producer<LoopCommand>,
    replies: Consumer<LoopReply>,
}

struct TelemetrySide {
    telemetry: Consumer<TickSample>,
    faults: Consumer<FaultEvent>,
}

/// The loop thread of the core, running a controller on a simulated or a UDP robot.
#[pyclass(module = "rehabarm._core", frozen)]
pub struct ControlLoop {
    command: Mutex<CommandSide>,
    telemetry: Mutex<TelemetrySide>,
    latest: Mutex<LatestOutput<Option<Latest>>>,
    join: Mutex<Option<JoinHandle<LoopReport>>>,
    thread: std::thread::Thread,
    mode: Mode,
}

fn input_error(py: Python<'_>, message: String) -> PyErr {
    raise(py, "InputError", message, "", &[])
}

fn loop_error(py: Python<'_>, message: &str) -> PyErr {
    raise(py, "RehabarmError", message.to_string(), "", &[])
}

#[pymethods]
impl ControlLoop {
    /// Start the loop on `device` (see rehabarm.control.ControlLoop for the arguments); the
    /// simulated subject takes `schedule`'s tasks, a (left, right) pair a round.
    #[new]
    #[pyo3(signature = (bench, controller, device, run, schedule=Vec::new()))]
    fn new(
        py: Python<'_>,
        bench: BenchArg<'_>,
        controller: ControllerArg,
        device: DeviceArg,
        run: RunArg,
        schedule: Vec<(TaskArg, TaskArg)>,
    ) -> PyResult<Self> {
        let mode = loop_mode(py, &run.mode)?;
        let bench = Bench::new(py, &bench)?;
        let config = LoopConfig {
            rate_hz: controller.tick.rate_hz,
            mode,
            realtime_priority: run.realtime_priority,
            lock_memory: run.lock_memory,
            ..LoopConfig::default()
        };
        let controller = bench
            .controller(&controller)
            .map_err(|e| core_error(py, e, ""))?;
        let handle = match device {
            DeviceArg::Sim { subject, lag_s } => {
                let rounds = schedule.into_iter().map(|(l, r)| [l.0, r.0]).collect();
                let sim = bench.sim_device(py, &subject, lag_s)?.with_schedule(rounds);
                spawn(controller, sim, config)
            }
            DeviceArg::Udp { local, peer } => {
                let parse = |name: &str, text: &str| {
                    text.parse::<SocketAddr>().map_err(|_| {
                        input_error(
                            py,
                            format!("{name} {text:?}: expected HOST:PORT (an IP address)"),
                        )
                    })
                };
                let local = parse("udp_local", &local)?;
                let peer = parse("udp_peer", &peer)?;
                let udp = UdpDevice::connect(local, peer)
                    .map_err(|e| core_error(py, e, &format!("udp {local} -> {peer}")))?;
                spawn(controller, udp, config)
            }
        }
        .map_err(|e| core_error(py, e, ""))?;
        let thread = handle.join.thread().clone();
        Ok(ControlLoop {
            command: Mutex::new(CommandSide {
                commands: handle.commands,
                replies: handle.replies,
            }),
            telemetry: Mutex::new(TelemetrySide {
                telemetry: handle.telemetry,
                faults: handle.faults,
            }),
            latest: Mutex::new(handle.latest),
            join: Mutex::new(Some(handle.join)),
            thread,
            mode,
        })
    }

    /// Send a supervisor command (arm, start, pause, resume, stop, reset, estop, status) and
    /// wait for its answer: the state after it. A refusal raises with the supervisor's reason.
    fn command(&self, py: Python<'_>, name: &str) -> PyResult<String> {
        Ok(self.command_timed(py, name)?.0)
    }

    /// As `command`, with when it took effect: (state, time_s on the loop's clock).
    fn command_timed(&self, py: Python<'_>, name: &str) -> PyResult<(String, f64)> {
        let command = match name {
            "arm" => LoopCommand::Arm,
            "start" => LoopCommand::Start,
            "pause" => LoopCommand::Pause,
            "resume" => LoopCommand::Resume,
            "stop" => LoopCommand::Stop,
            "reset" => LoopCommand::Reset,
            "estop" => LoopCommand::EStop,
            "status" => LoopCommand::Status,
            _ => {
                return Err(input_error(
                    py,
                    format!(
                        "command {name:?}: expected arm, start, pause, resume, stop, reset, \
                         estop or status"
                    ),
                ))
            }
        };
        let answer = self.answer(py, command)?;
        Ok((answer.state.name().to_string(), answer.time_s))
    }

    /// New k [(m/s)/N] and eta [1/m^2] for a handle (0 left, 1 right), ramped in.
    fn set_levels(&self, py: Python<'_>, handle: usize, k: f64, eta: f64) -> PyResult<String> {
        self.ask(py, LoopCommand::SetLevels { handle, k, eta })
    }

    /// Mirror-couple the handles with `leader` leading (0 left, 1 right), or uncouple (None).
    #[pyo3(signature = (leader))]
    fn set_coupling(&self, py: Python<'_>, leader: Option<usize>) -> PyResult<String> {
        self.ask(py, LoopCommand::SetCoupling { leader })
    }

    /// Round `round` starts now: the simulated subject takes that round's scheduled tasks.
    fn begin_round(&self, py: Python<'_>, round: u32) -> PyResult<String> {
        self.ask(py, LoopCommand::BeginRound { round })
    }

    /// The session layer is alive (real time: at least every session timeout).
    fn heartbeat(&self, py: Python<'_>) -> PyResult<()> {
        self.send(py, LoopCommand::Heartbeat)
    }

    /// Stepped mode: run `ticks` more ticks and return their telemetry (columns of
    /// rehabarm.records.SAMPLE_SCHEMA without round). Releases the GIL while it waits.
    fn advance<'py>(&self, py: Python<'py>, ticks: u64) -> PyResult<Bound<'py, PyDict>> {
        if self.mode != Mode::Stepped {
            return Err(input_error(py, "advance: only in mode 'stepped'".into()));
        }
        self.send(py, LoopCommand::Grant { ticks })?;
        let wanted = ticks as usize;
        let mut rows: Vec<TickSample> = Vec::with_capacity(wanted);
        let locked = py.detach(|| {
            let Ok(mut side) = self.telemetry.lock() else {
                return false;
            };
            let mut idle = 0u32;
            while rows.len() < wanted {
                let mut got = false;
                while let Ok(sample) = side.telemetry.pop() {
                    rows.push(sample);
                    got = true;
                    if rows.len() == wanted {
                        break;
                    }
                }
                if got {
                    idle = 0;
                    continue;
                }
                if self.thread_ended() {
                    break;
                }
                idle += 1;
                if idle < 64 {
                    std::thread::yield_now();
                } else {
                    std::thread::sleep(Duration::from_micros(50));
                }
            }
            true
        });
        if !locked {
            return Err(loop_error(py, "telemetry lock poisoned"));
        }
        py.detach(|| Columns::gather(&rows)).into_dict(py)
    }

    /// Real time or free mode: the telemetry that has arrived (at most `max_samples`).
    #[pyo3(signature = (max_samples=1_000_000))]
    fn drain<'py>(&self, py: Python<'py>, max_samples: usize) -> PyResult<Bound<'py, PyDict>> {
        let rows = py.detach(|| {
            let mut side = self.telemetry.lock().ok()?;
            let mut rows = Vec::with_capacity(side.telemetry.slots().min(max_samples));
            while rows.len() < max_samples {
                match side.telemetry.pop() {
                    Ok(sample) => rows.push(sample),
                    Err(_) => break,
                }
            }
            Some(rows)
        });
        let rows = rows.ok_or_else(|| loop_error(py, "telemetry lock poisoned"))?;
        py.detach(|| Columns::gather(&rows)).into_dict(py)
    }

    /// The newest tick as one row (None before the first), read without draining the
    /// telemetry: the columns of `drain` as numbers, `tick_monotonic_s` (when the tick began,
    /// on time.monotonic's clock) and `tick`. Wait-free for the loop.
    fn latest<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let newest = py.detach(|| self.latest.lock().ok().map(|mut out| *out.read()));
        match newest.ok_or_else(|| loop_error(py, "latest lock poisoned"))? {
            Some(latest) => Ok(Some(latest_dict(py, &latest)?)),
            None => Ok(None),
        }
    }

    /// The faults raised since the last call: dicts with time_s, cause and its values.
    fn faults<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let events = py.detach(|| {
            let mut side = self.telemetry.lock().ok()?;
            let mut events = Vec::new();
            while let Ok(event) = side.faults.pop() {
                events.push(event);
            }
            Some(events)
        });
        let events = events.ok_or_else(|| loop_error(py, "telemetry lock poisoned"))?;
        let list = PyList::empty(py);
        for event in &events {
            list.append(fault_dict(py, event)?)?;
        }
        Ok(list)
    }

    /// Whether the loop thread has ended.
    #[getter]
    fn finished(&self) -> bool {
        self.thread_ended()
    }

    /// End the loop (the device is left holding) and return its report; None if already closed.
    fn close<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(join) = self
            .join
            .lock()
            .map_err(|_| loop_error(py, "join lock poisoned"))?
            .take()
        else {
            return Ok(None);
        };
        let report = py.detach(|| {
            if let Ok(mut side) = self.command.lock() {
                let _ = side.commands.push(LoopCommand::Shutdown);
            }
            // a stepped loop waiting for room in the telemetry ring sees the shutdown first
            while !join.is_finished() {
                self.thread.unpark();
                if let Ok(mut side) = self.telemetry.try_lock() {
                    while side.telemetry.pop().is_ok() {}
                }
                std::thread::sleep(Duration::from_micros(200));
            }
            join.join()
        });
        let report = report.map_err(|_| loop_error(py, "the loop thread panicked"))?;
        Ok(Some(report_dict(py, &report)?))
    }
}

/// A loop dropped without `close()` is told to end (it writes hold), not left ticking.
impl Drop for ControlLoop {
    fn drop(&mut self) {
        if let Ok(mut side) = self.command.lock() {
            let _ = side.commands.push(LoopCommand::Shutdown);
        }
        self.thread.unpark();
    }
}

impl ControlLoop {
    fn thread_ended(&self) -> bool {
        match self.join.lock() {
            Ok(guard) => guard.as_ref().is_none_or(|j| j.is_finished()),
            Err(_) => true,
        }
    }

    /// Push a command that has no answer. The locks are always taken without the GIL, so a
    /// thread holding one never waits for the GIL.
    fn send(&self, py: Python<'_>, command: LoopCommand) -> PyResult<()> {
        let sent = py.detach(|| {
            let mut side = self.command.lock().map_err(|_| "command lock poisoned")?;
            side.commands
                .push(command)
                .map_err(|_| "the loop's command ring is full: is the loop running?")?;
            self.thread.unpark();
            Ok(())
        });
        sent.map_err(|message: &str| loop_error(py, message))
    }

    fn ask(&self, py: Python<'_>, command: LoopCommand) -> PyResult<String> {
        Ok(self.answer(py, command)?.state.name().to_string())
    }

    fn answer(&self, py: Python<'_>, command: LoopCommand) -> PyResult<Answer> {
        if self.thread_ended() {
            return Err(loop_error(py, "the loop has ended: start a new one"));
        }
        let answer = py.detach(|| {
            let Ok(mut side) = self.command.lock() else {
                return Err("command lock poisoned");
            };
            while side.replies.pop().is_ok() {} // answers nobody waited for
            if side.commands.push(command).is_err() {
                return Err("the loop's command ring is full: is the loop running?");
            }
            self.thread.unpark();
            let until = Instant::now() + ANSWER_TIMEOUT;
            let mut polls = 0u32;
            loop {
                if let Ok(reply) = side.replies.pop() {
                    return Ok(reply);
                }
                if Instant::now() > until {
                    return Err("the loop did not answer within 5 s: has it ended or stalled?");
                }
                // an answer takes a few microseconds (a tick at most): yield first; a sleep
                // lasts 50 us or more on Linux, ten times the usual wait
                polls += 1;
                if polls < 2_000 {
                    std::thread::yield_now();
                } else {
                    std::thread::sleep(Duration::from_micros(20));
                }
            }
        });
        match answer {
            Ok(Ok(answer)) => Ok(answer),
            Ok(Err(e)) => Err(refusal(py, e)),
            Err(message) => Err(loop_error(py, message)),
        }
    }
}

fn refusal(py: Python<'_>, e: CoreError) -> PyErr {
    match e {
        CoreError::Refused { .. } => raise(py, "CommandRefusedError", e.to_string(), "", &[]),
        _ => core_error(py, e, ""),
    }
}
