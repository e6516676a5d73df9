//! The picture of a viewshed (`covrank viewshed --out v.png`): the terrain hillshaded in grey
//! under semi-transparent colours for the visible, hidden and beyond-range cells, the observer
//! and the maximum distance, on a north-up map with axes in metres, a scale bar, a north arrow, a
//! legend with the share of each class, and a title with the observer's position and heights.
//!
//! It shows the whole DEM, each cell a square of whole pixels (1 to 16 a side, chosen so that a
//! small DEM's longer side comes to about 600 pixels), so no cell is resampled.
//!
//! The colours are chosen to be told apart with the common colour-vision deficiencies: amber for
//! visible, indigo for hidden, a white veil beyond the range, and opaque pink where the DEM has
//! no elevation.

use std::path::Path;

use crate::contract::{Grid, GridGeometry, Point2};
use crate::figure::{self, Entry, Key, MAP_LEFT, MAP_TOP, map_chart, map_furniture, map_panel_size, pixels_per_cell};
use crate::raster::{RasterError, Rgb, RgbImage, grey, hillshade, over};
use figure::Label;

/// Visible cells: amber over the relief.
pub const VISIBLE_RGB: Rgb = [255, 196, 0];
/// Hidden cells: indigo over the relief.
pub const HIDDEN_RGB: Rgb = [40, 40, 170];
/// Cells beyond the maximum distance: a white veil over the relief.
pub const BEYOND_RGB: Rgb = [255, 255, 255];
/// Cells without an elevation (opaque).
pub const NODATA_RGB: Rgb = [255, 150, 200];
/// The observer.
pub const OBSERVER_RGB: Rgb = [220, 30, 30];
/// The opacity of the visible and hidden colours over the relief.
pub const CLASS_ALPHA: f64 = 0.5;
/// The opacity of the veil beyond the range.
pub const BEYOND_ALPHA: f64 = 0.65;

/// The viewshed codes (as `covrank viewshed` writes them).
const VISIBLE: u8 = 1;
const BEYOND: u8 = 2;

/// What the picture shows.
#[derive(Debug, Clone, Copy)]
pub struct ViewshedScene<'a> {
    /// the DEM
    pub terrain: &'a Grid<f32>,
    /// one code a cell, row-major: 1 visible, 2 beyond the maximum distance, anything else hidden
    pub codes: &'a [u8],
    /// where the observer stands, map coordinates, metres
    pub observer: Point2,
    /// eye height above the ground, metres
    pub observer_height: f64,
    /// height above each target cell's ground, metres
    pub target_height: f64,
    /// maximum horizontal distance, metres (None: unlimited)
    pub max_distance: Option<f64>,
    /// what the DEM is called in the title (its file name)
    pub source: &'a str,
}

/// Where the parts of a viewshed picture go, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewshedLayout {
    /// pixels per DEM cell (each cell is a square block)
    pub pixels_per_cell: u32,
    /// the top-left corner of the map's plotting area (cell row 0, column 0)
    pub plot_origin: (u32, u32),
    /// the top-left corner of the legend
    pub legend_origin: (u32, u32),
    /// the whole picture
    pub size: (u32, u32),
}

const PAD: u32 = 12;
const TITLE_H: u32 = 24;
const SIDE_W: u32 = 300;
/// Heights are doubled in the hillshade so that gentle relief shows through the colours.
const Z_FACTOR: f64 = 2.0;
/// The longer side of the map, about.
const MAP_PIXELS: u32 = 600;

/// The layout of the picture of a viewshed over a grid of geometry `g`.
pub fn layout(g: &GridGeometry) -> ViewshedLayout {
    let ppc = pixels_per_cell(g, MAP_PIXELS);
    let (pw, ph) = map_panel_size(g, ppc);
    let height = PAD + TITLE_H + ph.max(8 * figure::LEGEND_ROW) + PAD;
    ViewshedLayout {
        pixels_per_cell: ppc,
        plot_origin: (PAD + MAP_LEFT, PAD + TITLE_H + MAP_TOP),
        legend_origin: (PAD + pw + 8, PAD + TITLE_H + MAP_TOP),
        size: (PAD + pw + 8 + SIDE_W + PAD, height),
    }
}

/// The colour of a cell: its class over the relief (`shade` from [`hillshade`]); a cell without
/// an elevation is [`NODATA_RGB`].
pub fn cell_colour(code: u8, shade: f64, elevation: f32) -> Rgb {
    if !elevation.is_finite() {
        return NODATA_RGB;
    }
    let base = grey(shade);
    match code {
        VISIBLE => over(base, VISIBLE_RGB, CLASS_ALPHA),
        BEYOND => over(base, BEYOND_RGB, BEYOND_ALPHA),
        _ => over(base, HIDDEN_RGB, CLASS_ALPHA),
    }
}

fn metres(v: f64) -> String {
    let s = format!("{v:.1}");
    s.strip_suffix(".0").map_or(s.clone(), str::to_string)
}

