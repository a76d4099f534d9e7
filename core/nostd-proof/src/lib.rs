//! Links only if gersho-core and all its dependencies are `no_std`.
#![no_std]

use core::panic::PanicInfo;

use gersho_core::{evaluate, Domain, QuadratureRule, Rho1, Uniform, Workspace};

const N: usize = 4;

/// Evaluates four sites in the unit square under ρ ≡ 1 and ρ1; returns the two energies' sum,
/// or a negative value on error.
#[no_mangle]
pub extern "C" fn gersho_nostd_energy() -> f64 {
    let mut f = [0.0f64; Workspace::f64_len(N)];
    let mut u = [0u32; Workspace::u32_len(N)];
    let mut grad = [0.0f64; 2 * N];
    let sites = [0.2, 0.3, 0.7, 0.2, 0.4, 0.8, 0.9, 0.6];
    let rule = QuadratureRule::default();
    let mut ws = Workspace::new(&mut f, &mut u);
    let a = match evaluate(&Domain::unit(), &Uniform, &rule, &sites, &mut ws, &mut grad) {
        Ok(e) => e.energy,
        Err(_) => return -1.0,
    };
    match evaluate(&Domain::unit(), &Rho1, &rule, &sites, &mut ws, &mut grad) {
        Ok(e) => a + e.energy,
        Err(_) => -1.0,
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    loop {}
}
