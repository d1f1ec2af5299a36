//! numpy arrays in and out.
//!
//! Inputs are taken as any array-like of floats (lists, tuples, arrays of
//! any float or int dtype; converted to `float64` only when they are not
//! already) and read in place when C-contiguous. Outputs are built in Rust
//! buffers and handed to numpy without a copy (`into_pyarray`).

use crate::errors::value_error;
use glam::DVec3;
use numpy::ndarray::{Array2, Array3};
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use polylight_core::render::film::Image;
use pyo3::prelude::*;

/// A float array-like argument of any shape.
pub type FloatArray<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// The `(n, 3)` rows of `a` (named `name` in errors), read in place when
/// contiguous.
///
/// # Errors
/// `ValueError` for another shape.
pub fn rows3(name: &str, a: &FloatArray<'_>) -> PyResult<Vec<[f64; 3]>> {
    let shape = a.shape();
    if shape.len() != 2 || shape[1] != 3 {
        return Err(value_error(format!("{name} must have shape (n, 3), got {shape:?}")));
    }
    Ok(match a.as_slice() {
        Ok(s) => s.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Err(_) => a.as_array().rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect(),
    })
}

/// Like [`rows3`], also accepting one `(3,)` vector (returned as one row,
/// with `true`: "was a single vector").
///
/// # Errors
/// `ValueError` for another shape.
pub fn rows3_or_vector(name: &str, a: &FloatArray<'_>) -> PyResult<(Vec<[f64; 3]>, bool)> {
    let shape = a.shape();
    if shape == [3] {
        let v = a.as_array();
        return Ok((vec![[v[0], v[1], v[2]]], true));
    }
    if shape.len() != 2 || shape[1] != 3 {
        return Err(value_error(format!("{name} must have shape (3,) or (n, 3), got {shape:?}")));
    }
    Ok((rows3(name, a)?, false))
}

/// Three finite numbers (a point, a direction or an RGB value).
///
/// # Errors
/// `ValueError` for another shape or a non-finite value.
pub fn triple(name: &str, a: &FloatArray<'_>) -> PyResult<[f64; 3]> {
    let shape = a.shape();
    if shape != [3] {
        return Err(value_error(format!("{name} must be three numbers, got an array of shape {shape:?}")));
    }
    let v = a.as_array();
    let t = [v[0], v[1], v[2]];
    if t.iter().any(|x| !x.is_finite()) {
        return Err(value_error(format!("{name} must be finite, got {t:?}")));
    }
    Ok(t)
}

/// Rows as `DVec3`s.
#[must_use]
pub fn dvec3s(rows: &[[f64; 3]]) -> Vec<DVec3> {
    rows.iter().map(|r| DVec3::from_array(*r)).collect()
}

/// An image as an `(height, width, 4)` `float32` array: linear RGB and
/// alpha, row 0 at the top.
#[must_use]
pub fn image_array<'py>(py: Python<'py>, img: &Image) -> Bound<'py, PyArray3<f32>> {
    let mut rgba = Vec::with_capacity(img.pixels.len() * 4);
    for (p, a) in img.pixels.iter().zip(&img.alpha) {
        rgba.extend_from_slice(&[p[0], p[1], p[2], *a]);
    }
    Array3::from_shape_vec((img.height, img.width, 4), rgba).expect("h · w · 4 values").into_pyarray(py)
}

/// `n` rows of three as an `(n, 3)` array (the buffer moves to numpy).
#[must_use]
pub fn rows_array<T: numpy::Element>(py: Python<'_>, rows: Vec<[T; 3]>) -> Bound<'_, PyArray2<T>> {
    let n = rows.len();
    Array2::from_shape_vec((n, 3), rows.into_flattened()).expect("n · 3 values").into_pyarray(py)
}
