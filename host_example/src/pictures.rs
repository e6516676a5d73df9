//! The demo's pictures, in the spirit of the paper's Figs. 4-9: terrain (a priori and true),
//! priorities, executed and pending coverage matrices with observation markers and the traverse
//! path, and a plan timeline with the energy, data and score curves.
//!
//! Every map has axes in metres (x east, y north), a scale bar, a north arrow, a colour bar with
//! the unit of its values and a legend of its markers ([`crate::figure`]). The coverage values
//! are the engine's per-cell quality x priority, in [0, 1]; a coverage score is their sum over
//! the cells of the working grid.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use plotters::prelude::*;

use crate::contract::{Grid, GridGeometry, ObsState, Point2};
use crate::figure::{
    self, Area, COLOUR_BAR_H, DrawResult, Entry, Key, LEGEND_ROW, MAP_LEFT, MapChart, MapCoord, colour_bar, map_chart,
    map_furniture, map_panel_size, pixels_per_cell, rgb,
};
use crate::plan::Step;
use crate::raster::{RasterError, Rgb, RgbImage, colors, finite_range, heat, hillshade, mix, sand, viridis};
use crate::rover::Outcome;
use crate::run::{MissionLog, Snapshot};
use crate::site::Site;

/// Room around the panels, pixels.
const PAD: u32 = 12;
/// Space between two panels, pixels.
const GAP: u32 = 16;
/// The longer side of a map's plotting area, about.
const MAP_PIXELS: u32 = 512;
/// Heights are exaggerated this much in the hillshade so that rocks show.
const Z_FACTOR: f64 = 3.0;
/// The unit of coverage values, as the colour bars say it.
const COVERAGE_UNIT: &str = "coverage: quality \u{00d7} priority per cell (0 to 1)";

fn shaded(c: Rgb, shade: f64) -> Rgb {
    let s = if shade.is_nan() { 0.5 } else { 0.2 + 0.8 * shade };
    [0, 1, 2].map(|i| (c[i] as f64 * s).round().clamp(0.0, 255.0) as u8)
}

fn state_color(s: Option<ObsState>) -> Rgb {
    match s {
        Some(ObsState::Executed) => colors::GREEN,
        Some(ObsState::Pending) => colors::YELLOW,
        Some(ObsState::Committed) => colors::ORANGE,
        _ => colors::WHITE,
    }
}

/// Legend entries of the observation states.
fn state_entries() -> Vec<Entry> {
    vec![
        Entry::new(Key::Swatch(colors::WHITE), "requested"),
        Entry::new(Key::Swatch(colors::YELLOW), "pending (in the plan)"),
        Entry::new(Key::Swatch(colors::ORANGE), "committed"),
        Entry::new(Key::Swatch(colors::GREEN), "executed"),
    ]
}

/// Legend entries of the marker shapes (ring: panorama; wedge: pointed, along its azimuth and as
/// wide as its field of view), naming the site's instruments, in `color`.
fn shape_entries(site: &Site, color: Rgb) -> Vec<Entry> {
    let names = |pano: bool| {
        let v: Vec<&str> =
            site.instruments.iter().filter(|i| (i.fov_deg >= 360.0) == pano).map(|i| i.name.as_str()).collect();
        v.join(", ")
    };
    let mut out = Vec::new();
    let (pano, pointed) = (names(true), names(false));
    if !pano.is_empty() {
        out.push(Entry::new(Key::Ring(color), format!("panorama ({pano})")));
    }
    if !pointed.is_empty() {
        out.push(Entry::new(Key::Wedge(color), format!("pointed, azimuth and field of view ({pointed})")));
    }
    out.push(Entry::new(Key::Square(colors::CYAN), "start"));
    out
}

/// Draws every candidate: a ring for a panorama, a wedge for a pointing, in the colour of its
/// state; returns where they are (the scale bar and north arrow keep clear of them).
fn markers(
    root: &Area<'_>,
    chart: &MapChart<'_, '_>,
    site: &Site,
    state: &dyn Fn(u32) -> Option<ObsState>,
) -> DrawResult<Vec<(i32, i32)>> {
    let mut at = Vec::with_capacity(site.candidates.len() + 1);
    for c in &site.candidates {
        let fov = site.instruments.get(c.spec.instrument as usize).map_or(360.0, |i| i.fov_deg);
        let p = figure::px(chart, &c.position());
        at.push(p);
        let color = state_color(state(c.id()));
        if fov >= 360.0 {
            figure::ring(root, p, 5, color)?;
        } else {
            figure::wedge(root, p, 18.0, c.spec.azimuth_deg, fov.max(8.0), color)?;
        }
    }
    let start = figure::px(chart, &site.mission.start());
    at.push(start);
    figure::square(root, start, 5, colors::CYAN)?;
    Ok(at)
}

