//! A progress display for long runs, fed by the core's [`Observer`] events, and the stop
//! switch of Ctrl-C.
//!
//! The bar is drawn on stderr, and only when stderr is a terminal and the user did not ask for
//! quiet ([`Progress::on_stderr`]); otherwise [`Progress`] is silent and the output of a run
//! (stdout, files) never depends on it. The observers also watch a stop flag, so that the
//! same callback that draws the bar ends a run at the next event when Ctrl-C arrives.

use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use gersho_core::{Event, Observer};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar on stderr, or nothing.
#[derive(Clone, Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
}

/// The display of a run that draws nothing (see [`Watch::stop_only`]).
static HIDDEN: Progress = Progress::hidden();

impl Progress {
    /// A display that never draws.
    pub const fn hidden() -> Self {
        Progress { bar: None }
    }

    /// A bar on stderr if stderr is a terminal and `quiet` is false, else [`Progress::hidden`].
    pub fn on_stderr(quiet: bool) -> Self {
        if quiet || !std::io::stderr().is_terminal() {
            return Self::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        // A steady tick keeps the elapsed time moving while one long local search runs.
        bar.enable_steady_tick(Duration::from_millis(200));
        Progress { bar: Some(bar) }
    }

    /// True if the bar is drawn.
    pub fn is_visible(&self) -> bool {
        self.bar.is_some()
    }

    /// Starts a stage of `total` steps named `label` (the bar restarts, with a fresh ETA).
    pub fn begin(&self, label: &str, total: u64) {
        self.begin_at(label, total, 0);
    }

    /// [`Progress::begin`] with `done` steps already behind (a resumed run), so that the
    /// ETA is measured from here.
    pub fn begin_at(&self, label: &str, total: u64, done: u64) {
        if let Some(bar) = &self.bar {
            let template = "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} ETA {eta}\n  {msg}";
            let style = ProgressStyle::with_template(template)
                .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_prefix(label.to_string());
            bar.set_length(total);
            bar.set_position(done);
            bar.set_message("");
            bar.reset_eta();
            bar.reset_elapsed();
        }
    }

    /// Advances the stage by `steps`.
    pub fn advance(&self, steps: u64) {
        if let Some(bar) = &self.bar {
            bar.inc(steps);
        }
    }

    /// Removes the bar, so that what is printed next is not mixed with it.
    pub fn clear(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }

    fn set(&self, position: u64, message: String) {
        if let Some(bar) = &self.bar {
            bar.set_position(position);
            bar.set_message(message);
        }
    }

    fn message(&self, message: String) {
        if let Some(bar) = &self.bar {
            bar.set_message(message);
        }
    }
}

/// What a [`Watch`] measures progress by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Measure {
    /// A global method of this many updates: the bar counts updates (one run of `gersho run`).
    Updates,
    /// A local method stopping at ε ≤ `eps` or ‖∇F‖/‖X‖ ≤ `grad_rel` (0: not that test): the
    /// bar follows the logarithm of each from its first value down to its tolerance, and
    /// shows the one nearer its goal.
    Local {
        /// The ε tolerance.
        eps: f64,
        /// The ‖∇F‖/‖X‖ tolerance.
        grad_rel: f64,
    },
    /// One of many runs sharing the bar: every update advances it by one.
    Shared,
}

/// Steps of the bar of a local run (the fraction of the way in log ε, in thousandths).
const LOCAL_STEPS: u64 = 1000;

/// An [`Observer`] that draws a [`Progress`] and breaks when `stop` is set.
pub struct Watch<'a> {
    progress: &'a Progress,
    stop: Option<&'a AtomicBool>,
    measure: Measure,
    /// The first ε and ‖∇F‖/‖X‖ of a local run.
    first: Option<(f64, f64)>,
    updates_seen: bool,
    stopped: bool,
}

/// How far `value` has come from `first` towards `goal` on a log scale, in [0, 1]; 0 if there
/// is no goal below `first`.
fn log_fraction(first: f64, value: f64, goal: f64) -> f64 {
    if goal > 0.0 && first > goal && value > 0.0 {
        ((first / value).ln() / (first / goal).ln()).clamp(0.0, 1.0)
    } else if goal > 0.0 && value <= goal {
        1.0
    } else {
        0.0
    }
}

