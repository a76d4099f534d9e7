//! Checkpoints of the global methods (`gersho run --checkpoint-every S`, `gersho resume DIR`).
//!
//! A checkpoint is taken between two updates, never inside a local search, from the core's
//! [`gersho_core::mcm::Checkpoint`] hook: the run's [`McmState`], its current and best
//! minimisers and scales, the update trace, and the position of the random stream. The stream
//! is a [`CountingRng`]: the generator of `gersho run` (`seed_from_u64(seed)` then one
//! `jump()`) counting its 64-bit draws, so that a resumed run re-creates it exactly by
//! skipping as many draws. Every `f64` is stored as its bits, so a resumed run performs the
//! same floating-point operations as the uninterrupted one and ends with the same bits.

use std::convert::Infallible;
use std::path::{Path, PathBuf};
use std::time::Instant;

use gersho_core::mcm::McmState;
use rand_core::{Rng, SeedableRng, TryRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::{json, Value};

use crate::global::UpdateRecord;

/// The name of the checkpoint file in the output directory.
pub const FILE: &str = "checkpoint.json";

/// The `format` field of a checkpoint file.
const FORMAT: &str = "gersho-checkpoint-1";

/// The random stream of a global run: `Xoshiro256PlusPlus::seed_from_u64(seed)` after one
/// `jump()`, counting the 64-bit words drawn.
#[derive(Clone, Debug)]
pub struct CountingRng {
    inner: Xoshiro256PlusPlus,
    seed: u64,
    draws: u64,
}

impl CountingRng {
    /// The stream of `seed`, before its first draw.
    pub fn new(seed: u64) -> Self {
        let mut inner = Xoshiro256PlusPlus::seed_from_u64(seed);
        inner.jump();
        CountingRng {
            inner,
            seed,
            draws: 0,
        }
    }

    /// The stream of chain `chain` of `seed`: after the jump, `chain` `long_jump()`s.
    pub fn for_chain(seed: u64, chain: u64) -> Self {
        let mut rng = Self::new(seed);
        for _ in 0..chain {
            rng.inner.long_jump();
        }
        rng
    }

    /// The stream of `seed` after `draws` words.
    pub fn resume(seed: u64, draws: u64) -> Self {
        let mut rng = Self::new(seed);
        for _ in 0..draws {
            rng.inner.next_u64();
        }
        rng.draws = draws;
        rng
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Words drawn so far.
    pub fn draws(&self) -> u64 {
        self.draws
    }
}

impl TryRng for CountingRng {
    type Error = Infallible;

    // Every draw goes through the one counted 64-bit step, as Xoshiro256PlusPlus does itself
    // (its next_u32 is the upper half of next_u64), so the values are the plain generator's.
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok((self.try_next_u64()? >> 32) as u32)
    }

    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        self.draws += 1;
        Ok(self.inner.next_u64())
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        rand_core::utils::fill_bytes_via_next_word(dst, || self.try_next_u64())
    }
}

/// What a global run offers at each checkpoint (borrowed from the running method).
#[derive(Debug, Clone, Copy)]
pub struct Snapshot<'a> {
    /// The state between two updates.
    pub state: &'a McmState,
    /// The current minimiser.
    pub current: &'a [f64],
    /// The best minimiser.
    pub best: &'a [f64],
    /// The current perturbation scales.
    pub scales: &'a [f64],
    /// The random stream.
    pub rng: &'a CountingRng,
    /// Every update so far.
    pub trace: &'a [UpdateRecord],
}

/// A saved global run, to be resumed.
#[derive(Debug, Clone, PartialEq)]
pub struct Resume {
    /// The state between two updates.
    pub state: McmState,
    /// The current minimiser.
    pub current: Vec<f64>,
    /// The best minimiser.
    pub best: Vec<f64>,
    /// The current perturbation scales.
    pub scales: Vec<f64>,
    /// Seed of the random stream.
    pub seed: u64,
    /// Words drawn from it.
    pub draws: u64,
    /// Every update so far.
    pub trace: Vec<UpdateRecord>,
}

/// A checkpoint file: the command that started the run, where it ran, and the run itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Saved {
    /// The arguments of the `gersho` process that started the run (`run …`).
    pub args: Vec<String>,
    /// Its working directory (relative paths in `args` are relative to it).
    pub cwd: PathBuf,
    /// Wall time spent before the checkpoint, seconds.
    pub elapsed_s: f64,
    /// The run.
    pub run: Resume,
}

fn bits(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| json!(x.to_bits())).collect())
}

