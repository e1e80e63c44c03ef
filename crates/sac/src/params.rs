//! Validated settings (linfa style): a `…Params` struct is plain serde data; its `check()` returns
//! a [`Valid`] wrapper, the only form the constructors accept, or an error naming the field and
//! its allowed range.

use std::ops::Deref;

use crate::SacError;

/// Settings that passed their `check()`. Read them through `Deref`.
#[derive(Clone, Debug, PartialEq)]
pub struct Valid<P>(P);

impl<P> Valid<P> {
    /// Wraps settings that were just checked (crate-internal: only `check()` calls it).
    pub(crate) fn checked(params: P) -> Self {
        Self(params)
    }

    /// The settings, unwrapped.
    pub fn into_inner(self) -> P {
        self.0
    }
}

impl<P> Deref for Valid<P> {
    type Target = P;
    fn deref(&self) -> &P {
        &self.0
    }
}

/// An [`SacError::Invalid`] unless `ok`.
pub(crate) fn require(ok: bool, field: &'static str, value: impl ToString, allowed: &'static str) -> Result<(), SacError> {
    if ok { Ok(()) } else { Err(SacError::Invalid { field, value: value.to_string(), allowed }) }
}