/// The title lines.
fn titles(scene: &ViewshedScene<'_>) -> (String, String) {
    let max = scene.max_distance.map_or("unlimited".to_string(), |d| format!("{} m", metres(d)));
    (
        format!(
            "Viewshed of {} from x = {} m, y = {} m",
            scene.source,
            metres(scene.observer.x),
            metres(scene.observer.y)
        ),
        format!(
            "observer {} m and targets {} m above the ground; maximum distance {max}",
            metres(scene.observer_height),
            metres(scene.target_height)
        ),
    )
}

/// Draws the picture of a viewshed.
pub fn render(scene: &ViewshedScene<'_>, path: &Path) -> Result<RgbImage, RasterError> {
    let t = scene.terrain;
    let g = *t.geometry();
    if scene.codes.len() != g.len() {
        return Err(RasterError::Size {
            path: path.display().to_string(),
            expected: g.len(),
            found: scene.codes.len(),
        });
    }
    let lay = layout(&g);
    let shade = hillshade(t, Z_FACTOR);
    let count = |f: &dyn Fn(usize) -> bool| (0..g.len()).filter(|&i| f(i)).count();
    let known = |i: usize| t.data()[i].is_finite();
    let visible = count(&|i| known(i) && scene.codes[i] == VISIBLE);
    let beyond = count(&|i| known(i) && scene.codes[i] == BEYOND);
    let nodata = count(&|i| !known(i));
    let hidden = g.len() - visible - beyond - nodata;
    let cell_area = g.cell_size * g.cell_size;
    let share = |n: usize| {
        let pct = 100.0 * n as f64 / g.len().max(1) as f64;
        let area = n as f64 * cell_area;
        let area = if area >= 1e6 {
            format!("{:.2} km\u{00b2}", area / 1e6)
        } else if area >= 1e4 {
            format!("{:.2} ha", area / 1e4)
        } else {
            format!("{area:.0} m\u{00b2}")
        };
        format!("{pct:.1} %, {area}")
    };
    let probe = 0.7;
    let mut entries = vec![
        Entry::new(Key::Swatch(cell_colour(VISIBLE, probe, 0.0)), format!("visible: {}", share(visible))),
        Entry::new(Key::Swatch(cell_colour(0, probe, 0.0)), format!("hidden: {}", share(hidden))),
    ];
    if scene.max_distance.is_some() || beyond > 0 {
        entries
            .push(Entry::new(Key::Swatch(cell_colour(BEYOND, probe, 0.0)), format!("beyond range: {}", share(beyond))));
    }
    if nodata > 0 {
        entries.push(Entry::new(Key::Swatch(NODATA_RGB), format!("no elevation: {}", share(nodata))));
    }
    entries.push(Entry::new(Key::Observer(OBSERVER_RGB), "observer"));
    if let Some(d) = scene.max_distance.filter(|d| d.is_finite()) {
        entries.push(Entry::new(Key::Circle(OBSERVER_RGB), format!("maximum distance, {} m", metres(d))));
    }
    let notes = [
        format!("{} \u{00d7} {} cells of {} m", g.cols, g.rows, metres(g.cell_size)),
        "relief: hillshade, heights \u{00d7} 2,".to_string(),
        "sun from the north-west".to_string(),
    ];
    let (line1, line2) = titles(scene);
    let (w, h) = lay.size;
    figure::render(w, h, path, |root| {
        figure::write(root, &line1, Label::new(18.0), (PAD as i32, PAD as i32))?;
        figure::write(root, &line2, Label::new(14.0), (PAD as i32, PAD as i32 + 26))?;
        let panel = root.clone().shrink((PAD as i32, (PAD + TITLE_H) as i32), map_panel_size(&g, lay.pixels_per_cell));
        let mut chart = map_chart(&panel, &g, "")?;
        figure::draw_raster(&mut chart, |pw, ph| {
            RgbImage::of_grid(t, pw, ph, |i, z| cell_colour(scene.codes[i], shade[i], z))
        })?;
        let o = figure::px(&chart, &scene.observer);
        if let Some(d) = scene.max_distance.filter(|d| d.is_finite() && *d > 0.0) {
            let r = d / g.cell_size * f64::from(lay.pixels_per_cell);
            figure::dashed_circle(root, o, r, OBSERVER_RGB)?;
        }
        figure::observer(root, o, OBSERVER_RGB)?;
        map_furniture(root, &chart, &g, &[o])?;
        let (lx, ly) = (lay.legend_origin.0 as i32, lay.legend_origin.1 as i32);
        let used = figure::legend(root, (lx, ly), 0, None, &entries)?;
        for (k, note) in notes.iter().enumerate() {
            figure::write(root, note, Label::new(13.0), (lx, ly + used as i32 + 12 + 18 * k as i32))?;
        }
        Ok(())
    })
}