/// Serialises a checkpoint.
pub fn to_json(args: &[String], cwd: &Path, elapsed_s: f64, snapshot: &Snapshot<'_>) -> String {
    let s = snapshot.state;
    let trace: Vec<Value> = snapshot
        .trace
        .iter()
        .map(|r| {
            json!([
                r.update,
                r.temperature.to_bits(),
                r.energy.to_bits(),
                r.accepted,
                r.current.to_bits(),
                r.best.to_bits()
            ])
        })
        .collect();
    let value = json!({
        "format": FORMAT,
        "args": args,
        "cwd": cwd.display().to_string(),
        "elapsed_s": elapsed_s,
        "seed": snapshot.rng.seed(),
        "rng_draws": snapshot.rng.draws(),
        "state": {
            "updates": s.updates,
            "accepted": s.accepted,
            "best_update": s.best_update,
            "start_energy": s.start_energy.to_bits(),
            "current_energy": s.current_energy.to_bits(),
            "best_energy": s.best_energy.to_bits(),
            "initial_temperature": s.initial_temperature.to_bits(),
            "iterations": s.iterations,
            "evaluations": s.evaluations,
            "failed": s.failed,
            "relocations": s.relocations,
        },
        "current": bits(snapshot.current),
        "best": bits(snapshot.best),
        "scales": bits(snapshot.scales),
        "trace": trace,
    });
    let mut text = value.to_string();
    text.push('\n');
    text
}

