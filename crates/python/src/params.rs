//! `hdrtm.Params` and `hdrtm.Estimate`: frozen value classes over the Rust structs, and the
//! keyword overrides (`**overrides`) that every entry point takes, by Rust field name.

use hdrtm_core::{Estimate, Params};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};

fn number(name: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    // bool is an int in Python, but True as a luminance is surely a mistake.
    if v.is_instance_of::<pyo3::types::PyBool>() || v.is_instance_of::<PyString>() {
        return Err(type_error(name, "a number", v));
    }
    v.extract::<f64>()
        .map_err(|_| type_error(name, "a number", v))
}

fn optional(name: &str, v: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if v.is_none() {
        Ok(None)
    } else {
        number(name, v).map(Some)
    }
}

fn type_error(name: &str, expected: &str, v: &Bound<'_, PyAny>) -> PyErr {
    let ty = v
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into());
    PyTypeError::new_err(format!("parameter {name} must be {expected}, not {ty}"))
}

/// The accepted keywords (every field of [`Params`], in declaration order), comma-separated.
fn keyword_names() -> String {
    let names: Vec<&str> = hdrtm_core::PARAM_FIELDS.iter().map(|f| f.name).collect();
    names.join(", ")
}

/// Sets the field `name` of `p` from a Python value. An unknown name is a `TypeError`, as
/// for any unexpected keyword argument; a value of the wrong type too. Ranges are checked
/// later, all at once, by [`Params::validate`].
pub fn set_param(p: &mut Params, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    match name {
        "display_adaptation" => p.display_adaptation = number(name, v)?,
        "max_contrast" => p.max_contrast = number(name, v)?,
        "display_max" => p.display_max = number(name, v)?,
        "white_display" => p.white_display = number(name, v)?,
        "sample_fraction" => p.sample_fraction = number(name, v)?,
        "white_percentile" => p.white_percentile = number(name, v)?,
        "dark_adaptation_divisor" => p.dark_adaptation_divisor = number(name, v)?,
        "dark_white_divisor" => p.dark_white_divisor = number(name, v)?,
        "log_offset" => p.log_offset = number(name, v)?,
        "saturation" => p.saturation = number(name, v)?,
        "luminance_scale" => p.luminance_scale = optional(name, v)?,
        "adaptation" => p.adaptation = optional(name, v)?,
        "white" => p.white = optional(name, v)?,
        "luminance_weights" => {
            let expected = "a sequence of 3 numbers (R, G, B)";
            if v.is_instance_of::<PyString>() {
                return Err(type_error(name, expected, v));
            }
            let items: Vec<Bound<'_, PyAny>> = v
                .try_iter()
                .map_err(|_| type_error(name, expected, v))?
                .collect::<PyResult<_>>()?;
            if items.len() != 3 {
                return Err(PyValueError::new_err(format!(
                    "parameter luminance_weights must hold 3 weights (R, G, B), got {}",
                    items.len()
                )));
            }
            let mut w = [0.0; 3];
            for (wi, item) in w.iter_mut().zip(&items) {
                *wi = number(name, item)?;
            }
            p.luminance_weights = w;
        }
        other => {
            return Err(PyTypeError::new_err(format!(
                "unexpected keyword argument '{other}' (parameters are: {})",
                keyword_names()
            )))
        }
    }
    Ok(())
}

/// Applies every `key=value` of `kwargs` to `p`.
pub fn apply(p: &mut Params, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
    if let Some(kw) = kwargs {
        for (k, v) in kw.iter() {
            let name: String = k.extract()?;
            set_param(p, &name, &v)?;
        }
    }
    Ok(())
}

/// `ValueError` naming the first field out of range.
pub fn validate(p: &Params) -> PyResult<()> {
    p.validate().map_err(crate::errors::core_error)
}

