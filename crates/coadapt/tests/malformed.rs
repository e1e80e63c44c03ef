//! The hostile-config corpus: every file in `tests/malformed/` is a config that must be
//! rejected, its first line `# expect: <part of the error>`. Each is loaded as `coadapt run
//! --config FILE` loads it (`Config::load`, then `check()`); the error must contain the
//! expectation, and no file may panic.

mod common;

use coadapt::Config;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

/// The error `coadapt run --config FILE` reports, or `None` when the file is accepted.
fn load_error(path: &Path) -> Option<String> {
    Config::load(path.to_str().unwrap()).and_then(Config::check).err().map(|e| e.to_string())
}

#[test]
fn every_malformed_config_is_rejected_with_its_expected_error() {
    let files = common::corpus();
    assert!(files.len() >= 50, "the corpus has {} files", files.len());
    let mut failures = Vec::new();
    for path in &files {
        let expected = common::expectation(path);
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        match catch_unwind(AssertUnwindSafe(|| load_error(path))) {
            Err(_) => failures.push(format!("{name}: PANICKED")),
            Ok(None) => failures.push(format!("{name}: accepted (expected `{expected}`)")),
            Ok(Some(error)) if !error.contains(&expected) => failures.push(format!("{name}: `{error}` does not contain `{expected}`")),
            Ok(Some(error)) if error.contains('\n') => failures.push(format!("{name}: not one line: `{error}`")),
            Ok(Some(_)) => {}
        }
    }
    assert!(failures.is_empty(), "{} of {} files:\n{}", failures.len(), files.len(), failures.join("\n"));
}

#[test]
fn an_empty_config_text_is_rejected() {
    for text in ["", "\n\n", "# a comment\n"] {
        let err = Config::from_toml(text).unwrap_err().to_string();
        assert!(err.contains("sets no field"), "{text:?}: {err}");
    }
}

/// The corpus is not a list of typos of one field: every section of a config is hit.
#[test]
fn the_corpus_covers_every_section() {
    let texts: Vec<String> = common::corpus().iter().map(|p| String::from_utf8_lossy(&std::fs::read(p).unwrap()).into_owned()).collect();
    for section in [
        "[designs]",
        "[sac]",
        "[buffers]",
        "[method]",
        "[method.pso]",
        "[checkpoint]",
        "[q_prime]",
        "[ensemble]",
        "[guard]",
        "[sac.dropout]",
    ] {
        assert!(texts.iter().any(|t| t.contains(section)), "no malformed file has {section}");
    }
}
