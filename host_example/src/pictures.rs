//! The demo's pictures, in the spirit of the paper's Figs. 4-9: terrain (a priori and true),
//! priorities, executed and pending coverage matrices with observation markers and the traverse
//! path, and a plan timeline with the energy, data and score curves.

use std::path::Path;

use crate::contract::{Grid, ObsState, Point2};
use crate::mission::Candidate;
use crate::plan::Step;
use crate::raster::{Canvas, RasterError, Rgb, colors, finite_range, heat, hillshade, mix, sand, viridis};
use crate::rover::Outcome;
use crate::run::{MissionLog, Snapshot};
use crate::site::Site;

const MARGIN: i64 = 16;
const TITLE_H: i64 = 24;
const LEGEND_H: i64 = 40;

/// Pixels per cell so that a panel is about 512 px wide.
fn scale_for(g: &Grid<f32>) -> i64 {
    (512 / g.cols().max(1) as i64).max(1)
}

/// Maps map-frame points into a panel.
#[derive(Debug, Clone, Copy)]
struct Panel {
    x: i64,
    y: i64,
    scale: i64,
    origin_x: f64,
    origin_y: f64,
    cell: f64,
}

impl Panel {
    fn new(g: &Grid<f32>, x: i64, y: i64) -> Self {
        let geo = g.geometry();
        Self { x, y, scale: scale_for(g), origin_x: geo.origin_x, origin_y: geo.origin_y, cell: geo.cell_size }
    }
    fn px(&self, p: &Point2) -> (f64, f64) {
        (
            self.x as f64 + (p.x - self.origin_x) / self.cell * self.scale as f64,
            self.y as f64 + (self.origin_y - p.y) / self.cell * self.scale as f64,
        )
    }
}

fn shaded(c: Rgb, shade: f64) -> Rgb {
    let s = if shade.is_nan() { 0.5 } else { 0.2 + 0.8 * shade };
    [0, 1, 2].map(|i| (c[i] as f64 * s).round().clamp(0.0, 255.0) as u8)
}

fn draw_terrain(cv: &mut Canvas, t: &Grid<f32>, p: &Panel, range: (f64, f64)) {
    let hs = hillshade(t);
    let (lo, hi) = range;
    cv.grid(t, p.x, p.y, p.scale, |i, v| {
        let e = (v as f64 - lo) / (hi - lo).max(1e-9);
        shaded(sand(e), hs[i])
    });
}

fn state_color(s: Option<ObsState>) -> Rgb {
    match s {
        Some(ObsState::Executed) => colors::GREEN,
        Some(ObsState::Pending) => colors::YELLOW,
        Some(ObsState::Committed) => colors::ORANGE,
        _ => colors::WHITE,
    }
}

/// Draws a candidate: a ring for a panorama, a wedge for a pointing, in the colour of its state.
fn marker(cv: &mut Canvas, p: &Panel, c: &Candidate, fov_deg: f64, color: Rgb) {
    let (x, y) = p.px(&c.position());
    if fov_deg >= 360.0 {
        cv.ring(x, y, 5.0, colors::BLACK, 3.5);
        cv.ring(x, y, 5.0, color, 1.5);
    } else {
        let len = 18.0;
        cv.sector(x, y, len + 1.5, c.spec.azimuth_deg, fov_deg + 14.0, colors::BLACK);
        cv.sector(x, y, len, c.spec.azimuth_deg, fov_deg.max(8.0), color);
        cv.disc(x, y, 3.0, colors::BLACK);
        cv.disc(x, y, 2.0, color);
    }
}

fn markers(cv: &mut Canvas, p: &Panel, site: &Site, state: &dyn Fn(u32) -> Option<ObsState>) {
    for c in &site.candidates {
        let fov = site.instruments.get(c.spec.instrument as usize).map_or(360.0, |i| i.fov_deg);
        marker(cv, p, c, fov, state_color(state(c.id())));
    }
}

fn start_marker(cv: &mut Canvas, p: &Panel, at: &Point2) {
    let (x, y) = p.px(at);
    cv.fill_rect(x as i64 - 5, y as i64 - 5, 11, 11, colors::BLACK);
    cv.fill_rect(x as i64 - 3, y as i64 - 3, 7, 7, colors::CYAN);
}

