//! `rehabarm._core`: the compiled half of rehabarm, seen from Python.
//!
//! This crate only translates: arrays are checked here (shapes) and handed to `rehabarm-core`,
//! whose one error type is mapped once, in [`core_error`], to the `rehabarm.errors` tree.

use std::collections::BTreeMap;

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rehabarm_core::{repulsive, CoreError, CouplingParams, FieldParams, Polygon, SafetyLimits};
use rehabarm_sim::SimDevice;

mod args;
mod control;
mod convert;
mod csv;
mod sim;

/// A field of an error, as Python will see it.
enum Detail {
    Index(usize),
    Value(f64),
}

/// Raise `rehabarm.errors.<class>(message)` with `kind` and `details` set where it has them.
pub(crate) fn raise(
    py: Python<'_>,
    class: &str,
    message: String,
    kind: &str,
    details: &[(&str, Detail)],
) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let module = py.import("rehabarm.errors")?;
        let dict = PyDict::new(py);
        for (k, v) in details {
            match v {
                Detail::Index(i) => dict.set_item(k, i)?,
                Detail::Value(x) => dict.set_item(k, x)?,
            }
        }
        let err = if class == "BoundaryError" {
            module
                .getattr(class)?
                .call1((message.clone(), kind, dict))?
        } else {
            module.getattr(class)?.call1((message.clone(),))?
        };
        Ok(PyErr::from_value(err))
    };
    build().unwrap_or_else(|e| e)
}

/// The one mapping of core errors to Python exceptions. `context` prefixes the message
/// (`"points_m row 3"`).
pub(crate) fn core_error(py: Python<'_>, err: CoreError, context: &str) -> PyErr {
    let message = if context.is_empty() {
        err.to_string()
    } else {
        format!("{context}: {err}")
    };
    match err {
        CoreError::TooFewVertices { count } => raise(
            py,
            "BoundaryError",
            message,
            "TooFewVertices",
            &[("count", Detail::Index(count))],
        ),
        CoreError::NonFiniteVertex { index } => raise(
            py,
            "BoundaryError",
            message,
            "NonFiniteVertex",
            &[("index", Detail::Index(index))],
        ),
        CoreError::RepeatedVertex { index } => raise(
            py,
            "BoundaryError",
            message,
            "RepeatedVertex",
            &[("index", Detail::Index(index))],
        ),
        CoreError::ZeroArea { area } => raise(
            py,
            "BoundaryError",
            message,
            "ZeroArea",
            &[("area", Detail::Value(area))],
        ),
        CoreError::SelfIntersecting { first, second } => raise(
            py,
            "BoundaryError",
            message,
            "SelfIntersecting",
            &[
                ("first", Detail::Index(first)),
                ("second", Detail::Index(second)),
            ],
        ),
        CoreError::ReferenceOutside { x, y } => raise(
            py,
            "BoundaryError",
            message,
            "ReferenceOutside",
            &[("x", Detail::Value(x)), ("y", Detail::Value(y))],
        ),
        CoreError::NoCrossing => raise(py, "BoundaryError", message, "NoCrossing", &[]),
        CoreError::SafetyFault { time_s, .. } => raise(
            py,
            "SafetyFaultError",
            message,
            "",
            &[("time_s", Detail::Value(time_s))],
        ),
        CoreError::InvalidParameter { .. }
        | CoreError::NonFinitePosition { .. }
        | CoreError::NonFiniteValue { .. } => raise(py, "InputError", message, "", &[]),
        _ => raise(py, "RehabarmError", message, "", &[]),
    }
}

