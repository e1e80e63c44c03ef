//! Slurm: the sweep as an `sbatch` job array whose task k runs task k of the sweep.

use super::Sweep;
use std::path::Path;

/// Options of the emitted Slurm job-array script.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlurmOptions {
    /// `--job-name`.
    pub job_name: String,
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// `--time` (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH`), if any.
    pub time: Option<String>,
    /// `--cpus-per-task`; also each run's `RAYON_NUM_THREADS`. At least 1.
    pub cpus_per_task: usize,
    /// At most this many tasks at once (`--array=0-N%limit`), if any.
    pub array_limit: Option<usize>,
    /// Further `#SBATCH` options, passed as written (e.g. `--mem=4G`, `--account=rl`).
    pub extra: Vec<String>,
}

impl Sweep {
    /// An `sbatch` script whose array task `k` runs task `k` of this sweep: `exe sweep --config
    /// sweep_file --out out --task-index $SLURM_ARRAY_TASK_ID`. Paths should be absolute, since
    /// the job starts wherever Slurm puts it; Slurm's own output goes to `out/.sweep/slurm/`.
    pub fn slurm_script(&self, opts: &SlurmOptions, exe: &Path, sweep_file: &Path, out: &Path) -> String {
        let last = self.runs.len().saturating_sub(1);
        let limit = opts.array_limit.map(|l| format!("%{l}")).unwrap_or_default();
        let mut lines = vec![
            "#!/bin/bash".to_string(),
            format!("# {} runs of the sweep {}; task k = run k of `coadapt sweep --list`.", self.runs.len(), sweep_file.display()),
            format!("#SBATCH --job-name={}", opts.job_name),
            format!("#SBATCH --array=0-{last}{limit}"),
            format!("#SBATCH --cpus-per-task={}", opts.cpus_per_task.max(1)),
            "#SBATCH --ntasks=1".to_string(),
            format!("#SBATCH --output={}/%A_%a.out", out.join(".sweep/slurm").display()),
        ];
        lines.extend(opts.partition.iter().map(|p| format!("#SBATCH --partition={p}")));
        lines.extend(opts.time.iter().map(|t| format!("#SBATCH --time={t}")));
        lines.extend(opts.extra.iter().map(|x| format!("#SBATCH {x}")));
        lines.extend([
            "set -euo pipefail".to_string(),
            "export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"".to_string(),
            format!(
                "exec {} sweep --config {} --out {} --task-index \"$SLURM_ARRAY_TASK_ID\"",
                shell_quote(exe),
                shell_quote(sweep_file),
                shell_quote(out)
            ),
        ]);
        lines.join("\n") + "\n"
    }
}

/// `path` in single quotes for a POSIX shell.
fn shell_quote(path: &Path) -> String {
    format!("'{}'", path.to_string_lossy().replace('\'', r"'\''"))
}
