//! Fuzzing the config parser (proptest): arbitrary text, the shipped presets with their text
//! mutated, and the presets with one value replaced by anything. Parsing and checking must
//! never panic, and a config that passes its check must read back as itself from the
//! `config.toml` a run writes.

use coadapt::Config;
use coadapt::config::PRESETS;
use proptest::prelude::*;

/// Parses and checks `text`; a valid config must survive its own `to_toml`.
fn parse_and_check(text: &str) -> Result<(), TestCaseError> {
    if let Ok(valid) = Config::from_toml(text).and_then(Config::check) {
        let again = Config::from_toml(&valid.get().to_toml());
        prop_assert_eq!(again.as_ref().ok(), Some(valid.get()), "config.toml does not read back: {:?}", again.as_ref().err());
    }
    Ok(())
}

/// Pieces of TOML that a typo or a broken copy puts into a config.
const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "[[",
    "{",
    "}",
    ",",
    "\"",
    "'",
    "\n",
    "#",
    ".",
    "-",
    "0",
    "-1",
    "1e400",
    "nan",
    "inf",
    "-inf",
    "18446744073709551616",
    "true",
    "[]",
    "{}",
    "\"\"",
    "total",
    "designs",
    "q_prime",
    "p = 1.0",
    "[method.pso]",
];

/// One edit of a preset's text.
#[derive(Clone, Debug)]
enum Edit {
    /// Insert `TOKENS[token]` at byte `at`.
    Insert { at: usize, token: usize },
    /// Delete `len` bytes from `at`.
    Delete { at: usize, len: usize },
    /// Duplicate line `line`.
    DuplicateLine { line: usize },
    /// Swap lines `a` and `b`.
    SwapLines { a: usize, b: usize },
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(at, token)| Edit::Insert { at, token }),
        (any::<usize>(), 1..20usize).prop_map(|(at, len)| Edit::Delete { at, len }),
        any::<usize>().prop_map(|line| Edit::DuplicateLine { line }),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::SwapLines { a, b }),
    ]
}

/// The nearest char boundary at or below `at % (len + 1)`.
fn boundary(text: &str, at: usize) -> usize {
    let mut at = at % (text.len() + 1);
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

impl Edit {
    fn apply(&self, text: &mut String) {
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        match *self {
            Edit::Insert { at, token } => text.insert_str(boundary(text, at), TOKENS[token]),
            Edit::Delete { at, len } => {
                let start = boundary(text, at);
                let end = boundary(text, start.saturating_add(len).min(text.len()));
                text.replace_range(start..end, "");
            }
            Edit::DuplicateLine { line } if !lines.is_empty() => {
                let line = line % lines.len();
                lines.insert(line, lines[line].clone());
                *text = lines.join("\n");
            }
            Edit::SwapLines { a, b } if !lines.is_empty() => {
                let n = lines.len();
                lines.swap(a % n, b % n);
                *text = lines.join("\n");
            }
            Edit::DuplicateLine { .. } | Edit::SwapLines { .. } => {}
        }
    }
}

/// A TOML value to put in place of a preset's value.
fn toml_value() -> impl Strategy<Value = toml::Value> {
    use toml::Value;
    prop_oneof![
        any::<i64>().prop_map(Value::Integer),
        any::<f64>().prop_map(Value::Float),
        prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-0.0), Just(1.0), Just(0.5)].prop_map(Value::Float),
        (-3i64..1000).prop_map(Value::Integer),
        any::<bool>().prop_map(Value::Boolean),
        ".{0,12}".prop_map(Value::String),
        prop::collection::vec(-2i64..100, 0..4).prop_map(|v| Value::Array(v.into_iter().map(Value::Integer).collect())),
        Just(Value::Table(toml::Table::new())),
    ]
}

/// Every dotted path to a value in `table`.
fn value_paths(table: &toml::Table, prefix: &[String], out: &mut Vec<Vec<String>>) {
    for (key, value) in table {
        let mut path = prefix.to_vec();
        path.push(key.clone());
        if let toml::Value::Table(inner) = value {
            value_paths(inner, &path, out);
        }
        out.push(path);
    }
}

fn set_path(table: &mut toml::Table, path: &[String], value: toml::Value) {
    match path {
        [last] => {
            table.insert(last.clone(), value);
        }
        [first, rest @ ..] => {
            if let Some(toml::Value::Table(inner)) = table.get_mut(first) {
                set_path(inner, rest, value);
            }
        }
        [] => {}
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in ".{0,200}") {
        parse_and_check(&text)?;
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        parse_and_check(&String::from_utf8_lossy(&bytes))?;
    }

    #[test]
    fn a_preset_with_its_text_mutated_never_panics(preset in 0..PRESETS.len(), edits in prop::collection::vec(edit(), 1..6)) {
        let mut text = PRESETS[preset].1.to_string();
        for e in &edits {
            e.apply(&mut text);
        }
        parse_and_check(&text)?;
    }

    #[test]
    fn a_preset_with_one_value_replaced_never_panics(preset in 0..PRESETS.len(), pick in any::<usize>(), value in toml_value()) {
        let mut table: toml::Table = toml::from_str(PRESETS[preset].1).unwrap();
        let mut paths = Vec::new();
        value_paths(&table, &[], &mut paths);
        set_path(&mut table, &paths[pick % paths.len()], value);
        parse_and_check(&toml::to_string(&table).unwrap())?;
    }
}
