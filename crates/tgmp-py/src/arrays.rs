//! Checked conversion between numpy arrays and Rust slices.
//!
//! Inputs may be float32 or float64 and must be C-contiguous. A float64 array is read in place
//! (no copy); a float32 array is widened once, because all tgmp geometry is `f64`.

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

enum Data<'py> {
    F64(PyReadonlyArrayDyn<'py, f64>),
    Widened(Vec<f64>),
}

/// A float array argument read from Python, as `f64` values in C order.
pub(crate) struct FloatArray<'py> {
    name: &'static str,
    shape: Vec<usize>,
    data: Data<'py>,
}

impl<'py> FloatArray<'py> {
    /// Reads `obj` as a C-contiguous float32 or float64 numpy array named `name`.
    ///
    /// # Errors
    /// `ValueError` when `obj` is not such an array (wrong dtype, not contiguous, not an array).
    pub(crate) fn extract(obj: &Bound<'py, PyAny>, name: &'static str) -> PyResult<Self> {
        if let Ok(array) = obj.extract::<PyReadonlyArrayDyn<'py, f64>>() {
            if !array.is_c_contiguous() {
                return Err(not_contiguous(name));
            }
            let shape = array.shape().to_vec();
            return Ok(Self {
                name,
                shape,
                data: Data::F64(array),
            });
        }
        if let Ok(array) = obj.extract::<PyReadonlyArrayDyn<'py, f32>>() {
            // `as_slice` also succeeds on a Fortran-ordered array (its memory order): only a
            // C-contiguous one holds the values in C order.
            if !array.is_c_contiguous() {
                return Err(not_contiguous(name));
            }
            let slice = array.as_slice().map_err(|_| not_contiguous(name))?;
            let widened = slice.iter().map(|&v| f64::from(v)).collect();
            return Ok(Self {
                name,
                shape: array.shape().to_vec(),
                data: Data::Widened(widened),
            });
        }
        let type_name = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "unknown".to_owned());
        let dtype = obj
            .getattr("dtype")
            .map(|d| d.to_string())
            .unwrap_or_else(|_| type_name);
        Err(PyValueError::new_err(format!(
            "{name} must be a numpy array of float32 or float64, got {dtype}"
        )))
    }

    /// The array's shape.
    pub(crate) fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The values in C order.
    pub(crate) fn values(&self) -> &[f64] {
        match &self.data {
            // A C-contiguous array (checked in `extract`) always has a slice view.
            Data::F64(array) => array.as_slice().unwrap_or(&[]),
            Data::Widened(values) => values,
        }
    }

    /// Checks the shape against `expected`, where `None` is a free dimension (a batch size).
    ///
    /// `label` is how the expected shape is written in the error, e.g. `"(N, 3)"`.
    ///
    /// # Errors
    /// `ValueError` naming the array, the expected and the actual shape.
    pub(crate) fn expect_shape(&self, expected: &[Option<usize>], label: &str) -> PyResult<()> {
        let matches = self.shape.len() == expected.len()
            && self
                .shape
                .iter()
                .zip(expected)
                .all(|(&got, want)| want.is_none_or(|w| w == got));
        if matches {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!(
                "{} must have shape {label}, got {:?}",
                self.name, self.shape
            )))
        }
    }

    /// Checks that every value is finite.
    ///
    /// # Errors
    /// `ValueError` naming the array, the flat index and the value of the first non-finite entry.
    pub(crate) fn expect_finite(&self) -> PyResult<()> {
        match self.values().iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(PyValueError::new_err(format!(
                "{} holds a non-finite value {} at flat index {i}",
                self.name,
                self.values()[i]
            ))),
        }
    }
}

fn not_contiguous(name: &str) -> PyErr {
    PyValueError::new_err(format!(
        "{name} must be C-contiguous (use numpy.ascontiguousarray)"
    ))
}

/// Moves `values` into a new float64 numpy array of `shape`.
///
/// # Errors
/// `ValueError` when the number of values does not match the shape (a bug in the caller).
pub(crate) fn to_numpy<'py>(
    py: Python<'py>,
    values: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let array = ArrayD::from_shape_vec(IxDyn(shape), values)
        .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
    Ok(array.into_pyarray(py))
}
