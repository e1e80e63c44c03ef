//! coadapt-params: validated settings, one dialect for every crate (linfa's `Params` →
//! `check()` → `ValidParams`).
//!
//! A settings struct is plain serde data. It implements [`Check::validate`], which names the
//! first field out of range in an [`Invalid`]; [`Check::check`] then wraps it in [`Valid`], the
//! only form that constructors accept. Nothing else can build a [`Valid`], so holding one
//! proves the check ran. A section nested in a bigger config is checked by the same method,
//! and [`Invalid::within`] puts the section in front of the field's name.
#![warn(missing_docs)]

use std::fmt::Display;
use std::ops::Deref;

/// A field whose value is not allowed: `field = value: must be in [0, 1)`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{field} = {value}: {allowed}")]
pub struct Invalid {
    /// The field's dotted path as in the config file, e.g. `sac.q_lr`.
    pub field: String,
    /// The rejected value, printed.
    pub value: String,
    /// What is allowed, in words: `must be in [0, 1)`, or a reason.
    pub allowed: String,
}

impl Invalid {
    /// `field = value` is outside `range` ("must be {range}").
    pub fn new(field: impl Into<String>, value: impl Display, range: impl Display) -> Self {
        Self::because(field, value, format!("must be {range}"))
    }

    /// `field = value` is not allowed, for the reason given in words.
    pub fn because(field: impl Into<String>, value: impl Display, reason: impl Into<String>) -> Self {
        Self { field: field.into(), value: value.to_string(), allowed: reason.into() }
    }

    /// The same error, its field inside `section` (`q_lr` → `sac.q_lr`).
    pub fn within(mut self, section: &str) -> Self {
        self.field = format!("{section}.{}", self.field);
        self
    }
}

/// `Err(Invalid)` unless `ok`: the one way a check rejects a field.
pub fn require(ok: bool, field: impl Into<String>, value: impl Display, range: impl Display) -> Result<(), Invalid> {
    if ok { Ok(()) } else { Err(Invalid::new(field, value, range)) }
}

/// `field = value` must be at least `min`.
pub fn at_least(field: &str, value: usize, min: usize) -> Result<(), Invalid> {
    require(value >= min, field, value, format!("at least {min}"))
}

/// `field = value` must be at most `max`; `why` names the bound.
pub fn at_most(field: &str, value: usize, max: usize, why: &str) -> Result<(), Invalid> {
    require(value <= max, field, value, format!("at most {max} ({why})"))
}

/// Settings that can check themselves.
pub trait Check: Sized {
    /// Checks every field; the error names the first one out of range.
    fn validate(&self) -> Result<(), Invalid>;

    /// The settings, validated.
    fn check(self) -> Result<Valid<Self>, Invalid> {
        self.validate()?;
        Ok(Valid(self))
    }
}

/// Settings that passed their [`Check::check`]. Read them through `Deref`.
#[derive(Clone, Debug, PartialEq)]
pub struct Valid<P>(P);

impl<P> Valid<P> {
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

/// Overrides `base` with `over`, table by table: a table merges key by key, any other value
/// (arrays included) replaces. Config and body-spec inheritance (`base = …`) and a sweep's
/// `set` merge this way.
pub fn merge_tables(base: &mut toml::Table, over: &toml::Table) {
    for (key, value) in over {
        match (base.get_mut(key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(over_inner)) => merge_tables(inner, over_inner),
            _ => {
                base.insert(key.clone(), value.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq)]
    struct Rate(f32);

    impl Check for Rate {
        fn validate(&self) -> Result<(), Invalid> {
            require((0.0..1.0).contains(&self.0), "p", self.0, "in [0, 1)")
        }
    }

    /// The message names the field with its section, the value and the range.
    #[test]
    fn an_invalid_field_is_named_with_its_section() {
        let err = Rate(1.5).check().unwrap_err().within("q_prime");
        assert_eq!(err.to_string(), "q_prime.p = 1.5: must be in [0, 1)");
        assert_eq!(Rate(0.2).check().map(Valid::into_inner), Ok(Rate(0.2)));
    }

    #[test]
    fn bounds_say_what_they_bound() {
        assert_eq!(at_least("keep", 0, 1).unwrap_err().to_string(), "keep = 0: must be at least 1");
        assert_eq!(at_most("presets", 9, 5, "the body's presets").unwrap_err().allowed, "must be at most 5 (the body's presets)");
        assert!(at_most("presets", 5, 5, "").is_ok());
    }
}
