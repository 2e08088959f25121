//! A snapshot: a self-contained copy of the state at one time. Taking one changes nothing.

use crate::engine::Simulation;

#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub time: f64,
    /// Drive cycles elapsed, and the phase in [0, 1) (0 without a plate).
    pub cycles: Option<f64>,
    pub phase: f64,
    pub plate_height: f64,
    pub plate_velocity: f64,
    /// Box lengths (for a plate container the height is the grid's, or the lid's).
    pub box_size: [f64; 3],
    pub ids: Vec<u32>,
    pub species: Vec<u32>,
    pub diameters: Vec<f64>,
    pub masses: Vec<f64>,
    /// Row-major (n, 3).
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    /// None in a smooth scene.
    pub angular_velocities: Option<Vec<f64>>,
}

impl Snapshot {
    pub fn of(sim: &Simulation) -> Snapshot {
        let n = sim.n();
        let flat = |f: &dyn Fn(usize) -> glam::DVec3| -> Vec<f64> {
            (0..n).flat_map(|i| f(i).to_array()).collect()
        };
        let (plate_height, plate_velocity) = sim.plate();
        let scene = sim.scene();
        let mut box_size = scene.container.size;
        if let crate::scene::Vertical::Plate { lid: Some(lid) } = scene.container.z {
            box_size[2] = lid;
        }
        Snapshot {
            time: sim.time(),
            cycles: sim.cycles(),
            phase: sim.phase(),
            plate_height,
            plate_velocity,
            box_size,
            ids: (0..n as u32).collect(),
            species: (0..n).map(|i| sim.species_of(i)).collect(),
            diameters: (0..n).map(|i| 2.0 * sim.radius(i)).collect(),
            masses: (0..n).map(|i| sim.mass(i)).collect(),
            positions: flat(&|i| sim.position(i)),
            velocities: flat(&|i| sim.velocity(i)),
            angular_velocities: sim.is_rough().then(|| flat(&|i| sim.angular_velocity(i))),
        }
    }

    pub fn n(&self) -> usize {
        self.ids.len()
    }
}