/// The layout of a figure of `n` map panels side by side over a legend region.
struct Panels {
    panel: (u32, u32),
    n: u32,
}

impl Panels {
    fn new(g: &GridGeometry, n: u32) -> Self {
        Self { panel: map_panel_size(g, pixels_per_cell(g, MAP_PIXELS)), n }
    }
    fn width(&self) -> u32 {
        2 * PAD + self.n * self.panel.0 + (self.n - 1) * GAP
    }
    /// The top-left corner of panel `k`.
    fn corner(&self, k: u32) -> (i32, i32) {
        ((PAD + k * (self.panel.0 + GAP)) as i32, PAD as i32)
    }
    fn area<'b>(&self, root: &Area<'b>, k: u32) -> Area<'b> {
        root.clone().shrink(self.corner(k), self.panel)
    }
    /// Where the legend region below panel `k` starts, and how wide it is.
    fn below(&self, k: u32) -> ((i32, i32), u32) {
        let (x, y) = self.corner(k);
        ((x + MAP_LEFT as i32, y + self.panel.1 as i32), self.panel.0 - MAP_LEFT - 8)
    }
    fn figure_height(&self, legend_h: u32) -> u32 {
        PAD + self.panel.1 + legend_h + PAD
    }
}

fn draw_terrain(chart: &mut MapChart<'_, '_>, t: &Grid<f32>, range: (f64, f64)) -> DrawResult {
    let hs = hillshade(t, Z_FACTOR);
    let (lo, hi) = range;
    figure::draw_raster(chart, |w, h| {
        RgbImage::of_grid(t, w, h, |i, v| shaded(sand((v as f64 - lo) / (hi - lo).max(1e-9)), hs[i]))
    })
}

/// Fig. 4/5: the a priori map and the true terrain, hillshaded, with the candidate observations.
pub fn terrain_figure(site: &Site, path: &Path) -> Result<(), RasterError> {
    let g = *site.truth.geometry();
    let layout = Panels::new(&g, 2);
    let range = finite_range(site.truth.data().iter().chain(site.a_priori.data()).map(|&v| v as f64));
    let shapes = shape_entries(site, colors::WHITE);
    let title = format!("{} candidate observations:", site.candidates.len());
    let (_, avail) = layout.below(1);
    let legend_h = COLOUR_BAR_H.max(figure::legend_height(avail, Some(&title), &shapes)? + 8);
    figure::save(path, layout.width(), layout.figure_height(legend_h), |root| {
        for (k, (t, name)) in
            [(&site.a_priori, "A priori map (smoothed, without the small rocks)"), (&site.truth, "True terrain")]
                .into_iter()
                .enumerate()
        {
            let area = layout.area(root, k as u32);
            let mut chart = map_chart(&area, &g, name)?;
            draw_terrain(&mut chart, t, range)?;
            let avoid = markers(root, &chart, site, &|_| Some(ObsState::Requested))?;
            map_furniture(root, &chart, &g, &avoid)?;
        }
        let (at, w) = layout.below(0);
        colour_bar(root, at, w.min(360), range, &|e| shaded(sand(e), 0.7), "elevation, m")?;
        let (at, w) = layout.below(1);
        figure::legend(root, (at.0, at.1 + 8), w, Some(&title), &shapes)?;
        Ok(())
    })
}

