//! ESRI ASCII grid (`.asc`, "Arc/Info ASCII Grid") reader.
//!
//! The header is one `key value` pair per line, keys case-insensitive: `ncols`, `nrows`,
//! `xllcorner` or `xllcenter`, `yllcorner` or `yllcenter`, `cellsize`, and optionally
//! `nodata_value`. The values follow, whitespace-separated, north row first; a row may wrap
//! over several lines (only the total count is checked). Values equal to `nodata_value`, and
//! non-finite values, become NaN.
//!
//! Refused, with the line number: unknown or repeated keys, a missing key, bad numbers, too few or
//! too many values, and `dx` / `dy` headers (non-square cells, as GDAL writes them). A header
//! claiming more cells than the [`DemLimits`] allow, or more than the rest of the file could
//! hold (every value takes at least one character and a separator), is refused before the grid
//! is allocated.

use std::path::Path;

use super::{DemLimits, TerrainError, try_with_capacity};
use crate::engine::grid::{Grid, GridGeometry};

/// Reads an ESRI ASCII grid within the default [`DemLimits`].
pub fn read_ascii_grid(path: &Path) -> Result<Grid<f32>, TerrainError> {
    read_ascii_grid_with(path, &DemLimits::default())
}

/// [`read_ascii_grid`] within the given limits.
pub fn read_ascii_grid_with(path: &Path, limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| TerrainError::io(path, e))?;
    parse_ascii_grid_with(path, &text, limits)
}

/// An ESRI ASCII grid held in memory (what [`read_ascii_grid_with`] reads from a file); it must
/// be UTF-8 text; errors name the file `<memory>`.
pub fn read_ascii_grid_bytes(bytes: &[u8], limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    let origin = Path::new("<memory>");
    let text =
        std::str::from_utf8(bytes).map_err(|e| TerrainError::format(origin, format!("is not UTF-8 text: {e}")))?;
    parse_ascii_grid_with(origin, text, limits)
}

/// The parser with its size checks; errors name `origin`.
fn parse_ascii_grid_with(origin: &Path, text: &str, limits: &DemLimits) -> Result<Grid<f32>, TerrainError> {
    match parse(text, origin, limits) {
        Ok(grid) => Ok(grid),
        Err(Refusal::Text(reason)) => Err(TerrainError::format(origin, reason)),
        Err(Refusal::Terrain(e)) => Err(e),
    }
}

/// Why a text is refused: a problem with the text (named with its line), or a size or
/// allocation refusal already naming the file.
#[derive(Debug)]
enum Refusal {
    Text(String),
    Terrain(TerrainError),
}

impl From<String> for Refusal {
    fn from(reason: String) -> Self {
        Refusal::Text(reason)
    }
}

/// Parses the text of an ESRI ASCII grid within the default limits; errors name the line.
#[cfg(test)]
fn parse_ascii_grid(text: &str) -> Result<Grid<f32>, String> {
    parse(text, Path::new("<string>"), &DemLimits::default()).map_err(|r| match r {
        Refusal::Text(reason) => reason,
        Refusal::Terrain(e) => e.to_string(),
    })
}

#[derive(Debug, Default)]
struct Header {
    ncols: Option<usize>,
    nrows: Option<usize>,
    /// (value, is it a cell centre)
    xll: Option<(f64, bool)>,
    yll: Option<(f64, bool)>,
    cellsize: Option<f64>,
    nodata: Option<f64>,
}

fn parse_count(line_no: usize, key: &str, value: &str) -> Result<usize, String> {
    match value.parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(format!("line {line_no}: {key} {value:?} is not a positive whole number")),
    }
}

fn parse_real(line_no: usize, key: &str, value: &str) -> Result<f64, String> {
    match value.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("line {line_no}: {key} {value:?} is not a finite number")),
    }
}

