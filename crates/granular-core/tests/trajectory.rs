//! Regression guard for optimisations: fixed scenes run a fixed number of events and the state
//! they reach is fingerprinted bit for bit. An optimisation must leave these numbers alone; a
//! change of the physics or of the event order must change them on purpose, with the reason
//! in its commit. (The drive's sin and cos come from the platform's libm: the fingerprints hold for
//! one platform and toolchain, as the determinism promise does.)

mod common;

use common::with_skin;
use granular_core::presets::{elastic_gas, heated_gas, vibrated_layer, VibratedLayer};
use granular_core::{Scene, Simulation, Species};

/// FNV-1a over the bits of every position, velocity and angular velocity, and the counters.
fn fingerprint(scene: Scene, events: u64) -> u64 {
    let mut sim = Simulation::new(scene).unwrap();
    sim.advance(f64::INFINITY, events).unwrap();
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            hash = (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for i in 0..sim.n() {
        for v in [sim.position(i), sim.velocity(i), sim.angular_velocity(i)] {
            v.to_array().iter().for_each(|c| eat(c.to_bits()));
        }
    }
    let c = sim.counters();
    for x in [
        c.events,
        c.pair_collisions,
        c.plate_collisions,
        c.cell_crossings,
        c.stale_events,
    ] {
        eat(x);
    }
    eat(sim.time().to_bits());
    hash
}

/// The skin the dense gases' fingerprints were taken at: they guard the engine's arithmetic,
/// which a change of the default skin (now 0.3, `Scene::neighbour_skin`) leaves alone.
const FINGERPRINTED_SKIN: f64 = 0.25;

#[test]
fn elastic_gas_trajectory_is_unchanged() {
    let hash = fingerprint(elastic_gas(2000, 0.3, 1).unwrap(), 300_000);
    assert_eq!(hash, GAS, "got {hash:#x}");
}

#[test]
fn vibrated_layer_trajectory_is_unchanged() {
    let scene = vibrated_layer(&VibratedLayer {
        lx: 30.0,
        ly: 6.0,
        depth: 4.0,
        ..VibratedLayer::default()
    })
    .unwrap();
    let hash = fingerprint(scene, 300_000);
    assert_eq!(hash, LAYER, "got {hash:#x}");
}

/// A dense gas runs on neighbour lists (the default at φ ≥ 1/3): their rebuilds, rows and
/// searches must leave its run alone too. Fingerprinted when a list rebuild began keeping the
/// grain's stored contact instead of predicting it again from the rebuilt list: the contact
/// times it keeps were computed from the grain's stored position before the rebuild brought
/// it up to date, so they differ from the old ones in the last bits (the same collisions at
/// the same times to round-off: `lists_and_cells_find_the_same_first_collisions`; no contact
/// missed: the engine's `no_pair_touches_before_one_of_its_grains_is_due`).
#[test]
fn dense_gas_on_neighbour_lists_trajectory_is_unchanged() {
    let hash = fingerprint(
        with_skin(elastic_gas(2000, 0.45, 1).unwrap(), FINGERPRINTED_SKIN),
        300_000,
    );
    assert_eq!(hash, DENSE_GAS, "got {hash:#x}");
}

/// 40 000 grains hold more state than a core's own cache. The elastic gas files its cells'
/// grains in rows of slots, whose walk is not prefetched; the dilute heated gas keeps linked
/// cells, and the engine prefetches the next events' neighbourhoods and the coming kicks'; so
/// it does for 10⁵ grains of the elastic gas, whose state outgrows slotting, and for 20 000
/// grains of the dense gases on neighbour lists. A prefetching run also reads a stored pair
/// event's partner counter an event late (`Simulation::read_partner_counters`). The
/// fingerprints of the gases of 40 000 were taken before prefetching existed, that of 10⁵
/// before the slotted walk, those of the dense gases before counters were read late.
#[test]
fn gases_larger_than_a_core_cache_keep_their_trajectories() {
    let hash = fingerprint(elastic_gas(40_000, 0.3, 2).unwrap(), 200_000);
    assert_eq!(hash, LARGE_GAS, "got {hash:#x}");
    let hash = fingerprint(heated_gas(40_000, 0.0429, 0.5, 2).unwrap(), 200_000);
    assert_eq!(hash, LARGE_HEATED_GAS, "got {hash:#x}");
    let hash = fingerprint(elastic_gas(100_000, 0.3, 2).unwrap(), 200_000);
    assert_eq!(hash, LARGER_GAS, "got {hash:#x}");
    let hash = fingerprint(
        with_skin(elastic_gas(20_000, 0.45, 2).unwrap(), FINGERPRINTED_SKIN),
        200_000,
    );
    assert_eq!(hash, LARGE_DENSE_GAS, "got {hash:#x}");
    let hash = fingerprint(
        with_skin(heated_gas(20_000, 0.4, 0.5, 2).unwrap(), FINGERPRINTED_SKIN),
        200_000,
    );
    assert_eq!(hash, LARGE_DENSE_HEATED_GAS, "got {hash:#x}");
}

/// Sorting grains in memory by cell changes where their state is stored, never the run: with
/// sorts every third of an event per grain, never, or at the default interval, heated gases
/// (kicks pick grains by id), dense gases on neighbour lists, and a rough layer mixed at size
/// ratio 4 (two grids) come out bit for bit the same; and the mixture runs as it did on linked
/// cells.
#[test]
fn sorting_grains_in_memory_leaves_the_trajectory_alone() {
    let glass = Species {
        diameter: 4.0,
        mass: 64.0 * 2.5 / 8.9,
        inertia_factor: 0.4,
    };
    let mixture = vibrated_layer(&VibratedLayer {
        lx: 40.0,
        ly: 12.0,
        depth: 5.0,
        species: vec![Species::unit(), glass],
        composition: vec![0.97, 0.03],
        ..VibratedLayer::default()
    })
    .unwrap();
    let mixture_of_sizes = mixture.clone();
    // The dense gases run on neighbour lists, whose rows are renamed with the grains.
    for scene in [
        heated_gas(1000, 0.1, 0.5, 3).unwrap(),
        heated_gas(1000, 0.4, 0.5, 3).unwrap(),
        elastic_gas(1000, 0.45, 3).unwrap(),
        mixture,
    ] {
        let prints: Vec<u64> = [0.0, 0.3, 20.0]
            .iter()
            .map(|&interval| {
                let mut s = scene.clone();
                s.numerics.sort_interval = interval;
                fingerprint(s, 100_000)
            })
            .collect();
        assert!(prints.iter().all(|&p| p == prints[0]), "{prints:x?}");
    }
    // Taken before the mixture's two grids were slotted.
    let hash = fingerprint(mixture_of_sizes, 200_000);
    assert_eq!(hash, MIXTURE, "got {hash:#x}");
}

/// The pair tests run eight, four or one at a time as the processor allows (or as
/// `GRANULAR_PAIR_TEST_WIDTH` asks), and every width must leave the fingerprints above: this
/// test binary runs them again under each narrower width than the processor's own (on a
/// processor without AVX2 there is none, and the fingerprints themselves test width 1).
#[test]
fn every_pair_test_width_keeps_the_trajectories() {
    if std::env::var_os("GRANULAR_PAIR_TEST_WIDTH").is_some() {
        return;
    }
    let fingerprinted = [
        "elastic_gas_trajectory_is_unchanged",
        "vibrated_layer_trajectory_is_unchanged",
        "dense_gas_on_neighbour_lists_trajectory_is_unchanged",
        "sorting_grains_in_memory_leaves_the_trajectory_alone",
    ];
    let widest = granular_core::engine::pair_test_width();
    for width in [4, 1].into_iter().filter(|&w| w < widest) {
        let run = std::process::Command::new(std::env::current_exe().unwrap())
            .env("GRANULAR_PAIR_TEST_WIDTH", width.to_string())
            .args(["--exact", "--test-threads", "1"])
            .args(fingerprinted)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&run.stdout);
        assert!(run.status.success(), "width {width}:\n{said}");
        let passed = format!("{} passed", fingerprinted.len());
        assert!(said.contains(&passed), "width {width}:\n{said}");
    }
}

const GAS: u64 = 0x365cc19300a90485;
const LAYER: u64 = 0xa99c90aa1eece9ca;
const DENSE_GAS: u64 = 0x6b2ef5b87ca6abc7;
const LARGE_GAS: u64 = 0x82e6a6961e75461c;
const LARGE_HEATED_GAS: u64 = 0x7029edf95d544d15;
const LARGER_GAS: u64 = 0x5491d3c5e0697f84;
const LARGE_DENSE_GAS: u64 = 0x5e65cf893537b091;
const LARGE_DENSE_HEATED_GAS: u64 = 0x6a872eaa0dd14046;
const MIXTURE: u64 = 0xa3b183fb73ab1725;
