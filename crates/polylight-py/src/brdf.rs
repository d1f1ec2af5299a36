//! `polylight.Brdf`: a BRDF from a MERL file or a built-in model, evaluated
//! and projected by `polylight-core` (`ARCHITECTURE.md` § Conventions:
//! local frame z = normal, both directions pointing away from the surface,
//! `f_r` without the cosine).

use crate::arrays::{FloatArray, rows_array, rows3_or_vector};
use crate::errors::{plain, value_error, with_context};
use crate::progress::{self, Bar};
use glam::DVec3;
use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3};
use polylight_core::brdf::sh_projection::{BrdfShTable, ProjectionSettings};
use polylight_core::brdf::{Brdf as BrdfTrait, MerlLookup};
use polylight_io::merl::read_merl;
use polylight_io::scene_desc::{MaterialDesc, build_brdf};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The built-in models, by the `type` names of the scene file's materials.
const BUILTIN_NAMES: [&str; 3] = ["fruitwood", "lambert", "ggx"];

/// Default Lambert albedo (that of `polylight brdf tabulate`).
const DEFAULT_ALBEDO: [f64; 3] = [0.5, 0.5, 0.5];
/// Default GGX roughness α (that of `polylight brdf tabulate`).
const DEFAULT_ROUGHNESS: f64 = 0.2;
/// Default GGX Schlick F0 (that of `polylight brdf tabulate`).
const DEFAULT_SPECULAR: [f64; 3] = [0.9, 0.6, 0.3];

/// An isotropic BRDF: a measured MERL table or an analytic model.
///
/// Create one with `Brdf.load(path)` (a MERL `.binary` or `.binary.gz`
/// file) or `Brdf.builtin(name, ...)` (the scene file's material types
/// `"fruitwood"`, `"lambert"`, `"ggx"`). Directions are in the local shading
/// frame (z = the surface normal) and both point away from the surface.
#[pyclass(frozen, module = "polylight")]
#[derive(Debug)]
pub struct Brdf {
    brdf: Arc<dyn BrdfTrait>,
}

#[pymethods]
impl Brdf {
    /// Loads a MERL BRDF file (`.binary`, or gzip-compressed `.binary.gz`).
    ///
    /// `lookup` is `"nearest"` (the MERL reference reader's, default) or
    /// `"trilinear"`. Raises `FileNotFoundError` for a missing file and
    /// `polylight.Error` for a file that is not a MERL BRDF.
    #[staticmethod]
    #[pyo3(signature = (path, lookup = "nearest"))]
    fn load(py: Python<'_>, path: PathBuf, lookup: &str) -> PyResult<Self> {
        let lookup: MerlLookup = lookup.parse().map_err(|e| value_error(format!("lookup: {e}")))?;
        let table = py
            .detach(|| read_merl(&path, lookup))
            .map_err(|e| with_context(format!("loading BRDF {}", path.display()), e))?;
        Ok(Self { brdf: Arc::new(table) })
    }

    /// A built-in BRDF by the scene file's material `type`:
    ///
    /// * `"fruitwood"` — the stand-in for MERL fruitwood-241 (the Ngan et
    ///   al. 2005 Cook–Torrance fit; analytic, not the measurement);
    /// * `"lambert"` — `albedo / π` (`albedo`: RGB in [0, 1], default 0.5);
    /// * `"ggx"` — GGX with height-correlated Smith shadowing, `roughness`
    ///   α in (0, 1] (default 0.2) and either Schlick Fresnel `specular`
    ///   (F0, RGB; default (0.9, 0.6, 0.3)) or a conductor (`eta` and `k`,
    ///   RGB each).
    ///
    /// Raises `ValueError` for an unknown name, a parameter the model does
    /// not take, or a value out of range.
    #[staticmethod]
    #[pyo3(signature = (name, *, albedo = None, roughness = None, specular = None, eta = None, k = None))]
    fn builtin(
        name: &str,
        albedo: Option<[f64; 3]>,
        roughness: Option<f64>,
        specular: Option<[f64; 3]>,
        eta: Option<[f64; 3]>,
        k: Option<[f64; 3]>,
    ) -> PyResult<Self> {
        let given = |names: &[(&str, bool)]| -> Vec<String> {
            names.iter().filter(|(_, g)| *g).map(|(n, _)| format!("`{n}`")).collect()
        };
        let unused = match name {
            "fruitwood" => given(&[
                ("albedo", albedo.is_some()),
                ("roughness", roughness.is_some()),
                ("specular", specular.is_some()),
                ("eta", eta.is_some()),
                ("k", k.is_some()),
            ]),
            "lambert" => given(&[
                ("roughness", roughness.is_some()),
                ("specular", specular.is_some()),
                ("eta", eta.is_some()),
                ("k", k.is_some()),
            ]),
            "ggx" => given(&[("albedo", albedo.is_some())]),
            _ => {
                return Err(value_error(format!(
                    "unknown built-in BRDF `{name}` (expected {}); load MERL files with Brdf.load",
                    BUILTIN_NAMES.join(", ")
                )));
            }
        };
        if !unused.is_empty() {
            return Err(value_error(format!("built-in BRDF `{name}` takes no {}", unused.join(", "))));
        }
        let desc = match name {
            "fruitwood" => MaterialDesc::Fruitwood {},
            "lambert" => MaterialDesc::Lambert { albedo: albedo.unwrap_or(DEFAULT_ALBEDO) },
            _ => {
                let specular = match (specular, eta, k) {
                    (None, None, None) => Some(DEFAULT_SPECULAR),
                    _ => specular,
                };
                MaterialDesc::Ggx { roughness: roughness.unwrap_or(DEFAULT_ROUGHNESS), specular, eta, k }
            }
        };
        let brdf = build_brdf(&desc, name, &|p: &Path| p.to_path_buf())
            .map_err(|msg| value_error(format!("built-in BRDF `{name}`: {msg}")))?;
        Ok(Self { brdf })
    }