/// Fig. 6: the scientists' priorities with the candidate observations.
pub fn priority_figure(site: &Site, path: &Path) -> Result<(), RasterError> {
    let g = *site.priority.geometry();
    let layout = Panels::new(&g, 1);
    let shapes = shape_entries(site, colors::WHITE);
    let (_, avail) = layout.below(0);
    let legend_h = COLOUR_BAR_H + figure::legend_height(avail, None, &shapes)? + 8;
    figure::save(path, layout.width(), layout.figure_height(legend_h), |root| {
        let area = layout.area(root, 0);
        let mut chart = map_chart(&area, &g, "Science priority")?;
        let hs = hillshade(&site.a_priori, Z_FACTOR);
        figure::draw_raster(&mut chart, |w, h| {
            RgbImage::of_grid(&site.priority, w, h, |i, v| mix(heat(v as f64), shaded(heat(v as f64), hs[i]), 0.4))
        })?;
        let avoid = markers(root, &chart, site, &|_| Some(ObsState::Requested))?;
        map_furniture(root, &chart, &g, &avoid)?;
        let (at, w) = layout.below(0);
        colour_bar(root, at, w.min(360), (0.0, 1.0), &heat, "priority weight (0 to 1)")?;
        figure::legend(root, (at.0, at.1 + COLOUR_BAR_H as i32 + 4), w, None, &shapes)?;
        Ok(())
    })
}

fn draw_coverage(chart: &mut MapChart<'_, '_>, site: &Site, m: &Grid<f32>) -> DrawResult {
    let hs = hillshade(&site.a_priori, Z_FACTOR);
    figure::draw_raster(chart, |w, h| {
        RgbImage::of_grid(m, w, h, |i, v| {
            if v > 0.0 {
                mix(viridis(v as f64), shaded(viridis(v as f64), hs[i]), 0.35)
            } else {
                shaded(colors::LIGHT, hs[i])
            }
        })
    })
}

fn to_px(chart: &MapChart<'_, '_>, pts: &[Point2]) -> Vec<(i32, i32)> {
    pts.iter().map(|p| figure::px(chart, p)).collect()
}

/// The colour bar of coverage values, with a swatch for "not covered".
fn coverage_bar(root: &Area<'_>, at: (i32, i32), w: u32) -> DrawResult {
    colour_bar(root, at, w.min(360), (0.0, 1.0), &viridis, COVERAGE_UNIT)
}

/// Fig. 9: the executed and pending coverage matrices at one moment, with the path driven so far,
/// the planned route through the pending observations, and every observation in its state.
pub fn coverage_figure(site: &Site, snap: &Snapshot, driven_path: &[Point2], path: &Path) -> Result<(), RasterError> {
    let g = *snap.executed.geometry();
    let layout = Panels::new(&g, 2);
    let mut entries = state_entries();
    entries.extend(shape_entries(site, colors::WHITE));
    entries.extend([
        Entry::new(Key::Disc(colors::MAGENTA), "rover"),
        Entry::new(Key::Line(colors::RED), "driven"),
        Entry::new(Key::Dashed(colors::BLUE), "planned route"),
    ]);
    let (_, avail) = layout.below(1);
    let not_covered = [Entry::new(Key::Swatch(shaded(colors::LIGHT, 0.7)), "not covered (shaded relief)")];
    let legend_h = (COLOUR_BAR_H + LEGEND_ROW + 8).max(figure::legend_height(avail, None, &entries)? + 8);
    let states: BTreeMap<u32, ObsState> = snap.states.iter().copied().collect();
    let t = snap.time_s / 60.0;
    figure::save(path, layout.width(), layout.figure_height(legend_h), |root| {
        let titles =
            [format!("Executed coverage E at T+{t:.0} min"), "Pending coverage P (E and the plan)".to_string()];
        for (k, (m, title)) in [&snap.executed, &snap.pending].into_iter().zip(titles).enumerate() {
            let area = layout.area(root, k as u32);
            let mut chart = map_chart(&area, &g, &title)?;
            draw_coverage(&mut chart, site, m)?;
            let driven = to_px(&chart, driven_path);
            figure::path(root, &driven, colors::RED, 2)?;
            let mut route = vec![snap.position];
            route.extend(snap.planned_path.iter().copied());
            let route = to_px(&chart, &route);
            figure::dashed(root, &route, colors::BLUE, 2, 6.0)?;
            let mut avoid = markers(root, &chart, site, &|id| states.get(&id).copied())?;
            figure::disc(root, figure::px(&chart, &snap.position), 4, colors::MAGENTA)?;
            avoid.extend(driven.into_iter().chain(route));
            map_furniture(root, &chart, &g, &avoid)?;
        }
        let (at, w) = layout.below(0);
        coverage_bar(root, at, w)?;
        figure::legend(root, (at.0, at.1 + COLOUR_BAR_H as i32 + 4), w, None, &not_covered)?;
        let (at, w) = layout.below(1);
        figure::legend(root, (at.0, at.1 + 8), w, None, &entries)?;
        Ok(())
    })
}

