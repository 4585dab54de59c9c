//! [internal] The map file: the two trained maps and the example-target
//! database (every learning target with its image coordinates in each camera
//! that saw it; the planner's substitute for calibration), in one versioned
//! binary file.
//!
//! Layout, little-endian throughout:
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `VMMAPS\r\n` (the CR LF catches text-mode mangling) |
//! | 4 | format version, [`FORMAT_VERSION`] |
//! | 8 + 8 | training seed, training targets |
//! | 6 × 8 | the cell's fingerprint ([`vm_config::CellFingerprint`]), one hash per section of [`vm_config::CELL_SECTIONS`] |
//! | 4 | joint count n |
//! | per map (2) | cameras (2 × u32), rank (u32), pinv tolerance (f64), neuron count (u32), then per neuron W (4 f64), J (4 × n f64, row-major), θ, ξ_M, ξ_O (n f64 each) |
//! | 8 | example count, then per example and camera: a seen flag (u8) and u, v (2 f64) |
//! | 4 | CRC-32 of everything before it |
//!
//! Loading checks the magic, the version, the length, the checksum and then
//! every value (via [`vm_som::Map::from_parts`]), so a truncated, foreign,
//! corrupted or wrong-version file gets its own error, never a panic.
//!
//! ```
//! # use vm_mapfile::{MapFile, MapFileError};
//! assert_eq!(MapFile::from_bytes(b"hello").unwrap_err(), MapFileError::Foreign);
//! ```
#![deny(missing_docs)]

use vm_cell::{TargetView, MAX_JOINTS, NUM_CAMERAS};
use vm_som::{InVec, Jacobian, JointVec, Map, MapError, Neuron, RankPolicy};

/// File magic.
pub const MAGIC: [u8; 8] = *b"VMMAPS\r\n";
/// The format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 2;

/// Everything a trained system needs besides the config.
#[derive(Clone, Debug)]
pub struct MapFile {
    /// Seed the maps were trained with.
    pub seed: u64,
    /// Number of learning targets presented.
    pub training_targets: u64,
    /// The config sections the maps were trained under.
    pub cell: vm_config::CellFingerprint,
    /// Map 1 and map 2.
    pub maps: [Map; 2],
    /// The example-target database.
    pub database: Vec<TargetView>,
}

/// Why a map file could not be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MapFileError {
    /// The file could not be opened or read.
    #[error("cannot read map file {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's reason.
        message: String,
    },
    /// It does not start with the magic: not a map file.
    #[error("not a visuomotor map file (bad magic); train one with `visuomotor train`")]
    Foreign,
    /// A version this build does not read.
    #[error("map file format version {found} is not supported (this build reads version {expected}); retrain the maps")]
    Version {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// The file ends early.
    #[error("map file is truncated: it ends at byte {len} while reading {what}")]
    Truncated {
        /// File length.
        len: usize,
        /// What was being read.
        what: &'static str,
    },
    /// Bytes remain after the checksum.
    #[error("map file has {0} unexpected bytes after its end")]
    TrailingBytes(usize),
    /// The checksum does not match: the file was corrupted.
    #[error("map file is corrupted: checksum {found:#010x} does not match the contents ({computed:#010x})")]
    Checksum {
        /// Stored checksum.
        found: u32,
        /// Checksum of the contents.
        computed: u32,
    },
    /// A count or value is impossible.
    #[error("map file is invalid: {0}")]
    Invalid(String),
    /// A map's contents are invalid.
    #[error("map file is invalid: map {map}: {source}")]
    Map {
        /// 1 or 2.
        map: usize,
        /// What is wrong.
        source: MapError,
    },
}

