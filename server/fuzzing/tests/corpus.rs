//! Every fuzz target on the stable toolchain: over its committed corpus (`fuzz/corpus/<target>`),
//! a few thousand inputs made by mutating it with a seeded RNG, and the inputs that once failed
//! (`fuzz/regressions/<target>`); a panic or an input still running after 10 s fails. This is
//! what CI runs of the fuzzing; `make fuzz` runs the same targets under libFuzzer. Also checks
//! the committed seeds are the ones `seeds` writes (`GRASPD_FUZZ_WRITE_SEEDS=1` rewrites them)
//! and reach deep into their target.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

use graspd_fuzzing::Reached;
use graspd_fuzzing::input::{Reader, Writer};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fuzz_dir() -> PathBuf {
    graspd_fuzzing::repo_dir().join("fuzz")
}

/// The files of a folder, by name (none when it does not exist).
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<(String, Vec<u8>)> = entries
        .filter_map(Result::ok)
        .filter(|e| e.path().is_file())
        .map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            (name, std::fs::read(e.path()).unwrap())
        })
        .collect();
    files.sort();
    files
}

/// `input` changed a few times the way a fuzzer changes it.
fn mutate(rng: &mut ChaCha8Rng, input: &[u8], donor: &[u8]) -> Vec<u8> {
    const INTERESTING: [u8; 8] = [0, 1, 0x7f, 0x80, 0xfe, 0xff, 0xe0, 0xf8];
    let mut out = input.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = out.len();
        match rng.random_range(0..7) {
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                out[i] ^= 1 << rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = rng.random_range(0..len);
                out[i] = if rng.random_bool(0.5) {
                    INTERESTING[rng.random_range(0..INTERESTING.len())]
                } else {
                    rng.random()
                };
            }
            2 => {
                let i = rng.random_range(0..=len);
                let n = rng.random_range(1..=16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                out.splice(i..i, bytes);
            }
            3 if len > 0 => {
                let i = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - i).min(64));
                out.drain(i..i + n);
            }
            4 if len > 0 => out.truncate(rng.random_range(0..len)),
            5 if !donor.is_empty() => {
                // Splice: this input's head, the donor's tail.
                let at = rng.random_range(0..=len);
                let from = rng.random_range(0..donor.len());
                out.truncate(at);
                out.extend_from_slice(&donor[from..]);
            }
            _ if len > 0 => {
                let i = rng.random_range(0..len);
                let v = u16::from_le_bytes([rng.random(), rng.random()]);
                for (k, b) in v.to_le_bytes().iter().enumerate() {
                    if let Some(slot) = out.get_mut(i + k) {
                        *slot = *b;
                    }
                }
            }
            _ => out.push(rng.random()),
        }
    }
    out.truncate(1 << 18);
    out
}

/// Longest one input may take before it counts as a hang (`make fuzz` runs libFuzzer with
/// `-timeout=10`).
const HANG: Duration = Duration::from_secs(10);

/// What became of one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Passed,
    Panicked,
    Hung,
}

/// Runs `f` on `input` on a thread of its own, so that a hang is reported (and its thread left
/// behind) rather than hanging the test.
fn attempt(f: fn(&[u8]) -> Reached, input: Vec<u8>) -> Outcome {
    let (done, outcome) = std::sync::mpsc::sync_channel(1);
    std::thread::Builder::new()
        .name("fuzz-input".to_owned())
        .spawn(move || {
            let passed = catch_unwind(AssertUnwindSafe(|| f(&input))).is_ok();
            let _ = done.send(passed);
        })
        .expect("a thread");
    match outcome.recv_timeout(HANG) {
        Ok(true) => Outcome::Passed,
        Ok(false) | Err(RecvTimeoutError::Disconnected) => Outcome::Panicked,
        Err(RecvTimeoutError::Timeout) => Outcome::Hung,
    }
}

/// Runs `target` over its corpus, `mutations` mutated inputs, then its regressions; fails
/// listing every input that panicked or hung (after a hang the target is left, since the hung
/// call may hold what the next one needs).
fn run(target: &str, mutations: usize) {
    let f = graspd_fuzzing::target(target).expect("a built target");
    let corpus = files(&fuzz_dir().join("corpus").join(target));
    assert!(!corpus.is_empty(), "{target}: the corpus is committed");
    let regressions = files(&fuzz_dir().join("regressions").join(target));
    let mut rng = ChaCha8Rng::seed_from_u64(0x0067_7261_7370);
    let mutated = (0..mutations).map(|i| {
        let base = &corpus[rng.random_range(0..corpus.len())].1;
        let donor = &corpus[rng.random_range(0..corpus.len())].1;
        let input = if rng.random_bool(0.05) {
            let n = rng.random_range(0..256);
            (0..n).map(|_| rng.random()).collect()
        } else {
            mutate(&mut rng, base, donor)
        };
        (format!("mutation {i} ({} bytes)", input.len()), input)
    });
    let named = |dir: &'static str| {
        move |(name, input): &(String, Vec<u8>)| (format!("{dir}/{target}/{name}"), input.clone())
    };
    let inputs = corpus
        .iter()
        .map(named("corpus"))
        .chain(mutated)
        .chain(regressions.iter().map(named("regressions")));
    let mut failed = Vec::new();
    for (name, input) in inputs {
        match attempt(f, input) {
            Outcome::Passed => {}
            Outcome::Panicked => failed.push(format!("{name}: panicked")),
            Outcome::Hung => {
                failed.push(format!("{name}: still running after {HANG:?}"));
                break;
            }
        }
    }
    assert!(failed.is_empty(), "{target} failed on: {failed:#?}");
}

#[test]
fn urdf() {
    run("urdf", 3000);
}