/// Fig. 8: the final executed coverage with the whole traverse and the executed observations in
/// execution order.
pub fn final_figure(site: &Site, log: &MissionLog, path: &Path) -> Result<(), RasterError> {
    let Some(last) = &log.last else { return Ok(()) };
    let g = *last.executed.geometry();
    let layout = Panels::new(&g, 1);
    let mut entries = vec![
        Entry::new(Key::Swatch(colors::GREEN), "executed (number: order)"),
        Entry::new(Key::Swatch(colors::WHITE), "not executed"),
    ];
    entries.extend(shape_entries(site, colors::WHITE));
    entries.push(Entry::new(Key::Line(colors::RED), format!("driven, {:.0} m", log.distance_m)));
    entries.push(Entry::new(Key::Swatch(shaded(colors::LIGHT, 0.7)), "not covered"));
    let (_, avail) = layout.below(0);
    let legend_h = COLOUR_BAR_H + figure::legend_height(avail, None, &entries)? + 8;
    let executed: BTreeSet<u32> = log.executed.iter().copied().collect();
    let title = format!("Executed coverage: {} observations, score {:.0}", log.executed.len(), log.executed_score);
    figure::save(path, layout.width(), layout.figure_height(legend_h), |root| {
        let area = layout.area(root, 0);
        let mut chart = map_chart(&area, &g, &title)?;
        draw_coverage(&mut chart, site, &last.executed)?;
        let driven = to_px(&chart, &log.path);
        figure::path(root, &driven, colors::RED, 2)?;
        let mut avoid = markers(root, &chart, site, &|id| {
            Some(if executed.contains(&id) { ObsState::Executed } else { ObsState::Requested })
        })?;
        avoid.extend(driven);
        let style = figure::Label::new(12.0);
        for (k, id) in log.executed.iter().enumerate() {
            if let Some(c) = site.candidates.iter().find(|c| c.id() == *id) {
                let (x, y) = figure::px(&chart, &c.position());
                let label = format!("{}", k + 1);
                let (tw, _) = figure::text_size(&label, style.size)?;
                let (x0, y0) = (x + 7, y - 19);
                root.draw(&Rectangle::new([(x0, y0), (x0 + tw as i32 + 5, y0 + 15)], WHITE.mix(0.9).filled()))?;
                root.draw(&Rectangle::new([(x0, y0), (x0 + tw as i32 + 5, y0 + 15)], BLACK.stroke_width(1)))?;
                figure::write(root, &label, style, (x0 + 3, y0 + 1))?;
            }
        }
        map_furniture(root, &chart, &g, &avoid)?;
        let (at, w) = layout.below(0);
        coverage_bar(root, at, w)?;
        figure::legend(root, (at.0, at.1 + COLOUR_BAR_H as i32 + 4), w, None, &entries)?;
        Ok(())
    })
}

fn step_color(s: &Step) -> Rgb {
    match s {
        Step::Traverse { .. } => colors::BLUE,
        Step::Observe { .. } => colors::GREEN,
        Step::Charge { .. } => colors::YELLOW,
    }
}

/// A chart over mission time.
type TimeChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, MapCoord>;

const PLOT_LEFT: u32 = 84;
const PLOT_RIGHT: u32 = 24;
const PLOT_TOP: u32 = 26;

/// A chart over mission time on `area` with its title and legend on the first line; the time
/// axis is labelled when `time_axis` (the lowest chart).
#[allow(clippy::too_many_arguments)]
fn time_chart<'a, 'b>(
    area: &'a Area<'b>,
    t_max: f64,
    y: figure::Ticked,
    y_desc: &str,
    title: &str,
    entries: &[Entry],
    time_axis: bool,
) -> DrawResult<TimeChart<'a, 'b>> {
    let (w, _) = area.dim_in_pixel();
    let xa = figure::Ticked::with_ticks(
        0.0,
        t_max,
        figure::time_ticks(t_max, (w.saturating_sub(PLOT_LEFT + PLOT_RIGHT) / 70) as usize),
    );
    figure::write(area, title, figure::Label::new(15.0).at(0.0, 0.5), (PLOT_LEFT as i32, 11))?;
    let tw = figure::text_size(title, 15.0)?.0;
    figure::legend(
        area,
        ((PLOT_LEFT + tw + 28) as i32, 0),
        w.saturating_sub(PLOT_LEFT + tw + 28 + PLOT_RIGHT),
        None,
        entries,
    )?;
    let mut chart = ChartBuilder::on(area)
        .margin_top(PLOT_TOP)
        .margin_right(PLOT_RIGHT)
        .x_label_area_size(if time_axis { 46 } else { 26 })
        .y_label_area_size(PLOT_LEFT)
        .build_cartesian_2d(xa.clone(), y.clone())?;
    figure::axes(area, &mut chart, Some([225, 225, 225]))?;
    let x_title = if time_axis { "mission time, h:mm" } else { "" };
    label_time_axes(area, &chart, &xa, x_title)?;
    figure::label_axes(area, &chart, None, Some((&y, y_desc)))?;
    Ok(chart)
}