    /// `f_r` per RGB channel (1/sr, without the cosine factor) for incident
    /// directions `wi` and outgoing directions `wo` in the local shading
    /// frame (z = normal; both pointing away from the surface).
    ///
    /// `wi` and `wo` are `(n, 3)` arrays, or one `(3,)` direction used for
    /// every row of the other; rows are normalised. Returns `(n, 3)`
    /// `float64` (or `(3,)` when both are single directions); zero where
    /// either direction is below the horizon. The core's `eval(wo, wi)`.
    #[pyo3(signature = (wi, wo))]
    fn eval<'py>(&self, py: Python<'py>, wi: FloatArray<'py>, wo: FloatArray<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (wi, wi_single) = rows3_or_vector("wi", &wi)?;
        let (wo, wo_single) = rows3_or_vector("wo", &wo)?;
        let n = match (wi.len(), wo.len()) {
            (a, b) if a == b => a,
            (1, b) if wi_single => b,
            (a, 1) if wo_single => a,
            (a, b) => return Err(value_error(format!("wi has {a} rows but wo has {b}"))),
        };
        let wi = unit_rows("wi", &wi)?;
        let wo = unit_rows("wo", &wo)?;
        let brdf = &self.brdf;
        let out: Vec<[f64; 3]> =
            py.detach(|| (0..n).map(|i| brdf.eval(wo[i.min(wo.len() - 1)], wi[i.min(wi.len() - 1)])).collect());
        if wi_single && wo_single {
            return Ok(numpy::PyArray1::from_vec(py, out[0].to_vec()).into_any());
        }
        Ok(rows_array(py, out).into_any())
    }

    /// Projects `f_r · cos θi` onto real SH for `bins` view angles (paper
    /// eq. 4; `polylight brdf project`): bin `t` has `θo = (t + ½) · 90° /
    /// bins` and `ωo = (sin θo, 0, cos θo)`.
    ///
    /// Returns `(bins, order·(order+1)/2, 3)` `float64`: per bin, the
    /// coefficients with `m ≥ 0` (the `m < 0` ones vanish for isotropic
    /// BRDFs) at triangular index `l·(l+1)/2 + m`, RGB. `n_theta` and `n_phi`
    /// are the Gauss–Legendre nodes in θi and midpoint nodes in φi ∈ [0, π];
    /// `threads` workers (0 = all cores); a progress bar on a terminal when
    /// `progress`.
    #[pyo3(signature = (order, bins = 90, *, n_theta = 256, n_phi = 512, threads = 0, progress = false))]
    fn project<'py>(
        &self,
        py: Python<'py>,
        order: usize,
        bins: usize,
        n_theta: usize,
        n_phi: usize,
        threads: usize,
        progress: bool,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let settings = ProjectionSettings { order, bins, n_theta, n_phi };
        settings.validate().map_err(plain)?;
        let pool = crate::pool(threads)?;
        let bar = Bar::new("view bins", bins as u64, progress);
        let brdf = &self.brdf;
        let table =
            progress::run(py, &pool, &bar, || BrdfShTable::project(brdf.as_ref(), settings, &bar))?.map_err(plain)?;
        let tri = settings.stored_per_bin();
        let flat: Vec<f64> = table.stored_coeffs().iter().flatten().copied().collect();
        Ok(Array3::from_shape_vec((bins, tri, 3), flat).expect("bins · tri · 3").into_pyarray(py))
    }

    /// What the BRDF is (model and parameters, or the MERL file).
    fn describe(&self) -> String {
        self.brdf.describe()
    }

    fn __repr__(&self) -> String {
        format!("<polylight.Brdf {}>", self.brdf.describe())
    }
}

/// Rows normalised; `ValueError` for a zero or non-finite one.
fn unit_rows(name: &str, rows: &[[f64; 3]]) -> PyResult<Vec<DVec3>> {
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            DVec3::from_array(*r)
                .try_normalize()
                .ok_or_else(|| value_error(format!("{name} row {i} {r:?} is not a finite non-zero direction")))
        })
        .collect()
}
