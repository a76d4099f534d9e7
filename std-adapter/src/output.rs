//! Writing results atomically: every file goes to a temporary name in the same directory and
//! is renamed into place, so a failed or interrupted run never leaves a half-written file.

use std::io::Write;
use std::path::Path;

/// Writes `contents` to `path` through a temporary file and a rename.
///
/// # Errors
/// Any I/O error (the temporary file is removed).
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The curvature check ([`gersho_core::lanczos`]) as JSON fields: `min_curvature` (the lowest
/// Ritz value, an upper bound on the lowest curvature; negative: not a local minimum),
/// `min_curvature_converged` and `curvature_steps` (all `null` when the check was skipped).
pub fn curvature_json(
    c: Option<&gersho_core::LowestCurvature>,
) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    m.insert(
        "min_curvature".into(),
        serde_json::json!(c.map(|c| c.value)),
    );
    m.insert(
        "min_curvature_converged".into(),
        serde_json::json!(c.map(|c| c.converged)),
    );
    m.insert(
        "curvature_steps".into(),
        serde_json::json!(c.map(|c| c.steps)),
    );
    m
}

/// The topology and quality figures as JSON (SPEC §5).
pub fn quality_json(q: &gersho_core::Quality) -> serde_json::Value {
    serde_json::json!({
        "interior_sites": q.interior,
        "regular_sites": q.regular,
        "irregular_interior_sites": q.irregular(),
        "dual_triangles": q.triangles,
        "min_angle_deg": q.min_angle,
        "mean_min_angle_deg": q.mean_min_angle,
        "angle_histogram_5deg": q.angle_histogram,
        "cell_energy_spread": q.energy_spread,
    })
}