/// Time tick labels (h:mm) under a chart, and the axis title when given.
fn label_time_axes(area: &Area<'_>, chart: &TimeChart<'_, '_>, xa: &figure::Ticked, title: &str) -> DrawResult {
    let (bx, by) = area.get_base_pixel();
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let bottom = chart.backend_coord(&(xr.start, yr.start)).1;
    for &t in xa.ticks() {
        let (px, _) = chart.backend_coord(&(t, yr.start));
        figure::write(
            area,
            &figure::clock_label(t),
            figure::Label::new(13.0).at(0.5, 0.0),
            (px - bx, bottom - by + 7),
        )?;
    }
    if !title.is_empty() {
        let (l, r) = (chart.backend_coord(&(xr.start, yr.start)).0, chart.backend_coord(&(xr.end, yr.start)).0);
        figure::write(area, title, figure::Label::new(14.0).at(0.5, 0.0), ((l + r) / 2 - bx, bottom - by + 24))?;
    }
    Ok(())
}

fn line(pts: Vec<(f64, f64)>, c: Rgb, width: u32) -> LineSeries<BitMapBackend<'static>, (f64, f64)> {
    LineSeries::new(pts, rgb(c).stroke_width(width))
}

fn level(t_max: f64, v: f64, c: Rgb) -> DashedLineSeries<std::vec::IntoIter<(f64, f64)>, i32> {
    DashedLineSeries::new(vec![(0.0, v), (t_max, v)], 6, 5, rgb(c).stroke_width(2))
}

