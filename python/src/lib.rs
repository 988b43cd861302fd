//! `snowkey._native`: the Rust core under the `snowkey` Python package (python/snowkey/).
//! The Python layer checks and converts arguments (dtypes, defaults, keyword names); this
//! module calls the library with the GIL released and maps its errors (errors.rs).

mod dataset;
mod errors;
mod events;
mod io;
mod ops;

use numpy::PyArrayDescr;
use pyo3::prelude::*;

/// The structured dtypes of events (plain and labelled).
#[pyfunction]
fn event_dtypes(py: Python<'_>) -> (Bound<'_, PyArrayDescr>, Bound<'_, PyArrayDescr>) {
    use numpy::Element;
    (
        events::Event::get_dtype(py),
        events::LabelledEvent::get_dtype(py),
    )
}

/// Panics inside a call (test hook for the RuntimeError mapping).
#[pyfunction]
fn _panic_for_test(py: Python<'_>) -> PyResult<()> {
    errors::guarded(py, || -> errors::Result<()> {
        panic!("test panic from snowkey._native")
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", snowkey::VERSION)?;
    m.add_function(wrap_pyfunction!(event_dtypes, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    m.add_function(wrap_pyfunction!(io::read_events, m)?)?;
    m.add_function(wrap_pyfunction!(io::write_events, m)?)?;
    m.add_class::<io::EventIter>()?;
    m.add_class::<io::DsecSequence>()?;
    m.add_function(wrap_pyfunction!(ops::composite, m)?)?;
    m.add_function(wrap_pyfunction!(ops::coverage, m)?)?;
    m.add_function(wrap_pyfunction!(ops::voxel_grid, m)?)?;
    m.add_function(wrap_pyfunction!(ops::haze, m)?)?;
    m.add_function(wrap_pyfunction!(ops::snowy, m)?)?;
    m.add_function(wrap_pyfunction!(ops::augment, m)?)?;
    m.add_class::<dataset::Recipe>()?;
    m.add_function(wrap_pyfunction!(dataset::generate, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::draw_augment, m)?)?;
    m.add_class::<dataset::NativeDataset>()?;
    Ok(())
}