fn state_legend(cv: &mut Canvas, x: i64, y: i64) {
    let mut cx = x;
    for (name, c) in [
        ("REQUESTED", colors::WHITE),
        ("PENDING", colors::YELLOW),
        ("COMMITTED", colors::ORANGE),
        ("EXECUTED", colors::GREEN),
    ] {
        cv.fill_rect(cx, y, 10, 10, colors::BLACK);
        cv.fill_rect(cx + 2, y + 2, 6, 6, c);
        cx += 14 + cv.text(cx + 14, y + 2, name, colors::BLACK, 1) + 10;
    }
    cv.fill_rect(cx, y, 10, 10, colors::BLACK);
    cv.fill_rect(cx + 2, y + 2, 6, 6, colors::CYAN);
    cx += 14 + cv.text(cx + 14, y + 2, "START", colors::BLACK, 1) + 10;
    cv.line(cx as f64, (y + 5) as f64, (cx + 14) as f64, (y + 5) as f64, colors::RED, 2);
    cv.text(cx + 18, y + 2, "DRIVEN", colors::BLACK, 1);
}

fn two_panel_canvas(g: &Grid<f32>) -> (Canvas, Panel, Panel) {
    let s = scale_for(g);
    let (w, h) = (g.cols() as i64 * s, g.rows() as i64 * s);
    let cv = Canvas::new((3 * MARGIN + 2 * w) as usize, (MARGIN + TITLE_H + h + LEGEND_H + 20) as usize, colors::WHITE);
    let a = Panel::new(g, MARGIN, MARGIN + TITLE_H);
    let b = Panel::new(g, 2 * MARGIN + w, MARGIN + TITLE_H);
    (cv, a, b)
}

/// Fig. 4/5: the a priori map and the true terrain, hillshaded, with the candidate observations.
pub fn terrain_figure(site: &Site, path: &Path) -> Result<(), RasterError> {
    let (mut cv, a, b) = two_panel_canvas(&site.truth);
    let range = finite_range(site.truth.data().iter().chain(site.a_priori.data()).map(|&v| v as f64));
    draw_terrain(&mut cv, &site.a_priori, &a, range);
    draw_terrain(&mut cv, &site.truth, &b, range);
    for p in [&a, &b] {
        markers(&mut cv, p, site, &|_| Some(ObsState::Requested));
        start_marker(&mut cv, p, &site.mission.start());
    }
    cv.text(a.x, MARGIN, "A PRIORI MAP (SMOOTHED, NO ROCKS)", colors::BLACK, 2);
    cv.text(b.x, MARGIN, "TRUE TERRAIN", colors::BLACK, 2);
    let ly = a.y + site.truth.rows() as i64 * a.scale + 8;
    cv.legend(a.x, ly, 256, sand, &format!("{:.1} M", range.0), &format!("{:.1} M", range.1), "ELEVATION");
    cv.text(
        b.x,
        ly,
        &format!("{} CANDIDATES: RING = PANORAMA, WEDGE = POINTING", site.candidates.len()),
        colors::BLACK,
        1,
    );
    cv.write_png(path)
}

/// Fig. 6: the scientists' priorities with the candidate observations.
pub fn priority_figure(site: &Site, path: &Path) -> Result<(), RasterError> {
    let g = &site.priority;
    let s = scale_for(g);
    let (w, h) = (g.cols() as i64 * s, g.rows() as i64 * s);
    let mut cv = Canvas::new((2 * MARGIN + w) as usize, (MARGIN + TITLE_H + h + LEGEND_H + 20) as usize, colors::WHITE);
    let p = Panel::new(g, MARGIN, MARGIN + TITLE_H);
    let hs = hillshade(&site.a_priori);
    cv.grid(g, p.x, p.y, p.scale, |i, v| mix(heat(v as f64), shaded(heat(v as f64), hs[i]), 0.4));
    markers(&mut cv, &p, site, &|_| Some(ObsState::Requested));
    start_marker(&mut cv, &p, &site.mission.start());
    cv.text(p.x, MARGIN, "SCIENCE PRIORITY", colors::BLACK, 2);
    cv.legend(p.x, p.y + h + 8, 256, heat, "0", "1", "WEIGHT");
    cv.write_png(path)
}

fn coverage_panel(cv: &mut Canvas, site: &Site, m: &Grid<f32>, p: &Panel) {
    let hs = hillshade(&site.a_priori);
    cv.grid(m, p.x, p.y, p.scale, |i, v| {
        let base = shaded(colors::LIGHT, hs[i]);
        if v > 0.0 { viridis(v as f64) } else { base }
    });
}

