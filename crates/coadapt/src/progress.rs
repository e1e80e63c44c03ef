//! What a user watches while a run trains, the same from the CLI and from Python: a bar over
//! all training episodes of the run with one line per design as it starts and as it finishes,
//! or, where no terminal shows a bar (a pipe, `nohup`, `sbatch`), those lines and one every few
//! minutes with the episode count and the ETA. A run whose designs train for a minimum of
//! steps counts env steps instead: how many episodes that takes is only known as they end.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

use crate::config::Budget;
use crate::run::Observer;
use crate::rundir::{DesignRecord, median_return};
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

/// What the progress counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Unit {
    /// Training episodes (a budget in episodes).
    Episodes,
    /// Environment steps of the training episodes (a budget with a minimum of steps).
    Steps,
}

impl Unit {
    fn plural(self) -> &'static str {
        match self {
            Unit::Episodes => "episodes",
            Unit::Steps => "steps",
        }
    }

    fn singular(self) -> &'static str {
        match self {
            Unit::Episodes => "episode",
            Unit::Steps => "step",
        }
    }

    /// What a design of `budget` counts: its episodes, or its steps (its minimum, or its
    /// episodes at full length where that is more).
    fn of(self, budget: Budget, steps_per_episode: usize) -> u64 {
        match self {
            Unit::Episodes => budget.episodes as u64,
            Unit::Steps => budget.min_steps.max(budget.episodes * steps_per_episode) as u64,
        }
    }
}

/// The progress [`Observer`] of a run; `stop` is asked after every episode whether the run
/// should checkpoint and return (a signal arrived).
pub struct RunProgress<S> {
    bar: ProgressBar,
    view: View,
    unit: Unit,
    total_designs: usize,
    /// Each design's count of training episodes (or steps): its budget ([`Unit::of`]) until it
    /// has finished, then what it took (a design finished before a resume in steps keeps its
    /// budget: its steps are not kept).
    plan: Vec<u64>,
    /// The count done in the whole run (the resumed designs included), and in the design in
    /// training.
    done: u64,
    design_done: u64,
    /// When this process started training, and the count done then (the ETA's rate is this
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
        let unit = if budget.min_steps > 0 || budget.min_steps_init > 0 { Unit::Steps } else { Unit::Episodes };
        let design = |i: usize| unit.of(budget.for_design(i), budget.steps_per_episode);
        let plan: Vec<u64> = (0..budget.total).map(design).collect();
        let design_done = match unit {
            _ if session.state.design_finished(&session.cfg) => 0,
            Unit::Episodes => session.state.episode as u64,
            Unit::Steps => session.state.design_steps as u64,
        };
        let done = match unit {
            Unit::Episodes => session.state.history.iter().map(|r| r.returns.len() as u64).sum(),
            // The finished designs' steps are not kept: each counts as its budget.
            Unit::Steps => match session.state.history.len() {
                0 => 0,
                n if session.state.design_finished(&session.cfg) => (0..n).map(design).sum(),
                n => (0..n - 1).map(design).sum::<u64>() + session.state.design_steps as u64,
            },
        };
        let total = plan.iter().sum();
        let bar = if view == View::Bar { ProgressBar::new(total) } else { ProgressBar::hidden() };
        bar.set_style(
            ProgressStyle::with_template(&format!("{{prefix}} [{{bar:30}}] {{pos}}/{{len}} {}, ETA {{eta}} | {{msg}}", unit.plural()))
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_position(done);
        let now = Instant::now();
        Self {
            bar,
            view,
            unit,
            total_designs: budget.total,
            plan,
            done,
            design_done,
            started: (now, done),
            every: DEFAULT_EVERY,
            last_line: now,
            stop,
        }
    }

