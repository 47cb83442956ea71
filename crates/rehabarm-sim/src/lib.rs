//! The simulated side of rehabarm: a virtual subject on a simulated robot, as a
//! [`rehabarm_core::Device`] like any other; the run of a session's rounds, the UDP emulator
//! and the CSV of a run's samples.

pub mod csv;
pub mod device;
pub mod emulator;
pub mod run;
mod step_memo;
pub mod subject;

pub use csv::{SampleLine, SamplesCsv, CSV_CHUNK};
pub use device::SimDevice;
pub use emulator::{serve, ClockFault, EmulatorClock, EmulatorConfig, EmulatorStats, Window};
pub use run::{run_rounds, RoundSpec, Row};
pub use subject::{SubjectParams, Task, VirtualSubject};
