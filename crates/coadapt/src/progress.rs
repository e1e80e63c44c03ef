//! What a user watches while a run trains, the same from the CLI and from Python: a bar over
//! all training episodes of the run, and one line per design as it starts.

use indicatif::{ProgressBar, ProgressStyle};

use crate::run::Observer;
use crate::rundir::DesignRecord;
use crate::session::Session;

/// How a run shows its progress.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// The bar on stderr, each design's line printed above it.
    Bar,
    /// Only the designs' lines, on stderr (`coadapt run --quiet`: logs stay readable).
    Lines,
    /// Nothing.
    Hidden,
}

/// The progress [`Observer`] of a run; `stop` is asked after every episode whether the run
/// should checkpoint and return (a signal arrived).
pub struct RunProgress<S> {
    bar: ProgressBar,
    view: View,
    total_designs: usize,
    stop: S,
}

impl<S: FnMut() -> bool> RunProgress<S> {
    /// The bar of `session`'s run, at the episodes it has already trained.
    pub fn new(session: &Session, view: View, stop: S) -> Self {
        let budget = session.cfg.designs();
        let total: usize = (0..budget.total).map(|i| budget.episodes_for(i)).sum();
        let done: usize = session.state.history.iter().map(|r| r.returns.len()).sum();
        let bar = if view == View::Bar { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} episodes, ETA {eta} | {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_position(done as u64);
        Self { bar, view, total_designs: budget.total, stop }
    }

    /// Leaves the bar where it is (the run ended or stopped).
    pub fn finish(&self) {
        self.bar.finish();
    }
}

impl<S: FnMut() -> bool> Observer for RunProgress<S> {
    fn design_started(&mut self, record: &DesignRecord, episodes: usize, episode: usize) {
        // Numbered from 1, as designs.csv and the report number designs.
        let (number, total, kind) = (record.index + 1, self.total_designs, record.kind.as_str());
        self.bar.set_prefix(format!("design {number}/{total} ({kind})"));
        let xi: Vec<String> = record.xi.iter().map(|x| format!("{x:.2}")).collect();
        let resuming = if episode > 0 { format!(", resuming at {episode}") } else { String::new() };
        let line = format!("design {number}/{total} {kind} [{}] by {}: {episodes} episodes{resuming}", xi.join(","), record.objective);
        match self.view {
            View::Bar => self.bar.println(line),
            View::Lines => eprintln!("{line}"),
            View::Hidden => {}
        }
    }

    fn episode_finished(&mut self, _design: usize, _episode: usize, eval_return: f32) {
        self.bar.inc(1);
        self.bar.set_message(format!("eval return {eval_return:.1}"));
    }

    fn stop_requested(&mut self) -> bool {
        (self.stop)()
    }
}
