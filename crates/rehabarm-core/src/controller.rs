//! The controller tick: read, safety, field, admittance, write (DESIGN's tick).
//!
//! ```text
//! device.read -> supervisor.tick -> F_rep = field(P) -> admittance: v = step(F_h + F_rep)
//!             -> v * output_scale (hold when not running) -> device.write -> telemetry
//! ```
//!
//! Planar tasks (the paper's): x and y follow the admittance law, z is held. The difficulty
//! level k and the field's eta of each handle are ramped in over `ramp_s`, never stepped; the
//! session layer sets them between rounds.

use crate::admittance::{step, AxisParams, AxisState, LevelMapping};
use crate::coupling::{CouplingParams, MirrorCoupling};
use crate::device::{Device, DeviceCommand, HandleCommand};
use crate::device::{DeviceSample, HANDLES};
use crate::error::CoreError;
use crate::fault::FaultEvent;
use crate::field::{repulsive_force, FieldParams};
use crate::geometry::Polygon;
use crate::ramp::Ramp;
use crate::safety::{SafetyState, Supervisor};

/// How the controller is set up: immutable.
#[derive(Debug, Clone)]
pub struct ControllerConfig {
    /// Each handle's field boundary (the workspace), device frame x-y.
    pub boundaries: [Polygon; HANDLES],
    /// The admittance of an axis before the level is applied (its mass; its damping or
    /// stiffness, whichever the level does not set).
    pub base: AxisParams,
    /// Which parameter k sets.
    pub mapping: LevelMapping,
    /// Range of the field d0 [m].
    pub d0_m: f64,
    /// Gain of the field [N m].
    pub gain_nm: f64,
    /// Ramp time of new k and eta [s].
    pub ramp_s: f64,
    /// Initial k of each handle [(m/s)/N].
    pub k0: [f64; HANDLES],
    /// Initial eta of each handle [1/m^2].
    pub eta0: [f64; HANDLES],
}

/// One tick's telemetry: what happened, for the session layer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickSample {
    /// Time of the tick [s].
    pub time_s: f64,
    /// The sample the tick acted on (the last received).
    pub sample: DeviceSample,
    /// Repulsive force of each handle, x-y [N].
    pub force_rep_n: [[f64; 2]; HANDLES],
    /// Commanded velocity of each handle [m/s].
    pub command_m_s: [[f64; 3]; HANDLES],
    /// Whether each handle was inside its field boundary.
    pub inside: [bool; HANDLES],
    /// The k and eta in force (ramped) of each handle.
    pub k: [f64; HANDLES],
    /// eta in force [1/m^2].
    pub eta: [f64; HANDLES],
    /// The supervisor's output scale.
    pub output_scale: f64,
    /// The mirror coupling's force on each handle, x-y [N] (zero on the leader and when off).
    pub force_coupling_n: [[f64; 2]; HANDLES],
    /// The supervisor's state.
    pub state: SafetyState,
}

/// The parameters of one handle at its current k and eta, validated once for each new value
/// (while they are steady, as they are between ramps, nothing is validated again).
#[derive(Debug, Clone, Copy)]
struct Levels {
    k: f64,
    eta: f64,
    axis: Result<AxisParams, CoreError>,
    field: Result<FieldParams, CoreError>,
}

impl Levels {
    /// The parameters at `k` and `eta`, recomputed only for a value that changed.
    ///
    /// Real-time safe.
    fn at(&mut self, config: &ControllerConfig, k: f64, eta: f64) -> Self {
        if k.to_bits() != self.k.to_bits() {
            self.k = k;
            self.axis = config.base.with_level(k, config.mapping);
        }
        if eta.to_bits() != self.eta.to_bits() {
            self.eta = eta;
            self.field = FieldParams::new(eta, config.d0_m, config.gain_nm);
        }
        *self
    }
}

/// The controller: its configuration, the supervisor and the changing state.
#[derive(Debug, Clone)]
pub struct Controller {
    config: ControllerConfig,
    supervisor: Supervisor,
    axes: [[AxisState; 2]; HANDLES],
    k: [Ramp; HANDLES],
    eta: [Ramp; HANDLES],
    coupling: MirrorCoupling,
    levels: [Levels; HANDLES],
    last: Option<DeviceSample>,
    last_time_s: f64,
    was_running: bool,
}

