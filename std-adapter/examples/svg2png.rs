//! Renders SVG files to PNG beside them (`cells.svg` → `cells.png`), to look at the pictures
//! `gersho run` writes without a browser:
//!
//!     cargo run --release -p gersho --example svg2png -- gersho-out/*.svg
//!
//! Text uses the system's fonts (resvg, pure Rust; a dev-dependency only).

use std::path::Path;
use std::process::ExitCode;

fn render(path: &Path) -> Result<(), String> {
    let data = std::fs::read(path).map_err(|e| e.to_string())?;
    let mut options = resvg::usvg::Options::default();
    options.fontdb_mut().load_system_fonts();
    let tree = resvg::usvg::Tree::from_data(&data, &options).map_err(|e| e.to_string())?;
    let size = tree.size().to_int_size();
    let mut pixmap =
        resvg::tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("empty picture")?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    let out = path.with_extension("png");
    pixmap.save_png(&out).map_err(|e| e.to_string())?;
    println!("{} -> {}", path.display(), out.display());
    Ok(())
}

fn main() -> ExitCode {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        eprintln!("usage: svg2png FILE.svg...");
        return ExitCode::FAILURE;
    }
    let mut ok = true;
    for p in &paths {
        if let Err(e) = render(Path::new(p)) {
            eprintln!("svg2png: {p}: {e}");
            ok = false;
        }
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
