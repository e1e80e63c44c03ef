//! `.ci/run` runs the README's test command, and a failure in it fails CI.

use std::path::Path;

fn workspace_file(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The README's test command: the line of its `sh` blocks that runs `cargo test`.
fn readme_test_command() -> String {
    let readme = workspace_file("README.md");
    let mut in_sh = false;
    for line in readme.lines() {
        match line.trim() {
            "```sh" => in_sh = true,
            "```" => in_sh = false,
            l if in_sh && l.contains("cargo test") => return l.to_string(),
            _ => {}
        }
    }
    panic!("README.md has no sh block that runs cargo test");
}

/// Bug: `.ci/run` ran the README's `scripts/setup.sh && cargo test … && pytest …` as a bare
/// `&&` list. Under `set -e`, bash stops only when the last command of such a list fails, so a
/// failing `cargo test` skipped pytest, and CI went on to clippy and Slurm and could pass. The
/// command now runs in a subshell, whose failure stops the script.
#[test]
fn ci_runs_the_readme_test_command_in_a_subshell() {
    let command = readme_test_command();
    let ci = workspace_file(".ci/run");
    let subshell = format!("({command})");
    assert!(ci.lines().any(|l| l.trim() == subshell), ".ci/run has no line `{subshell}`");
}

/// `.ci/run`'s own `set` line and its test line, run by bash with the test command failing
/// (`cargo test --workspace` replaced by `false`, the set-up and pytest by `true`), then a
/// marker: the script must stop with the failure and never reach the marker. The same line
/// without its subshell (the bug above) does reach it, which shows the check can fail.
#[test]
fn a_failing_test_command_stops_ci() {
    let ci = workspace_file(".ci/run");
    let set = ci.lines().find(|l| l.trim_start().starts_with("set -")).expect(".ci/run has a `set` line");
    let command = readme_test_command();
    let failing = command
        .replace("scripts/setup.sh", "true")
        .replace("cargo test --workspace", "false")
        .replace(".venv/bin/pytest python/tests", "true");
    assert!(failing.contains("false") && !failing.contains("cargo"), "the test command changed: {command}");
    let run = |line: &str| {
        let script = format!("{set}\n{line}\necho REACHED\n");
        std::process::Command::new("bash").arg("-c").arg(script).output().unwrap()
    };
    let line = ci.lines().find(|l| l.trim() == format!("({command})")).expect("the test line").replace(&command, &failing);
    let out = run(&line);
    assert!(!out.status.success(), "a failing test command did not fail the script");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("REACHED"), "the script went on after a failing test command");
    let bare = run(&failing);
    assert!(
        String::from_utf8_lossy(&bare.stdout).contains("REACHED"),
        "without the subshell set -e would not stop: the check proves something"
    );
}
