//! The device boundary: what the controller reads from a robot and writes to it.
//!
//! A [`Device`] is a robot (or the simulator, or the UDP bridge to a robot's controller): the
//! controller reads its newest [`DeviceSample`] and writes a [`DeviceCommand`] every tick. The
//! simulator is one more device, never a special path through the controller.

use crate::error::CoreError;
use crate::safety::{DeviceSample, HANDLES};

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
