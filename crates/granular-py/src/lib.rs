use pyo3::prelude::*;

#[pymodule]
fn _granular(_m: &Bound<'_, PyModule>) -> PyResult<()> {
    Ok(())
}