/// Parses the text of an ESRI ASCII grid; text errors name the line, size errors `origin`.
fn parse(text: &str, origin: &Path, limits: &DemLimits) -> Result<Grid<f32>, Refusal> {
    let mut h = Header::default();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).peekable();
    // bytes of the text from the current line on
    let mut rest = text.len();
    // header: lines whose first token is not a number
    while let Some(&(line_no, line)) = lines.peek() {
        let mut tokens = line.split_whitespace();
        let Some(key) = tokens.next() else {
            lines.next();
            continue;
        };
        if key.parse::<f64>().is_ok() {
            break;
        }
        lines.next();
        rest = rest.saturating_sub(line.len() + 1);
        let Some(value) = tokens.next() else {
            return Err(format!("line {line_no}: header key {key:?} has no value").into());
        };
        if let Some(extra) = tokens.next() {
            return Err(format!("line {line_no}: header line has more than a key and a value ({extra:?})").into());
        }
        let lower = key.to_ascii_lowercase();
        let dup = |set: bool| if set { Err(format!("line {line_no}: {key} is given twice")) } else { Ok(()) };
        let parse_count = |key, value| parse_count(line_no, key, value);
        let parse_real = |key, value| parse_real(line_no, key, value);
        match lower.as_str() {
            "ncols" => {
                dup(h.ncols.is_some())?;
                h.ncols = Some(parse_count(key, value)?);
            }
            "nrows" => {
                dup(h.nrows.is_some())?;
                h.nrows = Some(parse_count(key, value)?);
            }
            "xllcorner" | "xllcenter" | "xllcentre" => {
                dup(h.xll.is_some())?;
                h.xll = Some((parse_real(key, value)?, lower != "xllcorner"));
            }
            "yllcorner" | "yllcenter" | "yllcentre" => {
                dup(h.yll.is_some())?;
                h.yll = Some((parse_real(key, value)?, lower != "yllcorner"));
            }
            "cellsize" => {
                dup(h.cellsize.is_some())?;
                let s = parse_real(key, value)?;
                if s <= 0.0 {
                    return Err(format!("line {line_no}: cellsize {value} is not positive").into());
                }
                h.cellsize = Some(s);
            }
            "nodata_value" => {
                dup(h.nodata.is_some())?;
                h.nodata = Some(
                    value
                        .parse::<f64>()
                        .map_err(|_| format!("line {line_no}: NODATA_value {value:?} is not a number"))?,
                );
            }
            "dx" | "dy" => {
                return Err(format!(
                    "line {line_no}: {key} gives a separate x / y cell size; cells must be square (one cellsize)"
                )
                .into());
            }
            _ => return Err(format!("line {line_no}: unknown header key {key:?}").into()),
        }
    }
    let missing = |what: &str| format!("the header has no {what}");
    let ncols = h.ncols.ok_or_else(|| missing("ncols"))?;
    let nrows = h.nrows.ok_or_else(|| missing("nrows"))?;
    let (xll, x_centre) = h.xll.ok_or_else(|| missing("xllcorner or xllcenter"))?;
    let (yll, y_centre) = h.yll.ok_or_else(|| missing("yllcorner or yllcenter"))?;
    let s = h.cellsize.ok_or_else(|| missing("cellsize"))?;
    let origin_x = if x_centre { xll - 0.5 * s } else { xll };
    let south = if y_centre { yll - 0.5 * s } else { yll };
    let origin_y = south + nrows as f64 * s;
    let expected = limits.check(origin, nrows, ncols).map_err(Refusal::Terrain)?;
    // each value is at least one character and a separator (the last one may lack it)
    let room = rest / 2 + 1;
    if expected > room {
        return Err(format!(
            "the header claims nrows x ncols = {nrows} x {ncols} = {expected} values but the {rest} bytes after it \
             hold at most {room}"
        )
        .into());
    }
    let geometry = GridGeometry::new(nrows, ncols, s, origin_x, origin_y).map_err(|e| e.to_string())?;

    let nodata = h.nodata;
    let mut data = try_with_capacity(origin, expected).map_err(Refusal::Terrain)?;
    let mut last_line = 0;
    for (line_no, line) in lines {
        for token in line.split_whitespace() {
            if data.len() == expected {
                return Err(format!(
                    "line {line_no}: more values than nrows x ncols = {nrows} x {ncols} = {expected} (extra {token:?})"
                )
                .into());
            }
            let v: f64 = token.parse().map_err(|_| {
                format!("line {line_no}: {token:?} is not a number (value {} of {expected})", data.len() + 1)
            })?;
            let z = v as f32; // beyond f32's range becomes infinite, hence unknown
            data.push(if Some(v) == nodata || !z.is_finite() { f32::NAN } else { z });
        }
        last_line = line_no;
    }
    if data.len() != expected {
        return Err(format!(
            "line {last_line}: the file ends after {} of the nrows x ncols = {nrows} x {ncols} = {expected} values \
             ({} full rows)",
            data.len(),
            data.len() / ncols
        )
        .into());
    }
    Ok(Grid::from_vec(geometry, data).map_err(|e| e.to_string())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    #[test]
    fn reads_corner_and_centre_headers_case_insensitively() {
        let text = "NCOLS 3\nnrows 2\nxllcorner 100\nYLLCORNER 200.5\ncellsize 2\nNODATA_value -9999\n\
                    1 2 3\n4 -9999 1e300\n";
        let g = parse_ascii_grid(text).expect("valid grid");
        let geo = g.geometry();
        assert_eq!((geo.rows, geo.cols, geo.cell_size, geo.origin_x, geo.origin_y), (2, 3, 2.0, 100.0, 204.5));
        assert!(same(g.data(), &[1.0, 2.0, 3.0, 4.0, f32::NAN, f32::NAN]));

        let text = "ncols 2\nnrows 2\nXllCenter 1\nyllcenter 1\ncellsize 2\n1 2 3\n4\n";
        let g = parse_ascii_grid(text).expect("wrapped rows are fine");
        let geo = g.geometry();
        assert_eq!((geo.origin_x, geo.origin_y), (0.0, 4.0));
        assert_eq!(g.data(), &[1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn errors_name_the_line_and_the_problem() {
        let head = "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n";
        let cases = [
            (format!("{head}1 2\n3\n"), "line 7: the file ends after 3 of"),
            (format!("{head}1 2\n3 4 5\n"), "line 7: more values than"),
            (format!("{head}1 2\n3 x4\n"), "line 7: \"x4\" is not a number"),
            ("ncols 2\nnrows 2\nxllcorner 0\ncellsize 1\n1 2 3 4\n".to_string(), "no yllcorner or yllcenter"),
            ("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\n1 2 3 4\n".to_string(), "no cellsize"),
            ("ncols 2\nnrows two\n".to_string(), "line 2: nrows \"two\" is not a positive whole number"),
            ("ncols 0\n".to_string(), "line 1: ncols \"0\""),
            (format!("{head}ncols 2\n1 2 3 4\n"), "line 6: ncols is given twice"),
            (format!("{head}colour red\n1 2 3 4\n"), "line 6: unknown header key \"colour\""),
            (format!("{head}nodata_value\n1 2 3 4\n"), "line 6: header key \"nodata_value\" has no value"),
            (
                "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize -1\n".to_string(),
                "line 5: cellsize -1 is not positive",
            ),
            ("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ndx 1\ndy 2\n".to_string(), "line 5: dx gives a separate"),
            ("ncols 2\nnrows 2\nxllcorner nan\n".to_string(), "line 3: xllcorner \"nan\" is not a finite number"),
        ];
        for (text, needle) in cases {
            let err = parse_ascii_grid(&text).expect_err(needle);
            assert!(err.contains(needle), "expected {needle:?} in {err:?}");
        }
    }

    #[test]
    fn reads_a_file_and_names_it_in_errors() {
        let dir = std::env::temp_dir().join(format!("covrank-asc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join("tiny.asc");
        std::fs::write(&p, "ncols 1\nnrows 1\nxllcorner 0\nyllcorner 0\ncellsize 1\n7\n").expect("write");
        let g = read_ascii_grid(&p).expect("reads");
        assert_eq!(g.data(), &[7.0]);
        let bad = dir.join("bad.asc");
        std::fs::write(&bad, "ncols 1\n").expect("write");
        let err = read_ascii_grid(&bad).expect_err("no nrows");
        assert!(err.to_string().contains("bad.asc") && err.to_string().contains("no nrows"), "{err}");
        let err = read_ascii_grid(&dir.join("missing.asc")).expect_err("missing");
        assert!(matches!(err, TerrainError::Io { .. }));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn matches_the_raw_volcano_when_written_as_ascii() {
        let p = crate::test_data::dir().join("volcano_maungawhau_10m.f32");
        let raw = super::super::raw::read_raw_f32(&p).expect("volcano");
        let geo = raw.geometry();
        let mut text = format!(
            "ncols {}\nnrows {}\nxllcorner {}\nyllcorner {}\ncellsize {}\n",
            geo.cols,
            geo.rows,
            geo.origin_x,
            geo.origin_y - geo.rows as f64 * geo.cell_size,
            geo.cell_size
        );
        for r in 0..geo.rows {
            let row: Vec<String> = raw.row(r).iter().map(|v| v.to_string()).collect();
            text.push_str(&row.join(" "));
            text.push('\n');
        }
        let g = parse_ascii_grid(&text).expect("volcano as ascii");
        assert_eq!(g.geometry(), raw.geometry());
        assert!(same(g.data(), raw.data()));
    }

    #[test]
    fn size_claims_beyond_the_limit_or_the_text_are_refused_before_allocating() {
        let limits = DemLimits::default();
        let huge = b"ncols 46000\nnrows 46000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n";
        let err = read_ascii_grid_bytes(huge, &limits).expect_err("46 000^2");
        assert!(err.to_string().contains("claims 46000 x 46000 cells, more than the limit"), "{err}");
        let big = b"ncols 10000\nnrows 10000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n";
        let err = read_ascii_grid_bytes(big, &limits).expect_err("1e8 values in 6 bytes");
        assert!(err.to_string().contains("= 100000000 values but the 6 bytes after it hold at most 4"), "{err}");
        // exactly as many one-character values as the text can hold
        let tight = b"ncols 3\nnrows 1\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3";
        assert_eq!(read_ascii_grid_bytes(tight, &limits).expect("fits").data(), &[1.0, 2.0, 3.0]);
        let err = read_ascii_grid_bytes(tight, &DemLimits { max_cells: 2 }).expect_err("limit 2");
        assert!(err.to_string().contains("<memory>: claims 1 x 3 cells, more than the limit of 2"), "{err}");
        let err = read_ascii_grid_bytes(b"ncols \xff\n", &limits).expect_err("not UTF-8");
        assert!(err.to_string().contains("is not UTF-8"), "{err}");
    }
}
