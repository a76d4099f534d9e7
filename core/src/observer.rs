//! Watching an optimiser without allocation or `dyn`: an [`Observer`] trait with a default
//! no-op body (argmin-style), implemented for `()` and for closures.

use core::ops::ControlFlow;

/// What an optimiser reports.
#[non_exhaustive]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// One accepted iteration of a local method.
    Iteration {
        /// Iteration number, from 1.
        iteration: usize,
        /// Evaluations so far.
        evaluations: usize,
        /// The energy after the iteration.
        energy: f64,
        /// The scale-free residual ε after it (SPEC §5).
        eps: f64,
        /// Lu's ‖∇F‖/‖X‖ after it.
        grad_rel: f64,
        /// The step length taken along the search direction.
        step: f64,
    },
    /// One update of a global method ([`mod@crate::mcm`]): a proposal minimised and judged.
    Update {
        /// Update number, from 1.
        update: usize,
        /// Temperature `T_k` of the update (0 for descent and multistart).
        temperature: f64,
        /// Energy of the proposal's local minimiser (+∞ if it could not be evaluated).
        energy: f64,
        /// True if the proposal replaced the current minimiser.
        accepted: bool,
        /// Energy of the current minimiser after the update.
        current: f64,
        /// Lowest energy seen so far.
        best: f64,
    },
    /// One defect taken by the repair driver ([`mod@crate::repair`]).
    Repair {
        /// Defects taken so far, from 1.
        step: usize,
        /// Defects left (outside the border band and the hard set).
        defects: usize,
        /// True if a try was kept.
        accepted: bool,
        /// The energy after the step.
        energy: f64,
    },
}

/// Sees every event; returning `ControlFlow::Break(())` stops the run (reported as
/// [`crate::lbfgs::Termination::Interrupted`]).
pub trait Observer {
    /// Called for every event.
    fn observe(&mut self, _event: &Event) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

impl Observer for () {}

impl<F: FnMut(&Event) -> ControlFlow<()>> Observer for F {
    fn observe(&mut self, event: &Event) -> ControlFlow<()> {
        self(event)
    }
}
