//! The report of `covrank experiment fig11`: per-k aggregates of the problem sets, the CSV files,
//! the SVG charts and the summary table on stdout.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;

use super::plan::{Plan, Site, cell_m};
use super::problems::SetResult;
use super::stats;
use super::svg::{Axis, Chart, Corner, Series};
use super::timing::RowA;

fn write_file(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    let path = dir.join(name);
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}

/// Per-k aggregate of (b) and (c).
#[derive(Debug, Clone)]
pub(super) struct RowBC {
    pub(super) k: usize,
    pub(super) rank_s: f64,
    pub(super) build_s: f64,
    pub(super) spearman: f64,
    pub(super) spearman_min: f64,
    pub(super) kendall: f64,
    pub(super) kendall_min: f64,
    pub(super) top_agreement: f64,
}

/// The per-k aggregates of the sets' results (`results[ki][s]`, k in the site's order) and the
/// per-set rows of `fig11c_sets.csv`.
pub(super) fn aggregate(site: &Site, results: &[Vec<SetResult>]) -> (Vec<RowBC>, String) {
    let mut sets_csv = String::from("set,k,cell_m,spearman,kendall_tau_b,top_finest,top,build_ms,rank_us\n");
    let mut rows_bc = Vec::new();
    for ((k, _), at_k) in site.grids.iter().zip(results) {
        let (mut rho, mut tau, mut agree) = (Vec::new(), Vec::new(), 0usize);
        for (s, r) in at_k.iter().enumerate() {
            let finest = &results[0][s];
            let (sp, kt) = (
                stats::spearman(&finest.contributions, &r.contributions),
                stats::kendall_tau_b(&finest.contributions, &r.contributions),
            );
            rho.push(sp);
            tau.push(kt);
            agree += usize::from(finest.top == r.top);
            let _ = writeln!(
                sets_csv,
                "{s},{k},{},{sp:.6},{kt:.6},{},{},{:.6},{:.6}",
                cell_m(*k),
                finest.top,
                r.top,
                r.build_s * 1e3,
                r.rank_s * 1e6
            );
        }
        let fold_min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        rows_bc.push(RowBC {
            k: *k,
            rank_s: stats::median(&at_k.iter().map(|r| r.rank_s).collect::<Vec<_>>()),
            build_s: stats::median(&at_k.iter().map(|r| r.build_s).collect::<Vec<_>>()),
            spearman: stats::mean(&rho),
            spearman_min: fold_min(&rho),
            kendall: stats::mean(&tau),
            kendall_min: fold_min(&tau),
            top_agreement: agree as f64 / at_k.len() as f64,
        });
    }
    (rows_bc, sets_csv)
}

/// Appends one row of a per-grid CSV table: the grid's `k` and cell size (the key columns every
/// such table starts with), then `rest`, already comma-separated.
fn grid_row(csv: &mut String, k: usize, rest: std::fmt::Arguments<'_>) {
    let _ = writeln!(csv, "{k},{},{rest}", cell_m(k));
}

/// Writes `fig11a.csv`, `fig11b.csv`, `fig11c.csv` and `fig11c_sets.csv` to `dir`.
pub(super) fn write_csvs(
    dir: &Path,
    plan: &Plan,
    rows_a: &[RowA],
    rows_bc: &[RowBC],
    sets_csv: &str,
) -> anyhow::Result<()> {
    let mut csv_a = String::from(
        "k,cell_m,instrument,block_cells,init_median_us,contribution_median_us,init_samples,contribution_samples,\
         exact_r3_fraction\n",
    );
    for r in rows_a {
        let RowA { k, instrument, block_cells, init_samples, contribution_samples, exact_fraction, .. } = r;
        let (init_us, contribution_us) = (r.init_s * 1e6, r.contribution_s * 1e6);
        grid_row(
            &mut csv_a,
            *k,
            format_args!(
                "{instrument},{block_cells:.1},{init_us:.3},{contribution_us:.4},{init_samples},{contribution_samples},\
                 {exact_fraction:.5}"
            ),
        );
    }
    let mut csv_b = String::from("k,cell_m,observations,planned,sets,rank_median_us,build_median_ms\n");
    let mut csv_c = String::from(
        "k,cell_m,observations,sets,spearman_mean,spearman_min,kendall_tau_b_mean,kendall_tau_b_min,top_agreement\n",
    );
    let Plan { observations, planned, sets, .. } = plan;
    for r in rows_bc {
        let (rank_us, build_ms) = (r.rank_s * 1e6, r.build_s * 1e3);
        grid_row(&mut csv_b, r.k, format_args!("{observations},{planned},{sets},{rank_us:.4},{build_ms:.4}"));
        let RowBC { spearman, spearman_min, kendall, kendall_min, top_agreement, .. } = r;
        grid_row(
            &mut csv_c,
            r.k,
            format_args!(
                "{observations},{sets},{spearman:.6},{spearman_min:.6},{kendall:.6},{kendall_min:.6},{top_agreement:.6}"
            ),
        );
    }
    write_file(dir, "fig11a.csv", &csv_a)?;
    write_file(dir, "fig11b.csv", &csv_b)?;
    write_file(dir, "fig11c.csv", &csv_c)?;
    write_file(dir, "fig11c_sets.csv", sets_csv)?;
    Ok(())
}

