//! Links only if gersho-core and all its dependencies are `no_std`.
#![no_std]

use core::panic::PanicInfo;

use gersho_core::{
    evaluate, minimize, minimize_newton, CvtHessianObjective, CvtObjective, Domain, Hessian,
    LbfgsConfig, LbfgsMemory, NewtonConfig, NewtonMemory, QuadratureRule, Rho1, Uniform,
    Workspace,
};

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

/// Minimises the energy of four sites with L-BFGS on static-sized stack buffers; returns the
/// final energy, or a negative value on error.
#[no_mangle]
pub extern "C" fn gersho_nostd_lbfgs() -> f64 {
    let mut f = [0.0f64; Workspace::f64_len(N)];
    let mut u = [0u32; Workspace::u32_len(N)];
    let mut scratch = [0.0f64; CvtObjective::<Uniform>::scratch_len(N)];
    let mut memory = [0.0f64; LbfgsMemory::f64_len(2 * N, 7)];
    let mut sites = [0.2, 0.3, 0.7, 0.2, 0.4, 0.8, 0.9, 0.6];
    let ws = Workspace::new(&mut f, &mut u);
    let Ok(mut objective) = CvtObjective::new(
        Domain::unit(),
        Uniform,
        QuadratureRule::default(),
        ws,
        &mut scratch,
        N,
    ) else {
        return -1.0;
    };
    let Ok(mut memory) = LbfgsMemory::new(&mut memory, 2 * N, 7) else {
        return -1.0;
    };
    match minimize(
        &mut objective,
        &mut sites,
        &LbfgsConfig::new(),
        &mut memory,
        &mut (),
    ) {
        Ok(r) => r.energy,
        Err(_) => -1.0,
    }
}

/// Minimises the ρ1 energy of four sites by truncated Newton on static-sized stack buffers;
/// returns the final energy, or a negative value on error.
#[no_mangle]
pub extern "C" fn gersho_nostd_newton() -> f64 {
    let mut f = [0.0f64; Workspace::f64_len(N)];
    let mut u = [0u32; Workspace::u32_len(N)];
    let mut hf = [0.0f64; Hessian::f64_len(N)];
    let mut hu = [0u32; Hessian::u32_len(N)];
    let mut scratch = [0.0f64; CvtObjective::<Rho1>::scratch_len(N)];
    let mut memory = [0.0f64; NewtonMemory::f64_len(2 * N)];
    let mut sites = [0.2, 0.3, 0.7, 0.2, 0.4, 0.8, 0.9, 0.6];
    let ws = Workspace::new(&mut f, &mut u);
    let Ok(cvt) = CvtObjective::new(
        Domain::unit(),
        Rho1,
        QuadratureRule::default(),
        ws,
        &mut scratch,
        N,
    ) else {
        return -1.0;
    };
    let Ok(mut objective) = CvtHessianObjective::new(cvt, Hessian::new(&mut hf, &mut hu)) else {
        return -1.0;
    };
    let Ok(mut memory) = NewtonMemory::new(&mut memory, 2 * N) else {
        return -1.0;
    };
    match minimize_newton(
        &mut objective,
        &mut sites,
        &NewtonConfig::new(),
        &mut memory,
        &mut (),
    ) {
        Ok(r) => r.energy,
        Err(_) => -1.0,
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    loop {}
}