/// The parameters of a call: `params` (a `Params`, an `Estimate` whose adaptation, initial
/// white and luminance scale are then fixed, a mapping of overrides, or `None` for the
/// defaults), then `overrides`, then `luminance_scale` when given; validated.
pub fn resolve(
    params: Option<&Bound<'_, PyAny>>,
    luminance_scale: Option<f64>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<Params> {
    let mut p = match params {
        None => Params::default(),
        Some(obj) if obj.is_none() => Params::default(),
        Some(obj) => {
            if let Ok(pp) = obj.cast::<PyParams>() {
                pp.get().inner.clone()
            } else if let Ok(est) = obj.cast::<PyEstimate>() {
                est.get().fixed()
            } else if let Ok(d) = obj.cast::<PyDict>() {
                let mut p = Params::default();
                apply(&mut p, Some(d))?;
                p
            } else {
                return Err(type_error(
                    "params",
                    "a hdrtm.Params, a hdrtm.Estimate, a dict or None",
                    obj,
                ));
            }
        }
    };
    apply(&mut p, overrides)?;
    if luminance_scale.is_some() {
        p.luminance_scale = luminance_scale;
    }
    validate(&p)?;
    Ok(p)
}

/// The operator's parameters (Barladian et al. 2005; equation numbers as in the paper).
///
/// `Params(**kwargs)` starts from the defaults and sets the fields given by name; every
/// value is checked and a bad one raises `ValueError` naming it. Luminances are in cd/m².
///
/// - `display_adaptation` (`Lda`, eq. 1, 3, 4), default 20
/// - `max_contrast` (`Cmax`, eq. 4), default 100
/// - `display_max` (`Ldmax`, eq. 1), default 100
/// - `white_display` (`Ldwt`, section 3), default 0.98
/// - `sample_fraction` (section 3), default 0.01
/// - `white_percentile` (`Lwhite0`, section 3), default 99
/// - `dark_adaptation_divisor`, `dark_white_divisor` (dark exclusion), defaults 20, 100
/// - `log_offset` (eq. 2, 3), default 2.3e-5
/// - `luminance_weights` (eq. 5), default (0.252, 0.664, 0.084)
/// - `luminance_scale` (`k`, cd/m² per unit), default None (the file's, else 179)
/// - `saturation` (`s`), default 1
/// - `adaptation` (a fixed `Lwa`), `white` (a fixed `Lwhite0`), default None (estimated)
#[pyclass(frozen, eq, module = "hdrtm", name = "Params")]
#[derive(Debug, Clone, PartialEq)]
pub struct PyParams {
    pub inner: Params,
}

#[pymethods]
impl PyParams {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut inner = Params::default();
        apply(&mut inner, kwargs)?;
        validate(&inner)?;
        Ok(PyParams { inner })
    }

    /// `Lda`, the display adaptation luminance in cd/m² (eq. 1, 3, 4).
    #[getter]
    fn display_adaptation(&self) -> f64 {
        self.inner.display_adaptation
    }
    /// `Cmax`, the maximum display contrast (eq. 4).
    #[getter]
    fn max_contrast(&self) -> f64 {
        self.inner.max_contrast
    }
    /// `Ldmax`, the display's maximum luminance in cd/m², mapped to 1 (eq. 1).
    #[getter]
    fn display_max(&self) -> f64 {
        self.inner.display_max
    }
    /// `Ldwt`, the display value the initial white is fine-tuned to (section 3).
    #[getter]
    fn white_display(&self) -> f64 {
        self.inner.white_display
    }
    /// Fraction of the pixels sampled on the sparse grid (section 3).
    #[getter]
    fn sample_fraction(&self) -> f64 {
        self.inner.sample_fraction
    }
    /// Percentile of the sample luminances taken as the initial white `Lwhite0`.
    #[getter]
    fn white_percentile(&self) -> f64 {
        self.inner.white_percentile
    }
    /// Dark exclusion `Lt = min(Lwa / a, Lwhite0 / b)`: this is `a`.
    #[getter]
    fn dark_adaptation_divisor(&self) -> f64 {
        self.inner.dark_adaptation_divisor
    }
    /// Dark exclusion divisor `b` of `Lwhite0`.
    #[getter]
    fn dark_white_divisor(&self) -> f64 {
        self.inner.dark_white_divisor
    }
    /// Constant added under the logarithms of eq. 2 and 3, in cd/m².
    #[getter]
    fn log_offset(&self) -> f64 {
        self.inner.log_offset
    }
    /// Weights of R, G, B in the luminance (eq. 5).
    #[getter]
    fn luminance_weights(&self) -> (f64, f64, f64) {
        let [r, g, b] = self.inner.luminance_weights;
        (r, g, b)
    }
    /// `k`, cd/m² per unit of the input; None takes the file's own, else 179.
    #[getter]
    fn luminance_scale(&self) -> Option<f64> {
        self.inner.luminance_scale
    }
    /// Saturation exponent `s`: `C_out = Ldf · (C / Lw)^s`.
    #[getter]
    fn saturation(&self) -> f64 {
        self.inner.saturation
    }
    /// A fixed scene adaptation `Lwa` in cd/m², or None to estimate it (eq. 2).
    #[getter]
    fn adaptation(&self) -> Option<f64> {
        self.inner.adaptation
    }
    /// A fixed initial white `Lwhite0` in cd/m², or None to estimate it.
    #[getter]
    fn white(&self) -> Option<f64> {
        self.inner.white
    }

    /// The fields as a dict, in declaration order.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        // Destructured without `..` so that a new field cannot be forgotten here.
        let Params {
            display_adaptation,
            max_contrast,
            display_max,
            white_display,
            sample_fraction,
            white_percentile,
            dark_adaptation_divisor,
            dark_white_divisor,
            log_offset,
            luminance_weights,
            luminance_scale,
            saturation,
            adaptation,
            white,
        } = &self.inner;
        let d = PyDict::new(py);
        d.set_item("display_adaptation", display_adaptation)?;
        d.set_item("max_contrast", max_contrast)?;
        d.set_item("display_max", display_max)?;
        d.set_item("white_display", white_display)?;
        d.set_item("sample_fraction", sample_fraction)?;
        d.set_item("white_percentile", white_percentile)?;
        d.set_item("dark_adaptation_divisor", dark_adaptation_divisor)?;
        d.set_item("dark_white_divisor", dark_white_divisor)?;
        d.set_item("log_offset", log_offset)?;
        let [r, g, b] = *luminance_weights;
        d.set_item("luminance_weights", (r, g, b))?;
        d.set_item("luminance_scale", luminance_scale)?;
        d.set_item("saturation", saturation)?;
        d.set_item("adaptation", adaptation)?;
        d.set_item("white", white)?;
        Ok(d)
    }

    /// A copy with the fields given changed (validated).
    #[pyo3(signature = (**changes))]
    fn replace(&self, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut inner = self.inner.clone();
        apply(&mut inner, changes)?;
        validate(&inner)?;
        Ok(PyParams { inner })
    }

    fn __repr__(slf: &Bound<'_, Self>) -> PyResult<String> {
        let d = slf.get().to_dict(slf.py())?;
        repr_of("Params", &d)
    }

    // Pickling: Params(**state).
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        Ok((PyTuple::empty(py), self.to_dict(py)?))
    }
}

