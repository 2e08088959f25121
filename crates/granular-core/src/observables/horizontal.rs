//! Fields on a horizontal nx × ny grid (ny = 1 for a quasi-2d layer), integrated over height:
//! grains per cell, their mean height, the layer's bottom and top, and the cell's momentum,
//! averaged over any number of frames (the seed's figs. 2.4 and 2.9).
//!
//! The bottom and top of the layer in a cell are quantiles of the heights of the grain centres
//! in the cell in one frame, linearly interpolated between order statistics: the q-quantile
//! and the (1 − q)-quantile. q = 0 gives the lowest and highest centre; q > 0 makes the top
//! robust against a few grains thrown high above the layer. They are averaged over the frames
//! in which the cell holds at least one grain.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{check_range, Error, Result};
use crate::observables::{check_count, map_chunks, Frame, Height, CHUNK, MAX_BINS};

/// The grid and the quantile that defines the layer's bottom and top.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    pub height: Height,
    /// Cells along x and y, each spanning the box: cell (ix, iy) covers
    /// [ix·Lx/nx, (ix + 1)·Lx/nx) × [iy·Ly/ny, (iy + 1)·Ly/ny).
    pub nx: usize,
    pub ny: usize,
    /// q in [0, 0.5]: bottom = q-quantile, top = (1 − q)-quantile of the centre heights.
    pub quantile: f64,
}

/// Averages in one grid cell. Number and momentum are NaN while no frame has been added; the
/// heights are NaN while no grain has fallen in the cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridCell {
    /// The cell [x_lo, x_hi) × [y_lo, y_hi).
    pub x_lo: f64,
    pub x_hi: f64,
    pub y_lo: f64,
    pub y_hi: f64,
    /// Frames added.
    pub samples: u64,
    /// Frames in which the cell held at least one grain.
    pub occupied: u64,
    /// Mean number of grains in the column above the cell per frame.
    pub number: f64,
    /// Mean height of the grain centres, over all grain samples.
    pub mean_height: f64,
    /// Mean over occupied frames of the bottom and top quantiles of the centre heights.
    pub bottom: f64,
    pub top: f64,
    /// Total momentum Σ m v of the cell's grains, mean per frame: (p_x, p_y) horizontal,
    /// p_z vertical.
    pub momentum: [f64; 3],
}

const NUMBER: usize = 0;
const HEIGHT: usize = 1;
const MOMENTUM: usize = 2;
const BOTTOM: usize = 5;
const TOP: usize = 6;
const OCCUPIED: usize = 7;
const FIELDS: usize = 8;

/// Accumulates grid fields over frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HorizontalFields {
    spec: GridSpec,
    /// Horizontal box lengths of the first frame; later frames must match.
    size: Option<[f64; 2]>,
    frames: u64,
    /// Sums per cell, x fastest: [iy][ix][field].
    sums: Vec<f64>,
}