    /// The count of the whole run while `design` trains: the designs before it as they
    /// finished, this one's budget (or its count where it ran past), the rest's budgets.
    fn total(&self, design: usize) -> u64 {
        let before: u64 = self.plan[..design].iter().sum();
        let after: u64 = self.plan[design + 1..].iter().sum();
        before + self.plan[design].max(self.design_done) + after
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

    /// "episode 120/300 (40%), design 6/15, eval return 310.2, ETA 12m 5s" (or "step …").
    fn count_line(&self, design: usize, eval_return: f32) -> String {
        let (t0, done0) = self.started;
        let rate = (self.done - done0) as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let total = self.total(design);
        let left = total.saturating_sub(self.done) as f64;
        let eta = if rate > 0.0 { duration_text(left / rate) } else { "?".into() };
        let percent = 100 * self.done / total.max(1);
        format!(
            "{} {}/{} ({percent}%), design {}/{}, eval return {eval_return:.1}, ETA {eta}",
            self.unit.singular(),
            self.done,
            total,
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
        if episode == 0 {
            // A resumed design's count so far came from its checkpoint.
            self.design_done = 0;
        }
        self.line(format!("design {number}/{total} {kind} [{}] by {}: {budget}{resuming}", xi.join(","), record.objective));
    }

    fn episode_finished(&mut self, design: usize, _episode: usize, steps: usize, eval_return: f32) {
        let count = match self.unit {
            Unit::Episodes => 1,
            Unit::Steps => steps as u64,
        };
        (self.done, self.design_done) = (self.done + count, self.design_done + count);
        // A design's last episode may run past its minimum of steps.
        self.bar.set_length(self.total(design));
        self.bar.inc(count);
        self.bar.set_message(format!("eval return {eval_return:.1}"));
        if self.view == View::Lines && self.last_line.elapsed() >= self.every {
            self.line(self.count_line(design, eval_return));
            self.last_line = Instant::now();
        }
    }

    fn design_finished(&mut self, record: &DesignRecord) {
        // What it took, where its budget counted more (episodes that ended early) or less.
        self.plan[record.index] = self.design_done;
        self.bar.set_length(self.total(record.index));
        let robust = record.robust_return.map_or("–".into(), |r| format!("{r:.1}"));
        let (number, total, kind) = (record.index + 1, self.total_designs, record.kind.as_str());
        let (best, median) = (record.best(), median_return(&record.returns));
        self.line(format!("finished design {number}/{total} {kind}: best {best:.1}, median {median:.1}, robust {robust}"));
    }

    fn stop_requested(&mut self) -> bool {
        (self.stop)()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The progress of a fresh run of `cfg` (no bar shown).
    fn progress(cfg: crate::Config) -> (tempfile::TempDir, RunProgress<fn() -> bool>) {
        let dir = tempfile::tempdir().unwrap();
        let session = crate::session::start(cfg, dir.path()).unwrap();
        let progress = RunProgress::new(&session, View::Hidden, (|| false) as fn() -> bool);
        (dir, progress)
    }

    /// A budget in episodes counts episodes (smoke: 3 + 2 + 2); one with a minimum of steps
    /// counts steps, each design as its minimum or its episodes at full length where that is
    /// more (a preset's 400 steps, then 2 chosen designs of max(50, 2 × 50) = 100).
    #[test]
    fn a_minimum_of_steps_is_counted_in_steps() {
        let (_dir, mut p) = progress(crate::Config::load("smoke").unwrap());
        p.episode_finished(0, 0, 50, 1.0);
        assert!(p.count_line(0, 1.0).starts_with("episode 1/7 (14%)"), "{}", p.count_line(0, 1.0));
        let mut cfg = crate::Config::load("smoke").unwrap();
        (cfg.designs.min_steps_init, cfg.designs.min_steps) = (400, 50);
        let (_dir, mut p) = progress(cfg);
        p.episode_finished(0, 0, 37, 1.0);
        assert!(p.count_line(0, 1.0).starts_with("step 37/600 (6%)"), "{}", p.count_line(0, 1.0));
        p.episode_finished(0, 1, 600, 1.0);
        assert_eq!((p.done, p.total(0)), (637, 837), "a design past its budget raises the total by its excess");
    }

    /// Where a design's budget counts more than it took (episodes at full length that ended
    /// early), the total falls to what it took once it finishes, so the bar ends full; a design
    /// resumed inside counts from its checkpoint's steps.
    #[test]
    fn a_finished_design_counts_what_it_took() {
        let mut cfg = crate::Config::load("smoke").unwrap();
        (cfg.designs.min_steps_init, cfg.designs.min_steps) = (400, 50);
        let (_dir, mut p) = progress(cfg);
        let record = |index| DesignRecord::new(index, crate::DesignKind::Explore, "random", vec![1.0; 6]);
        let budget = Budget { episodes: 2, min_steps: 50 };
        p.design_started(&record(0), budget, 0);
        p.episode_finished(0, 0, 400, 1.0);
        p.design_finished(&record(0));
        p.design_started(&record(1), budget, 0);
        p.episode_finished(1, 0, 30, 1.0);
        assert_eq!(p.total(1), 600, "design 1 still counts its 2 × 50 steps");
        p.episode_finished(1, 1, 30, 1.0);
        p.design_finished(&record(1));
        assert_eq!((p.done, p.total(1)), (460, 560), "design 1 took 60 of its 100");
        p.design_started(&record(2), budget, 0);
        p.episode_finished(2, 0, 50, 1.0);
        p.episode_finished(2, 1, 50, 1.0);
        p.design_finished(&record(2));
        assert_eq!((p.done, p.total(2)), (560, 560), "the bar ends full");

        // Resumed after one episode of 30 steps in the preset: 370 to go, past its start.
        let mut cfg = crate::Config::load("smoke").unwrap();
        (cfg.designs.min_steps_init, cfg.designs.min_steps) = (400, 50);
        let dir = tempfile::tempdir().unwrap();
        let mut session = crate::session::start(cfg, dir.path()).unwrap();
        (session.state.history, session.state.episode, session.state.design_steps) =
            (vec![DesignRecord { returns: vec![1.0], ..record(0) }], 1, 30);
        let mut p = RunProgress::new(&session, View::Hidden, (|| false) as fn() -> bool);
        p.design_started(&record(0), Budget { episodes: 3, min_steps: 400 }, 1);
        p.episode_finished(0, 1, 370, 1.0);
        p.design_finished(&record(0));
        assert_eq!((p.done, p.total(0)), (400, 600), "the preset took its 400 steps");
    }

    #[test]
    fn durations_read_as_hours_minutes_or_seconds() {
        assert_eq!(duration_text(40.4), "40s");
        assert_eq!(duration_text(725.0), "12m 5s");
        assert_eq!(duration_text(3720.0), "1h 2m");
    }
}