impl MapFile {
    /// Serialises to bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.maps[0].n_joints();
        let mut b = Vec::new();
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&self.seed.to_le_bytes());
        b.extend_from_slice(&self.training_targets.to_le_bytes());
        for h in self.cell.0 {
            b.extend_from_slice(&h.to_le_bytes());
        }
        b.extend_from_slice(&(n as u32).to_le_bytes());
        let f = |b: &mut Vec<u8>, x: f64| b.extend_from_slice(&x.to_le_bytes());
        for map in &self.maps {
            for c in map.cameras() {
                b.extend_from_slice(&(c as u32).to_le_bytes());
            }
            let rank = map.rank_policy();
            b.extend_from_slice(&(rank.max_rank as u32).to_le_bytes());
            f(&mut b, rank.relative_tolerance);
            b.extend_from_slice(&(map.len() as u32).to_le_bytes());
            for nr in map.neurons() {
                nr.w.iter().for_each(|&x| f(&mut b, x));
                for r in 0..4 {
                    (0..n).for_each(|c| f(&mut b, nr.jac[(r, c)]));
                }
                for v in [&nr.theta, &nr.xi_m, &nr.xi_o] {
                    v.iter().take(n).for_each(|&x| f(&mut b, x));
                }
            }
        }
        b.extend_from_slice(&(self.database.len() as u64).to_le_bytes());
        for ex in &self.database {
            for s in &ex.image {
                match s {
                    Some([u, v]) => {
                        b.push(1);
                        f(&mut b, *u);
                        f(&mut b, *v);
                    }
                    None => {
                        b.push(0);
                        f(&mut b, 0.0);
                        f(&mut b, 0.0);
                    }
                }
            }
        }
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Parses and validates bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, MapFileError> {
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(MapFileError::Foreign);
        }
        let mut r = Reader { b: bytes, at: 8 };
        let version = r.u32("the format version")?;
        if version != FORMAT_VERSION {
            return Err(MapFileError::Version {
                found: version,
                expected: FORMAT_VERSION,
            });
        }
        // Check the checksum before trusting any count.
        if bytes.len() < 8 + 4 + 4 {
            return Err(MapFileError::Truncated {
                len: bytes.len(),
                what: "the header",
            });
        }
        let body = &bytes[..bytes.len() - 4];
        let found = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().expect("4 bytes"));
        let computed = crc32fast::hash(body);
        if found != computed {
            // A short file most often fails here: say truncated if the
            // declared contents cannot fit, else corrupted.
            return Err(match Self::parse_body(&mut Reader { b: body, at: 12 }) {
                Err(e @ MapFileError::Truncated { .. }) => e,
                _ => MapFileError::Checksum { found, computed },
            });
        }
        let mut r = Reader { b: body, at: r.at };
        let file = Self::parse_body(&mut r)?;
        if r.at != body.len() {
            return Err(MapFileError::TrailingBytes(body.len() - r.at));
        }
        Ok(file)
    }

    fn parse_body(r: &mut Reader<'_>) -> Result<Self, MapFileError> {
        let seed = r.u64("the training seed")?;
        let training_targets = r.u64("the training target count")?;
        let mut cell = vm_config::CellFingerprint::default();
        for h in &mut cell.0 {
            *h = r.u64("the cell's fingerprint")?;
        }
        let n = r.u32("the joint count")? as usize;
        if n == 0 || n > MAX_JOINTS {
            return Err(MapFileError::Invalid(format!(
                "joint count {n} is outside 1..={MAX_JOINTS}"
            )));
        }
        let mut maps = Vec::with_capacity(2);
        for m in 0..2 {
            let cameras = [
                r.u32("map cameras")? as usize,
                r.u32("map cameras")? as usize,
            ];
            let max_rank = r.u32("the Jacobian rank")? as usize;
            let relative_tolerance = r.f64("the pinv tolerance")?;
            if !(1..=4).contains(&max_rank) || !(0.0..=1.0).contains(&relative_tolerance) {
                return Err(MapFileError::Invalid(format!(
                    "map {}: rank {max_rank} or tolerance {relative_tolerance} out of range",
                    m + 1
                )));
            }
            let count = r.u32("the neuron count")? as usize;
            let per_neuron = 8 * (4 + 4 * n + 3 * n);
            if count.saturating_mul(per_neuron) > r.remaining() {
                return Err(MapFileError::Truncated {
                    len: r.b.len(),
                    what: "neurons",
                });
            }
            let mut neurons = Vec::with_capacity(count);
            for _ in 0..count {
                let mut w = InVec::zeros();
                for x in w.iter_mut() {
                    *x = r.f64("a neuron")?;
                }
                let mut jac = Jacobian::zeros();
                for row in 0..4 {
                    for c in 0..n {
                        jac[(row, c)] = r.f64("a neuron")?;
                    }
                }
                let mut vecs = [JointVec::zeros(); 3];
                for v in &mut vecs {
                    for k in 0..n {
                        v[k] = r.f64("a neuron")?;
                    }
                }
                neurons.push(Neuron {
                    w,
                    jac,
                    theta: vecs[0],
                    xi_m: vecs[1],
                    xi_o: vecs[2],
                });
            }
            let rank = RankPolicy {
                max_rank,
                relative_tolerance,
            };
            maps.push(
                Map::from_parts(cameras, n, rank, neurons)
                    .map_err(|source| MapFileError::Map { map: m + 1, source })?,
            );
        }
        let count = r.u64("the example count")? as usize;
        if count.saturating_mul(NUM_CAMERAS * 17) > r.remaining() {
            return Err(MapFileError::Truncated {
                len: r.b.len(),
                what: "the example database",
            });
        }
        let mut database = Vec::with_capacity(count);
        for i in 0..count {
            let mut image = [None; NUM_CAMERAS];
            for s in &mut image {
                let flag = r.u8("an example")?;
                let (u, v) = (r.f64("an example")?, r.f64("an example")?);
                match flag {
                    0 => {}
                    1 if u.is_finite() && v.is_finite() => *s = Some([u, v]),
                    _ => {
                        return Err(MapFileError::Invalid(format!(
                            "example {i} has a bad sighting"
                        )))
                    }
                }
            }
            database.push(TargetView { image });
        }
        let [m1, m2]: [Map; 2] = maps.try_into().expect("two maps");
        if m1.n_joints() != m2.n_joints() {
            return Err(MapFileError::Invalid(
                "the maps have different joint counts".into(),
            ));
        }
        Ok(Self {
            seed,
            training_targets,
            cell,
            maps: [m1, m2],
            database,
        })
    }

    /// Writes the file atomically (a temporary file renamed into place), so a
    /// crash mid-write never leaves a half-written map file behind.
    pub fn save(&self, path: &std::path::Path) -> std::io::Result<()> {
        let tmp = path.with_extension("tmp-write");
        std::fs::write(&tmp, self.to_bytes())?;
        std::fs::rename(&tmp, path)
    }

    /// Why these maps do not belong to the cell with fingerprint `cell`:
    /// the sections that differ, in one line; `None` if they belong.
    pub fn other_cell(&self, cell: &vm_config::CellFingerprint) -> Option<String> {
        let d = self.cell.differs(cell);
        (!d.is_empty()).then(|| {
            format!(
                "was trained on another cell: the config's [{}] differ{} from the one it was trained with (retrain, or pass --allow-other-cell)",
                d.join("], ["),
                if d.len() == 1 { "s" } else { "" }
            )
        })
    }

    /// Reads and validates a file.
    pub fn load(path: &std::path::Path) -> Result<Self, MapFileError> {
        let bytes = std::fs::read(path).map_err(|e| MapFileError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_bytes(&bytes)
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn remaining(&self) -> usize {
        self.b.len().saturating_sub(self.at)
    }
    fn take<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], MapFileError> {
        let end = self.at + N;
        if end > self.b.len() {
            return Err(MapFileError::Truncated {
                len: self.b.len(),
                what,
            });
        }
        let out = self.b[self.at..end].try_into().expect("N bytes");
        self.at = end;
        Ok(out)
    }
    fn u8(&mut self, what: &'static str) -> Result<u8, MapFileError> {
        Ok(self.take::<1>(what)?[0])
    }
    fn u32(&mut self, what: &'static str) -> Result<u32, MapFileError> {
        Ok(u32::from_le_bytes(self.take(what)?))
    }
    fn u64(&mut self, what: &'static str) -> Result<u64, MapFileError> {
        Ok(u64::from_le_bytes(self.take(what)?))
    }
    fn f64(&mut self, what: &'static str) -> Result<f64, MapFileError> {
        Ok(f64::from_le_bytes(self.take(what)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use vm_som::MapInit;

    fn sample() -> MapFile {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let seeds: Vec<InVec> = (0..5).map(|i| InVec::repeat(i as f64 * 10.0)).collect();
        let m1 = Map::new_random([0, 2], 4, &seeds, &MapInit::default(), &mut rng).unwrap();
        let m2 = Map::new_random([1, 2], 4, &seeds, &MapInit::default(), &mut rng).unwrap();
        MapFile {
            seed: 42,
            training_targets: 5,
            cell: vm_config::CellFingerprint([1, 2, 3, 4, 5, 6]),
            maps: [m1, m2],
            database: vec![
                TargetView {
                    image: [Some([1.0, 2.0]), None, Some([3.5, 4.5])],
                },
                TargetView { image: [None; 3] },
            ],
        }
    }

    #[test]
    fn round_trip_preserves_every_value() {
        let f = sample();
        let g = MapFile::from_bytes(&f.to_bytes()).unwrap();
        assert_eq!(g.seed, 42);
        assert_eq!(g.training_targets, 5);
        assert_eq!(g.cell, f.cell);
        assert_eq!(g.database, f.database);
        for m in 0..2 {
            assert_eq!(g.maps[m].neurons(), f.maps[m].neurons());
            assert_eq!(g.maps[m].cameras(), f.maps[m].cameras());
        }
        assert_eq!(g.to_bytes(), f.to_bytes());
    }

    #[test]
    fn every_truncation_is_rejected_without_panic() {
        let bytes = sample().to_bytes();
        for len in 0..bytes.len() {
            assert!(
                MapFile::from_bytes(&bytes[..len]).is_err(),
                "length {len} accepted"
            );
        }
    }

    #[test]
    fn truncated_file_says_truncated() {
        let bytes = sample().to_bytes();
        let e = MapFile::from_bytes(&bytes[..bytes.len() / 2]).unwrap_err();
        assert!(matches!(e, MapFileError::Truncated { .. }), "{e}");
    }

    #[test]
    fn flipped_byte_fails_the_checksum() {
        let mut bytes = sample().to_bytes();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x40;
        assert!(matches!(
            MapFile::from_bytes(&bytes).unwrap_err(),
            MapFileError::Checksum { .. }
        ));
    }

    #[test]
    fn wrong_version_and_foreign_files_are_named() {
        let mut bytes = sample().to_bytes();
        bytes[8] = 9;
        assert_eq!(
            MapFile::from_bytes(&bytes).unwrap_err(),
            MapFileError::Version {
                found: 9,
                expected: FORMAT_VERSION
            }
        );
        assert_eq!(
            MapFile::from_bytes(b"{\"json\": true}").unwrap_err(),
            MapFileError::Foreign
        );
    }

    #[test]
    fn a_file_of_another_cell_names_the_sections_that_differ() {
        let f = sample();
        assert_eq!(f.other_cell(&f.cell), None);
        let mut other = f.cell;
        other.0[0] ^= 1;
        other.0[2] ^= 1;
        let e = f.other_cell(&other).unwrap();
        assert!(
            e.contains("[arm], [obstacles] differ") && !e.contains('\n'),
            "{e}"
        );
    }

    #[test]
    fn nan_inside_a_valid_checksum_is_still_rejected() {
        let f = sample();
        let mut bytes = f.to_bytes();
        // First neuron's W[0] of map 1 sits right after the map header.
        let at = 8 + 4 + 8 + 8 + 6 * 8 + 4 + 4 + 4 + 4 + 8 + 4;
        bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        let n = bytes.len();
        let crc = crc32fast::hash(&bytes[..n - 4]);
        bytes[n - 4..].copy_from_slice(&crc.to_le_bytes());
        let e = MapFile::from_bytes(&bytes).unwrap_err();
        assert!(matches!(e, MapFileError::Map { map: 1, .. }), "{e}");
    }
}
