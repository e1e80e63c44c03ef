//! Config inheritance: a config whose top level says `base = "paper"` (a shipped preset) or
//! `base = "path/to.toml"` (a file, relative to the including file's folder) states only its
//! differences from that base.
//!
//! - A base is a preset name, or a path when it ends in `.toml`. A preset's own base is always a
//!   preset name, so that the presets compiled into the binary resolve anywhere.
//! - Bases chain (a base may have its own); a file reached twice along a chain is an error that
//!   names the chain.
//! - The merge is a deep merge of TOML tables: a table in the child merges key by key into the
//!   base's (`[designs] total = 20` changes one field), any other value replaces the base's
//!   (`explore = "random"` replaces `explore = { ucb = { lambda = 1.0 } }`). An inline table is a
//!   table too: `early_stop = { patience = 5 }` keeps the base's `rel_tol`.
//! - The result is one [`Config`]: a run writes it out whole to its `config.toml`, without `base`.
//! - A bad field is reported as that file reports it on its own: the file, the field's dotted
//!   path and its line.

use super::{Config, ConfigError, PRESETS, did_you_mean, line_of, one_line};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Where a config text comes from: it names the text in errors and anchors a relative `base`.
#[derive(Clone, Debug)]
pub(super) enum Origin {
    /// A text with no file ([`Config::from_toml`]): a `base` path is relative to the current
    /// directory.
    Text,
    /// A shipped preset, by name.
    Preset(&'static str),
    /// A file: a `base` path is relative to its folder.
    File(PathBuf),
}

impl Origin {
    /// How errors name it; a bare text has no name (its errors read as before inheritance).
    fn label(&self) -> Option<String> {
        match self {
            Self::Text => None,
            Self::Preset(name) => Some(format!("preset '{name}'")),
            Self::File(path) => Some(path.display().to_string()),
        }
    }

    /// `message` as an error of this text: `label: message`.
    fn error(&self, message: impl std::fmt::Display) -> ConfigError {
        ConfigError::Parse(match self.label() {
            Some(label) => format!("{label}: {message}"),
            None => message.to_string(),
        })
    }