/// Writes `fig11a.svg`, `fig11b.svg` and `fig11c.svg` to `dir`.
pub(super) fn write_charts(dir: &Path, plan: &Plan, rows_a: &[RowA], rows_bc: &[RowBC]) -> anyhow::Result<()> {
    let x_axis = || Axis { label: "cell size (m per pixel)".into(), log: true, range: None };
    let series_a = |ins: &str, f: fn(&RowA) -> f64, what: &str, dashed: bool| Series {
        name: format!("{what}, {ins}"),
        points: rows_a.iter().filter(|r| r.instrument == ins).map(|r| (cell_m(r.k), f(r) * 1e3)).collect(),
        dashed,
    };
    let chart_a = Chart {
        title: "Fig. 11 (a): one observation vs resolution".into(),
        x: x_axis(),
        y: Axis { label: "median time (ms)".into(), log: true, range: None },
        series: vec![
            series_a("navcam", |r| r.init_s, "overlay init", false),
            series_a("pancam", |r| r.init_s, "overlay init", false),
            series_a("navcam", |r| r.contribution_s, "contribution", true),
            series_a("pancam", |r| r.contribution_s, "contribution", true),
        ],
        legend: Corner::TopRight,
    };
    let chart_b = Chart {
        title: format!("Fig. 11 (b): ranking {} observations vs resolution", plan.observations),
        x: x_axis(),
        y: Axis { label: "median time (ms)".into(), log: true, range: None },
        series: vec![
            Series {
                name: "rank (contributions + sort)".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.rank_s * 1e3)).collect(),
                dashed: false,
            },
            Series {
                name: format!("build engine ({} overlays + rank)", plan.observations + plan.planned),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.build_s * 1e3)).collect(),
                dashed: true,
            },
        ],
        legend: Corner::TopRight,
    };
    let y_lo = rows_bc.iter().map(|r| r.kendall.min(r.spearman).min(r.top_agreement)).fold(0.0f64, f64::min);
    let chart_c = Chart {
        title: format!("Fig. 11 (c): ranking vs finest (0.1 m), mean of {} sets of {}", plan.sets, plan.observations),
        x: x_axis(),
        y: Axis { label: "correlation with the 0.1 m ranking".into(), log: false, range: Some((y_lo - 0.05, 1.05)) },
        series: vec![
            Series {
                name: "Spearman rho".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.spearman)).collect(),
                dashed: false,
            },
            Series {
                name: "Kendall tau-b".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.kendall)).collect(),
                dashed: false,
            },
            Series {
                name: "top pick agrees (fraction)".into(),
                points: rows_bc.iter().map(|r| (cell_m(r.k), r.top_agreement)).collect(),
                dashed: true,
            },
        ],
        legend: Corner::BottomLeft,
    };
    write_file(dir, "fig11a.svg", &chart_a.to_svg())?;
    write_file(dir, "fig11b.svg", &chart_b.to_svg())?;
    write_file(dir, "fig11c.svg", &chart_c.to_svg())?;
    Ok(())
}

/// Prints the summary table on stdout.
pub(super) fn print_summary(
    dir: &Path,
    plan: &Plan,
    site: &Site,
    rows_a: &[RowA],
    rows_bc: &[RowBC],
    started: Instant,
) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "Fig. 11 on {} ({} m square), {} sets of {} requested + {} planned observations, seed {}",
        site.spec,
        plan.side_m(),
        plan.sets,
        plan.observations,
        plan.planned,
        plan.seed
    )?;
    writeln!(
        out,
        "{:>3} {:>6} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>7} {:>5}",
        "k", "cell", "cells", "init nav", "init pan", "contr nav", "rank", "build", "rho", "tau", "top"
    )?;
    writeln!(
        out,
        "{:>3} {:>6} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>7} {:>7} {:>5}",
        "", "m", "", "ms", "ms", "us", "us", "ms", "", "", ""
    )?;
    for (r, g) in rows_bc.iter().zip(&site.grids) {
        let a_of = |ins: &str| rows_a.iter().find(|x| x.k == r.k && x.instrument == ins);
        let (nav, pan) = (a_of("navcam"), a_of("pancam"));
        writeln!(
            out,
            "{:>3} {:>6} {:>9} {:>10.4} {:>10.4} {:>10.3} {:>10.2} {:>10.3} {:>7.3} {:>7.3} {:>5.2}",
            r.k,
            cell_m(r.k),
            format!("{}x{}", g.1.rows(), g.1.cols()),
            nav.map_or(f64::NAN, |x| x.init_s * 1e3),
            pan.map_or(f64::NAN, |x| x.init_s * 1e3),
            nav.map_or(f64::NAN, |x| x.contribution_s * 1e6),
            r.rank_s * 1e6,
            r.build_s * 1e3,
            r.spearman,
            r.kendall,
            r.top_agreement
        )?;
    }
    writeln!(out, "wrote fig11{{a,b,c}}.csv, fig11c_sets.csv and fig11{{a,b,c}}.svg to {}", dir.display())?;
    writeln!(out, "total {:.1} s", started.elapsed().as_secs_f64())?;
    Ok(())
}
