//! Mirror coupling of the two handles (bilateral mirror training).
//!
//! One handle leads; the other (the follower) is pulled towards the mirror image of the leader
//! about the device's sagittal plane (`x = 0`: the left handle works at `x < 0`) by a
//! spring-damper, `F_c = K (M p_l - p_f) + B (M v_l - v_f)`, `M = diag(-1, 1)`, its magnitude
//! capped at `max_force_n`. The force enters the follower's admittance beside the person's and
//! the field's (Eq 29 gains a term); the leader feels nothing (unilateral coupling, so the
//! unaffected side drives the affected one). Switching the coupling on or off blends it in or
//! out over the ramp time, never a step; a new leader is refused while another one's coupling
//! is still in force (switch off, let it ramp out, then choose the new leader).
//!
//! With a velocity admittance `v = k F` and a passive follower, a leader moving steadily at `v`
//! is followed at the same speed with the lag `v / (k K)` (the tests check this closed form).

use crate::device::HANDLES;
use crate::error::CoreError;
use crate::ramp::Ramp;

/// The spring-damper of the coupling: immutable, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingParams {
    /// Spring K [N/m].
    pub stiffness_n_m: f64,
    /// Damper B [N s/m].
    pub damping_ns_m: f64,
    /// Cap of |F_c| [N].
    pub max_force_n: f64,
}

impl CouplingParams {
    /// The coupling rehabarm runs with unless told otherwise: K = 200 N/m, B = 20 N s/m,
    /// |F_c| capped at 15 N (`CouplingParams::default()`; Python's `CouplingSettings` states
    /// the same, and a test holds it to this).
    pub const DEFAULT: CouplingParams = CouplingParams {
        stiffness_n_m: 200.0,
        damping_ns_m: 20.0,
        max_force_n: 15.0,
    };

    /// Validate `K, B >= 0` and `0 < max_force_n`, all finite.
    pub fn new(stiffness_n_m: f64, damping_ns_m: f64, max_force_n: f64) -> Result<Self, CoreError> {
        let bad = |name, value, expected| CoreError::InvalidParameter {
            name,
            value,
            expected,
        };
        if !(stiffness_n_m.is_finite() && stiffness_n_m >= 0.0) {
            return Err(bad(
                "stiffness_n_m",
                stiffness_n_m,
                "a finite value >= 0 [N/m]",
            ));
        }
        if !(damping_ns_m.is_finite() && damping_ns_m >= 0.0) {
            return Err(bad(
                "damping_ns_m",
                damping_ns_m,
                "a finite value >= 0 [N s/m]",
            ));
        }
        if !(max_force_n.is_finite() && max_force_n > 0.0) {
            return Err(bad("max_force_n", max_force_n, "a finite value > 0 [N]"));
        }
        Ok(CouplingParams {
            stiffness_n_m,
            damping_ns_m,
            max_force_n,
        })
    }
}

impl Default for CouplingParams {
    /// [`CouplingParams::DEFAULT`].
    fn default() -> Self {
        CouplingParams::DEFAULT
    }
}

/// The mirror image of a device-frame x-y vector about `x = 0`.
///
/// Real-time safe.
pub fn mirror(p: [f64; 2]) -> [f64; 2] {
    [-p[0], p[1]]
}

/// The coupling force on the follower, before blending (module docs).
///
/// Real-time safe.
pub fn coupling_force(
    params: &CouplingParams,
    leader: ([f64; 2], [f64; 2]),
    follower: ([f64; 2], [f64; 2]),
) -> [f64; 2] {
    let (p_l, v_l) = (mirror(leader.0), mirror(leader.1));
    let (p_f, v_f) = follower;
    let mut f = [0.0; 2];
    for axis in 0..2 {
        f[axis] = params.stiffness_n_m * (p_l[axis] - p_f[axis])
            + params.damping_ns_m * (v_l[axis] - v_f[axis]);
    }
    let norm2 = f[0] * f[0] + f[1] * f[1];
    let cap2 = params.max_force_n * params.max_force_n;
    if norm2 > cap2 {
        let s = params.max_force_n / norm2.sqrt();
        f = [f[0] * s, f[1] * s];
    }
    f
}

/// The changing state of the coupling: who leads and how far it is blended in.
#[derive(Debug, Clone)]
pub struct MirrorCoupling {
    params: CouplingParams,
    leader: Option<usize>,
    weight: Ramp,
    ramp_s: f64,
}

impl MirrorCoupling {
    /// Off, with these parameters and ramp time [s].
    pub fn new(params: CouplingParams, ramp_s: f64) -> Self {
        MirrorCoupling {
            params,
            leader: None,
            weight: Ramp::steady(0.0),
            ramp_s,
        }
    }

    /// The leader chosen from the affected side: the unaffected side leads. `affected` is 0
    /// (left) or 1 (right).
    pub fn led_by_unaffected(affected: usize) -> usize {
        1 - affected.min(1)
    }

    /// The leading handle, if the coupling is on (or ramping out).
    pub fn leader(&self) -> Option<usize> {
        self.leader
    }

    /// Switch on with `leader` leading (0 left, 1 right), or off with None; ramped.
    ///
    /// Real-time safe. Refused while another leader's coupling is still in force.
    pub fn set_leader(&mut self, leader: Option<usize>) -> Result<(), CoreError> {
        match leader {
            Some(l) if l >= HANDLES => Err(CoreError::InvalidParameter {
                name: "leader",
                value: l as f64,
                expected: "0 (left) or 1 (right)",
            }),
            Some(l) => {
                if self.leader.is_some_and(|old| old != l) && self.weight.value() > 0.0 {
                    return Err(CoreError::Refused {
                        command: "set_coupling",
                        state: "coupled",
                        reason: "the other handle still leads: switch the coupling off first",
                        cause: None,
                    });
                }
                self.leader = Some(l);
                self.weight.retarget(1.0, self.ramp_s);
                Ok(())
            }
            None => {
                self.weight.retarget(0.0, self.ramp_s);
                Ok(())
            }
        }
    }

    /// Advance the blend by `dt_s` and return, per handle, the coupling force x-y [N] given
    /// each handle's position and velocity (zero on the leader and when off).
    ///
    /// Real-time safe.
    pub fn forces(
        &mut self,
        dt_s: f64,
        state: [([f64; 2], [f64; 2]); HANDLES],
    ) -> [[f64; 2]; HANDLES] {
        let w = self.weight.advance(dt_s);
        let mut out = [[0.0; 2]; HANDLES];
        let Some(l) = self.leader else {
            return out;
        };
        if w <= 0.0 {
            if self.weight.target() <= 0.0 {
                self.leader = None; // ramped out
            }
            return out;
        }
        let f = 1 - l;
        let force = coupling_force(&self.params, state[l], state[f]);
        out[f] = [w * force[0], w * force[1]];
        out
    }
}
