//! The whole state of an accumulator as bytes, for pickling, copying and checkpoints: the
//! core's CBOR (`granular_core::observables::{to_bytes, from_bytes}`), every f64 bit for bit,
//! so that a restored accumulator reads the same averages and goes on adding frames exactly as
//! the original would have.
//!
//! Bytes that decode are checked before they are trusted: the bins they name must be valid,
//! and the state must have the shape of an empty accumulator with those bins, since an array
//! of the wrong length would otherwise show only later, as an index out of range in the middle
//! of a run. A refusal is a `SceneError` naming the kind and what is wrong.

use ciborium::Value;
use granular_core::observables::{from_bytes, to_bytes};
use granular_core::Error;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::observables::renamed;
use crate::{core_error, invalid};

/// The state of `accumulator` as Python bytes.
pub(crate) fn encode<'py, T: Serialize>(
    py: Python<'py>,
    accumulator: &T,
) -> PyResult<Bound<'py, PyBytes>> {
    Ok(PyBytes::new(
        py,
        &to_bytes(accumulator).map_err(core_error)?,
    ))
}

/// What `__reduce__` returns: a callable and its arguments.
pub(crate) type Reduced<'py> = (Bound<'py, PyAny>, (Bound<'py, PyBytes>,));

/// `__reduce__` of a native accumulator: its class's `from_bytes` and its state, so that pickle
/// and copy rebuild it from its bytes (a class has no argument-free constructor to call).
pub(crate) fn reduce<'py, T: Serialize>(
    object: &Bound<'py, PyAny>,
    accumulator: &T,
) -> PyResult<Reduced<'py>> {
    let restore = object.get_type().getattr("from_bytes")?;
    Ok((restore, (encode(object.py(), accumulator)?,)))
}

/// The accumulator of kind `kind` (its Python class name) whose state is `bytes`; `empty`
/// builds an empty accumulator with the bins of the one decoded, or says why they are not
/// valid.
pub(crate) fn decode<T: Serialize + DeserializeOwned>(
    kind: &str,
    bytes: &[u8],
    empty: impl FnOnce(&T) -> Result<T, Error>,
) -> PyResult<T> {
    let field = format!("{kind} state");
    let size = format!("{} bytes", bytes.len());
    let accumulator: T = from_bytes(bytes).map_err(|e| renamed(e, &[("accumulator", &field)]))?;
    let mut rest = bytes;
    let state: Value = ciborium::from_reader(&mut rest)
        .map_err(|e| invalid(&field, &size, format!("not CBOR: {e}")))?;
    if !rest.is_empty() {
        return Err(invalid(
            &field,
            &size,
            format!("{} bytes follow the end of the state", rest.len()),
        ));
    }
    let empty = empty(&accumulator)
        .map_err(|e| invalid(&field, &size, format!("its bins are not valid ({e})")))?;
    let expected: Value = ciborium::from_reader(to_bytes(&empty).map_err(core_error)?.as_slice())
        .map_err(|e| invalid(&field, &size, format!("not CBOR: {e}")))?;
    same_shape(&state, &expected).map_err(|mut mismatch| {
        mismatch.path.push(kind.to_string());
        mismatch.path.reverse();
        invalid(
            &field,
            &size,
            format!("{} {}", mismatch.path.join("."), mismatch.reason),
        )
    })?;
    Ok(accumulator)
}

/// Where a state departs from the shape of an empty accumulator: the path to it, innermost
/// first, and how.
struct Mismatch {
    path: Vec<String>,
    reason: String,
}

impl Mismatch {
    fn new(reason: String) -> Self {
        Mismatch {
            path: Vec::new(),
            reason,
        }
    }

    fn within(mut self, step: String) -> Self {
        self.path.push(step);
        self
    }
}

/// Checks that `state` has the shape of `empty`, an empty accumulator with the same bins: the
/// same fields, arrays of the same lengths, and the same dimensions. The nonzero integers of
/// an empty accumulator are its dimensions (numbers of bins), which the state must share; its
/// zeros are counts, and its nulls values that the first frame sets (the box size).
fn same_shape(state: &Value, empty: &Value) -> Result<(), Mismatch> {
    match (state, empty) {
        (_, Value::Null) => Ok(()),
        (Value::Map(fields), Value::Map(expected)) => {
            let names = |m: &[(Value, Value)]| m.iter().map(|(k, _)| key(k)).collect::<Vec<_>>();
            if names(fields) != names(expected) {
                return Err(Mismatch::new(format!(
                    "has the fields {:?} where {:?} are expected",
                    names(fields),
                    names(expected)
                )));
            }
            fields
                .iter()
                .zip(expected)
                .try_for_each(|((name, x), (_, y))| {
                    same_shape(x, y).map_err(|m| m.within(key(name)))
                })
        }
        (Value::Array(items), Value::Array(expected)) => {
            if items.len() != expected.len() {
                return Err(Mismatch::new(format!(
                    "holds {} entries where its bins need {}",
                    items.len(),
                    expected.len()
                )));
            }
            items
                .iter()
                .zip(expected)
                .enumerate()
                .try_for_each(|(k, (x, y))| same_shape(x, y).map_err(|m| m.within(k.to_string())))
        }
        (Value::Integer(n), Value::Integer(dimension))
            if i128::from(*dimension) != 0 && n != dimension =>
        {
            Err(Mismatch::new(format!(
                "is {} where its bins give {}",
                i128::from(*n),
                i128::from(*dimension)
            )))
        }
        _ => Ok(()),
    }
}

/// A field's name as the state spells it.
fn key(name: &Value) -> String {
    match name {
        Value::Text(text) => text.clone(),
        other => format!("{other:?}"),
    }
}
