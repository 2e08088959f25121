//! Checkpoints: the whole evolving state of a simulation in one file, so that a run can stop
//! and later go on exactly as if it had never stopped, bit for bit.
//!
//! Grains are stored lazily, each at its own last event time, as the engine holds them:
//! advancing them to a common time would round their positions differently from the run that
//! never stopped. Everything else is stored as it is too (event list and queue, cell lists,
//! counters, diagnostics, random state, kick order, schedule position, plate phases, clock
//! origin, materials), so that nothing has to be rebuilt and nothing can come out different.
//!
//! Layout, integers little-endian:
//!
//! | bytes  | content                                                          |
//! |--------|------------------------------------------------------------------|
//! | 0..8   | magic `GRANCKPT`                                                 |
//! | 8..12  | format version (u32)                                             |
//! | 12..28 | version of granular-core that wrote the file, UTF-8, zero-padded |
//! | 28..36 | length of the body in bytes (u64)                                |
//! | 36..44 | FNV-1a 64 checksum of bytes 0..36 followed by the body (u64)     |
//! | 44..   | body: CBOR of `{ simulation, note }`                             |
//!
//! CBOR keeps every f64 bit for bit (it narrows a number to 16 or 32 bits only when that is
//! exact). The note is free text that travels with the state, for a front end's own use.

use std::ffi::OsString;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use super::{Kind, PackedKind, Simulation};
use crate::error::{Error, Result};

const MAGIC: [u8; 8] = *b"GRANCKPT";

/// Version of the layout and of the serialised state; a file of another version is refused.
/// It changes whenever a stored type does.
const FORMAT_VERSION: u32 = 12;

const HEADER: usize = 44;

#[derive(Serialize)]
struct Written<'a> {
    simulation: &'a Simulation,
    note: &'a str,
}

#[derive(Deserialize)]
struct Read {
    simulation: Simulation,
    note: String,
}

