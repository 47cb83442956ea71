//! The device boundary: what the controller reads from a robot and writes to it.
//!
//! A [`Device`] is a robot (or the simulator, or the UDP bridge to a robot's controller): the
//! controller reads its newest [`DeviceSample`] and writes a [`DeviceCommand`] every tick. The
//! simulator is one more device, never a special path through the controller.

use crate::error::CoreError;

/// Number of handles (left, right).
pub const HANDLES: usize = 2;

/// What the device reports for one handle, device frame, SI.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandleSample {
    /// Position [m].
    pub position_m: [f64; 3],
    /// Velocity [m/s].
    pub velocity_m_s: [f64; 3],
    /// Force the person applies, from the handle's force sensor [N].
    pub force_n: [f64; 3],
}

/// One sample of the device: both handles and the e-stop, stamped with the device's time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeviceSample {
    /// When the device measured it, on the device's own clock [s]: any constant offset from
    /// the loop's clock, and strictly increasing from one sample to the next (the supervisor
    /// checks both: docs/safety.md, "The robot's clock").
    pub time_s: f64,
    /// Left and right handles.
    pub handles: [HandleSample; HANDLES],
    /// The e-stop input: true when pressed.
    pub estop: bool,
}

/// What the controller asks of one handle: a velocity, device frame [m/s].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandleCommand {
    /// Commanded velocity [m/s].
    pub velocity_m_s: [f64; 3],
}

/// One tick's command to the device.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DeviceCommand {
    /// When it was computed, on the controller's clock [s].
    pub time_s: f64,
    /// Left and right handles.
    pub handles: [HandleCommand; HANDLES],
    /// The safe command: hold both handles where they are (zero velocity), whatever the
    /// velocities say. Set in every supervisor state but running.
    pub hold: bool,
}

impl DeviceCommand {
    /// The defined safe command: hold, zero velocity.
    pub fn hold(time_s: f64) -> Self {
        DeviceCommand {
            time_s,
            handles: [HandleCommand::default(); HANDLES],
            hold: true,
        }
    }

    /// The first value (time, then velocities) that is NaN or infinite, if any: a robot
    /// refuses such a command and holds.
    ///
    /// Real-time safe.
    pub fn non_finite(&self) -> Option<f64> {
        std::iter::once(&self.time_s)
            .chain(self.handles.iter().flat_map(|h| h.velocity_m_s.iter()))
            .copied()
            .find(|v| !v.is_finite())
    }
}

/// A robot as the controller sees it.
pub trait Device {
    /// The newest sample since the last read, or None when nothing new arrived.
    ///
    /// Real-time safe: must not block, allocate or panic.
    fn read(&mut self, now_s: f64) -> Result<Option<DeviceSample>, CoreError>;

    /// Send a command.
    ///
    /// Real-time safe: must not block, allocate or panic.
    fn write(&mut self, command: &DeviceCommand) -> Result<(), CoreError>;

    /// The session layer starts round `round` at `now_s` (the simulator gives its virtual
    /// subject that round's tasks; a real robot ignores it: the person follows the screen).
    ///
    /// Real-time safe: must not block, allocate or panic.
    fn begin_round(&mut self, round: u32, now_s: f64) {
        let _ = (round, now_s);
    }
}