fn points(
    py: Python<'_>,
    name: &str,
    array: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Vec<[f64; 2]>> {
    let a = array.as_array();
    if a.ncols() != 2 {
        let message = format!(
            "{name}: expected shape (N, 2), got ({}, {})",
            a.nrows(),
            a.ncols()
        );
        return Err(raise(py, "InputError", message, "", &[]));
    }
    Ok(a.rows().into_iter().map(|r| [r[0], r[1]]).collect())
}

/// The repulsive field of Eq 5-7 on one boundary polygon (see `rehabarm.constraint`).
#[pyclass(module = "rehabarm._core", frozen)]
struct RepulsiveField {
    polygon: Polygon,
    params: FieldParams,
}

#[pymethods]
impl RepulsiveField {
    #[new]
    fn new(
        py: Python<'_>,
        boundary_m: PyReadonlyArray2<'_, f64>,
        reference_m: PyReadonlyArray1<'_, f64>,
        eta_per_m2: f64,
        d0_m: f64,
        gain_nm: f64,
    ) -> PyResult<Self> {
        let vertices = points(py, "boundary_m", &boundary_m)?;
        let r = reference_m.as_array();
        if r.len() != 2 {
            let message = format!("reference_m: expected shape (2,), got ({},)", r.len());
            return Err(raise(py, "InputError", message, "", &[]));
        }
        let params =
            FieldParams::new(eta_per_m2, d0_m, gain_nm).map_err(|e| core_error(py, e, ""))?;
        let polygon = Polygon::new(&vertices, [r[0], r[1]]).map_err(|e| core_error(py, e, ""))?;
        Ok(RepulsiveField { polygon, params })
    }

    /// The same boundary with other field parameters (the boundary index is reused).
    fn with_params(
        &self,
        py: Python<'_>,
        eta_per_m2: f64,
        d0_m: f64,
        gain_nm: f64,
    ) -> PyResult<Self> {
        let params =
            FieldParams::new(eta_per_m2, d0_m, gain_nm).map_err(|e| core_error(py, e, ""))?;
        Ok(RepulsiveField {
            polygon: self.polygon.clone(),
            params,
        })
    }

    #[getter]
    fn eta_per_m2(&self) -> f64 {
        self.params.eta_per_m2()
    }

    #[getter]
    fn d0_m(&self) -> f64 {
        self.params.d0_m()
    }

    #[getter]
    fn gain_nm(&self) -> f64 {
        self.params.gain_nm()
    }

    #[getter]
    fn peak_distance_m(&self) -> f64 {
        self.params.peak_distance_m()
    }

    #[getter]
    fn area_m2(&self) -> f64 {
        self.polygon.area()
    }

    #[getter]
    fn reference_m<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        use rehabarm_core::Boundary;
        Array1::from(self.polygon.reference().to_vec()).into_pyarray(py)
    }

    #[getter]
    fn vertices_m<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let v = self.polygon.vertices();
        Array2::from_shape_fn((v.len(), 2), |(i, k)| v[i][k]).into_pyarray(py)
    }

    /// Where the ray from the reference at each angle [rad] first leaves the boundary, (N, 2) [m].
    fn ray_exit<'py>(
        &self,
        py: Python<'py>,
        angles_rad: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let angles = angles_rad.as_array();
        let mut out = Array2::<f64>::zeros((angles.len(), 2));
        for (i, a) in angles.iter().enumerate() {
            let x = self
                .polygon
                .ray_exit([a.cos(), a.sin()])
                .map_err(|e| core_error(py, e, &format!("angles_rad[{i}]")))?;
            out[[i, 0]] = x[0];
            out[[i, 1]] = x[1];
        }
        Ok(out.into_pyarray(py))
    }

    /// Query the field at each row of `points_m` (N, 2) [m]: force (N, 2) [N], potential (N,),
    /// obstacle (N, 2) [m], distance (N,) [m], inside (N,) bool. Releases the GIL.
    #[allow(clippy::type_complexity)]
    fn query<'py>(
        &self,
        py: Python<'py>,
        points_m: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let pts = points(py, "points_m", &points_m)?;
        let n = pts.len();
        let result = py.detach(|| {
            let mut force = Array2::<f64>::zeros((n, 2));
            let mut potential = Array1::<f64>::zeros(n);
            let mut obstacle = Array2::<f64>::zeros((n, 2));
            let mut distance = Array1::<f64>::zeros(n);
            let mut inside = Array1::<bool>::from_elem(n, false);
            for (i, p) in pts.iter().enumerate() {
                let s = repulsive(&self.polygon, &self.params, *p).map_err(|e| (i, e))?;
                force[[i, 0]] = s.force_n[0];
                force[[i, 1]] = s.force_n[1];
                potential[i] = s.potential;
                obstacle[[i, 0]] = s.obstacle_m[0];
                obstacle[[i, 1]] = s.obstacle_m[1];
                distance[i] = s.distance_m;
                inside[i] = s.inside;
            }
            Ok((force, potential, obstacle, distance, inside))
        });
        let (force, potential, obstacle, distance, inside) =
            result.map_err(|(i, e)| core_error(py, e, &format!("points_m row {i}")))?;
        Ok((
            force.into_pyarray(py),
            potential.into_pyarray(py),
            obstacle.into_pyarray(py),
            distance.into_pyarray(py),
            inside.into_pyarray(py),
        ))
    }
}

/// Version of the compiled core; `rehabarm` refuses to import a core whose version differs.
#[pyfunction]
fn core_version() -> &'static str {
    rehabarm_core::version()
}

/// The names of the supervisor's fault causes, in the order of its checks (docs/safety.md).
#[pyfunction]
fn fault_causes() -> Vec<&'static str> {
    rehabarm_core::FaultCause::NAMES.to_vec()
}

/// The core's named defaults, by name (SI units in the name), for the Python settings that
/// must agree with them: the coupling's spring-damper (`coupling_*`, `CouplingParams::DEFAULT`),
/// the supervisor's output ramp (`supervisor_ramp_s`) and the simulated robot's lag
/// (`sim_lag_s`).
#[pyfunction]
fn core_defaults() -> BTreeMap<&'static str, f64> {
    let coupling = CouplingParams::DEFAULT;
    BTreeMap::from([
        ("coupling_stiffness_n_m", coupling.stiffness_n_m),
        ("coupling_damping_ns_m", coupling.damping_ns_m),
        ("coupling_max_force_n", coupling.max_force_n),
        ("supervisor_ramp_s", SafetyLimits::DEFAULT_RAMP_S),
        ("sim_lag_s", SimDevice::DEFAULT_LAG_S),
    ])
    .into_iter()
    .chain(sim::emulator_defaults())
    .collect()
}

/// The `rehabarm._core` extension module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", rehabarm_core::VERSION)?;
    m.add_function(wrap_pyfunction!(core_version, m)?)?;
    m.add_function(wrap_pyfunction!(fault_causes, m)?)?;
    m.add_function(wrap_pyfunction!(core_defaults, m)?)?;
    m.add_class::<RepulsiveField>()?;
    m.add_class::<control::ControlLoop>()?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::emulate, m)?)?;
    m.add_function(wrap_pyfunction!(csv::write_samples_csv, m)?)?;
    Ok(())
}
