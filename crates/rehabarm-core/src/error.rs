//! The one error type of the core, mapped once to `rehabarm.errors` by `rehabarm-py`.

use thiserror::Error;

use crate::fault::FaultCause;

/// `: <cause>` when there is one, for a refusal's message.
fn because(cause: &Option<FaultCause>) -> String {
    cause.map(|c| format!(": {c}")).unwrap_or_default()
}

/// Every error the core reports. `Copy` and allocation-free, so that a real-time query can
/// return one instead of panicking.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[non_exhaustive]
pub enum CoreError {
    /// A polygon needs at least three vertices.
    #[error("boundary has {count} vertices: expected at least 3")]
    TooFewVertices {
        /// Vertices given.
        count: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("boundary vertex {index} is not finite: expected finite coordinates [m]")]
    NonFiniteVertex {
        /// Index of the vertex.
        index: usize,
    },
    /// Two consecutive vertices coincide (a zero-length edge).
    #[error("boundary vertices {index} and the next coincide: expected distinct vertices")]
    RepeatedVertex {
        /// Index of the first of the two vertices.
        index: usize,
    },
    /// The polygon encloses no area (collinear or repeated vertices).
    #[error("boundary has zero area ({area:e} m^2): expected a polygon with positive area")]
    ZeroArea {
        /// Absolute signed area [m^2].
        area: f64,
    },
    /// Two non-adjacent edges intersect (or adjacent edges overlap).
    #[error("boundary edges {first} and {second} intersect: expected a simple polygon")]
    SelfIntersecting {
        /// Index of the first edge (from vertex `first` to `first + 1`).
        first: usize,
        /// Index of the second edge.
        second: usize,
    },
    /// The interior reference point is not strictly inside the polygon.
    #[error("reference point ({x}, {y}) is not strictly inside the boundary")]
    ReferenceOutside {
        /// x [m].
        x: f64,
        /// y [m].
        y: f64,
    },
    /// A parameter is out of its allowed range.
    #[error("{name} = {value}: expected {expected}")]
    InvalidParameter {
        /// Name with unit, e.g. `"eta_per_m2"`.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed, e.g. `"a finite value > 0"`.
        expected: &'static str,
    },
    /// The line through the reference point and the position crosses no edge (cannot happen
    /// for a valid boundary; reported rather than assumed).
    #[error("no boundary crossing found on the line through the reference point and the position")]
    NoCrossing,
    /// An input value (a force, a time) is NaN or infinite.
    #[error("{name} = {value} is not finite")]
    NonFiniteValue {
        /// Name with unit, e.g. `"force_n"`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The safety supervisor refused a command.
    #[error("{command} refused in state {state}: {reason}{}", because(.cause))]
    Refused {
        /// The command (`"start"`, `"reset"`...).
        command: &'static str,
        /// The supervisor's state at the time.
        state: &'static str,
        /// Why.
        reason: &'static str,
        /// The check that fails, when a check is why.
        cause: Option<FaultCause>,
    },
    /// The safety supervisor faulted (a run stops on it).
    #[error("safety fault at {time_s} s: {cause}")]
    SafetyFault {
        /// When [s].
        time_s: f64,
        /// Why, with its values.
        cause: FaultCause,
    },
    /// A queried position is NaN or infinite.
    #[error("position ({x}, {y}) is not finite: expected finite coordinates [m]")]
    NonFinitePosition {
        /// x as given.
        x: f64,
        /// y as given.
        y: f64,
    },
}
