//! `covrank viewshed`: the visibility of every DEM cell from one observer, written as a GeoTIFF,
//! raw bytes or a picture.
//!
//! Codes: 1 visible, 0 not visible (or unknown elevation), 2 beyond the maximum distance. The
//! observer stands at map point (x, y) on the elevation of the DEM cell containing it, its eye
//! `--height` metres above that; targets are cell centres at their elevation plus
//! `--target-height`. The DEM's own resolution; `--reference` uses the exact R3 definition instead
//! of the production sweep.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use covrank_component::engine::grid::{CellWindow, Grid};
use covrank_component::engine::math::Point2;
use covrank_component::engine::terrain::{load_dem, write_geotiff_u8};
use covrank_component::engine::visibility::{
    ReferenceR3, SightOrigin, SweepViewshed, Viewshed, ViewshedRequest, Visibility,
};
use covrank_host_example::viewshed_picture::{self, ViewshedScene};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Arguments of `covrank viewshed`.
#[derive(Debug, clap::Args)]
pub struct ViewshedArgs {
    /// DEM: GeoTIFF float32 (.tif/.tiff), ESRI ASCII grid (.asc) or raw .f32 with a .json sidecar
    #[arg(long)]
    pub dem: PathBuf,
    /// observer x (east), map coordinates of the DEM, metres
    #[arg(long, allow_hyphen_values = true)]
    pub x: f64,
    /// observer y (north), map coordinates of the DEM, metres
    #[arg(long, allow_hyphen_values = true)]
    pub y: f64,
    /// eye height above the ground under the observer, metres
    #[arg(long, default_value_t = 1.5, allow_hyphen_values = true)]
    pub height: f64,
    /// height above each target cell's ground, metres
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub target_height: f64,
    /// maximum horizontal distance, metres; cells farther are written as 2 (default: unlimited)
    #[arg(long, allow_hyphen_values = true)]
    pub max_distance: Option<f64>,
    /// use the exact reference algorithm (R3, O(n) per cell) instead of the production propagation
    #[arg(long)]
    pub reference: bool,
    /// output: .tif/.tiff (GeoTIFF u8), .u8 (raw row-major bytes) or .png (a picture)
    #[arg(long)]
    pub out: PathBuf,
}

/// Output formats, chosen by the extension of `--out`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OutFormat {
    GeoTiff,
    Raw,
    Png,
}

impl OutFormat {
    fn of(path: &Path) -> anyhow::Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("tif" | "tiff") => Ok(Self::GeoTiff),
            Some("u8") => Ok(Self::Raw),
            Some("png") => Ok(Self::Png),
            _ => bail!(
                "{}: unsupported output format (expected .tif/.tiff for a GeoTIFF, .u8 for raw bytes or .png for a picture)",
                path.display()
            ),
        }
    }
}

/// Above this many cell-steps (cells times their mean distance for R3, rays times their length
/// for the sweep) a progress bar is drawn on stderr (when it is a terminal).
const PROGRESS_THRESHOLD: f64 = 1e7;

/// Runs `covrank viewshed`.
pub fn run(args: &ViewshedArgs) -> anyhow::Result<()> {
    let format = OutFormat::of(&args.out)?;
    let terrain = load_dem(&args.dem).with_context(|| format!("cannot load the DEM {}", args.dem.display()))?;
    let geometry = *terrain.geometry();
    let max_distance_cells = match args.max_distance {
        None => f64::INFINITY,
        Some(m) if m.is_nan() || m < 0.0 => bail!("--max-distance {m} must be a number of metres >= 0"),
        Some(m) => m / geometry.cell_size,
    };
    if !(args.height.is_finite() && args.height >= 0.0) {
        bail!("--height {} must be a finite number >= 0 (metres above the ground)", args.height);
    }
    if !(args.target_height.is_finite() && args.target_height >= 0.0) {
        bail!("--target-height {} must be a finite number of metres >= 0", args.target_height);
    }
    let p = Point2::new(args.x, args.y);
    let origin = SightOrigin::standing_at(&terrain, &p, args.height).with_context(|| {
        format!(
            "cannot place the observer (the DEM covers x {} .. {}, y {} .. {})",
            geometry.origin_x,
            geometry.origin_x + geometry.cols as f64 * geometry.cell_size,
            geometry.origin_y - geometry.rows as f64 * geometry.cell_size,
            geometry.origin_y
        )
    })?;
    let req = ViewshedRequest {
        origin,
        target_height: args.target_height,
        max_distance_cells,
        window: geometry.full_window(),
    };
    let codes = compute(&terrain, &req, args.reference)?;
    write(&args.out, format, &terrain, args, &codes)?;

    let count = |v: Visibility| codes.iter().filter(|&&c| c == v.code()).count();
    eprintln!(
        "viewshed ({}): {} visible, {} hidden, {} beyond range of {} cells -> {}",
        if args.reference { "r3" } else { "sweep" },
        count(Visibility::Visible),
        count(Visibility::Hidden),
        count(Visibility::Beyond),
        codes.len(),
        args.out.display()
    );
    Ok(())
}

