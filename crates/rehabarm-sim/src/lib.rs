//! The simulated side of rehabarm: a virtual subject on a simulated robot, as a
//! [`rehabarm_core::Device`] like any other.

pub mod device;
pub mod subject;

pub use device::SimDevice;
pub use subject::{SubjectParams, Task, VirtualSubject};