/// The plan timeline: executed activities and the first plan as bars over time, then the battery
/// (measured, first-plan projection, reserve), the solar input, the data volume and the scores.
pub fn timeline_figure(site: &Site, log: &MissionLog, path: &Path) -> Result<(), RasterError> {
    let m = &site.mission;
    let t_max = m.duration_s;
    let (w, h) = (1000u32, 1000u32);
    figure::save(path, w, h, |root| {
        figure::write(root, "Plan timeline", figure::Label::new(19.0), (PAD as i32, 8))?;
        let body = root.clone().margin(38, 4, 4, 4);
        let rows = body.split_by_breakpoints([] as [i32; 0], [130, 330, 510, 690]);
        // lanes: what was executed and what the first plan intended
        {
            let entries = [
                Entry::new(Key::Swatch(colors::BLUE), "traverse"),
                Entry::new(Key::Swatch(colors::GREEN), "observe"),
                Entry::new(Key::Swatch(colors::YELLOW), "charge or idle"),
                Entry::new(Key::Swatch(colors::RED), "aborted"),
            ];
            let y = figure::Ticked::with_ticks(0.0, 2.0, Vec::new());
            let mut chart = time_chart(&rows[0], t_max, y, "", "Activities", &entries, false)?;
            for (k, name) in ["first plan", "executed"].iter().enumerate() {
                let (x, y) = chart.backend_coord(&(0.0, k as f64 + 0.5));
                figure::write(root, name, figure::Label::new(13.0).at(1.0, 0.5), (x - 8, y))?;
            }
            let bar = |k: f64, t0: f64, t1: f64, c: Rgb| {
                Rectangle::new([(t0, k + 0.15), (t1.max(t0 + t_max * 1e-3), k + 0.85)], rgb(c).filled())
            };
            chart.draw_series(log.activities.iter().map(|a| {
                let c = match a.kind {
                    "traverse" => colors::BLUE,
                    "observe" if a.outcome == Outcome::Completed => colors::GREEN,
                    "observe" => colors::RED,
                    _ => colors::YELLOW,
                };
                bar(1.0, a.start_s, a.end_s, c)
            }))?;
            chart.draw_series(
                log.initial_projection.activities.iter().map(|a| bar(0.0, a.start_s, a.end_s, step_color(&a.kind))),
            )?;
        }
        // battery
        {
            let entries = [
                Entry::new(Key::Line(colors::BLACK), "measured"),
                Entry::new(Key::Line(colors::BLUE), "first plan"),
                Entry::new(Key::Dashed(colors::RED), "reserve"),
                Entry::new(Key::Dashed(colors::GREY), "hard floor (5 %)"),
            ];
            let y = figure::Ticked::new(0.0, m.battery_wh * 1.05, 6);
            let mut chart = time_chart(&rows[1], t_max, y, "energy, Wh", "Battery", &entries, false)?;
            chart.draw_series(level(t_max, m.reserve_wh(), colors::RED))?;
            chart.draw_series(level(t_max, 0.05 * m.battery_wh, colors::GREY))?;
            chart.draw_series(line(log.initial_projection.energy.clone(), colors::BLUE, 1))?;
            chart.draw_series(line(log.energy.clone(), colors::BLACK, 2))?;
        }
        // solar
        {
            let entries = [
                Entry::new(Key::Line(colors::ORANGE), "predicted"),
                Entry::new(Key::Line(colors::BLACK), "on the rover (dust)"),
            ];
            let y = figure::Ticked::new(0.0, m.solar_peak_w * 1.05, 5);
            let mut chart = time_chart(&rows[2], t_max, y, "power, W", "Solar input", &entries, false)?;
            let predicted = (0..=200).map(|k| k as f64 / 200.0 * t_max).map(|t| (t, m.solar_w(t))).collect();
            chart.draw_series(line(predicted, colors::ORANGE, 2))?;
            let actual: Vec<(f64, f64)> = log
                .energy
                .windows(2)
                .filter(|w| w[1].0 > w[0].0)
                .map(|w| (w[1].0, log_solar(log, site, w[1].0)))
                .collect();
            chart.draw_series(line(actual, colors::BLACK, 1))?;
        }
        // data
        {
            let entries =
                [Entry::new(Key::Line(colors::BLACK), "stored"), Entry::new(Key::Dashed(colors::RED), "capacity")];
            let y = figure::Ticked::new(0.0, m.data_capacity_mbit * 1.05, 5);
            let mut chart = time_chart(&rows[3], t_max, y, "data, Mbit", "Stored data", &entries, false)?;
            let mut steps = Vec::new();
            for w in log.data.windows(2) {
                steps.push(w[0]);
                steps.push((w[1].0, w[0].1));
            }
            if let Some(l) = log.data.last() {
                steps.push(*l);
                steps.push((log.end_time_s, l.1));
            }
            chart.draw_series(level(t_max, m.data_capacity_mbit, colors::RED))?;
            chart.draw_series(line(steps, colors::BLACK, 2))?;
        }
        // scores
        {
            let entries = [
                Entry::new(Key::Line(colors::GREEN), "executed E"),
                Entry::new(Key::Line(colors::BLUE), "pending P (executed and planned)"),
            ];
            let hi = log.samples.iter().map(|s| s.pending_score.max(s.executed_score)).fold(1.0, f64::max);
            let y = figure::Ticked::new(0.0, hi * 1.1, 6);
            let title = "Coverage score (\u{03a3} quality \u{00d7} priority over the cells)";
            let mut chart = time_chart(&rows[4], t_max, y, "score", title, &entries, true)?;
            let pts = |f: fn(&crate::run::ScoreSample) -> f64| {
                log.samples.iter().map(|s| (s.time_s, f(s))).collect::<Vec<_>>()
            };
            chart.draw_series(line(pts(|s| s.pending_score), colors::BLUE, 2))?;
            chart.draw_series(line(pts(|s| s.executed_score), colors::GREEN, 2))?;
        }
        Ok(())
    })
}

fn log_solar(log: &MissionLog, site: &Site, t: f64) -> f64 {
    let f = match log.dust {
        Some((a, b, f)) if t >= a && t < b => f,
        _ => 1.0,
    };
    site.mission.solar_w(t) * f
}