fn driven(cv: &mut Canvas, p: &Panel, pts: &[Point2]) {
    let px: Vec<(f64, f64)> = pts.iter().map(|q| p.px(q)).collect();
    cv.polyline(&px, colors::BLACK, 4);
    cv.polyline(&px, colors::RED, 2);
}

/// Fig. 9: the executed and pending coverage matrices at one moment, with the path driven so far,
/// the planned route through the pending observations, and every observation in its state.
pub fn coverage_figure(site: &Site, snap: &Snapshot, driven_path: &[Point2], path: &Path) -> Result<(), RasterError> {
    let (mut cv, a, b) = two_panel_canvas(&snap.executed);
    coverage_panel(&mut cv, site, &snap.executed, &a);
    coverage_panel(&mut cv, site, &snap.pending, &b);
    let states: std::collections::BTreeMap<u32, ObsState> = snap.states.iter().copied().collect();
    for p in [&a, &b] {
        driven(&mut cv, p, driven_path);
        // planned route (dashed, blue)
        let mut route = vec![p.px(&snap.position)];
        route.extend(snap.planned_path.iter().map(|q| p.px(q)));
        for (k, w) in route.windows(2).enumerate() {
            let n = 8;
            for j in 0..n {
                if (j + k) % 2 == 0 {
                    let (t0, t1) = (j as f64 / n as f64, (j + 1) as f64 / n as f64);
                    let (x0, y0) = (w[0].0 + t0 * (w[1].0 - w[0].0), w[0].1 + t0 * (w[1].1 - w[0].1));
                    let (x1, y1) = (w[0].0 + t1 * (w[1].0 - w[0].0), w[0].1 + t1 * (w[1].1 - w[0].1));
                    cv.line(x0, y0, x1, y1, colors::BLUE, 2);
                }
            }
        }
        markers(&mut cv, p, site, &|id| states.get(&id).copied());
        start_marker(&mut cv, p, &site.mission.start());
        let (x, y) = p.px(&snap.position);
        cv.disc(x, y, 6.0, colors::BLACK);
        cv.disc(x, y, 4.0, colors::MAGENTA);
    }
    let t = snap.time_s / 60.0;
    cv.text(a.x, MARGIN, &format!("EXECUTED COVERAGE E AT T+{t:.0} MIN"), colors::BLACK, 2);
    cv.text(b.x, MARGIN, "PENDING COVERAGE P (E + PLAN)", colors::BLACK, 2);
    let ly = a.y + snap.executed.rows() as i64 * a.scale + 8;
    cv.legend(a.x, ly, 256, viridis, "0", "1", "QUALITY X PRIORITY");
    state_legend(&mut cv, b.x, ly);
    cv.text(b.x, ly + 18, "DASHED BLUE: PLANNED ROUTE   MAGENTA: ROVER", colors::BLACK, 1);
    cv.write_png(path)
}

/// Fig. 8: the final executed coverage with the whole traverse and the executed observations in
/// execution order.
pub fn final_figure(site: &Site, log: &MissionLog, path: &Path) -> Result<(), RasterError> {
    let Some(last) = &log.last else { return Ok(()) };
    let g = &last.executed;
    let s = scale_for(g);
    let (w, h) = (g.cols() as i64 * s, g.rows() as i64 * s);
    let mut cv = Canvas::new((2 * MARGIN + w) as usize, (MARGIN + TITLE_H + h + LEGEND_H + 20) as usize, colors::WHITE);
    let p = Panel::new(g, MARGIN, MARGIN + TITLE_H);
    coverage_panel(&mut cv, site, g, &p);
    driven(&mut cv, &p, &log.path);
    let executed: std::collections::BTreeSet<u32> = log.executed.iter().copied().collect();
    markers(&mut cv, &p, site, &|id| {
        Some(if executed.contains(&id) { ObsState::Executed } else { ObsState::Requested })
    });
    start_marker(&mut cv, &p, &site.mission.start());
    for (k, id) in log.executed.iter().enumerate() {
        if let Some(c) = site.candidates.iter().find(|c| c.id() == *id) {
            let (x, y) = p.px(&c.position());
            let label = format!("{}", k + 1);
            cv.fill_rect(x as i64 + 5, y as i64 - 12, 6 * label.len() as i64 + 2, 9, colors::WHITE);
            cv.text(x as i64 + 6, y as i64 - 11, &label, colors::BLACK, 1);
        }
    }
    cv.text(p.x, MARGIN, &format!("EXECUTED COVERAGE, {} OBSERVATIONS", log.executed.len()), colors::BLACK, 2);
    cv.legend(p.x, p.y + h + 8, 200, viridis, "0", "1", "E");
    cv.text(
        p.x + 220,
        p.y + h + 8,
        &format!("DRIVEN {:.0} M, SCORE {:.0}", log.distance_m, log.executed_score),
        colors::BLACK,
        1,
    );
    cv.write_png(path)
}