impl<'a> Watch<'a> {
    /// Watches a run measured by `measure`, stopping it when `stop` becomes true.
    pub fn new(progress: &'a Progress, stop: Option<&'a AtomicBool>, measure: Measure) -> Self {
        Watch {
            progress,
            stop,
            measure,
            first: None,
            updates_seen: false,
            stopped: false,
        }
    }

    /// Watches a run that draws nothing, only to stop it when `stop` becomes true.
    pub fn stop_only(stop: Option<&'a AtomicBool>) -> Self {
        Self::new(&HIDDEN, stop, Measure::Shared)
    }

    /// True if this watch stopped its run (it saw the stop flag at one of the run's events):
    /// the run was cut short, and its result is not the finished run's.
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    fn iteration(&mut self, iteration: usize, energy: f64, eps: f64, grad_rel: f64) {
        match self.measure {
            Measure::Local {
                eps: eps_tol,
                grad_rel: grad_tol,
            } => {
                let (first_eps, first_grad) = *self.first.get_or_insert((eps, grad_rel));
                let fraction = log_fraction(first_eps, eps, eps_tol)
                    .max(log_fraction(first_grad, grad_rel, grad_tol));
                self.progress.set(
                    (fraction * LOCAL_STEPS as f64) as u64,
                    format!("iteration {iteration}  F {energy:.10e}  eps {eps:.2e}"),
                );
            }
            // Before the first update the start is minimised and T0 calibrated.
            Measure::Updates if !self.updates_seen => self.progress.message(format!(
                "start / calibration: iteration {iteration}  F {energy:.10e}  eps {eps:.2e}"
            )),
            _ => {}
        }
    }
}

impl Observer for Watch<'_> {
    fn observe(&mut self, event: &Event) -> ControlFlow<()> {
        match *event {
            Event::Iteration {
                iteration,
                energy,
                eps,
                grad_rel,
                ..
            } => self.iteration(iteration, energy, eps, grad_rel),
            Event::Update {
                update,
                temperature,
                energy,
                current,
                best,
                ..
            } => {
                self.updates_seen = true;
                match self.measure {
                    Measure::Shared => self.progress.advance(1),
                    _ => self.progress.set(
                        update as u64,
                        format!(
                            "T {temperature:.2e}  F {energy:.10e}  current {current:.10e}  best {best:.10e}"
                        ),
                    ),
                }
            }
            _ => {}
        }
        if self.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            self.stopped = true;
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// The number of steps of a stage measured by `measure` (`updates` of a global run).
pub fn steps(measure: Measure, updates: usize) -> u64 {
    match measure {
        Measure::Local { .. } => LOCAL_STEPS,
        _ => updates as u64,
    }
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler and returns its flag: the first SIGINT sets it (the run stops
/// at its next observer event and writes its best so far), a second one exits at once with
/// status 130.
///
/// # Errors
/// The handler could not be installed (one is already installed in this process).
pub fn interrupt_flag() -> Result<&'static AtomicBool, ctrlc::Error> {
    ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
    })?;
    Ok(&INTERRUPTED)
}

/// True if Ctrl-C was pressed since [`interrupt_flag`] was installed.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

#[cfg(test)]
mod tests {
    use super::log_fraction;

    #[test]
    fn local_progress_is_the_way_done_on_a_log_scale() {
        assert_eq!(log_fraction(1e-1, 1e-1, 1e-7), 0.0);
        assert!((log_fraction(1e-1, 1e-4, 1e-7) - 0.5).abs() < 1e-12);
        assert_eq!(log_fraction(1e-1, 1e-9, 1e-7), 1.0);
        // No tolerance, or a start already below it.
        assert_eq!(log_fraction(1e-1, 1e-3, 0.0), 0.0);
        assert_eq!(log_fraction(1e-8, 1e-9, 1e-7), 1.0);
    }
}