#[test]
fn perception() {
    run("perception", 2000);
}

#[test]
fn sampler() {
    run("sampler", 2000);
}

#[test]
fn ik() {
    run("ik", 3000);
}

#[cfg(feature = "rpc")]
#[test]
fn rpc_requests() {
    run("rpc_requests", 1500);
}

/// What each seed must reach: (target, seed, stage, at least this count).
const DEEP: &[(&str, &str, &str, usize)] = &[
    ("rpc_requests", "solve-ik-ur5e", "OK", 1),
    ("rpc_requests", "solve-ik-panda", "OK", 1),
    ("rpc_requests", "forward-kinematics-ur5e", "OK", 1),
    ("rpc_requests", "register-robot-ur5e", "OK", 3),
    ("rpc_requests", "register-robot-session", "OK", 3),
    ("rpc_requests", "list-robots", "OK", 4),
    ("rpc_requests", "plan-grasps-cloud", "OK", 1),
    ("rpc_requests", "plan-grasps-depth-reach", "OK", 1),
    ("rpc_requests", "step-policy", "OK", 2),
    ("rpc_requests", "stream-policy", "OK", 2),
    ("rpc_requests", "list-models", "OK", 1),
    ("urdf", "ur5e", "urdf chain", 6),
    ("urdf", "panda", "urdf chain", 7),
    ("urdf", "two-links", "urdf chain", 1),
    ("urdf", "ur5e-dh", "dh chain", 6),
    ("urdf", "ur5-dh", "dh chain", 6),
    ("perception", "grid-cloud", "perceived", 1),
    ("perception", "raw-cloud-object", "selected", 1),
    ("perception", "depth-uint16", "perceived", 1),
    ("perception", "depth-float32-mask", "selected", 1),
    ("perception", "depth-uint16-box", "selected", 1),
    ("perception", "grid-depth", "perceived", 1),
    ("sampler", "cube-analytic", "planned", 1),
    ("sampler", "cube-learned", "planned", 1),
    ("sampler", "cube-random-view", "planned", 1),
    ("sampler", "antipodal-quality", "quality", 1),
    ("ik", "ur5e-analytic", "solved", 1),
    ("ik", "ur5e-dh-auto", "solved", 1),
    ("ik", "ur5-numerical", "solved", 1),
    ("ik", "panda-numerical", "solved", 1),
    ("ik", "dh-three-rows", "solved", 1),
];

#[test]
fn the_seeds_reach_deep() {
    let seeds = graspd_fuzzing::seeds::all();
    let mut shallow = Vec::new();
    for &(target, name, stage, count) in DEEP {
        let Some(f) = graspd_fuzzing::target(target) else {
            continue;
        };
        let seed = seeds
            .iter()
            .find(|s| s.target == target && s.name == name)
            .expect("a seed of that name");
        let reached = f(&seed.bytes);
        if reached.stage != stage || reached.count < count {
            shallow.push(format!(
                "{target}/{name}: {reached:?}, not {stage:?} with {count} or more"
            ));
        }
    }
    assert!(shallow.is_empty(), "{shallow:#?}");
}

#[test]
fn the_committed_seeds_are_the_seeds() {
    let write = std::env::var_os("GRASPD_FUZZ_WRITE_SEEDS").is_some();
    let mut stale = Vec::new();
    for seed in graspd_fuzzing::seeds::all() {
        let path = fuzz_dir()
            .join("corpus")
            .join(seed.target)
            .join(format!("seed-{}", seed.name));
        if write {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &seed.bytes).unwrap();
        } else if std::fs::read(&path).ok().as_deref() != Some(seed.bytes.as_slice()) {
            stale.push(path.display().to_string());
        }
    }
    assert!(
        stale.is_empty(),
        "seeds missing or changed (GRASPD_FUZZ_WRITE_SEEDS=1 rewrites them): {stale:?}"
    );
}

#[test]
fn every_target_has_a_corpus_and_a_libfuzzer_target() {
    for target in graspd_fuzzing::TARGETS {
        assert!(
            fuzz_dir().join("corpus").join(target).is_dir(),
            "{target}: fuzz/corpus/{target}"
        );
        assert!(
            fuzz_dir()
                .join("fuzz_targets")
                .join(format!("{target}.rs"))
                .is_file(),
            "{target}: fuzz/fuzz_targets/{target}.rs"
        );
    }
}

#[test]
fn the_writer_writes_what_the_reader_reads() {
    let mut w = Writer::new();
    w.u8(7)
        .u16(300)
        .number(0.25, 1e-3)
        .raw_number(f64::NAN)
        .option_number(None, 1.0)
        .option_number(Some(-2.0), 1e-2)
        .pose([0.1, -0.2, 0.3], [1.0, 0.0, 0.0, 0.0])
        .grid_point([1, -2, 3]);
    let bytes = w.finish();
    let mut r = Reader::new(&bytes);
    assert_eq!(r.u8(), 7);
    assert_eq!(r.u16(), 300);
    assert!((r.number(1e-3) - 0.25).abs() < 1e-12);
    assert!(r.number(1.0).is_nan());
    assert_eq!(r.option_number(1.0), None);
    assert_eq!(r.option_number(1e-2), Some(-2.0));
    let pose = r.pose();
    assert!((pose.translation.vector - Vector3::new(0.1, -0.2, 0.3)).norm() < 1e-12);
    assert!(pose.rotation.angle() < 1e-12);
    let p = r.grid_point(1.0, &Vector3::zeros());
    assert_eq!(p, Point3::new(1.0, -2.0, 3.0));
    assert!(r.is_empty());
    // Past the end: zeros.
    assert_eq!(r.u64(), 0);
    assert_eq!(r.number(1.0), 0.0);
}
