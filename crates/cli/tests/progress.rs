//! Progress where no terminal is attached: a bar hides itself there, so a run falls back to
//! lines by default.

use std::path::Path;
use std::process::Command;

/// Bug (issue 29): under `nohup`, `sbatch` or a pipe, `coadapt run` printed nothing from its
/// start to its end (the bar hid itself and no line replaced it). Now a piped run, without
/// `--quiet`, prints a line as each design starts, one as it finishes with its best and robust
/// return, and (here every episode, `--progress-every 0`) the episode count with the ETA.
#[test]
fn a_piped_run_prints_design_and_progress_lines() {
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("progress-lines");
    let _ = std::fs::remove_dir_all(&out_dir);
    // `output()` pipes stderr: no terminal.
    let out = Command::new(env!("CARGO_BIN_EXE_coadapt"))
        .args(["run", "--config", "smoke", "--no-report", "--progress-every", "0", "--out", out_dir.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    let starts: Vec<&&str> = lines.iter().filter(|l| l.starts_with("design ") && l.contains(" by ")).collect();
    let finishes: Vec<&&str> = lines.iter().filter(|l| l.starts_with("finished design ")).collect();
    let counts: Vec<&&str> = lines.iter().filter(|l| l.starts_with("episode ")).collect();
    // smoke: 3 designs, the preset trained for 3 episodes and each chosen one for 2.
    assert_eq!(starts.len(), 3, "{stderr}");
    assert_eq!(finishes.len(), 3, "{stderr}");
    assert_eq!(counts.len(), 7, "{stderr}");
    assert!(starts[0].starts_with("design 1/3 preset ") && starts[0].ends_with(": 3 episodes"), "{stderr}");
    let csv = std::fs::read_to_string(out_dir.join("designs.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|c| *c == name).unwrap();
    for (k, (line, row)) in finishes.iter().zip(csv.lines().skip(1)).enumerate() {
        let row: Vec<&str> = row.split(',').collect();
        let number: f32 = row[column("best_return")].parse().unwrap();
        let robust: f32 = row[column("robust_return")].parse().unwrap();
        let returns: Vec<f32> = row[column("returns")].split(';').map(|r| r.parse().unwrap()).collect();
        let median = coadapt::rundir::median_return(&returns);
        let want = format!("finished design {}/3 {}: best {number:.1}, median {median:.1}, robust {robust:.1}", k + 1, row[column("kind")]);
        assert_eq!(**line, want, "{stderr}");
    }
    // "episode 3/7 (42%), design 1/3, eval return -0.3, ETA 1s"; each after its design's start.
    for (k, line) in counts.iter().enumerate() {
        assert!(line.starts_with(&format!("episode {}/7 ({}%), design ", k + 1, 100 * (k + 1) / 7)), "{line}");
        assert!(line.contains(", ETA "), "{line}");
    }
    let position = |needle: &str| lines.iter().position(|l| l.starts_with(needle)).unwrap();
    assert!(position("design 2/3 ") < position("episode 4/7 ") && position("episode 3/7 ") < position("finished design 1/3 "));
}