fn repr_of(name: &str, d: &Bound<'_, PyDict>) -> PyResult<String> {
    let mut s = format!("{name}(");
    for (i, (k, v)) in d.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        s.push_str(&k.str()?.to_string_lossy());
        s.push('=');
        s.push_str(&v.repr()?.to_string_lossy());
    }
    s.push(')');
    Ok(s)
}

/// What the estimation found (section 3 of the paper), with the parameters it used.
///
/// Luminances are world luminances in cd/m²; `reinhard_white` is in display units and is
/// `inf` when no finite white reaches `white_display`. Pass it as `params=` to map another
/// image with this estimate's `adaptation`, `white_initial` and `luminance_scale` fixed.
#[pyclass(frozen, eq, module = "hdrtm", name = "Estimate")]
#[derive(Debug, Clone, PartialEq)]
pub struct PyEstimate {
    pub inner: Estimate,
    pub params: Params,
}

impl PyEstimate {
    pub fn fixed(&self) -> Params {
        self.inner.fixed_params(&self.params)
    }
}

#[pymethods]
impl PyEstimate {
    /// The estimate and its parameters as JSON (the `--json` form of the CLI's
    /// `estimate`/`params` objects).
    fn to_json(&self) -> PyResult<String> {
        let v = serde_json::json!({ "estimate": &self.inner, "params": &self.params });
        Ok(v.to_string())
    }