fn step_color(s: &Step) -> Rgb {
    match s {
        Step::Traverse { .. } => colors::BLUE,
        Step::Observe { .. } => colors::GREEN,
        Step::Charge { .. } => colors::YELLOW,
    }
}

/// A time axis for plots.
struct Plot {
    x: i64,
    y: i64,
    w: i64,
    h: i64,
    t_max: f64,
    lo: f64,
    hi: f64,
}

impl Plot {
    fn tx(&self, t: f64) -> f64 {
        self.x as f64 + t / self.t_max * self.w as f64
    }
    fn vy(&self, v: f64) -> f64 {
        self.y as f64 + (1.0 - (v - self.lo) / (self.hi - self.lo).max(1e-9)) * self.h as f64
    }
    fn frame(&self, cv: &mut Canvas, title: &str) {
        cv.fill_rect(self.x, self.y, self.w, self.h, [248, 248, 248]);
        cv.rect(self.x - 1, self.y - 1, self.w + 2, self.h + 2, colors::GREY);
        cv.text(self.x, self.y - 11, title, colors::BLACK, 1);
        cv.text(self.x - 6 * 6, self.y, &format!("{:5.0}", self.hi), colors::BLACK, 1);
        cv.text(self.x - 6 * 6, self.y + self.h - 7, &format!("{:5.0}", self.lo), colors::BLACK, 1);
    }
    fn curve(&self, cv: &mut Canvas, pts: &[(f64, f64)], c: Rgb, th: i64) {
        let px: Vec<(f64, f64)> = pts.iter().map(|&(t, v)| (self.tx(t), self.vy(v))).collect();
        cv.polyline(&px, c, th);
    }
    fn hline(&self, cv: &mut Canvas, v: f64, c: Rgb) {
        let y = self.vy(v);
        let mut x = self.x as f64;
        while x < (self.x + self.w) as f64 {
            cv.line(x, y, (x + 4.0).min((self.x + self.w) as f64), y, c, 1);
            x += 8.0;
        }
    }
}