impl Controller {
    /// Validate the configuration (parameters as the field and admittance check them).
    pub fn new(config: ControllerConfig, supervisor: Supervisor) -> Result<Self, CoreError> {
        for h in 0..HANDLES {
            FieldParams::new(config.eta0[h], config.d0_m, config.gain_nm)?;
            config.base.with_level(config.k0[h], config.mapping)?;
        }
        if !(config.ramp_s.is_finite() && config.ramp_s >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "ramp_s",
                value: config.ramp_s,
                expected: "a finite value >= 0 [s]",
            });
        }
        let k = [Ramp::steady(config.k0[0]), Ramp::steady(config.k0[1])];
        let eta = [Ramp::steady(config.eta0[0]), Ramp::steady(config.eta0[1])];
        let coupling = MirrorCoupling::new(CouplingParams::default(), config.ramp_s);
        let unset = Levels {
            k: f64::NAN,
            eta: f64::NAN,
            axis: Err(CoreError::NoCrossing),
            field: Err(CoreError::NoCrossing),
        };
        Ok(Controller {
            levels: [unset; HANDLES],
            config,
            supervisor,
            axes: [[AxisState::default(); 2]; HANDLES],
            k,
            eta,
            coupling,
            last: None,
            last_time_s: f64::NAN,
            was_running: false,
        })
    }

    /// The same controller with other mirror-coupling parameters (off until
    /// [`Controller::set_coupling`]).
    pub fn with_coupling(mut self, params: CouplingParams) -> Self {
        self.coupling = MirrorCoupling::new(params, self.config.ramp_s);
        self
    }

    /// Couple the handles with `leader` leading (0 left, 1 right), or uncouple with None;
    /// blended over the ramp time.
    ///
    /// Real-time safe. Refused while the other handle's coupling is still in force.
    pub fn set_coupling(&mut self, leader: Option<usize>) -> Result<(), CoreError> {
        self.coupling.set_leader(leader)
    }

    /// The supervisor (to arm, start, pause, resume, stop, reset, e-stop).
    pub fn supervisor(&mut self) -> &mut Supervisor {
        &mut self.supervisor
    }

    /// Blend a new k and eta in for `handle` over the configured ramp time.
    ///
    /// Real-time safe.
    pub fn set_levels(&mut self, handle: usize, k: f64, eta: f64) -> Result<(), CoreError> {
        if handle >= HANDLES {
            return Err(CoreError::InvalidParameter {
                name: "handle",
                value: handle as f64,
                expected: "0 (left) or 1 (right)",
            });
        }
        self.config.base.with_level(k, self.config.mapping)?;
        FieldParams::new(eta, self.config.d0_m, self.config.gain_nm)?;
        self.k[handle].retarget(k, self.config.ramp_s);
        self.eta[handle].retarget(eta, self.config.ramp_s);
        Ok(())
    }

    /// One tick at `now_s`: read, check, compute, write. Returns the telemetry and any fault.
    ///
    /// Real-time safe: no allocation, no panic. A device error is handled as a missing sample
    /// (the link watchdog then trips) and the safe command is written.
    pub fn tick<D: Device>(
        &mut self,
        device: &mut D,
        now_s: f64,
    ) -> (TickSample, Option<FaultEvent>) {
        let dt = if self.last_time_s.is_finite() {
            now_s - self.last_time_s
        } else {
            0.0
        };
        self.last_time_s = now_s;
        let sample = device.read(now_s).ok().flatten();
        if sample.is_some() {
            self.last = sample;
        }
        let verdict = self.supervisor.tick(now_s, sample);
        let running = verdict.state == SafetyState::Running;
        let mut out = TickSample {
            time_s: now_s,
            output_scale: verdict.output_scale,
            ..TickSample::default()
        };
        let mut command = DeviceCommand::hold(now_s);
        out.state = verdict.state;
        if let Some(s) = self.last {
            out.sample = s;
            let planar = |h: usize| {
                let (p, v) = (s.handles[h].position_m, s.handles[h].velocity_m_s);
                ([p[0], p[1]], [v[0], v[1]])
            };
            let coupled = self.coupling.forces(dt, [planar(0), planar(1)]);
            out.force_coupling_n = coupled;
            #[allow(clippy::needless_range_loop)] // h indexes six per-handle arrays
            for h in 0..HANDLES {
                let k = self.k[h].advance(dt);
                let eta = self.eta[h].advance(dt);
                out.k[h] = k;
                out.eta[h] = eta;
                let handle = s.handles[h];
                let p = [handle.position_m[0], handle.position_m[1]];
                let levels = self.levels[h].at(&self.config, k, eta);
                let field = levels
                    .field
                    .and_then(|params| repulsive_force(&self.config.boundaries[h], &params, p));
                let (f_rep, inside) = field.unwrap_or(([0.0; 2], false));
                out.force_rep_n[h] = f_rep;
                out.inside[h] = inside;
                if !running {
                    continue;
                }
                if !self.was_running {
                    // (re)start from where the handle is, at rest
                    for (axis, state) in self.axes[h].iter_mut().enumerate() {
                        *state = AxisState {
                            position_m: handle.position_m[axis],
                            velocity_m_s: 0.0,
                        };
                    }
                }
                let params = levels.axis;
                let mut velocity = [0.0; 3]; // z is held: planar tasks
                for axis in 0..2 {
                    let force = handle.force_n[axis] + f_rep[axis] + coupled[h][axis];
                    let next =
                        params.and_then(|p| step(&p, self.axes[h][axis], force, dt.max(1e-6)));
                    // a step that cannot be taken holds the axis where it is
                    self.axes[h][axis] = next.unwrap_or(AxisState {
                        position_m: handle.position_m[axis],
                        velocity_m_s: 0.0,
                    });
                    velocity[axis] = self.axes[h][axis].velocity_m_s * verdict.output_scale;
                }
                command.handles[h] = HandleCommand {
                    velocity_m_s: velocity,
                };
                out.command_m_s[h] = command.handles[h].velocity_m_s;
            }
            command.hold = !running;
        }
        self.was_running = running;
        // a failed write is the device's to report; the link watchdog catches a dead link
        let _ = device.write(&command);
        (out, verdict.fault)
    }
}
