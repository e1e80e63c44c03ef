//! A body a user brings, through the binary as the README tells it: `env check`, `env show`
//! (a drawing and the MJCF), a smoke run with `--env`, and every malformed spec of
//! `crates/env/tests/malformed/` exiting 2 with one line naming its field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const COADAPT: &str = env!("CARGO_BIN_EXE_coadapt");

fn coadapt(args: &[&str]) -> Output {
    Command::new(COADAPT).args(args).output().unwrap()
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path)
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn the_readme_crawler_checks_draws_exports_and_runs() {
    let spec = repo("examples/bodies/crawler.toml");
    let spec = spec.to_str().unwrap();
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("crawler");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();

    let check = coadapt(&["env", "check", spec]);
    assert!(check.status.success(), "{}{}", text(&check.stdout), text(&check.stderr));
    assert!(text(&check.stdout).contains("checking 18 designs"), "default, centre, 16 corners: {}", text(&check.stdout));

    for out in ["crawler.svg", "crawler.xml"] {
        let path = tmp.join(out);
        let shown = coadapt(&["env", "show", "--env", spec, "--design", "2,2,0.5,0.5", "--out", path.to_str().unwrap()]);
        assert!(shown.status.success(), "{}", text(&shown.stderr));
        assert!(std::fs::metadata(&path).unwrap().len() > 100);
    }
    let xml = std::fs::read_to_string(tmp.join("crawler.xml")).unwrap();
    assert!(xml.contains(r#"fromto="0 0 0 0 0 -0.4""#), "the front thigh doubled");

    let run_dir = tmp.join("run");
    let ran = coadapt(&["run", "--config", "smoke", "--env", spec, "--out", run_dir.to_str().unwrap(), "--quiet", "--no-report"]);
    assert!(ran.status.success(), "{}", text(&ran.stderr));
    let config = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(config.contains("crawler.toml"), "the resolved config names the spec");
    assert!(run_dir.join("best/body.xml").exists() && run_dir.join("DONE").exists());
    let rows = std::fs::read_to_string(run_dir.join("designs.csv")).unwrap();
    assert!(rows.lines().next().unwrap().contains("xi_3") && !rows.lines().next().unwrap().contains("xi_4"), "a 4-D design");
}

#[test]
fn every_malformed_spec_exits_2_with_one_line_naming_its_field() {
    let dir = repo("crates/env/tests/malformed");
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
    files.sort();
    assert!(files.len() >= 30);
    for spec in &files {
        let expected = std::fs::read_to_string(spec).unwrap().lines().next().unwrap().trim_start_matches("# expect: ").to_string();
        for args in
            [vec!["env", "check", spec.to_str().unwrap()], vec!["env", "show", "--env", spec.to_str().unwrap(), "--out", "never.svg"]]
        {
            let out = coadapt(&args);
            let stderr = text(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{}: {stderr}", spec.display());
            assert_eq!(stderr.lines().count(), 1, "{}: one line: {stderr}", spec.display());
            assert!(stderr.contains(&expected), "{}: {stderr}", spec.display());
        }
    }
    assert!(!Path::new("never.svg").exists());
}

#[test]
fn an_unstable_body_exits_1_and_names_the_designs() {
    // A motor with an enormous gear on a feather-light crawler blows up under random torques.
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("unstable");
    std::fs::create_dir_all(&tmp).unwrap();
    let xml = std::fs::read_to_string(repo("examples/bodies/crawler.xml")).unwrap().replace(r#"gear="30""#, r#"gear="3e9""#);
    std::fs::write(tmp.join("crawler.xml"), xml).unwrap();
    std::fs::copy(repo("examples/bodies/crawler.toml"), tmp.join("crawler.toml")).unwrap();
    let out = coadapt(&["env", "check", tmp.join("crawler.toml").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "{}{}", text(&out.stdout), text(&out.stderr));
    assert!(text(&out.stdout).contains("UNSTABLE default"), "{}", text(&out.stdout));
    assert!(text(&out.stderr).contains("went unstable under random actions"));
}

/// Hopper and Ant ship: each draws (`env show`, `env rollout`), and a smoke run finishes on it
/// with its best design's model beside the policy.
#[test]
fn hopper_and_ant_draw_and_finish_a_smoke_run() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("shipped");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    for (body, dim) in [("hopper", 4), ("ant", 8)] {
        let show = tmp.join(format!("{body}.svg"));
        let shown = coadapt(&["env", "show", "--env", body, "--out", show.to_str().unwrap()]);
        assert!(shown.status.success(), "{}", text(&shown.stderr));
        let strobe = tmp.join(format!("{body}.png"));
        let rolled = coadapt(&["env", "rollout", "--env", body, "--steps", "60", "--out", strobe.to_str().unwrap()]);
        assert!(rolled.status.success() && strobe.exists(), "{}", text(&rolled.stderr));
        let run_dir = tmp.join(body);
        let ran = coadapt(&["run", "--config", "smoke", "--env", body, "--out", run_dir.to_str().unwrap(), "--quiet", "--no-report"]);
        assert!(ran.status.success(), "{body}: {}", text(&ran.stderr));
        let design: serde_json::Value = serde_json::from_slice(&std::fs::read(run_dir.join("best/design.json")).unwrap()).unwrap();
        assert_eq!(design["xi"].as_array().unwrap().len(), dim);
        assert!(std::fs::read_to_string(run_dir.join("best/body.xml")).unwrap().contains(&format!("<mujoco model=\"{body}\">")));
    }
}
