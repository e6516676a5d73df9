//! Ticks and scales: tick steps at round numbers, the axis coordinate that carries them, tick,
//! scale-bar and clock labels.

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;

/// How many multiples of `step` lie in [lo, hi] (a relative 1e-9 of slack at the ends).
fn multiples(lo: f64, hi: f64, step: f64) -> (i64, i64) {
    let eps = 1e-9;
    ((lo / step - eps).ceil() as i64, (hi / step + eps).floor() as i64)
}

/// The round step, 1, 2 or 5 times a power of ten, that puts the most ticks in [lo, hi] without
/// exceeding `max_ticks` (at least 2). A degenerate range gives 1.
pub fn tick_step(lo: f64, hi: f64, max_ticks: usize) -> f64 {
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let max = max_ticks.max(2) as i64;
    let mut mag = 10f64.powf((span / max as f64).log10().floor() - 1.0);
    loop {
        for m in [1.0, 2.0, 5.0] {
            let step = m * mag;
            let (a, b) = multiples(lo, hi, step);
            if b - a < max {
                return step;
            }
        }
        mag *= 10.0;
    }
}

/// Tick values at the multiples of [`tick_step`] within [lo, hi], ascending.
pub fn ticks(lo: f64, hi: f64, max_ticks: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let step = tick_step(lo, hi, max_ticks);
    let (a, b) = multiples(lo, hi, step);
    (a..=b).map(|k| if k == 0 { 0.0 } else { k as f64 * step }).collect()
}

/// An axis over [lo, hi] whose labelled ticks are [`ticks`] (no minor ticks).
#[derive(Debug, Clone, PartialEq)]
pub struct Ticked {
    lo: f64,
    hi: f64,
    step: f64,
    ticks: Vec<f64>,
    /// labels show values divided by this (1000: metres labelled in km)
    unit: f64,
}

impl Ticked {
    /// An axis over [lo, hi] with at most `max_ticks` ticks at round numbers; a degenerate range
    /// is widened to [lo, lo + 1].
    pub fn new(lo: f64, hi: f64, max_ticks: usize) -> Self {
        let hi = if hi - lo > 1e-12 * lo.abs().max(1.0) { hi } else { lo + 1.0 };
        Self { lo, hi, step: tick_step(lo, hi, max_ticks), ticks: ticks(lo, hi, max_ticks), unit: 1.0 }
    }
    /// An axis with the ticks given.
    pub fn with_ticks(lo: f64, hi: f64, ticks: Vec<f64>) -> Self {
        let step = if ticks.len() >= 2 { ticks[1] - ticks[0] } else { 1.0 };
        Self { lo, hi, step, ticks, unit: 1.0 }
    }
    /// The distance between ticks.
    pub fn spacing(&self) -> f64 {
        self.step
    }
    /// The tick values.
    pub fn ticks(&self) -> &[f64] {
        &self.ticks
    }
    /// The same axis labelled in units of `unit` (1000 for km on a metre axis).
    pub fn labelled_in(self, unit: f64) -> Self {
        Self { unit, ..self }
    }
    /// The label of the tick at `v`.
    pub fn label(&self, v: f64) -> String {
        tick_label(v / self.unit, self.step / self.unit)
    }
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let t = (value - self.lo) / (self.hi - self.lo);
        limit.0 + (t * f64::from(limit.1 - limit.0)).round() as i32
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        // the labelled (bold) points only
        if hint.weight().allow_light_points() { Vec::new() } else { self.ticks.clone() }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// A tick label: as many decimals as `step` needs, a true minus sign.
pub fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 || step <= 0.0 { 0 } else { (-step.log10().floor()).max(0.0) as usize };
    let s = format!("{v:.decimals$}");
    let s = if s.trim_start_matches(['-', '0', '.']).is_empty() { s.trim_start_matches('-').to_string() } else { s };
    s.replacen('-', "\u{2212}", 1)
}

/// The length of a scale bar for a map `width_m` wide: the largest 1, 2 or 5 times a power of
/// ten at most a quarter of the width.
pub fn scale_bar_length(width_m: f64) -> f64 {
    if !(width_m.is_finite() && width_m > 0.0) {
        return 1.0;
    }
    let target = width_m / 4.0;
    let mag = 10f64.powf(target.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * mag).find(|&l| l <= target * (1.0 + 1e-9)).unwrap_or(mag)
}

/// The label of a scale bar `len` metres long: metres, or kilometres from 1 km.
pub fn scale_label(len: f64) -> String {
    if len >= 1000.0 {
        format!("{} km", tick_label(len / 1000.0, len / 1000.0))
    } else {
        format!("{} m", tick_label(len, len))
    }
}

/// Mission-time ticks: the smallest of 5, 10, 15, 30, 60, 120 ... minutes that puts at most
/// `max_ticks` ticks in [0, t_max_s]; seconds.
pub fn time_ticks(t_max_s: f64, max_ticks: usize) -> Vec<f64> {
    if !(t_max_s.is_finite() && t_max_s > 0.0) {
        return vec![0.0];
    }
    let mut step = [300.0, 600.0, 900.0, 1800.0, 3600.0]
        .into_iter()
        .find(|&s| ((t_max_s / s).floor() as usize) < max_ticks.max(2))
        .unwrap_or(7200.0);
    while (t_max_s / step).floor() as usize >= max_ticks.max(2) {
        step *= 2.0;
    }
    (0..=(t_max_s / step + 1e-9).floor() as usize).map(|k| k as f64 * step).collect()
}

/// A mission time as h:mm.
pub fn clock_label(t_s: f64) -> String {
    let m = (t_s / 60.0).round().max(0.0) as u64;
    format!("{}:{:02}", m / 60, m % 60)
}
