//! The simulated side of rehabarm: a virtual subject on a simulated robot, as a
//! [`rehabarm_core::Device`] like any other.

pub mod device;
pub mod emulator;
pub mod run;
mod step_memo;
pub mod subject;

pub use device::SimDevice;
pub use emulator::{serve, ClockFault, EmulatorClock, EmulatorConfig, EmulatorStats, Window};
pub use run::{run_rounds, RoundSpec, Row};
pub use subject::{SubjectParams, Task, VirtualSubject};
