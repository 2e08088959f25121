//! Grain–grain collisions per grain per cycle by height and drive phase (seed eq. 6.4, fig.
//! 6.4), from the engine's collision record and the slab fields of the same window.

use crate::engine::CollisionRecord;
use crate::error::{check_positive, Error, Result};
use crate::observables::{Height, SlabFields, SlabSpec};
use serde::{Deserialize, Serialize};

/// Collision counts in the bins of a [`SlabSpec`]: each collision counts once for each of its
/// two grains, in the bin of that grain's centre (above the plate as it stood then, for
/// [`Height::AbovePlate`]) and of the drive phase at that moment.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CollisionRates {
    spec: SlabSpec,
    n_z: usize,
    /// counts[ip·n_z + iz].
    counts: Vec<u64>,
    collisions: u64,
}

impl CollisionRates {
    pub fn new(spec: SlabSpec) -> Result<CollisionRates> {
        // The same rules as the fields the rates are divided by.
        let fields = SlabFields::new(spec)?;
        let n_z = fields.n_z();
        Ok(CollisionRates {
            spec,
            n_z,
            counts: vec![0; n_z * spec.n_phase],
            collisions: 0,
        })
    }

    pub fn spec(&self) -> &SlabSpec {
        &self.spec
    }

    /// Collisions added so far.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// Counts `records`; nothing is counted if one is malformed (a phase outside [0, 1)).
    /// `z_period` is the box height when z is periodic: heights are then taken modulo it (a
    /// record holds positions as the grains' flights have them, which may lie an image away).
    pub fn add(&mut self, records: &[CollisionRecord], z_period: Option<f64>) -> Result<()> {
        if let Some(l) = z_period {
            check_positive("z_period", l)?;
        }
        for (k, r) in records.iter().enumerate() {
            if !(0.0..1.0).contains(&r.phase) {
                return Err(Error::invalid(
                    format!("records[{k}].phase"),
                    r.phase,
                    "in [0, 1)",
                ));
            }
        }
        let n_phase = self.spec.n_phase;
        for r in records {
            let origin = match self.spec.height {
                Height::Absolute => 0.0,
                Height::AbovePlate => r.plate_height,
            };
            let ip = ((r.phase * n_phase as f64) as usize).min(n_phase - 1);
            for z in [r.first_position.z, r.second_position.z] {
                let z = z_period.map_or(z, |l| z.rem_euclid(l));
                let u = (z - origin - self.spec.z_min) / self.spec.dz;
                if u >= 0.0 && z - origin < self.spec.z_max && (u as usize) < self.n_z {
                    self.counts[ip * self.n_z + u as usize] += 1;
                }
            }
            self.collisions += 1;
        }
        Ok(())
    }

    /// Raw counts of grain participations, indexed `[phase][height]`.
    pub fn counts(&self) -> Vec<Vec<u64>> {
        self.counts.chunks(self.n_z).map(|c| c.to_vec()).collect()
    }

    /// Collisions per grain per cycle in each (phase, height) bin over a window of `cycles`
    /// drive cycles (or units of time, for a gas without a plate): the bin's count over the
    /// mean number of grains in it, from `fields` sampled over the same window with the
    /// same spec, and over `cycles`. Summing a height's phase bins gives its rate per cycle.
    /// NaN where no grain was seen.
    pub fn per_grain_per_cycle(&self, fields: &SlabFields, cycles: f64) -> Result<Vec<Vec<f64>>> {
        check_positive("cycles", cycles)?;
        if *fields.spec() != self.spec {
            return Err(Error::invalid(
                "fields",
                format!("{:?}", fields.spec()),
                format!("must be binned as the collisions are ({:?})", self.spec),
            ));
        }
        Ok((0..self.spec.n_phase)
            .map(|ip| {
                (0..self.n_z)
                    .map(|iz| {
                        let number = fields.bin(iz, ip).number;
                        let count = self.counts[ip * self.n_z + iz] as f64;
                        if number > 0.0 {
                            count / (number * cycles)
                        } else {
                            f64::NAN
                        }
                    })
                    .collect()
            })
            .collect())
    }
}