    /// The estimate written by `to_json`, or by `hdrtm --json` (its `estimate` and `params`).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let v: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| PyValueError::new_err(format!("not valid JSON: {e}")))?;
        let inner: Estimate =
            serde_json::from_value(v.get("estimate").cloned().unwrap_or_default())
                .map_err(|e| PyValueError::new_err(format!("in \"estimate\": {e}")))?;
        let params: Params = serde_json::from_value(v.get("params").cloned().unwrap_or_default())
            .map_err(|e| PyValueError::new_err(format!("in \"params\": {e}")))?;
        params.validate().map_err(crate::errors::core_error)?;
        Ok(PyEstimate { inner, params })
    }

    // Pickling (for process pools and Dask workers): Estimate.from_json(to_json()).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let ctor = py.get_type::<PyEstimate>().getattr("from_json")?;
        Ok((ctor, (self.to_json()?,)))
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.width
    }
    /// Image height in pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.height
    }
    /// `k`, cd/m² per unit of the input, as used.
    #[getter]
    fn luminance_scale(&self) -> f64 {
        self.inner.luminance_scale
    }
    /// `Lwa` of stage 1: eq. 2 over all samples.
    #[getter]
    fn adaptation_initial(&self) -> f64 {
        self.inner.adaptation_initial
    }
    /// `Lwa` after dark exclusion (stage 2): the adaptation the curve uses (eq. 2).
    #[getter]
    fn adaptation(&self) -> f64 {
        self.inner.adaptation
    }
    /// `Lwhite0`: the `white_percentile` of the sample luminances.
    #[getter]
    fn white_initial(&self) -> f64 {
        self.inner.white_initial
    }
    /// `Lt = min(Lwa1 / 20, Lwhite0 / 100)`: samples below it were excluded in stage 2.
    #[getter]
    fn dark_threshold(&self) -> f64 {
        self.inner.dark_threshold
    }
    /// `T(Lwhite0)` (eq. 1), the display value of the initial white before compression.
    #[getter]
    fn white_display_initial(&self) -> f64 {
        self.inner.white_display_initial
    }
    /// `W` of eq. 6, fine-tuned so that `R(T(Lwhite0); W) = white_display`.
    #[getter]
    fn reinhard_white(&self) -> f64 {
        self.inner.reinhard_white
    }
    /// `T⁻¹(W)`: the world luminance eq. 1 maps to `W`, in cd/m².
    #[getter]
    fn white_physical(&self) -> f64 {
        self.inner.white_physical
    }
    /// `γw = γ(Lwa)` (eq. 3).
    #[getter]
    fn gamma_w(&self) -> f64 {
        self.inner.gamma_w
    }
    /// `γd = γ(Lda)` (eq. 3).
    #[getter]
    fn gamma_d(&self) -> f64 {
        self.inner.gamma_d
    }
    /// `m` of eq. 4.
    #[getter]
    fn multiplier(&self) -> f64 {
        self.inner.multiplier
    }
    /// The sampling grid step in pixels (section 3).
    #[getter]
    fn grid_step(&self) -> usize {
        self.inner.grid_step
    }
    /// Samples taken.
    #[getter]
    fn samples(&self) -> usize {
        self.inner.samples
    }
    /// Samples at or above `Lt`, used in stage 2.
    #[getter]
    fn samples_used(&self) -> usize {
        self.inner.samples_used
    }
    /// Samples below `Lt`, excluded in stage 2.
    #[getter]
    fn samples_excluded(&self) -> usize {
        self.inner.samples_excluded
    }
    /// Samples with a NaN or infinite component (treated as 0).
    #[getter]
    fn nonfinite_samples(&self) -> usize {
        self.inner.nonfinite_samples
    }
    /// Samples with a negative component (treated as 0).
    #[getter]
    fn negative_samples(&self) -> usize {
        self.inner.negative_samples
    }
    /// Whether `adaptation` was given rather than estimated.
    #[getter]
    fn adaptation_fixed(&self) -> bool {
        self.inner.adaptation_fixed
    }
    /// Whether `white_initial` was given rather than estimated.
    #[getter]
    fn white_fixed(&self) -> bool {
        self.inner.white_fixed
    }
    /// Whether `white_initial` and the stage-2 `adaptation` came from a log histogram
    /// (more than 2¹⁸ samples); `False`: exact.
    #[getter]
    fn histogram(&self) -> bool {
        self.inner.histogram
    }
    /// The parameters the estimate was made with.
    #[getter]
    fn params(&self) -> PyParams {
        PyParams {
            inner: self.params.clone(),
        }
    }

    /// `params` with `adaptation`, `white` and `luminance_scale` fixed to this estimate's
    /// values: mapping with them reproduces this estimate without sampling.
    fn fixed_params(&self) -> PyParams {
        PyParams {
            inner: self.fixed(),
        }
    }

    /// The estimate's fields as a dict, in declaration order (without `params`).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        // Destructured without `..` so that a new field cannot be forgotten here.
        let Estimate {
            width,
            height,
            luminance_scale,
            adaptation_initial,
            adaptation,
            white_initial,
            dark_threshold,
            white_display_initial,
            reinhard_white,
            white_physical,
            gamma_w,
            gamma_d,
            multiplier,
            grid_step,
            samples,
            samples_used,
            samples_excluded,
            nonfinite_samples,
            negative_samples,
            adaptation_fixed,
            white_fixed,
            histogram,
        } = &self.inner;
        let d = PyDict::new(py);
        d.set_item("width", width)?;
        d.set_item("height", height)?;
        d.set_item("luminance_scale", luminance_scale)?;
        d.set_item("adaptation_initial", adaptation_initial)?;
        d.set_item("adaptation", adaptation)?;
        d.set_item("white_initial", white_initial)?;
        d.set_item("dark_threshold", dark_threshold)?;
        d.set_item("white_display_initial", white_display_initial)?;
        d.set_item("reinhard_white", reinhard_white)?;
        d.set_item("white_physical", white_physical)?;
        d.set_item("gamma_w", gamma_w)?;
        d.set_item("gamma_d", gamma_d)?;
        d.set_item("multiplier", multiplier)?;
        d.set_item("grid_step", grid_step)?;
        d.set_item("samples", samples)?;
        d.set_item("samples_used", samples_used)?;
        d.set_item("samples_excluded", samples_excluded)?;
        d.set_item("nonfinite_samples", nonfinite_samples)?;
        d.set_item("negative_samples", negative_samples)?;
        d.set_item("adaptation_fixed", adaptation_fixed)?;
        d.set_item("white_fixed", white_fixed)?;
        d.set_item("histogram", histogram)?;
        Ok(d)
    }

    fn __repr__(slf: &Bound<'_, Self>) -> PyResult<String> {
        let d = slf.get().to_dict(slf.py())?;
        repr_of("Estimate", &d)
    }
}