/// Reads a checkpoint written by [`to_json`].
///
/// # Errors
/// A message naming the missing or malformed field.
pub fn from_json(text: &str) -> Result<Saved, String> {
    let v: Value = serde_json::from_str(text).map_err(|e| format!("not a checkpoint: {e}"))?;
    if v["format"] != FORMAT {
        return Err(format!(
            "not a checkpoint of this version (format {FORMAT})"
        ));
    }
    let field = |name: &str| -> Result<&Value, String> {
        v.get(name)
            .ok_or_else(|| format!("checkpoint lacks '{name}'"))
    };
    let uint = |x: &Value, name: &str| -> Result<u64, String> {
        x.as_u64()
            .ok_or_else(|| format!("checkpoint: '{name}' is not an unsigned integer"))
    };
    let count = |x: &Value, name: &str| -> Result<usize, String> {
        usize::try_from(uint(x, name)?).map_err(|_| format!("checkpoint: '{name}' is too large"))
    };
    let float =
        |x: &Value, name: &str| -> Result<f64, String> { Ok(f64::from_bits(uint(x, name)?)) };
    let floats = |name: &str| -> Result<Vec<f64>, String> {
        field(name)?
            .as_array()
            .ok_or_else(|| format!("checkpoint: '{name}' is not an array"))?
            .iter()
            .map(|x| float(x, name))
            .collect()
    };
    let args = field("args")?
        .as_array()
        .ok_or("checkpoint: 'args' is not an array")?
        .iter()
        .map(|a| {
            a.as_str()
                .map(String::from)
                .ok_or("checkpoint: 'args' holds a non-string")
        })
        .collect::<Result<Vec<_>, _>>()?;
    let cwd = PathBuf::from(
        field("cwd")?
            .as_str()
            .ok_or("checkpoint: 'cwd' is not a string")?,
    );
    let elapsed_s = field("elapsed_s")?
        .as_f64()
        .ok_or("checkpoint: 'elapsed_s' is not a number")?;
    let s = field("state")?;
    let get = |name: &str| -> Result<&Value, String> {
        s.get(name)
            .ok_or_else(|| format!("checkpoint state lacks '{name}'"))
    };
    let state = McmState {
        updates: count(get("updates")?, "updates")?,
        accepted: count(get("accepted")?, "accepted")?,
        best_update: count(get("best_update")?, "best_update")?,
        start_energy: float(get("start_energy")?, "start_energy")?,
        current_energy: float(get("current_energy")?, "current_energy")?,
        best_energy: float(get("best_energy")?, "best_energy")?,
        initial_temperature: float(get("initial_temperature")?, "initial_temperature")?,
        iterations: count(get("iterations")?, "iterations")?,
        evaluations: count(get("evaluations")?, "evaluations")?,
        failed: count(get("failed")?, "failed")?,
        // Checkpoints from before relocations existed had none.
        relocations: s
            .get("relocations")
            .map_or(Ok(0), |v| count(v, "relocations"))?,
    };
    let trace = field("trace")?
        .as_array()
        .ok_or("checkpoint: 'trace' is not an array")?
        .iter()
        .map(|r| -> Result<UpdateRecord, String> {
            let r = r
                .as_array()
                .filter(|r| r.len() == 6)
                .ok_or("checkpoint: a trace record is not an array of 6")?;
            Ok(UpdateRecord {
                update: count(&r[0], "trace")?,
                temperature: float(&r[1], "trace")?,
                energy: float(&r[2], "trace")?,
                accepted: r[3]
                    .as_bool()
                    .ok_or("checkpoint: 'trace' holds a non-boolean")?,
                current: float(&r[4], "trace")?,
                best: float(&r[5], "trace")?,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let run = Resume {
        state,
        current: floats("current")?,
        best: floats("best")?,
        scales: floats("scales")?,
        seed: uint(field("seed")?, "seed")?,
        draws: uint(field("rng_draws")?, "rng_draws")?,
        trace,
    };
    let dim = run.current.len();
    if run.best.len() != dim || 2 * run.scales.len() != dim || dim % 2 != 0 {
        return Err("checkpoint: the current, best and scales arrays do not match".into());
    }
    if run.trace.len() != run.state.updates {
        return Err("checkpoint: the trace does not have one record per update".into());
    }
    Ok(Saved {
        args,
        cwd,
        elapsed_s,
        run,
    })
}

/// Writes checkpoints of one run into its output directory, at most every `every` seconds.
pub struct Saver {
    dir: PathBuf,
    every: f64,
    args: Vec<String>,
    cwd: PathBuf,
    elapsed_before: f64,
    started: Instant,
    last: Instant,
    /// The first failure to write, reported once; later checkpoints are not attempted.
    failed: Option<String>,
}

impl Saver {
    /// Checkpoints of the run started by `args` in `cwd`, into `dir`, every `every` seconds
    /// (0: after every update), `elapsed_before` seconds having been spent before.
    pub fn new(
        dir: &Path,
        every: f64,
        args: Vec<String>,
        cwd: PathBuf,
        elapsed_before: f64,
    ) -> Self {
        let now = Instant::now();
        Saver {
            dir: dir.to_path_buf(),
            every,
            args,
            cwd,
            elapsed_before,
            started: now,
            last: now,
            failed: None,
        }
    }

    /// Writes `snapshot` if `every` seconds have passed since the last checkpoint.
    pub fn offer(&mut self, snapshot: &Snapshot<'_>) {
        if self.failed.is_some() || self.last.elapsed().as_secs_f64() < self.every {
            return;
        }
        let elapsed = self.elapsed_before + self.started.elapsed().as_secs_f64();
        let text = to_json(&self.args, &self.cwd, elapsed, snapshot);
        let path = self.dir.join(FILE);
        let result = std::fs::create_dir_all(&self.dir)
            .and_then(|()| crate::output::write_atomic(&path, text.as_bytes()));
        if let Err(e) = result {
            self.failed = Some(format!("{}: {e}", path.display()));
        }
        self.last = Instant::now();
    }

    /// The failure that stopped the checkpoints, if any.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }
}

/// Runs a global method as `gersho run` does ([`crate::global::global_sites_checkpointed`]),
/// writing checkpoints into `out` every `every` seconds if given, or resuming `resume`. The
/// checkpoints record the arguments and working directory of this process, or those of the
/// saved run when resuming it; the wall time includes the time spent before the checkpoint.
///
/// # Errors
/// The core's error, or a message if `resume` does not match the problem.
#[allow(clippy::too_many_arguments)]
pub fn run_global<B: gersho_core::Observer>(
    domain: &gersho_core::Domain<'_>,
    density: crate::DensityKind,
    settings: &crate::GlobalSettings,
    sites: &mut [f64],
    observer: &mut B,
    out: &Path,
    every: Option<f64>,
    resume: Option<&Saved>,
) -> Result<crate::GlobalOutcome, Box<dyn std::error::Error>> {
    let (args, cwd, before) = match resume {
        Some(saved) => (saved.args.clone(), saved.cwd.clone(), saved.elapsed_s),
        // A checkpoint stores text: arguments that are not UTF-8 could not be restored.
        None if every.is_some() => {
            let args = std::env::args_os()
                .skip(1)
                .map(|a| {
                    a.into_string().map_err(|a| {
                        format!("checkpoints need UTF-8 arguments: {}", a.to_string_lossy())
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            let cwd = std::env::current_dir()?;
            if cwd.to_str().is_none() {
                return Err("checkpoints need a UTF-8 working directory".into());
            }
            (args, cwd, 0.0)
        }
        // No checkpoints: nothing is recorded.
        None => (Vec::new(), PathBuf::new(), 0.0),
    };
    if let Some(saved) = resume {
        eprintln!(
            "gersho: resuming {} at update {} of {}",
            out.display(),
            saved.run.state.updates,
            settings.config.updates
        );
    }
    let mut saver = every.map(|every| Saver::new(out, every, args, cwd, before));
    let outcome = crate::global::global_sites_checkpointed(
        domain,
        density,
        settings,
        sites,
        observer,
        resume.map(|s| &s.run),
        &mut |snapshot: &Snapshot<'_>| {
            if let Some(saver) = &mut saver {
                saver.offer(snapshot)
            }
        },
    );
    let mut outcome = match outcome {
        Err(gersho_core::Error::InvalidParameter { name: "resume" }) if resume.is_some() => {
            return Err(format!(
                "{}: the checkpoint does not match its command (site count, seed or K)",
                out.join(FILE).display()
            )
            .into())
        }
        other => other?,
    };
    if let Some(failure) = saver.as_ref().and_then(|s| s.failure()) {
        eprintln!("gersho: warning: checkpoints stopped: {failure}");
    }
    outcome.wall_s += before;
    Ok(outcome)
}

/// Ends a run that wrote into `out`: after an interruption, says where the best result is
/// (and how to resume, if a checkpoint was written); after a complete run, removes the
/// checkpoint, which would otherwise resume a finished run.
///
/// # Errors
/// The checkpoint exists but cannot be removed.
pub fn finish(out: &Path, interrupted: bool) -> std::io::Result<()> {
    let path = out.join(FILE);
    if interrupted {
        eprintln!(
            "gersho: interrupted; the best result so far is in {}",
            out.display()
        );
        if path.exists() {
            eprintln!(
                "gersho: `gersho resume {}` continues from the last checkpoint",
                out.display()
            );
        }
        return Ok(());
    }
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Reads the checkpoint of `dir`.
///
/// # Errors
/// A message naming the file.
pub fn load(dir: &Path) -> Result<Saved, String> {
    let path = dir.join(FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checkpoint_reads_back_bit_for_bit_even_infinite_energies() {
        let state = McmState {
            updates: 2,
            accepted: 1,
            best_update: 1,
            start_energy: 0.1,
            current_energy: 0.1 - 1e-17,
            best_energy: 0.1 - 1e-17,
            initial_temperature: 3e-300,
            iterations: 40,
            evaluations: 52,
            failed: 1,
            relocations: 1,
        };
        let trace = [
            UpdateRecord {
                update: 1,
                temperature: 3e-300,
                energy: 0.1 - 1e-17,
                accepted: true,
                current: 0.1 - 1e-17,
                best: 0.1 - 1e-17,
            },
            // A proposal that could not be evaluated has energy +∞.
            UpdateRecord {
                update: 2,
                temperature: 1e-301,
                energy: f64::INFINITY,
                accepted: false,
                current: 0.1 - 1e-17,
                best: 0.1 - 1e-17,
            },
        ];
        let mut rng = CountingRng::new(5);
        rng.next_u64();
        let (current, best, scales) = ([0.25, -0.0, 1.0, 0.5], [0.3, 0.1, 0.9, 0.6], [0.2, 0.7]);
        let snapshot = Snapshot {
            state: &state,
            current: &current,
            best: &best,
            scales: &scales,
            rng: &rng,
            trace: &trace,
        };
        let args = vec!["run".to_string(), "--k".into(), "4".into()];
        let text = to_json(&args, Path::new("/tmp/x y"), 1.5, &snapshot);
        let saved = from_json(&text).unwrap();
        assert_eq!(saved.args, args);
        assert_eq!(saved.cwd, Path::new("/tmp/x y"));
        assert_eq!(saved.run.state, state);
        assert_eq!(saved.run.trace, trace);
        assert_eq!((saved.run.seed, saved.run.draws), (5, 1));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&saved.run.current), bits(&current));
        assert_eq!(bits(&saved.run.best), bits(&best));
        assert_eq!(bits(&saved.run.scales), bits(&scales));
        // A trace that does not match the state is refused.
        let short = text.replace(&format!("{}", f64::INFINITY.to_bits()), "true");
        assert!(from_json(&short).is_err());
    }

    #[test]
    fn the_counting_stream_is_the_plain_one_and_resumes_at_its_count() {
        let mut plain = Xoshiro256PlusPlus::seed_from_u64(9);
        plain.jump();
        let mut counted = CountingRng::new(9);
        let mut bytes = [0u8; 13];
        for _ in 0..50 {
            assert_eq!(plain.next_u64(), counted.next_u64());
        }
        assert_eq!(plain.next_u32(), counted.next_u32());
        let mut plain_bytes = [0u8; 13];
        plain.fill_bytes(&mut plain_bytes);
        counted.fill_bytes(&mut bytes);
        assert_eq!(plain_bytes, bytes);
        let mut resumed = CountingRng::resume(9, counted.draws());
        assert_eq!(resumed.draws(), counted.draws());
        for _ in 0..20 {
            assert_eq!(counted.next_u64(), resumed.next_u64());
        }
    }
}