impl Simulation {
    /// Writes everything the run needs to go on to `path`. Saving changes nothing in the run.
    ///
    /// The file is written beside `path` under a temporary name, synced and renamed over
    /// `path`, so `path` holds either what it held before or the whole checkpoint, never part
    /// of one; a failed save leaves no file behind. Fails with [`Error::Checkpoint`] naming the
    /// path and the reason.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        self.save_with_note(path, "")
    }

    /// [`save`](Self::save), with `note` stored beside the state and handed back by
    /// [`load_with_note`](Self::load_with_note).
    pub fn save_with_note(&self, path: impl AsRef<Path>, note: &str) -> Result<()> {
        let path = path.as_ref();
        encode(self, note)
            .and_then(|bytes| write_atomically(path, &bytes))
            .map_err(|reason| failure(path, reason))
    }

    /// Reads a checkpoint written by [`save`](Self::save): the simulation goes on exactly as
    /// the saved one would have. A file that is missing, empty, truncated, corrupted, of
    /// another format version or not a checkpoint at all is refused with
    /// [`Error::Checkpoint`] naming the path and what is wrong.
    pub fn load(path: impl AsRef<Path>) -> Result<Simulation> {
        Simulation::load_with_note(path).map(|(sim, _)| sim)
    }

    /// [`load`](Self::load), with the note the checkpoint was saved with (empty if none).
    pub fn load_with_note(path: impl AsRef<Path>) -> Result<(Simulation, String)> {
        let path = path.as_ref();
        if path.is_dir() {
            return Err(failure(path, "is a folder, not a checkpoint file".into()));
        }
        let bytes = fs::read(path).map_err(|e| failure(path, format!("cannot read it: {e}")))?;
        decode(&bytes).map_err(|reason| failure(path, reason))
    }

    /// Why the state read from a file cannot be run, if it cannot: every index the engine
    /// follows must point inside its array, and the queue and cell lists must be intact.
    fn check(&self) -> std::result::Result<(), String> {
        let g = &self.grains;
        let n = g.flight.len();
        if n == 0 || n != self.scene.n() {
            return Err(format!(
                "{n} grains in flight for a scene of {}",
                self.scene.n()
            ));
        }
        let spins = if self.rough { n } else { 0 };
        let kicked_grains = if self.kicks.is_some() { n } else { 0 };
        let dated = if self.protects() { n } else { 0 };
        for (name, len, expected) in [
            ("angular velocities", g.angular_velocity.len(), spins),
            ("last collision times", g.last_collision.len(), dated),
            (
                "species",
                g.species.len(),
                if self.species_count > 1 { n } else { 0 },
            ),
            (
                "levels",
                g.level.len(),
                if self.levels.grids.len() > 1 { n } else { 0 },
            ),
            ("ids by place", self.queue.ids().len(), n),
            ("places by id", self.place_of.len(), n),
            (
                "grains in the kick order",
                self.kick_order.order.len(),
                kicked_grains,
            ),
        ] {
            if len != expected {
                return Err(format!("{len} {name} where {expected} are needed"));
            }
        }
        let species = self.species_count;
        if self.scene.species.len() != species
            || self.materials.len() != species * species
            || self.wall_materials.len() != species
            || self.radii.len() != species
            || self.inv_mass.len() != species
            || self.inv_inertia.len() != species
            || g.species.iter().any(|&s| s as usize >= species)
        {
            return Err("species, mass and material tables do not match".into());
        }
        let levels = &self.levels;
        if levels.grids.is_empty()
            || levels.radius.len() != levels.grids.len()
            || levels.one_size.len() != levels.grids.len()
            || g.level.iter().any(|&l| l as usize >= levels.grids.len())
        {
            return Err("grains and neighbour grids do not match".into());
        }
        for (l, grid) in levels.grids.iter().enumerate() {
            grid.check(n, |i| self.level_at(i) == l)?;
        }
        if let Some(lists) = &self.lists {
            lists.check(n)?;
        }
        for i in 0..n {
            let packed = &self.queue.tag(i).kind;
            let e = self.event(i);
            // A tag or word that no event packs to is as wrong as an event that does not fit.
            let fits = PackedKind::from(e.kind) == *packed
                && match e.kind {
                    Kind::Nothing => e.time == f64::INFINITY,
                    Kind::Pair { partner, .. } => partner as usize != i && (partner as usize) < n,
                    Kind::Plate => self.plate.is_some(),
                    Kind::Lid => self.lid.is_some() && (self.plate.is_some() || !self.lid_shakes),
                    Kind::Wall { axis, .. } => axis < 2,
                    Kind::Cylinder => self.cylinder.is_some(),
                    Kind::Cross { axis, .. } => axis < 3 && self.lists.is_none(),
                };
            if !fits || e.time.is_nan() {
                return Err(format!("grain {i}'s next event does not fit the scene"));
            }
        }
        if (0..n).any(|k| {
            let id = self.queue.id(k) as usize;
            id >= n || self.place_of[id] as usize != k
        }) {
            return Err("grain ids and storage places do not match".into());
        }
        let times: Vec<f64> = g.flight.iter().map(|f| f.event_time).collect();
        self.queue.check(&times, self.lists.is_some())?;
        let mut kicked = vec![false; n];
        for &i in &self.kick_order.order {
            if i as usize >= n || std::mem::replace(&mut kicked[i as usize], true) {
                return Err("the kick order is not an order of the grains".into());
            }
        }
        if self.kick_order.cursor > self.kick_order.order.len() {
            return Err("the kick order is past its end".into());
        }
        if self
            .kicks
            .is_some_and(|k| !(k.interval > 0.0 && k.interval.is_finite()))
        {
            return Err("the time between kicks is not a positive number".into());
        }
        let pending = self.next_change < self.scene.schedule.len();
        if self.next_change > self.scene.schedule.len()
            || (!pending && self.change_time != f64::INFINITY)
            || (pending && self.plate.is_none())
        {
            return Err("the schedule position is past the schedule".into());
        }
        Ok(())
    }
}

fn failure(path: &Path, reason: String) -> Error {
    Error::Checkpoint {
        path: path.display().to_string(),
        reason,
    }
}