/// Writes the picture of a viewshed as a PNG.
pub fn write_png(scene: &ViewshedScene<'_>, path: &Path) -> Result<(), RasterError> {
    render(scene, path)?.write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 40 x 30 flat grid: the west half visible, the east half hidden, the last rows beyond the
    /// range, one cell without elevation.
    fn scene_grid() -> (Grid<f32>, Vec<u8>) {
        let g = GridGeometry::new(30, 40, 2.0, 1000.0, 2060.0).expect("geometry");
        let mut t = Grid::filled(g, 50.0f32);
        t.set(5, 35, f32::NAN);
        let codes = (0..g.len())
            .map(|i| {
                let (r, c) = (i / 40, i % 40);
                if r >= 25 {
                    BEYOND
                } else if c < 20 {
                    VISIBLE
                } else {
                    0
                }
            })
            .collect();
        (t, codes)
    }

    #[test]
    fn cells_take_the_colours_of_their_class_over_the_relief() {
        let (t, codes) = scene_grid();
        let scene = ViewshedScene {
            terrain: &t,
            codes: &codes,
            observer: Point2::new(1031.0, 2029.0),
            observer_height: 1.5,
            target_height: 0.0,
            max_distance: Some(50.0),
            source: "flat.tif",
        };
        let img = render(&scene, Path::new("flat.png")).expect("rendered");
        let lay = layout(t.geometry());
        assert_eq!((img.width(), img.height()), lay.size);
        assert_eq!(lay.pixels_per_cell, 15);
        let flat = 45f64.to_radians().sin();
        let at = |r: u32, c: u32| {
            let p = lay.pixels_per_cell;
            img.get(lay.plot_origin.0 + c * p + p / 2, lay.plot_origin.1 + r * p + p / 2).expect("inside")
        };
        assert_eq!(at(12, 3), over(grey(flat), VISIBLE_RGB, CLASS_ALPHA));
        assert_eq!(at(12, 30), over(grey(flat), HIDDEN_RGB, CLASS_ALPHA));
        assert_eq!(at(26, 30), over(grey(flat), BEYOND_RGB, BEYOND_ALPHA));
        assert_eq!(at(5, 35), NODATA_RGB);
        // visible reads warm, hidden cool, on any relief
        for s in [0.0, 0.5, 1.0, f64::NAN] {
            let (v, h) = (cell_colour(VISIBLE, s, 1.0), cell_colour(0, s, 1.0));
            assert!(v[0] > v[2] + 60 && h[2] > h[0] + 60, "shade {s}: {v:?} {h:?}");
        }
        // the observer is drawn on its cell (row 15, column 15)
        assert_eq!(at(15, 15), OBSERVER_RGB);
        // the legend: its swatches in the class colours, in the column right of the map
        let (lx, ly) = lay.legend_origin;
        let swatch = |row: u32| img.get(lx + 13, ly + row * figure::LEGEND_ROW + figure::LEGEND_ROW / 2);
        assert_eq!(swatch(0), Some(cell_colour(VISIBLE, 0.7, 0.0)));
        assert_eq!(swatch(1), Some(cell_colour(0, 0.7, 0.0)));
        assert_eq!(swatch(2), Some(cell_colour(BEYOND, 0.7, 0.0)));
        assert_eq!(swatch(3), Some(NODATA_RGB));
        // and its labels are written beside them
        let dark = (ly..ly + 4 * figure::LEGEND_ROW)
            .flat_map(|y| (lx + 32..lx + 200).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get(x, y).is_some_and(|c| c[0] < 90))
            .count();
        assert!(dark > 200, "{dark} dark label pixels");
    }

    #[test]
    fn the_title_states_the_observer_and_the_heights() {
        let (t, codes) = scene_grid();
        let mut scene = ViewshedScene {
            terrain: &t,
            codes: &codes,
            observer: Point2::new(275.0, 295.5),
            observer_height: 1.5,
            target_height: 0.0,
            max_distance: None,
            source: "dem.tif",
        };
        let (a, b) = titles(&scene);
        assert_eq!(a, "Viewshed of dem.tif from x = 275 m, y = 295.5 m");
        assert_eq!(b, "observer 1.5 m and targets 0 m above the ground; maximum distance unlimited");
        scene.max_distance = Some(120.0);
        assert!(titles(&scene).1.ends_with("maximum distance 120 m"));
    }

    #[test]
    fn codes_of_another_grid_are_refused() {
        let (t, codes) = scene_grid();
        let scene = ViewshedScene {
            terrain: &t,
            codes: &codes[1..],
            observer: Point2::new(1030.0, 2030.0),
            observer_height: 1.5,
            target_height: 0.0,
            max_distance: None,
            source: "flat.tif",
        };
        let err = render(&scene, Path::new("x.png")).expect_err("refused");
        assert!(err.to_string().contains("1199 viewshed codes for a grid of 1200 cells"), "{err}");
    }
}
