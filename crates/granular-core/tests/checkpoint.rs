//! Checkpoints: a run saved, loaded and continued equals the run that never stopped, bit for
//! bit (grains, counters, diagnostics, random state, kicks, schedule position, clock origin);
//! saving changes nothing in the run; bad files and bad paths are refused with
//! `Error::Checkpoint`, and a failed save leaves no file behind.

use std::fs;
use std::path::{Path, PathBuf};

use granular_core::plate::Modulation;
use granular_core::presets::{
    elastic_gas, heated_gas, vibrated_layer, LayerContainer, VibratedLayer,
};
use granular_core::scene::{Change, Setting};
use granular_core::{Error, Scene, Simulation, Species};

/// A fresh, empty folder for one test's files.
fn folder(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("granular-checkpoint-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Every grain's position, velocity and angular velocity, the clock, the drive, the counters
/// and the diagnostics, compared by their bits.
fn assert_same(a: &Simulation, b: &Simulation, what: &str) {
    assert_eq!(a.n(), b.n(), "{what}: grain count");
    assert_eq!(
        a.time().to_bits(),
        b.time().to_bits(),
        "{what}: time {} vs {}",
        a.time(),
        b.time()
    );
    assert_eq!(
        a.cycles().map(f64::to_bits),
        b.cycles().map(f64::to_bits),
        "{what}: cycles"
    );
    assert_eq!(a.phase().to_bits(), b.phase().to_bits(), "{what}: phase");
    assert_eq!(a.counters(), b.counters(), "{what}: counters");
    let (da, db) = (a.diagnostics(), b.diagnostics());
    for (x, y) in [
        (da.largest_pair_overlap, db.largest_pair_overlap),
        (da.largest_wall_overlap, db.largest_wall_overlap),
        (da.largest_plate_jump, db.largest_plate_jump),
    ] {
        assert_eq!(
            x.to_bits(),
            y.to_bits(),
            "{what}: diagnostics {da:?} vs {db:?}"
        );
    }
    assert_eq!(
        a.pair_virial().to_bits(),
        b.pair_virial().to_bits(),
        "{what}: pair virial"
    );
    assert_eq!(
        format!("{:?}", a.drive()),
        format!("{:?}", b.drive()),
        "{what}: drive"
    );
    for i in 0..a.n() {
        for (name, x, y) in [
            ("position", a.position(i), b.position(i)),
            ("velocity", a.velocity(i), b.velocity(i)),
            (
                "angular velocity",
                a.angular_velocity(i),
                b.angular_velocity(i),
            ),
        ] {
            assert_eq!(
                x.to_array().map(f64::to_bits),
                y.to_array().map(f64::to_bits),
                "{what}: {name} of grain {i}: {x} vs {y}"
            );
        }
    }
}

/// Runs `scene` through `first` and `second` three ways: saved after `first`, loaded and
/// continued; saved after `first` and continued without loading; never saved. All three must
/// end bit for bit alike, and their checkpoints at the end must be the same bytes. Returns the
/// run that never saved.
fn resume_matches(
    scene: Scene,
    first: &dyn Fn(&mut Simulation),
    second: &dyn Fn(&mut Simulation),
    dir: &Path,
) -> Simulation {
    let start = dir.join("start.ckpt");
    let mut saved = Simulation::new(scene.clone()).unwrap();
    first(&mut saved);
    saved.save(&start).unwrap();
    let mut resumed = Simulation::load(&start).unwrap();
    assert_same(&saved, &resumed, "just loaded");
    let again = dir.join("again.ckpt");
    resumed.save(&again).unwrap();
    assert!(
        fs::read(&start).unwrap() == fs::read(&again).unwrap(),
        "a loaded run saves as it was saved"
    );
    second(&mut resumed);
    second(&mut saved);

    let mut plain = Simulation::new(scene).unwrap();
    first(&mut plain);
    second(&mut plain);
    assert_same(&resumed, &plain, "resumed vs uninterrupted");
    assert_same(&saved, &plain, "saved on the way vs never saved");

    let (end_resumed, end_plain) = (dir.join("resumed.ckpt"), dir.join("plain.ckpt"));
    resumed.save(&end_resumed).unwrap();
    plain.save(&end_plain).unwrap();
    assert!(
        fs::read(&end_resumed).unwrap() == fs::read(&end_plain).unwrap(),
        "the whole state at the end is the same, byte for byte"
    );
    plain
}

fn advance_to(until: f64) -> impl Fn(&mut Simulation) {
    move |sim| {
        sim.advance(until, u64::MAX).unwrap();
    }
}

#[test]
fn a_vibrated_frictional_layer_resumes_bit_for_bit() {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 20.0,
        ly: 5.0,
        subharmonic: 0.05,
        phase: 1.0,
        ..VibratedLayer::default()
    })
    .unwrap();
    // A −0 must come back as −0, not as the default +0 the scene's text form stands for.
    scene.drive.as_mut().unwrap().phase_shift = -0.0;
    scene.schedule = vec![
        Change {
            cycle: 1,
            phase: 0.3,
            set: Setting::Modulation(Modulation {
                depth: 0.5,
                frequency: 0.01,
            }),
        },
        Change {
            cycle: 3,
            phase: 0.25,
            set: Setting::Gamma(3.5),
        },
        Change {
            cycle: 3,
            phase: 0.6,
            set: Setting::Friction(0.3),
        },
    ];
    scene.collapse.contact_time = 1e-4;
    let period = 1.0 / scene.drive.unwrap().frequency;
    let dir = folder("layer");
    let check = |sim: &Simulation| {
        assert!(sim.is_rough());
        assert_eq!(
            sim.counters().schedule_changes,
            1,
            "one change before the save, two after"
        );
    };
    let first = |sim: &mut Simulation| {
        sim.advance(2.37 * period, u64::MAX).unwrap();
        check(sim);
    };
    let end = resume_matches(scene.clone(), &first, &advance_to(4.0 * period), &dir);
    assert_eq!(end.counters().schedule_changes, 3);
    assert!(end.counters().plate_collisions > 0 && end.counters().pair_collisions > 0);

    // Saved right after an event, in the middle of a call's event budget.
    let first = |sim: &mut Simulation| {
        sim.advance(f64::INFINITY, 60_000).unwrap();
        let cycles = sim.cycles().unwrap();
        assert!(cycles > 1.5 && cycles < 3.0, "saved after {cycles} cycles");
        check(sim);
    };
    resume_matches(scene, &first, &advance_to(3.5 * period), &dir);
    let loaded = Simulation::load(dir.join("start.ckpt")).unwrap();
    assert_eq!(
        loaded.drive().unwrap().phase_shift.to_bits(),
        (-0.0f64).to_bits()
    );
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_heated_gas_resumes_bit_for_bit_with_its_random_numbers_mid_stream() {
    let scene = heated_gas(500, 0.1, 0.8, 7).unwrap();
    let dir = folder("heated");
    let first = |sim: &mut Simulation| {
        sim.advance(f64::INFINITY, 12_345).unwrap();
        let kicks = sim.counters().kicks;
        assert!(
            kicks > 0 && !kicks.is_multiple_of(250),
            "saved within a round of kicks ({kicks})"
        );
    };
    resume_matches(scene.clone(), &first, &advance_to(3.0), &dir);

    // Saved at a time between events, with a kick pending.
    resume_matches(scene, &advance_to(1.2345), &advance_to(2.5), &dir);
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_bidisperse_mixture_in_a_cylinder_resumes_bit_for_bit() {
    let scene = vibrated_layer(&VibratedLayer {
        container: LayerContainer::Cylinder { diameter: 14.0 },
        depth: 2.0,
        gamma: 4.0,
        f_star: 0.4,
        species: vec![
            Species::unit(),
            Species {
                diameter: 3.0,
                mass: 13.5,
                inertia_factor: 0.4,
            },
        ],
        composition: vec![0.95, 0.05],
        seed: 5,
        ..VibratedLayer::default()
    })
    .unwrap();
    assert!(
        scene.grains.species.contains(&1),
        "large grains: a second neighbour grid"
    );
    let mut scene = scene;
    scene.collapse.contact_time = 1e-4;
    let period = 1.0 / scene.drive.unwrap().frequency;
    let dir = folder("cylinder");
    let end = resume_matches(
        scene,
        &advance_to(2.5 * period),
        &advance_to(5.0 * period),
        &dir,
    );
    assert!(end.counters().wall_collisions > 0, "{:?}", end.counters());
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_gas_resumes_bit_for_bit_across_shifts_of_the_clock_origin() {
    // The clock is shifted back every 1024 time units: once before the save, once after.
    let scene = elastic_gas(20, 0.05, 3).unwrap();
    let dir = folder("origin");
    let end = resume_matches(scene, &advance_to(1500.0), &advance_to(2600.0), &dir);
    assert_eq!(end.time(), 2600.0);
    fs::remove_dir_all(dir).unwrap();
}

/// The bytes of a small checkpoint of a rough layer on a plate, saved in `dir` as good.ckpt.
fn small_checkpoint(dir: &Path) -> Vec<u8> {
    let mut scene = vibrated_layer(&VibratedLayer {
        lx: 6.0,
        ly: 3.0,
        depth: 2.0,
        ..VibratedLayer::default()
    })
    .unwrap();
    scene.collapse.contact_time = 1e-4;
    let mut sim = Simulation::new(scene).unwrap();
    sim.advance(f64::INFINITY, 3000).unwrap();
    let path = dir.join("good.ckpt");
    sim.save(&path).unwrap();
    fs::read(&path).unwrap()
}

/// The reason `load` gives for `bytes` written to a file, checking that the error names it.
fn refusal(dir: &Path, bytes: &[u8]) -> String {
    let path = dir.join("bad.ckpt");
    fs::write(&path, bytes).unwrap();
    reason_for(&path, Simulation::load(&path).map(|_| ()))
}

fn reason_for(path: &Path, result: granular_core::Result<()>) -> String {
    match result {
        Err(Error::Checkpoint {
            path: named,
            reason,
        }) => {
            assert_eq!(named, path.display().to_string());
            let message = Error::Checkpoint {
                path: named,
                reason: reason.clone(),
            }
            .to_string();
            assert!(message.contains(&path.display().to_string()) && message.contains(&reason));
            reason
        }
        other => panic!(
            "expected a checkpoint error for {}, got {other:?}",
            path.display()
        ),
    }
}

/// FNV-1a 64 of bytes 0..36 and the body, as the header holds it.
fn fix_checksum(bytes: &mut [u8]) {
    let hash = bytes[..36]
        .iter()
        .chain(&bytes[44..])
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        });
    bytes[36..44].copy_from_slice(&hash.to_le_bytes());
}

#[test]
fn truncated_corrupted_and_foreign_files_are_refused() {
    let dir = folder("corrupt");
    let good = small_checkpoint(&dir);
    let len = good.len();
    println!("a checkpoint of 36 grains: {len} bytes");
    assert!(Simulation::load(dir.join("good.ckpt")).is_ok());

    assert!(refusal(&dir, &[]).contains("empty"));
    let mut cuts: Vec<usize> = vec![1, 5, 8, 12, 30, 43, 44, 45, len / 2, len - 1];
    cuts.extend((1..100).map(|k| k * len / 100));
    for cut in cuts {
        let reason = refusal(&dir, &good[..cut]);
        assert!(reason.contains("truncated"), "cut at {cut}: {reason}");
    }
    let mut longer = good.clone();
    longer.extend_from_slice(b"more");
    assert!(refusal(&dir, &longer).contains("4 bytes beyond"));

    for at in 0..44 {
        let mut bad = good.clone();
        bad[at] ^= 0x10;
        let reason = refusal(&dir, &bad);
        let expected = match at {
            0..=7 => "not a granular checkpoint",
            8..=11 => "format version",
            28..=35 => "header announces",
            _ => "corrupted",
        };
        assert!(reason.contains(expected), "byte {at} flipped: {reason}");
    }
    for k in 0..200 {
        let mut bad = good.clone();
        bad[44 + k * (len - 44) / 200] ^= 0x01;
        let reason = refusal(&dir, &bad);
        assert!(reason.contains("corrupted"), "body byte flipped: {reason}");
    }

    let current = u32::from_le_bytes(good[8..12].try_into().unwrap());
    for other in [current - 1, current + 1] {
        let mut bytes = good.clone();
        bytes[8..12].copy_from_slice(&other.to_le_bytes());
        fix_checksum(&mut bytes);
        let reason = refusal(&dir, &bytes);
        assert!(
            reason.contains(&format!("format version {other}"))
                && reason.contains(&format!("reads version {current}")),
            "{reason}"
        );
    }

    let scene = elastic_gas(20, 0.05, 3).unwrap().to_toml().unwrap();
    assert!(refusal(&dir, scene.as_bytes()).contains("not a granular checkpoint"));
    fs::remove_dir_all(dir).unwrap();
}

/// With a checksum that vouches for them, changed bytes either fail to decode, are found
/// inconsistent, or give a state that loads: never a panic.
#[test]
fn bytes_changed_behind_a_valid_checksum_never_panic() {
    let dir = folder("forged");
    let good = small_checkpoint(&dir);
    let len = good.len();
    let (mut refused, mut loaded) = (0, 0);
    for k in 0..400 {
        let mut bad = good.clone();
        let at = 44 + k * (len - 44) / 400;
        bad[at] = bad[at].wrapping_add(1 + k as u8 % 7);
        fix_checksum(&mut bad);
        let path = dir.join("forged.ckpt");
        fs::write(&path, &bad).unwrap();
        match Simulation::load(&path) {
            Ok(_) => loaded += 1,
            Err(Error::Checkpoint { reason, .. }) => {
                assert!(
                    reason.starts_with("cannot decode") || reason.starts_with("inconsistent"),
                    "{reason}"
                );
                refused += 1;
            }
            Err(e) => panic!("not a checkpoint error: {e:?}"),
        }
    }
    println!("changed bytes behind a valid checksum: {refused} refused, {loaded} loaded");
    assert!(refused > 0);
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_paths_are_refused_and_a_failed_save_leaves_nothing() {
    let dir = folder("paths");
    let sim = Simulation::new(elastic_gas(20, 0.05, 3).unwrap()).unwrap();

    let missing = dir.join("missing.ckpt");
    assert!(reason_for(&missing, Simulation::load(&missing).map(|_| ())).contains("cannot read"));
    assert!(reason_for(&dir, Simulation::load(&dir).map(|_| ())).contains("is a folder"));

    let nowhere = dir.join("no such folder").join("run.ckpt");
    let reason = reason_for(&nowhere, sim.save(&nowhere));
    assert!(reason.contains("cannot create a file in"), "{reason}");
    assert!(!nowhere.exists());

    // A folder in the way: the temporary file is written, the rename fails, and it is removed.
    let occupied = dir.join("occupied");
    fs::create_dir(&occupied).unwrap();
    fs::write(occupied.join("inside"), b"kept").unwrap();
    let reason = reason_for(&occupied, sim.save(&occupied));
    assert!(reason.contains("cannot write it"), "{reason}");
    assert_eq!(files_in(&dir), vec!["occupied".to_string()]);
    assert_eq!(files_in(&occupied), vec!["inside".to_string()]);

    assert!(reason_for(Path::new(""), sim.save("")).contains("names no file"));

    // A good save replaces an old file whole, and leaves nothing else beside it.
    let path = dir.join("run.ckpt");
    fs::write(&path, b"an older file").unwrap();
    sim.save(&path).unwrap();
    assert_eq!(
        files_in(&dir),
        vec!["occupied".to_string(), "run.ckpt".to_string()]
    );
    assert_same(
        &Simulation::load(&path).unwrap(),
        &sim,
        "saved over an old file",
    );
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_note_travels_with_the_checkpoint() {
    let dir = folder("note");
    let sim = Simulation::new(elastic_gas(20, 0.05, 3).unwrap()).unwrap();
    let path = dir.join("noted.ckpt");
    sim.save_with_note(&path, "{\"made by\": \"a front end\"} ✓")
        .unwrap();
    let (loaded, note) = Simulation::load_with_note(&path).unwrap();
    assert_eq!(note, "{\"made by\": \"a front end\"} ✓");
    assert_same(&loaded, &sim, "with a note");
    sim.save(&path).unwrap();
    assert_eq!(Simulation::load_with_note(&path).unwrap().1, "");
    fs::remove_dir_all(dir).unwrap();
}