    /// Whether both name the same text (files compared by their canonical path).
    fn is(&self, other: &Self) -> bool {
        let canonical = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        match (self, other) {
            (Self::Preset(a), Self::Preset(b)) => a == b,
            (Self::File(a), Self::File(b)) => canonical(a) == canonical(b),
            _ => false,
        }
    }
}

/// One text of a chain, with its `base` line blanked (every other line keeps its number).
struct Layer {
    origin: Origin,
    own: String,
}

/// The config `text` resolves to: the text over its chain of bases, merged table by table.
pub(super) fn resolve(text: &str, origin: Origin) -> Result<Config, ConfigError> {
    let layers = chain(text, origin)?;
    if let [only] = layers.as_slice() {
        return parse_standalone(&only.own).map_err(|e| only.origin.error(e.error));
    }
    let mut merged = toml::Table::new();
    for layer in layers.iter().rev() {
        let table: toml::Table = toml::from_str(&layer.own).map_err(|e| layer.origin.error(one_line(&e, &layer.own)))?;
        coadapt_params::merge_tables(&mut merged, &table);
    }
    serde_path_to_error::deserialize(toml::Value::Table(merged)).map_err(|e| attribute(&layers, e))
}

/// The text and its bases, the text first; a cycle is an error naming the files.
fn chain(text: &str, origin: Origin) -> Result<Vec<Layer>, ConfigError> {
    let mut layers: Vec<Layer> = Vec::new();
    let (mut text, mut origin) = (text.to_string(), origin);
    loop {
        let (base, own) = split_base(&text, &origin)?;
        layers.push(Layer { origin: origin.clone(), own });
        let Some(base) = base else { return Ok(layers) };
        (origin, text) = locate(&base, &origin)?;
        if layers.iter().any(|l| l.origin.is(&origin)) {
            let names: Vec<String> = layers
                .iter()
                .chain([&Layer { origin, own: String::new() }])
                .map(|l| l.origin.label().unwrap_or_else(|| "the config".into()))
                .collect();
            return Err(ConfigError::Parse(format!("config inheritance cycle (base): {}", names.join(" -> "))));
        }
        check_not_empty(&text).map_err(|e| origin.error(e))?;
    }
}

/// The top-level `base` of `text`, if any, and the text with that line blanked. A text that is
/// not TOML has none: parsing it reports the syntax error.
fn split_base(text: &str, origin: &Origin) -> Result<(Option<String>, String), ConfigError> {
    #[derive(Deserialize)]
    struct Head {
        base: Option<toml::Spanned<toml::Value>>,
    }
    let Ok(Head { base: Some(base) }) = toml::from_str::<Head>(text) else { return Ok((None, text.to_string())) };
    let span = base.span();
    let toml::Value::String(name) = base.into_inner() else {
        let line = text[..span.start].matches('\n').count() + 1;
        return Err(origin.error(format!("base (line {line}): must be a preset name (e.g. \"paper\") or a path ending in .toml")));
    };
    let start = text[..span.start].rfind('\n').map_or(0, |i| i + 1);
    let end = text[span.end..].find('\n').map_or(text.len(), |i| span.end + i);
    let newlines = "\n".repeat(text[start..end].matches('\n').count());
    Ok((Some(name), format!("{}{newlines}{}", &text[..start], &text[end..])))
}

/// The base named `base` in the text from `from`: its origin and text.
fn locate(base: &str, from: &Origin) -> Result<(Origin, String), ConfigError> {
    if !base.ends_with(".toml") {
        let names: Vec<&str> = PRESETS.iter().map(|p| p.0).collect();
        return PRESETS.iter().find(|(name, _)| *name == base).map(|(name, text)| (Origin::Preset(name), text.to_string())).ok_or_else(
            || {
                from.error(format!(
                    "base = \"{base}\": no preset of that name (presets: {}); a file is named with its .toml ending",
                    names.join(", ")
                ))
            },
        );
    }
    let path = match from {
        Origin::Text => PathBuf::from(base),
        Origin::File(file) => file.parent().unwrap_or(Path::new("")).join(base),
        Origin::Preset(_) => return Err(from.error(format!("base = \"{base}\": a preset's base must be a preset name"))),
    };
    let text = std::fs::read_to_string(&path).map_err(|e| from.error(format!("base = \"{base}\": {}: {e}", path.display())))?;
    Ok((Origin::File(path), text))
}

/// An empty file is a mistake (a truncated copy, the wrong path), not a request for the
/// paper's defaults; a preset gives those by name.
fn check_not_empty(text: &str) -> Result<(), ConfigError> {
    if toml::from_str::<toml::Table>(text).is_ok_and(|t| t.is_empty()) {
        return Err(ConfigError::Parse("the config sets no field (empty file?); name a preset such as `paper` to run the defaults".into()));
    }
    Ok(())
}

/// A schema error of one text: the field's dotted path (`.` for the whole text) and the error.
struct FieldError {
    path: String,
    error: ConfigError,
}

/// One text on its own, absent fields at their defaults: the error is one line naming the
/// field (dotted path) and line, with a "did you mean" for a misspelt key.
fn parse_standalone(text: &str) -> Result<Config, FieldError> {
    let whole = |error| FieldError { path: ".".into(), error };
    let deserializer = toml::Deserializer::parse(text).map_err(|e| whole(ConfigError::Parse(one_line(&e, text))))?;
    check_not_empty(text).map_err(whole)?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let message = format!("{}{}", inner.message(), did_you_mean(inner.message()));
        let error = ConfigError::Parse(match (path.as_str(), line_of(&inner, text)) {
            (".", Some(line)) => format!("line {line}: {message}"),
            (".", None) => message,
            (field, Some(line)) => format!("{field} (line {line}): {message}"),
            (field, None) => format!("{field}: {message}"),
        });
        FieldError { path, error }
    })
}

/// A merged config that does not deserialize: the error as the text that wrote the field
/// reports it on its own (file, field, line); failing that (a value valid only in part, such as
/// an enum variant merged into another's table), the merged error naming the chain.
fn attribute(layers: &[Layer], e: serde_path_to_error::Error<toml::de::Error>) -> ConfigError {
    let path = e.path().to_string();
    for layer in layers {
        if let Err(own) = parse_standalone(&layer.own)
            && own.path == path
        {
            return layer.origin.error(own.error);
        }
    }
    let inner = e.into_inner();
    let names: Vec<String> = layers.iter().map(|l| l.origin.label().unwrap_or_else(|| "the config".into())).collect();
    layers[0].origin.error(format!(
        "{path}: {}{} (merged over its bases: {})",
        inner.message(),
        did_you_mean(inner.message()),
        names.join(" <- ")
    ))
}