impl HorizontalFields {
    pub fn new(spec: GridSpec) -> Result<HorizontalFields> {
        check_count("nx", spec.nx)?;
        check_count("ny", spec.ny)?;
        if spec.nx.saturating_mul(spec.ny) > MAX_BINS {
            return Err(Error::invalid(
                "ny",
                spec.ny,
                format!(
                    "with nx = {} gives more than the {MAX_BINS} cells allowed",
                    spec.nx
                ),
            ));
        }
        check_range("quantile", spec.quantile, 0.0, 0.5)?;
        Ok(HorizontalFields {
            spec,
            size: None,
            frames: 0,
            sums: vec![0.0; spec.nx * spec.ny * FIELDS],
        })
    }

    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// Frames added.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Adds one frame. Its horizontal box lengths must equal those of the first frame.
    pub fn add(&mut self, frame: &Frame) -> Result<()> {
        frame.check()?;
        let size = [frame.box_size[0], frame.box_size[1]];
        let first = *self.size.get_or_insert(size);
        for a in 0..2 {
            if size[a] != first[a] {
                return Err(Error::invalid(
                    format!("box_size[{a}]"),
                    size[a],
                    format!("must equal that of the first frame added, {}", first[a]),
                ));
            }
        }
        let (nx, ny) = (self.spec.nx, self.spec.ny);
        let index =
            |x: f64, l: f64, n: usize| (((x / l) * n as f64).floor().max(0.0) as usize).min(n - 1);
        let cell_of: Vec<u32> = map_chunks(frame.n(), 0, |range| {
            range
                .map(|i| {
                    let p = frame.position(i);
                    (index(p.y, size[1], ny) * nx + index(p.x, size[0], nx)) as u32
                })
                .collect::<Vec<u32>>()
        })
        .concat();
        let cells = nx * ny;
        let mut start = vec![0usize; cells + 1];
        for &c in &cell_of {
            start[c as usize + 1] += 1;
        }
        for c in 0..cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0usize; cell_of.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            order[fill[c as usize]] = i;
            fill[c as usize] += 1;
        }
        let height = self.spec.height;
        let q = self.spec.quantile;
        let fields = |c: usize| {
            let grains = &order[start[c]..start[c + 1]];
            let mut f = [0.0; FIELDS];
            if grains.is_empty() {
                return f;
            }
            let mut z: Vec<f64> = grains.iter().map(|&i| frame.height(i, height)).collect();
            f[NUMBER] = grains.len() as f64;
            f[HEIGHT] = z.iter().sum();
            for &i in grains {
                let p = frame.masses[i] * frame.velocity(i);
                for a in 0..3 {
                    f[MOMENTUM + a] += p[a];
                }
            }
            z.sort_by(f64::total_cmp);
            f[BOTTOM] = quantile(&z, q);
            f[TOP] = quantile(&z, 1.0 - q);
            f[OCCUPIED] = 1.0;
            f
        };
        // Each cell is summed on its own, so the order cells are visited in changes nothing.
        let per_cell: Vec<[f64; FIELDS]> = if frame.n() > CHUNK {
            (0..cells).into_par_iter().map(fields).collect()
        } else {
            (0..cells).map(fields).collect()
        };
        for (s, f) in self.sums.chunks_exact_mut(FIELDS).zip(&per_cell) {
            for (x, y) in s.iter_mut().zip(f) {
                *x += y;
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// The averages in cell (ix, iy); panics outside nx × ny.
    pub fn cell(&self, ix: usize, iy: usize) -> GridCell {
        let (nx, ny) = (self.spec.nx, self.spec.ny);
        let f = &self.sums[(iy * nx + ix) * FIELDS..][..FIELDS];
        let [lx, ly] = self.size.unwrap_or([f64::NAN; 2]);
        let ratio = |x: f64, n: f64| if n > 0.0 { x / n } else { f64::NAN };
        let frames = self.frames as f64;
        GridCell {
            x_lo: ix as f64 * lx / nx as f64,
            x_hi: (ix + 1) as f64 * lx / nx as f64,
            y_lo: iy as f64 * ly / ny as f64,
            y_hi: (iy + 1) as f64 * ly / ny as f64,
            samples: self.frames,
            occupied: f[OCCUPIED] as u64,
            number: ratio(f[NUMBER], frames),
            mean_height: ratio(f[HEIGHT], f[NUMBER]),
            bottom: ratio(f[BOTTOM], f[OCCUPIED]),
            top: ratio(f[TOP], f[OCCUPIED]),
            momentum: [0, 1, 2].map(|a| ratio(f[MOMENTUM + a], frames)),
        }
    }

    /// All cells, x fastest: `cells()[iy * nx + ix] == cell(ix, iy)`.
    pub fn cells(&self) -> Vec<GridCell> {
        (0..self.spec.ny)
            .flat_map(|iy| (0..self.spec.nx).map(move |ix| self.cell(ix, iy)))
            .collect()
    }
}

/// The p-quantile of ascending `sorted` (not empty), interpolated linearly between the order
/// statistics at ⌊p(n − 1)⌋ and ⌈p(n − 1)⌉.
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = p * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

#[cfg(test)]
mod tests {
    use super::quantile;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let z = [1.0, 2.0, 4.0, 8.0, 16.0];
        assert_eq!(quantile(&z, 0.0), 1.0);
        assert_eq!(quantile(&z, 1.0), 16.0);
        assert_eq!(quantile(&z, 0.5), 4.0);
        // h = 0.1·4 = 0.4: 1 + 0.4·(2 − 1).
        assert!((quantile(&z, 0.1) - 1.4).abs() < 1e-15);
        assert_eq!(quantile(&[3.0], 0.3), 3.0);
    }
}
