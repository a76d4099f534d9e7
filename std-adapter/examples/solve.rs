//! Minimises a CVT locally, then globally, through the library API, printing MCM's progress:
//!
//!     cargo run --release -p gersho --example solve -- [N] [K] [SEED]
//!
//! (defaults 100 sites in [−1,1]², K = 50 updates, seed 1).

use std::ops::ControlFlow;

use gersho::core::Event;
use gersho::{DensityKind, Method, Problem};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut next = |default: u64| -> Result<u64, String> {
        match args.next() {
            Some(a) => a.parse().map_err(|_| format!("not a number: {a}")),
            None => Ok(default),
        }
    };
    let (n, k, seed) = (next(100)? as usize, next(50)? as usize, next(1)?);
    let problem = Problem::new("sq1", DensityKind::Uniform)?.with_random_sites(n, seed)?;
    println!("start: F = {:.10e}", problem.evaluate()?.energy);

    let local = problem.solve(&Method::lbfgs(1e-8), &mut ())?;
    println!(
        "L-BFGS: F = {:.10e} (R = {:.6}) in {} iterations",
        local.energy,
        local.evaluation.ratio(),
        local.stats.iterations
    );

    // Every tenth update, the energies Lu plots (current and best against the update).
    let mut report = |e: &Event| {
        if let Event::Update {
            update,
            current,
            best,
            ..
        } = *e
        {
            if update % 10 == 0 {
                println!("  update {update:>4}: current {current:.10e}, best {best:.10e}");
            }
        }
        ControlFlow::Continue(())
    };
    let global = problem.solve(&Method::mcm(DensityKind::Uniform, k, seed), &mut report)?;
    println!(
        "MCM, K = {k}: F = {:.10e} (R = {:.6}), {} of {} proposals accepted, {} evaluations",
        global.energy,
        global.evaluation.ratio(),
        global.stats.accepted.unwrap_or(0),
        global.stats.updates.unwrap_or(0),
        global.stats.evaluations
    );
    Ok(())
}
