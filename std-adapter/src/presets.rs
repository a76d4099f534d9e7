//! The list of experiment presets (`gersho experiment list`): which table or figure of the
//! papers each one reproduces, and the exact command line it runs.
//!
//! The commands spell every option out, so a reader sees what runs without looking up the
//! defaults; the tests of the command line check that each command parses and that the
//! values of a preset marked [`Preset::default`] are the subcommand's own defaults.

/// One experiment preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preset {
    /// The subcommand of `gersho experiment`.
    pub name: &'static str,
    /// The table or figure it reproduces, and what it prints.
    pub reproduces: &'static str,
    /// The full command, every option given.
    pub command: &'static str,
    /// True if `command` is what `gersho experiment NAME` runs with no options.
    pub default: bool,
}

/// Every preset, in the order of the papers' sections; the first line of each subcommand is
/// its default run, further lines of the same subcommand are the other cases it covers.
pub const PRESETS: [Preset; 18] = [
    Preset {
        name: "lu-local",
        reproduces: "Lu 2012 Table 3, column F_local: mean local-minimum energy of the 7 rows (L-BFGS to ‖∇F‖/‖X‖ ≤ 1e-12)",
        command: "gersho experiment lu-local --runs 20 --rows 1,2,3,4,5,6,7 --start density --threads 2 --json lu-local.json",
        default: true,
    },
    Preset {
        name: "lu-table3",
        reproduces: "Lu 2012 Table 3, column F_MCM200Fast: MCM, K = 200, updates to ‖∇F‖/‖X‖ ≤ 1e-7, polish to 1e-12",
        command: "gersho experiment lu-table3 --runs 5 --threads 2 --search lbfgs --rows 1,2,3,4,5,6,7 --json lu-table3.json",
        default: true,
    },
    Preset {
        name: "lu-table3",
        reproduces: "Lu 2012 Table 3, column F_MCM200: MCM, K = 200, every update fully minimised",
        command: "gersho experiment lu-table3 --runs 5 --threads 2 --search lbfgs --rows 1,2,3,4,5,6,7 --full --json lu-table3.json",
        default: false,
    },
    Preset {
        name: "lu-table3",
        reproduces: "Lu 2012 Table 3, row 6 (256 sites, rho2) in a fixed-rule arithmetic: order 4 once per fan triangle, never split (--quadrature 4:inf); its start minima match Lu's F_local and its MCM Lu's F_MCM200Fast, 0.15 % below the same sites' accurate energies",
        command: "gersho experiment lu-table3 --runs 4 --threads 2 --search hybrid --rows 6 --quadrature 4:inf --json lu-table3-fixed-rule.json",
        default: false,
    },
    Preset {
        name: "lu-table3",
        reproduces: "Lu 2012 Table 3, rows 1–3 (ρ ≡ 1) beyond Lu: 80 % of the K = 200 updates relocate one site (ELBG's shift) instead of Lu's perturbation, hybrid local search; below Lu's F_MCM200Fast at about 20× Lu's speed",
        command: "gersho experiment lu-table3 --runs 5 --threads 2 --search hybrid --relocation 0.8 --rows 1,2,3 --json lu-table3-relocation.json",
        default: false,
    },
    Preset {
        name: "lu-table2",
        reproduces: "Lu 2012 Table 2: MCM energy against K = 100, 200, 1000, 3000 for 100/sq1, 444/sq2/rho1, 256/sq1/rho2",
        command: "gersho experiment lu-table2 --runs 5 --threads 2 --search lbfgs --cases sq1,sq2rho1,sq1rho2 --k 100,200,1000,3000 --json lu-table2.json",
        default: true,
    },
    Preset {
        name: "lu-fig11",
        reproduces: "Lu 2012 Fig. 11: multistart, descent and MCM (K = 200) from one local minimiser, 2000 sites in oct",
        command: "gersho experiment lu-fig11 --runs 5 --threads 2 --search lbfgs --case oct --k 200 --json lu-fig11.json",
        default: true,
    },
    Preset {
        name: "lu-fig11",
        reproduces: "Lu 2012 Fig. 12: the same comparison for 444 sites in sq2 with rho1, each run from its own random start",
        command: "gersho experiment lu-fig11 --runs 5 --threads 2 --search lbfgs --case sq2rho1 --random-starts --k 200 --json lu-fig11.json",
        default: false,
    },
    Preset {
        name: "lu-fig11",
        reproduces: "Lu 2012 Fig. 13: the same comparison for 256 sites in sq1 with rho2, each run from its own random start",
        command: "gersho experiment lu-fig11 --runs 5 --threads 2 --search lbfgs --case sq1rho2 --random-starts --k 200 --json lu-fig11.json",
        default: false,
    },
    Preset {
        name: "lu-fig17",
        reproduces: "Lu 2012 Fig. 17: remeshing an ellipsoid (semi-axes 1, 0.6, 0.4) with ρ = |K|³, 1000 sites: regular vertices and smallest angles of the dual mesh, local minimiser and after MCM K = 100 (Lu: 878, 942)",
        command: "gersho experiment lu-fig17 --runs 1 --n 1000 --k 100 --subdivisions 5 --threads 2 --json lu-fig17.json",
        default: true,
    },
    Preset {
        name: "hexpat",
        reproduces: "Lu 2012 Figs. 9–10: MCM on a pattern of 20×20 unit hexagons against the known optimum F* = n·5√3/8",
        command: "gersho experiment hexpat --runs 5 --threads 2 --search lbfgs --size 20x20 --k 200 --json hexpat.json",
        default: true,
    },
    Preset {
        name: "hexpat",
        reproduces: "Lu 2012 Figs. 9–10 beyond Lu: 30×30 hexagons, 20 % of the updates relocations (a site of a doubly occupied hexagon moved to a vacancy), which Lu's perturbation only reaches by a random walk",
        command: "gersho experiment hexpat --runs 10 --threads 2 --search hybrid --relocation 0.2 --size 30x30 --k 200 --json hexpat-relocation.json",
        default: false,
    },
    Preset {
        name: "hexpat",
        reproduces: "Lu 2012 Figs. 9–10 beyond Lu: 50×50 hexagons (Lu, K = 200: 2708.0 and K = 400: 2707.1 against F* = 2706.33), 20 % of the updates relocations",
        command: "gersho experiment hexpat --runs 4 --threads 2 --search hybrid --relocation 0.2 --size 50x50 --k 200 --json hexpat-relocation.json",
        default: false,
    },
    Preset {
        name: "lu-fig1",
        reproduces: "Lu 2012 Fig. 1: regular (valence 6) interior sites of 2000 sites in oct, local minimiser and after MCM (Lu: 1631, 1767 of 1849)",
        command: "gersho experiment lu-fig1 --runs 5 --threads 2 --search lbfgs --k 200 --json lu-fig1.json",
        default: true,
    },
    Preset {
        name: "ye-fig7",
        reproduces: "Ye 2019 Fig. 7: defects (interior valence ≠ 6) of 2000 sites on the periodic unit square before and after defect repair (local generation, then local random perturbation), and after Ye's whole hybrid method; Ye: almost none left",
        command: "gersho experiment ye-fig7 --domain periodic:1x1 --n 2000 --runs 3 --tries 4 --max-energy-rise inf --passes 6 --json ye-fig7.json",
        default: true,
    },
    Preset {
        name: "ye-fig7",
        reproduces: "Ye 2019's repair on Lu's Fig. 1 problem: 2000 sites in oct (Lu: 1767 regular of 1849 after MCM)",
        command: "gersho experiment ye-fig7 --domain oct --n 2000 --runs 3 --tries 4 --max-energy-rise inf --passes 6 --json ye-fig7.json",
        default: false,
    },
    Preset {
        name: "ye-table1",
        reproduces: "Ye 2019 Tables 1–2 on unit: traditional, MCM (K = 200, up to 1000 sites), hierarchical and hybrid energies as improvements over our traditional column beside Ye's, and times",
        command: "gersho experiment ye-table1 --sizes 100,250,500,1000,2000,4000,8000,16000 --runs 1 --mcm-k 200 --mcm-up-to 1000 --threads 0 --json ye-table1.json",
        default: true,
    },
    Preset {
        name: "lu-local",
        reproduces: "Lu 2012 Table 3, column F_local, from uniform random starts instead of starts sampled by the density",
        command: "gersho experiment lu-local --runs 20 --rows 1,2,3,4,5,6,7 --start uniform --threads 2 --json lu-local.json",
        default: false,
    },
];

/// The listing `gersho experiment list` prints: per preset, the subcommand and what it
/// reproduces, then the command indented below.
pub fn listing() -> String {
    let mut s = String::new();
    for p in &PRESETS {
        let tag = if p.default { "" } else { " (variant)" };
        s.push_str(&format!(
            "{}{tag}: {}\n    {}\n",
            p.name, p.reproduces, p.command
        ));
    }
    s
}