/// The viewshed of the whole DEM, with a progress bar for long runs.
fn compute(terrain: &Grid<f32>, req: &ViewshedRequest, reference: bool) -> anyhow::Result<Vec<u8>> {
    let g = terrain.geometry();
    let (rows, cols) = (g.rows as f64, g.cols as f64);
    let reach = req.max_distance_cells.min(rows.hypot(cols));
    let in_range = (g.len() as f64).min(std::f64::consts::PI * reach * reach);
    let mut codes = vec![0u8; g.len()];
    if reference {
        // R3 is per cell: compute in bands of rows and report each band
        let work = in_range * reach * 0.5;
        let band = (g.rows / 100).max(1);
        let bar = progress(work, g.rows as u64, "rows (r3)");
        let mut r3 = ReferenceR3::new();
        for row0 in (0..g.rows).step_by(band) {
            let rows = band.min(g.rows - row0);
            let window = CellWindow { row0, col0: 0, rows, cols: g.cols };
            let out = &mut codes[row0 * g.cols..(row0 + rows) * g.cols];
            r3.compute(terrain, &ViewshedRequest { window, ..*req }, out)?;
            bar.inc(rows as u64);
        }
        bar.finish_and_clear();
    } else {
        // one sweep over the whole DEM: a spinner while it runs
        let work = 2.0 * (rows + cols) * reach;
        let bar = progress(work, 0, "sweep");
        if !bar.is_hidden() {
            bar.enable_steady_tick(Duration::from_millis(120));
        }
        SweepViewshed::new().compute(terrain, req, &mut codes)?;
        bar.finish_and_clear();
    }
    Ok(codes)
}

/// A progress bar on stderr when `work` exceeds the threshold (hidden otherwise, and indicatif
/// draws nothing when stderr is not a terminal); `len` 0 gives a spinner.
fn progress(work: f64, len: u64, what: &str) -> ProgressBar {
    if work < PROGRESS_THRESHOLD {
        return ProgressBar::hidden();
    }
    let bar = if len == 0 { ProgressBar::new_spinner() } else { ProgressBar::new(len) };
    bar.set_draw_target(ProgressDrawTarget::stderr());
    let style = if len == 0 {
        ProgressStyle::with_template("{spinner} viewshed: {msg} {elapsed}")
    } else {
        ProgressStyle::with_template("viewshed {bar:40} {pos}/{len} {msg} {elapsed}/{duration}")
    };
    if let Ok(style) = style {
        bar.set_style(style);
    }
    bar.set_message(what.to_string());
    bar
}

/// Writes the codes in the chosen format.
fn write(path: &Path, format: OutFormat, terrain: &Grid<f32>, args: &ViewshedArgs, codes: &[u8]) -> anyhow::Result<()> {
    match format {
        OutFormat::Raw => std::fs::write(path, codes).with_context(|| format!("cannot write {}", path.display())),
        OutFormat::GeoTiff => write_geotiff_u8(path, terrain.geometry(), codes)
            .with_context(|| format!("cannot write {}", path.display())),
        OutFormat::Png => {
            let source =
                args.dem.file_name().map_or_else(|| args.dem.display().to_string(), |n| n.to_string_lossy().into());
            let scene = ViewshedScene {
                terrain,
                codes,
                observer: Point2::new(args.x, args.y),
                observer_height: args.height,
                target_height: args.target_height,
                max_distance: args.max_distance,
                source: &source,
            };
            // the error names the file already
            Ok(viewshed_picture::write_png(&scene, path)?)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_formats_follow_the_extension() {
        assert_eq!(OutFormat::of(Path::new("a.TIF")).ok(), Some(OutFormat::GeoTiff));
        assert_eq!(OutFormat::of(Path::new("a.tiff")).ok(), Some(OutFormat::GeoTiff));
        assert_eq!(OutFormat::of(Path::new("dir/a.u8")).ok(), Some(OutFormat::Raw));
        assert_eq!(OutFormat::of(Path::new("a.png")).ok(), Some(OutFormat::Png));
        let err = OutFormat::of(Path::new("a.jpg")).expect_err("jpg is not supported");
        assert!(err.to_string().contains("unsupported output format"), "{err}");
        assert!(OutFormat::of(Path::new("noext")).is_err());
    }

    #[test]
    fn short_runs_draw_no_progress() {
        assert!(progress(1e3, 10, "x").is_hidden());
    }
}
