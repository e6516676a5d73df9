//! `covrank viewshed`: the visibility of every DEM cell from one observer, written as a GeoTIFF,
//! raw bytes or a picture.
//!
//! Values (GeoTIFF and `.u8`), as `gdal_viewshed` writes them and with its option names:
//! `--visible-value` (default 1), `--hidden-value` (0), `--out-of-range-value` (2, beyond
//! `--max-distance`), and `--nodata` (255) for cells of unknown elevation, which the GeoTIFF tags
//! as its nodata (`GDAL_NODATA`). The GeoTIFF keeps the DEM's geotransform and, for a GeoTIFF
//! DEM, its CRS (the GeoKeys, copied). The observer stands at map point (x, y) on the elevation
//! of the DEM cell containing it, its eye `--height` metres above that; targets are cell centres
//! at their elevation plus `--target-height`. The DEM's own resolution; `--reference` uses the
//! exact R3 definition instead of the production sweep.
//!
//! Terrain is flat (no curvature) unless `--body` or `--body-radius` is given; then every height
//! is lowered by d^2 (1 - k) / 2R at horizontal distance d from the observer, with refraction
//! coefficient k (`--refraction`, default the body's: Earth 0.14286, Mars and Moon 0), as GRASS
//! `r.viewshed` does; `--curvature-coefficient` gives GDAL's `-cc`, which is 1 - k (Earth
//! 0.85714), instead. See [`Curvature`] for the radii and the definitions.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use covrank_component::engine::Threads;
use covrank_component::engine::grid::{CellWindow, Grid};
use covrank_component::engine::math::Point2;
use covrank_component::engine::terrain::geotiff::{WriteOptions, write_geotiff_u8_opts};
use covrank_component::engine::terrain::{Body, Curvature, GeoTiffCrs, load_dem_with_crs};
use covrank_component::engine::visibility::{
    ProductionViewshed, ReferenceR3, SightOrigin, Viewshed, ViewshedRequest, Visibility,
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
    /// value written for visible cells (.tif and .u8)
    #[arg(long, default_value_t = 1)]
    pub visible_value: u8,
    /// value written for cells hidden from the observer (.tif and .u8)
    #[arg(long, default_value_t = 0)]
    pub hidden_value: u8,
    /// value written for cells beyond --max-distance (.tif and .u8)
    #[arg(long, default_value_t = 2)]
    pub out_of_range_value: u8,
    /// value written for cells of unknown elevation, tagged as the GeoTIFF's nodata; must differ
    /// from the other three
    #[arg(long, default_value_t = 255)]
    pub nodata: u8,
    /// the body whose curvature the terrain follows (default: flat terrain); its radius and
    /// refraction: earth 6 378 137 m, k 0.14286; mars 3 389 500 m, k 0; moon 1 737 400 m, k 0
    #[arg(long, value_enum)]
    pub body: Option<BodyArg>,
    /// radius of the body, metres (a body of its own, or overriding --body's)
    #[arg(long)]
    pub body_radius: Option<f64>,
    /// refraction coefficient k: heights are lowered by d^2 (1 - k) / 2R (default: the body's;
    /// needs --body or --body-radius)
    #[arg(long, allow_hyphen_values = true, conflicts_with = "curvature_coefficient")]
    pub refraction: Option<f64>,
    /// GDAL's curvature coefficient (-cc), 1 - k: heights are lowered by cc d^2 / 2R (Earth's
    /// default 0.85714; needs --body or --body-radius)
    #[arg(long, allow_hyphen_values = true)]
    pub curvature_coefficient: Option<f64>,
}

/// `--body`
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BodyArg {
    /// R 6 378 137 m (WGS 84 semi-major axis, as GDAL), refraction 0.14286
    Earth,
    /// R 3 389 500 m, refraction 0
    Mars,
    /// R 1 737 400 m, refraction 0
    Moon,
}

