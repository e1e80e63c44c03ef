//! What a user watches while a run trains, the same from the CLI and from Python: a bar over
//! all training episodes of the run with one line per design as it starts and as it finishes,
//! or, where no terminal shows a bar (a pipe, `nohup`, `sbatch`), those lines and one every few
//! minutes with the episode count and the ETA.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use crate::config::Budget;
use crate::run::Observer;
use crate::rundir::DesignRecord;
use crate::session::Session;

/// How often the line view says how far the run is, by default.
pub const DEFAULT_EVERY: Duration = Duration::from_secs(180);

/// How a run shows its progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// The bar on stderr, each design's lines printed above it.
    Bar,
    /// Lines on stderr: each design's as it starts and finishes, and the episode count with
    /// the ETA every [`RunProgress::every`] (`--quiet`, or no terminal: logs stay readable).
    Lines,
    /// Nothing.
    Hidden,
}

impl View {
    /// The bar where stderr is a terminal, else lines (a bar hides itself where no terminal
    /// shows it, and a piped run would print nothing from start to end); lines with `quiet`.
    pub fn auto(quiet: bool) -> Self {
        if quiet || !std::io::stderr().is_terminal() { Self::Lines } else { Self::Bar }
    }
}

/// The progress [`Observer`] of a run; `stop` is asked after every episode whether the run
/// should checkpoint and return (a signal arrived).
pub struct RunProgress<S> {
    bar: ProgressBar,
    view: View,
    total_designs: usize,
    /// Training episodes of the whole run, and those done (the resumed ones included).
    total: u64,
    done: u64,
    /// When this process started training, and the episodes done then (the ETA's rate is this
    /// process's own: a resumed run's earlier episodes took no time here).
    started: (Instant, u64),
    every: Duration,
    last_line: Instant,
    stop: S,
}

impl<S: FnMut() -> bool> RunProgress<S> {
    /// The progress of `session`'s run, at the episodes it has already trained; the line view
    /// says how far it is every [`DEFAULT_EVERY`].
    pub fn new(session: &Session, view: View, stop: S) -> Self {
        let budget = session.cfg.designs();
        // At least: a body whose episodes end early takes more of them for its minimum steps.
        let total: usize = (0..budget.total).map(|i| budget.for_design(i).least_episodes(budget.steps_per_episode)).sum();
        let done: usize = session.state.history.iter().map(|r| r.returns.len()).sum();
        let bar = if view == View::Bar { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} episodes, ETA {eta} | {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_position(done as u64);
        let now = Instant::now();
        Self {
            bar,
            view,
            total_designs: budget.total,
            total: total as u64,
            done: done as u64,
            started: (now, done as u64),
            every: DEFAULT_EVERY,
            last_line: now,
            stop,
        }
    }

    /// The same, saying how far the run is every `every` in the line view (0: after every
    /// episode).
    pub fn every(mut self, every: Duration) -> Self {
        self.every = every;
        self
    }

    /// Leaves the bar where it is (the run ended or stopped).
    pub fn finish(&self) {
        self.bar.finish();
    }

    /// A line above the bar, or on stderr, as the view shows lines.
    fn line(&self, line: String) {
        match self.view {
            View::Bar => self.bar.println(line),
            View::Lines => eprintln!("{line}"),
            View::Hidden => {}
        }
    }

    /// "episode 120/300 (40%), design 6/15, eval return 310.2, ETA 12m 5s".
    fn count_line(&self, design: usize, eval_return: f32) -> String {
        let (t0, done0) = self.started;
        let rate = (self.done - done0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let left = self.total.saturating_sub(self.done) as f64;
        let eta = if rate > 0.0 { duration_text(left / rate) } else { "?".into() };
        let percent = 100 * self.done / self.total.max(1);
        format!(
            "episode {}/{} ({percent}%), design {}/{}, eval return {eval_return:.1}, ETA {eta}",
            self.done,
            self.total,
            design + 1,
            self.total_designs
        )
    }
}

/// Seconds as "1h 2m", "12m 5s" or "40s".
fn duration_text(seconds: f64) -> String {
    let s = seconds.round() as u64;
    match (s / 3600, s % 3600 / 60, s % 60) {
        (0, 0, s) => format!("{s}s"),
        (0, m, s) => format!("{m}m {s}s"),
        (h, m, _) => format!("{h}h {m}m"),
    }
}

impl<S: FnMut() -> bool> Observer for RunProgress<S> {
    fn design_started(&mut self, record: &DesignRecord, budget: Budget, episode: usize) {
        // Numbered from 1, as designs.csv and the report number designs.
        let (number, total, kind) = (record.index + 1, self.total_designs, record.kind.as_str());
        self.bar.set_prefix(format!("design {number}/{total} ({kind})"));
        let xi: Vec<String> = record.xi.iter().map(|x| format!("{x:.2}")).collect();
        let resuming = if episode > 0 { format!(", resuming at {episode}") } else { String::new() };
        self.line(format!("design {number}/{total} {kind} [{}] by {}: {budget}{resuming}", xi.join(","), record.objective));
    }

    fn episode_finished(&mut self, design: usize, _episode: usize, _steps: usize, eval_return: f32) {
        self.done += 1;
        if self.done > self.total {
            // Short episodes: a design's minimum steps took more of them than the least count.
            self.total = self.done;
            self.bar.set_length(self.total);
        }
        self.bar.inc(1);
        self.bar.set_message(format!("eval return {eval_return:.1}"));
        if self.view == View::Lines && self.last_line.elapsed() >= self.every {
            self.line(self.count_line(design, eval_return));
            self.last_line = Instant::now();
        }
    }

    fn design_finished(&mut self, record: &DesignRecord) {
        let robust = record.robust_return.map_or("–".into(), |r| format!("{r:.1}"));
        let (number, total, kind) = (record.index + 1, self.total_designs, record.kind.as_str());
        self.line(format!("finished design {number}/{total} {kind}: best {:.1}, robust {robust}", record.best()));
    }

    fn stop_requested(&mut self) -> bool {
        (self.stop)()
    }
}

#[cfg(test)]
mod tests {
    use super::duration_text;

    #[test]
    fn durations_read_as_hours_minutes_or_seconds() {
        assert_eq!(duration_text(40.4), "40s");
        assert_eq!(duration_text(725.0), "12m 5s");
        assert_eq!(duration_text(3720.0), "1h 2m");
    }
}
