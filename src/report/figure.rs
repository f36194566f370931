//! Writing a figure to `.png` or `.svg`: the same drawing on either backend, under a temporary
//! name renamed into place, so a failed draw leaves nothing behind.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// A figure any plotters backend can draw.
pub trait Figure {
    /// What the figure is, in the plural, for errors ("plots", "cost maps").
    const WHAT: &'static str;
    /// Width and height in pixels.
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Draws `fig` into `path`, a `.png` or `.svg`.
pub fn write_figure<F: Figure>(path: &Path, fig: &F) -> Result<(), String> {
    super::plot::register_font();
    let size = fig.size();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let tmp = path.with_extension(format!("tmp-{}.{ext}", std::process::id()));
    let result = match ext {
        "png" => fig.draw(BitMapBackend::new(&tmp, size).into_drawing_area()),
        "svg" => fig.draw(SVGBackend::new(&tmp, size).into_drawing_area()),
        other => Err(format!("{} are .png or .svg, not `.{other}`", F::WHAT)),
    };
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display())),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(format!("{}: {e}", path.display()))
        }
    }
}
