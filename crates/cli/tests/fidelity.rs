//! `coadapt fidelity` end to end on the `smoke` budget: what it writes, that a second call
//! reuses the finished preset phase and the finished designs and measures the same, and its
//! usage errors.

use std::path::Path;
use std::process::{Command, Output};

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

/// `coadapt fidelity` on smoke with 3 random designs, the long budget `factor` × the short.
fn fidelity(out: &Path, factor: &str, extra: &[&str]) -> Output {
    let mut args = vec!["fidelity", "--config", "smoke", "--random", "3", "--factor", factor, "--quiet", "--out"];
    args.push(out.to_str().unwrap());
    args.extend(extra);
    Command::new(COADAPT).args(args).output().unwrap()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_second_call_reuses_the_preset_phase_and_measures_the_same() {
    let tmp = tempfile::tempdir().unwrap();
    let first = fidelity(tmp.path(), "2", &[]);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(stdout.contains("Spearman rank correlation, 2 vs 4 episodes per design, over 4 designs"), "{stdout}");
    let csv = read(&tmp.path().join("fidelity.csv"));
    assert_eq!(csv.lines().count(), 1 + 4, "{csv}");
    assert!(csv.lines().nth(1).unwrap().starts_with("1,preset,") && csv.lines().nth(2).unwrap().starts_with("2,random,"));
    let json: serde_json::Value = serde_json::from_str(&read(&tmp.path().join("fidelity.json"))).unwrap();
    assert_eq!((json["short_episodes"].as_u64(), json["long_episodes"].as_u64()), (Some(2), Some(4)));
    assert!(read(&tmp.path().join("protocol.toml")).contains("total = 3"), "the protocol, not its preset phase");
    let presets_log = read(&tmp.path().join("presets/metrics.jsonl"));
    let second = fidelity(tmp.path(), "2", &[]);
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    assert_eq!(read(&tmp.path().join("presets/metrics.jsonl")), presets_log, "the preset phase is not trained again");
    let kept = |out: &Output| String::from_utf8_lossy(&out.stdout).matches("(kept from an earlier call)").count();
    assert_eq!((kept(&first), kept(&second)), (0, 4), "the designs are not trained again");
    assert!(tmp.path().join("designs/2-4/design-004.json").exists());
    assert_eq!(read(&tmp.path().join("fidelity.csv")), csv);
    // A protocol with a longer budget per chosen design shares the preset phase.
    let longer = tmp.path().join("longer.toml");
    std::fs::write(&longer, "base = \"smoke\"\n[designs]\nepisodes = 3\n").unwrap();
    let args = ["fidelity", "--config", longer.to_str().unwrap(), "--random", "1", "--factor", "2", "--quiet", "--out"];
    let third = Command::new(COADAPT).args(args).arg(tmp.path()).output().unwrap();
    assert!(third.status.success(), "{}", String::from_utf8_lossy(&third.stderr));
    assert_eq!(read(&tmp.path().join("presets/metrics.jsonl")), presets_log, "the same preset phase");
    assert!(String::from_utf8_lossy(&third.stdout).contains("3 vs 6 episodes per design, over 2 designs"));
    assert_eq!(kept(&third), 0, "another budget trains its designs anew");
    // A protocol that ranks by the median shares the preset phase and the designs of its
    // budget, and is judged on the median's ρ.
    let median = tmp.path().join("median.toml");
    std::fs::write(&median, "base = \"smoke\"\n[designs]\nscore = \"median\"\n").unwrap();
    let args = ["fidelity", "--config", median.to_str().unwrap(), "--random", "3", "--factor", "2", "--quiet", "--out"];
    let fourth = Command::new(COADAPT).args(args).arg(tmp.path()).output().unwrap();
    assert!(fourth.status.success(), "{}", String::from_utf8_lossy(&fourth.stderr));
    let stdout = String::from_utf8_lossy(&fourth.stdout);
    assert_eq!(kept(&fourth), 4, "the same budget's designs: {stdout}");
    assert!(stdout.contains("median evaluation return during training (the comparison ranks by it)"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(&read(&tmp.path().join("fidelity.json"))).unwrap();
    assert_eq!((json["score"].as_str(), json["ranked_by"].as_str()), (Some("median"), Some("median evaluation return")));
    assert_eq!(json["fit"].as_bool(), Some(json["spearman_median"].as_f64().is_some_and(|rho| rho >= 0.8)));
    let header = read(&tmp.path().join("fidelity.csv")).lines().next().unwrap().to_string();
    assert!(header.ends_with(",median_short,median_long,returns"), "{header}");
}

#[test]
fn bad_parameters_and_a_foreign_preset_phase_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = fidelity(tmp.path(), "1", &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("fidelity.factor = 1: must be at least 2"));
    assert!(fidelity(tmp.path(), "2", &[]).status.success());
    let other = fidelity(tmp.path(), "2", &["--seed", "9"]);
    let stderr = String::from_utf8_lossy(&other.stderr);
    assert_eq!(other.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("holds the preset phase of another config") && stderr.contains("seed: 0 -> 9"), "{stderr}");
}