impl ViewshedArgs {
    /// The curvature to apply, None for flat terrain.
    fn curvature(&self) -> anyhow::Result<Option<Curvature>> {
        let body = self.body.map(|b| match b {
            BodyArg::Earth => Body::Earth,
            BodyArg::Mars => Body::Mars,
            BodyArg::Moon => Body::Moon,
        });
        let radius = match (self.body_radius, body) {
            (Some(r), _) => r,
            (None, Some(b)) => b.radius(),
            (None, None) => {
                if self.refraction.is_some() || self.curvature_coefficient.is_some() {
                    bail!(
                        "--refraction and --curvature-coefficient need --body or --body-radius (terrain is flat otherwise)"
                    );
                }
                return Ok(None);
            }
        };
        let refraction = match (self.refraction, self.curvature_coefficient) {
            (Some(k), _) => k,
            (None, Some(cc)) => 1.0 - cc,
            (None, None) => body.map_or(0.0, Body::refraction),
        };
        Ok(Some(Curvature::new(radius, refraction)?))
    }

    /// The output values, checked: nodata must differ from the three visibility values.
    fn values(&self) -> anyhow::Result<Values> {
        let v = Values {
            visible: self.visible_value,
            hidden: self.hidden_value,
            out_of_range: self.out_of_range_value,
            nodata: self.nodata,
        };
        for (name, value) in
            [("--visible-value", v.visible), ("--hidden-value", v.hidden), ("--out-of-range-value", v.out_of_range)]
        {
            if value == v.nodata {
                bail!("--nodata {} equals {name} {value}: nodata must differ from the visibility values", v.nodata);
            }
        }
        Ok(v)
    }
}

/// What the GeoTIFF and raw outputs hold for each class of cell.
#[derive(Debug, Clone, Copy)]
struct Values {
    visible: u8,
    hidden: u8,
    out_of_range: u8,
    nodata: u8,
}

impl Values {
    /// The output value of each cell: nodata where the DEM is unknown, else by visibility code.
    fn apply(&self, terrain: &Grid<f32>, codes: &[u8]) -> Vec<u8> {
        codes
            .iter()
            .zip(terrain.data())
            .map(|(&code, z)| match code {
                _ if z.is_nan() => self.nodata,
                c if c == Visibility::Visible.code() => self.visible,
                c if c == Visibility::Beyond.code() => self.out_of_range,
                _ => self.hidden,
            })
            .collect()
    }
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
    let values = args.values()?;
    let curvature = args.curvature()?;
    let (terrain, crs) = load_dem_with_crs(&args.dem).context("cannot load the DEM")?; // the error names the file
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
    // the observer stands on the DEM as it is; every other height drops with its distance
    let codes = match curvature {
        Some(c) => compute(&c.lowered(&terrain, &p), &req, args.reference)?,
        None => compute(&terrain, &req, args.reference)?,
    };
    let output = Output { format, values, crs: &crs };
    write(&args.out, &output, &terrain, args, &codes)?;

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
        // one sweep over the whole DEM on every core (its sectors; the same answers as one
        // thread): a spinner while it runs
        let work = 2.0 * (rows + cols) * reach;
        let bar = progress(work, 0, "sweep");
        if !bar.is_hidden() {
            bar.enable_steady_tick(Duration::from_millis(120));
        }
        ProductionViewshed::with_threads(Threads::All).compute(terrain, req, &mut codes)?;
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

/// How the output is written: its format, values and CRS.
#[derive(Debug)]
struct Output<'a> {
    format: OutFormat,
    values: Values,
    crs: &'a GeoTiffCrs,
}

/// Writes the codes in the chosen format (the GeoTIFF and raw bytes in the chosen values, the
/// picture from the codes).
fn write(
    path: &Path,
    output: &Output<'_>,
    terrain: &Grid<f32>,
    args: &ViewshedArgs,
    codes: &[u8],
) -> anyhow::Result<()> {
    match output.format {
        OutFormat::Raw => std::fs::write(path, output.values.apply(terrain, codes))
            .with_context(|| format!("cannot write {}", path.display())),
        OutFormat::GeoTiff => {
            let options = WriteOptions { crs: output.crs.clone(), ..WriteOptions::default() };
            let values = output.values.apply(terrain, codes);
            write_geotiff_u8_opts(path, terrain.geometry(), &values, Some(output.values.nodata), &options)
                .with_context(|| format!("cannot write {}", path.display()))
        }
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