/// The plan timeline: executed activities and the first plan as bars over time, then the battery
/// (measured, first-plan projection, reserve), the solar input, the data volume and the scores.
pub fn timeline_figure(site: &Site, log: &MissionLog, path: &Path) -> Result<(), RasterError> {
    let m = &site.mission;
    let (w, lx) = (1000i64, 150i64);
    let pw = w - lx - 30;
    let mut cv = Canvas::new(w as usize, 760, colors::WHITE);
    cv.text(16, 10, "PLAN TIMELINE", colors::BLACK, 2);
    let t_max = m.duration_s;
    let axis = Plot { x: lx, y: 0, w: pw, h: 1, t_max, lo: 0.0, hi: 1.0 };
    // lanes
    let lane = |cv: &mut Canvas, y: i64, name: &str| {
        cv.text(16, y + 4, name, colors::BLACK, 1);
        cv.fill_rect(lx, y, pw, 16, [245, 245, 245]);
    };
    lane(&mut cv, 40, "EXECUTED");
    for a in &log.activities {
        let c = match a.kind {
            "traverse" => colors::BLUE,
            "observe" if a.outcome == Outcome::Completed => colors::GREEN,
            "observe" => colors::RED,
            _ => colors::YELLOW,
        };
        let (x0, x1) = (axis.tx(a.start_s), axis.tx(a.end_s));
        cv.fill_rect(x0 as i64, 40, ((x1 - x0).ceil() as i64).max(1), 16, c);
        cv.line(x0, 40.0, x0, 55.0, colors::WHITE, 1);
    }
    lane(&mut cv, 64, "FIRST PLAN");
    for a in &log.initial_projection.activities {
        let (x0, x1) = (axis.tx(a.start_s), axis.tx(a.end_s));
        cv.fill_rect(x0 as i64, 64, ((x1 - x0).ceil() as i64).max(1), 16, step_color(&a.kind));
        cv.line(x0, 64.0, x0, 79.0, colors::WHITE, 1);
    }
    let mut lx2 = lx;
    for (name, c) in [
        ("TRAVERSE", colors::BLUE),
        ("OBSERVE", colors::GREEN),
        ("CHARGE/IDLE", colors::YELLOW),
        ("ABORTED", colors::RED),
    ] {
        cv.fill_rect(lx2, 88, 10, 10, c);
        lx2 += 14 + cv.text(lx2 + 14, 90, name, colors::BLACK, 1) + 14;
    }
    // time ticks
    let mut t = 0.0;
    while t <= t_max + 1.0 {
        let x = axis.tx(t);
        cv.line(x, 104.0, x, 110.0, colors::BLACK, 1);
        let label = format!("{}:{:02}", (t / 3600.0) as u32, ((t % 3600.0) / 60.0) as u32);
        cv.text(x as i64 - 12, 113, &label, colors::BLACK, 1);
        t += 1800.0;
    }
    cv.text(16, 113, "MISSION TIME", colors::BLACK, 1);
    // battery
    let e = Plot { x: lx, y: 150, w: pw, h: 160, t_max, lo: 0.0, hi: m.battery_wh };
    e.frame(&mut cv, "BATTERY WH: MEASURED (BLACK), FIRST PLAN (BLUE), RESERVE (RED), HARD FLOOR (GREY)");
    e.hline(&mut cv, m.reserve_wh(), colors::RED);
    e.hline(&mut cv, 0.05 * m.battery_wh, colors::GREY);
    e.curve(&mut cv, &log.initial_projection.energy, colors::BLUE, 1);
    e.curve(&mut cv, &log.energy, colors::BLACK, 2);
    // solar
    let sp = Plot { x: lx, y: 345, w: pw, h: 100, t_max, lo: 0.0, hi: m.solar_peak_w };
    sp.frame(&mut cv, "SOLAR W: PREDICTED (ORANGE), ACTUAL ON THE ROVER (BLACK)");
    let ts: Vec<f64> = (0..=200).map(|k| k as f64 / 200.0 * t_max).collect();
    sp.curve(&mut cv, &ts.iter().map(|&t| (t, m.solar_w(t))).collect::<Vec<_>>(), colors::ORANGE, 2);
    let actual: Vec<(f64, f64)> =
        log.energy.windows(2).filter(|w| w[1].0 > w[0].0).map(|w| (w[1].0, log_solar(log, site, w[1].0))).collect();
    sp.curve(&mut cv, &actual, colors::BLACK, 1);
    // data
    let dp = Plot { x: lx, y: 480, w: pw, h: 100, t_max, lo: 0.0, hi: m.data_capacity_mbit };
    dp.frame(&mut cv, "DATA MBIT: STORED (BLACK), CAPACITY (RED)");
    dp.hline(&mut cv, m.data_capacity_mbit * 0.999, colors::RED);
    let mut steps = Vec::new();
    for w in log.data.windows(2) {
        steps.push(w[0]);
        steps.push((w[1].0, w[0].1));
    }
    if let Some(l) = log.data.last() {
        steps.push(*l);
        steps.push((log.end_time_s, l.1));
    }
    dp.curve(&mut cv, &steps, colors::BLACK, 2);
    // scores
    let hi = log.samples.iter().map(|s| s.pending_score.max(s.executed_score)).fold(1.0, f64::max);
    let sc = Plot { x: lx, y: 615, w: pw, h: 120, t_max, lo: 0.0, hi: hi * 1.05 };
    sc.frame(&mut cv, "COVERAGE SCORE: EXECUTED E (GREEN), PENDING P (BLUE)");
    let pts = |f: fn(&crate::run::ScoreSample) -> f64| log.samples.iter().map(|s| (s.time_s, f(s))).collect::<Vec<_>>();
    sc.curve(&mut cv, &pts(|s| s.pending_score), colors::BLUE, 2);
    sc.curve(&mut cv, &pts(|s| s.executed_score), colors::GREEN, 2);
    cv.write_png(path)
}

fn log_solar(log: &MissionLog, site: &Site, t: f64) -> f64 {
    let f = match log.dust {
        Some((a, b, f)) if t >= a && t < b => f,
        _ => 1.0,
    };
    site.mission.solar_w(t) * f
}
