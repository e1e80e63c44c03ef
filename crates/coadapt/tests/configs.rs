//! The shipped configs and config inheritance (`base = ...`): every shipped config resolves and
//! validates, the presets rewritten to inherit resolve to exactly what they did before, and a
//! child states only its differences, with errors that name the file, field and line.

use coadapt::Config;
use coadapt::config::PRESETS;
use std::path::{Path, PathBuf};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

/// A scratch folder with `files` (name, text) written into it.
fn folder(files: &[(&str, &str)]) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    for (name, text) in files {
        let path = tmp.path().join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }
    tmp
}

fn load(dir: &Path, name: &str) -> Result<Config, String> {
    Config::load(dir.join(name).to_str().unwrap()).map_err(|e| e.to_string())
}

/// The 12 presets were rewritten to inherit (before, each repeated the same blocks). Their
/// resolved configs from before the rewrite are `tests/fixtures/presets/*.toml`: by name (the
/// compiled-in text) and by path (the file on disk, its `base` found from there) each preset
/// must resolve to exactly that config.
#[test]
fn every_rewritten_preset_resolves_to_the_config_it_resolved_to_before() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/presets");
    let mut compared = 0;
    for entry in std::fs::read_dir(&fixtures).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        let before = Config::from_toml(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(Config::load(&name).unwrap(), before, "preset {name}");
        let file = configs_dir().join(format!("{name}.toml"));
        assert_eq!(Config::load(file.to_str().unwrap()).unwrap(), before, "{}", file.display());
        compared += 1;
    }
    assert_eq!(compared, 12);
}

/// Every `.toml` under `configs/` except the sweeps (checked in tests/sweep.rs) resolves and
/// passes its check, and each is a preset whose compiled-in text is the file's.
#[test]
fn every_shipped_config_resolves_validates_and_is_a_preset() {
    let mut files = Vec::new();
    let mut dirs = vec![configs_dir()];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            match path.file_name().unwrap().to_str().unwrap() {
                "sweeps" => {}
                _ if path.is_dir() => dirs.push(path),
                _ if path.extension().is_some_and(|e| e == "toml") => files.push(path),
                _ => {}
            }
        }
    }
    assert_eq!(files.len(), PRESETS.len(), "a config file that is not in PRESETS, or the reverse: {files:?}");
    for path in files {
        let name = path.strip_prefix(configs_dir()).unwrap().with_extension("").to_str().unwrap().to_string();
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == name).unwrap_or_else(|| panic!("{name} is not a preset"));
        assert_eq!(*text, std::fs::read_to_string(&path).unwrap(), "{name}");
        let cfg = Config::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{name}: {e}"));
        cfg.check().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

/// A table merges key by key into the base's, any other value replaces the base's, bases chain
/// through files relative to each other and end in a preset, and the resolved config
/// (what a run writes to config.toml) has every field and no `base`.
#[test]
fn a_child_states_only_its_differences() {
    let tmp = folder(&[
        ("mid.toml", "base = \"cpu\"\nname = \"mid\"\n[designs]\ntotal = 7\n[method]\nexplore = { ucb = { lambda = 2.0 } }\n"),
        (
            "sub/child.toml",
            "# a comment\nbase = \"../mid.toml\"\n\n[designs]\nepisodes = 9\n[method]\nexplore = \"random\"\n[method.pso]\nearly_stop = { patience = 3 }\n",
        ),
    ]);
    let child = load(tmp.path(), "sub/child.toml").unwrap();
    let mut want = Config::load("cpu").unwrap();
    want.name = "mid".into();
    want.designs.total = 7;
    want.designs.episodes = 9;
    want.method.pso.early_stop.as_mut().unwrap().patience = 3; // rel_tol stays cpu's
    assert_eq!(child, want);
    let resolved = child.to_toml();
    assert!(!resolved.contains("base"), "{resolved}");
    assert_eq!(Config::from_toml(&resolved).unwrap(), want);
    // A text with no file inherits presets too.
    assert_eq!(Config::from_toml("base = \"cpu\"\n").unwrap(), Config::load("cpu").unwrap());
}

/// A bad field in a child is reported as before inheritance, with the child's file and line;
/// one in a base with the base's file.
#[test]
fn a_bad_field_is_reported_with_its_own_file_and_line() {
    let tmp = folder(&[
        ("good.toml", "base = \"smoke\"\n[designs]\ntotal = 4\n"),
        ("bad.toml", "base = \"good.toml\"\n\n[designs]\ntotl = 4\n"),
        ("typed.toml", "base = \"good.toml\"\n[designs]\ntotal = \"four\"\n"),
        ("over-bad.toml", "base = \"bad.toml\"\nname = \"x\"\n"),
    ]);
    let err = load(tmp.path(), "bad.toml").unwrap_err();
    assert!(err.contains("bad.toml: designs") && err.contains("(line 4)") && err.contains("did you mean `total`"), "{err}");
    let err = load(tmp.path(), "typed.toml").unwrap_err();
    assert!(err.contains("typed.toml: designs.total (line 3)"), "{err}");
    let err = load(tmp.path(), "over-bad.toml").unwrap_err();
    assert!(err.contains("bad.toml: designs") && !err.contains("over-bad.toml") && err.contains("(line 4)"), "{err}");
    assert!(!err.contains('\n'), "{err}");
}

/// Inheritance's own mistakes name the files: a cycle, a missing base file, an unknown preset,
/// a `base` that is not a string, an empty base file.
#[test]
fn inheritance_mistakes_name_the_files() {
    let tmp = folder(&[
        ("a.toml", "base = \"b.toml\"\n"),
        ("b.toml", "base = \"a.toml\"\nname = \"b\"\n"),
        ("missing.toml", "base = \"nowhere.toml\"\n"),
        ("unknown.toml", "base = \"papr\"\n"),
        ("number.toml", "name = \"x\"\nbase = 3\n"),
        ("empty.toml", ""),
        ("on-empty.toml", "base = \"empty.toml\"\n"),
    ]);
    let err = load(tmp.path(), "a.toml").unwrap_err();
    assert!(err.contains("cycle") && err.contains("a.toml -> ") && err.contains("b.toml -> ") && err.ends_with("a.toml"), "{err}");
    let err = load(tmp.path(), "missing.toml").unwrap_err();
    assert!(err.contains("missing.toml: base = \"nowhere.toml\"") && err.contains("nowhere.toml:"), "{err}");
    let err = load(tmp.path(), "unknown.toml").unwrap_err();
    assert!(err.contains("unknown.toml: base = \"papr\": no preset") && err.contains("paper"), "{err}");
    let err = load(tmp.path(), "number.toml").unwrap_err();
    assert!(err.contains("number.toml: base (line 2)"), "{err}");
    let err = load(tmp.path(), "on-empty.toml").unwrap_err();
    assert!(err.contains("empty.toml: the config sets no field"), "{err}");
}

/// An enum variant written as a table merges into the base's variant table like any table, so
/// the merged value is neither: the error names the field and the chain.
#[test]
fn a_value_valid_only_in_part_is_reported_with_the_chain() {
    let tmp = folder(&[("lcb.toml", "base = \"qprime-p0.2\"\n[method]\nexplore = { lcb = { lambda = 1.0 } }\n")]);
    let err = load(tmp.path(), "lcb.toml").unwrap_err();
    assert!(err.contains("lcb.toml: method.explore") && err.contains("preset 'qprime-p0.2'") && err.contains("preset 'paper'"), "{err}");
}