/// The whole file: header and body.
fn encode(sim: &Simulation, note: &str) -> std::result::Result<Vec<u8>, String> {
    let mut bytes = vec![0u8; HEADER];
    ciborium::into_writer(
        &Written {
            simulation: sim,
            note,
        },
        &mut bytes,
    )
    .map_err(|e| format!("cannot encode the state: {e}"))?;
    let length = (bytes.len() - HEADER) as u64;
    bytes[0..8].copy_from_slice(&MAGIC);
    bytes[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    let version = env!("CARGO_PKG_VERSION").as_bytes();
    let k = version.len().min(16);
    bytes[12..12 + k].copy_from_slice(&version[..k]);
    bytes[28..36].copy_from_slice(&length.to_le_bytes());
    let sum = checksum(&bytes[..36], &bytes[HEADER..]);
    bytes[36..44].copy_from_slice(&sum.to_le_bytes());
    Ok(bytes)
}

/// The state and note of a whole file, once the header has vouched for the body.
fn decode(bytes: &[u8]) -> std::result::Result<(Simulation, String), String> {
    if bytes.is_empty() {
        return Err("the file is empty".into());
    }
    if !bytes.starts_with(&MAGIC) {
        return Err(if MAGIC.starts_with(bytes) {
            format!("truncated: {} bytes, shorter than the header", bytes.len())
        } else {
            "not a granular checkpoint (the file does not start with GRANCKPT)".into()
        });
    }
    if bytes.len() < HEADER {
        return Err(format!(
            "truncated: {} bytes, shorter than the {HEADER}-byte header",
            bytes.len()
        ));
    }
    let word = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    let written_by = String::from_utf8_lossy(&bytes[12..28])
        .trim_end_matches('\0')
        .to_string();
    if version != FORMAT_VERSION {
        return Err(format!(
            "format version {version} (written by granular-core {written_by}); granular-core {} reads version {FORMAT_VERSION}",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let (length, sum) = (word(28), word(36));
    let body = &bytes[HEADER..];
    if (body.len() as u64) < length {
        return Err(format!(
            "truncated: {} of the {length} bytes its header announces",
            body.len()
        ));
    }
    if body.len() as u64 > length {
        return Err(format!(
            "{} bytes beyond the {length} its header announces",
            body.len() as u64 - length
        ));
    }
    if checksum(&bytes[..36], body) != sum {
        return Err("corrupted: the checksum does not match the contents".into());
    }
    let read: Read = ciborium::from_reader(body).map_err(|e| {
        format!("cannot decode the state (written by granular-core {written_by}): {e}")
    })?;
    read.simulation
        .check()
        .map_err(|e| format!("inconsistent state: {e}"))?;
    Ok((read.simulation, read.note))
}

/// FNV-1a, 64 bits, over `head` then `body`. Each step is a bijection of the running hash, so
/// any one changed byte changes the result.
fn checksum(head: &[u8], body: &[u8]) -> u64 {
    head.iter()
        .chain(body)
        .fold(0xcbf2_9ce4_8422_2325, |hash, &b| {
            (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        })
}

/// Writes `bytes` to a new file beside `path`, syncs it and renames it to `path`; on any
/// failure the temporary file is removed and `path` is left as it was.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::result::Result<(), String> {
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| "names no file".to_string())?;
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut temporary = OsString::from(".");
    temporary.push(name);
    temporary.push(format!(
        ".{}-{}.tmp",
        std::process::id(),
        WRITES.fetch_add(1, Ordering::Relaxed)
    ));
    let temporary = folder.join(temporary);
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&temporary)
        .map_err(|e| format!("cannot create a file in {}: {e}", folder.display()))?;
    let written = file.write_all(bytes).and_then(|()| file.sync_all());
    drop(file);
    if let Err(e) = written.and_then(|()| fs::rename(&temporary, path)) {
        // Nothing half-written stays behind; the error that matters is the one above.
        let _ = fs::remove_file(&temporary);
        return Err(format!("cannot write it: {e}"));
    }
    // The rename itself lasts through a crash once the folder is synced; where a folder
    // cannot be opened or synced, the file is in place all the same.
    if let Ok(dir) = File::open(folder) {
        let _ = dir.sync_all();
    }
    Ok(())
}
