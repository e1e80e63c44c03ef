//! A design has one number wherever a user reads it: the progress lines, the last lines of
//! `coadapt run`, `designs.csv` and `best/design.json` all count from 1.

use std::path::Path;
use std::process::Command;

/// Bug: the end of `coadapt run` said "best design #6 (…)" for the design its progress lines
/// had called "design 7/10", and `designs.csv` and `best/design.json` numbered it 6 as well:
/// they counted from 0, the progress lines and the report from 1.
#[test]
fn the_best_design_has_the_number_its_progress_line_gave_it() {
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("numbering");
    let _ = std::fs::remove_dir_all(&out_dir);
    let out = Command::new(env!("CARGO_BIN_EXE_coadapt"))
        .args(["run", "--config", "smoke", "--quiet", "--no-report", "--out", out_dir.to_str().unwrap()])
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stderr}");

    // "design 2/3 exploit [1.02,…] by mean: 2 episodes"
    let progress: Vec<(String, String)> = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("design "))
        .map(|l| {
            let mut words = l.split(' ');
            (words.next().unwrap().to_string(), words.next().unwrap().to_string())
        })
        .collect();
    let total = progress.len();
    let numbers: Vec<String> = (1..=total).map(|k| format!("{k}/{total}")).collect();
    assert_eq!(progress.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(), numbers, "{stderr}");

    let csv = std::fs::read_to_string(out_dir.join("designs.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|c| *c == name).unwrap_or_else(|| panic!("no {name}: {csv}"));
    let (xi_0, best_col) = (column("xi_0"), column("best_return"));
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert!(csv.starts_with("design,kind,"), "{csv}");
    for (row, (number, kind)) in rows.iter().zip(&progress) {
        assert_eq!(format!("{}/{total}", row[0]), *number, "{csv}");
        assert_eq!(row[1], kind, "{csv}");
    }

    // "best design 2/3 [1.000,…] eval return -0.12; policy in …"
    let best_line = stdout.lines().find_map(|l| l.strip_prefix("best design ")).unwrap_or_else(|| panic!("{stdout}"));
    let best_number = best_line.split(' ').next().unwrap();
    let best: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("best/design.json")).unwrap()).unwrap();
    assert_eq!(format!("{}/{total}", best["design"]), best_number, "{best}");
    let row = &rows[best["design"].as_u64().unwrap() as usize - 1];
    let xi: Vec<f64> = row[xi_0..xi_0 + 6].iter().map(|x| x.parse().unwrap()).collect();
    let printed = xi.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(",");
    assert!(best_line.contains(&format!("[{printed}]")), "{best_line} is not row {row:?}");
    let best_return: f64 = row[best_col].parse().unwrap();
    let max = rows.iter().map(|r| r[best_col].parse::<f64>().unwrap()).fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(best_return, max, "the row named best has the run's best return: {csv}");
}