/// `operator_params={name: value}` of `tonemap(operator=...)`: a number, None (`auto`) or a
/// pair of numbers per name. An unknown name or a value out of range is a `ValueError`
/// naming the operator's valid parameters; a value of another type a `TypeError`.
pub fn operator_params(
    op: hdrtm_core::operators::Operator,
    d: Option<&Bound<'_, PyDict>>,
) -> PyResult<hdrtm_core::operators::OperatorParams> {
    use hdrtm_core::operators::{OperatorParams, ParamValue};
    let mut p = OperatorParams::default();
    let Some(d) = d else { return Ok(p) };
    for (k, v) in d.iter() {
        let name: String = k
            .extract()
            .map_err(|_| type_error("operator_params key", "a str", &k))?;
        let value = if v.is_none() {
            ParamValue::Auto
        } else if v.is_instance_of::<pyo3::types::PyBool>() {
            return Err(type_error(&name, "a number, None or a pair of numbers", &v));
        } else if let Ok(x) = v.extract::<f64>() {
            ParamValue::Number(x)
        } else if let Some([a, b]) = v
            .extract::<Vec<f64>>()
            .ok()
            .and_then(|x| <[f64; 2]>::try_from(x).ok())
        {
            ParamValue::Pair(a, b)
        } else {
            return Err(type_error(&name, "a number, None or a pair of numbers", &v));
        };
        p.set(op, &name, value)
            .map_err(|e| PyValueError::new_err(format!("operator_params: {e}")))?;
    }
    p.validate(op)
        .map_err(|e| PyValueError::new_err(format!("operator_params: {e}")))?;
    Ok(p)
}
