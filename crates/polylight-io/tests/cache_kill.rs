//! Cache writes survive `kill -9`: a child process (this test binary,
//! re-run on one test with an environment variable) writes a large cache
//! over an existing valid one and is killed with SIGKILL mid-write. The
//! previous file must be intact and read back valid, and the temporary file
//! the writer leaves behind must not pass for a cache.

#![cfg(unix)]

use polylight_io::atomic::write_atomic;
use polylight_io::cache::{CacheError, InputHasher, cache_bytes, read_cache, write_cache};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const KIND: &[u8; 8] = b"KILLTEST";
const VERSION: u32 = 1;

/// Set in the child: the cache file to write.
const CHILD_PATH: &str = "POLYLIGHT_CACHE_KILL_PATH";
/// Set in the child: `pause` (write half, report, wait to be killed) or
/// `loop` (write whole caches one after another until killed).
const CHILD_MODE: &str = "POLYLIGHT_CACHE_KILL_MODE";
/// The line the child prints once it is mid-write (`pause`) or writing (`loop`).
const READY: &str = "polylight-cache-kill: writing";

/// Payload bytes of the caches written: large enough that a write takes a
/// while (and spans many buffered writes), small enough for a test.
const PAYLOAD_BYTES: usize = 24 << 20;

/// The longest the child waits, mid-write, to be killed: a bound, so a
/// failed parent never leaves it running for long.
const CHILD_PAUSE: Duration = Duration::from_secs(60);

fn hash() -> [u8; 32] {
    InputHasher::new().bytes("test", b"cache kill").finish()
}

/// Payload of generation `g`: `g` as `u64`, then a pattern of `g`.
fn payload(g: u64) -> Vec<u8> {
    let mut p: Vec<u8> = (0..PAYLOAD_BYTES).map(|i| (i as u64 ^ g.wrapping_mul(0x9e37_79b9)) as u8).collect();
    p[..8].copy_from_slice(&g.to_le_bytes());
    p
}

/// The child's work. When run as an ordinary test (no environment variable)
/// it does nothing.
#[test]
fn child_writer() {
    let Some(path) = std::env::var_os(CHILD_PATH) else { return };
    let path = Path::new(&path);
    let mode = std::env::var(CHILD_MODE).unwrap();
    let ready = || {
        let mut out = std::io::stdout();
        writeln!(out, "{READY}").unwrap();
        out.flush().unwrap();
    };
    match mode.as_str() {
        "pause" => {
            let bytes = cache_bytes(KIND, VERSION, &hash(), &payload(2));
            write_atomic(path, |w| {
                w.write_all(&bytes[..bytes.len() / 2])?;
                w.flush()?;
                ready();
                std::thread::sleep(CHILD_PAUSE);
                w.write_all(&bytes[bytes.len() / 2..])
            })
            .unwrap();
        }
        "loop" => {
            ready();
            for g in 2.. {
                write_cache(path, KIND, VERSION, &hash(), &payload(g)).unwrap();
            }
        }
        other => panic!("mode {other}"),
    }
}

/// Starts the child on `path` in `mode` and waits for its ready line.
fn spawn_child(path: &Path, mode: &str) -> Child {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_writer", "--nocapture", "--test-threads=1"])
        .env(CHILD_PATH, path)
        .env(CHILD_MODE, mode)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    for line in BufReader::new(out).lines() {
        // libtest may print "test child_writer ... " before it on the same line.
        if line.unwrap().ends_with(READY) {
            return child;
        }
    }
    panic!("the child ended before writing: {:?}", child.wait());
}

fn kill(mut child: Child) {
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(9), "{status:?}");
}

/// Every file in `dir` other than the cache `name` (a temporary file a
/// killed writer left behind): it must be hidden and must carry neither the
/// cache's name nor its extension, so nothing takes it for the cache.
fn leftovers(dir: &Path, name: &str) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let f = e.file_name().to_string_lossy().into_owned();
        if f != name {
            assert!(f.starts_with('.') && !f.ends_with(".bspvt"), "leftover {f} looks like a cache");
            out.push(e.path());
        }
    }
    out
}

/// Killed halfway through writing (deterministically, while `write_atomic`
/// is filling its temporary file), the old cache is untouched.
#[test]
fn a_writer_killed_mid_write_leaves_the_old_cache_intact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.bspvt");
    write_cache(&path, KIND, VERSION, &hash(), &payload(1)).unwrap();
    let old = std::fs::read(&path).unwrap();
    let child = spawn_child(&path, "pause");
    // The half-written temporary file is there, next to the cache.
    let temps: Vec<u64> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_name() != "scene.bspvt")
        .map(|e| e.metadata().unwrap().len())
        .collect();
    assert_eq!(temps.len(), 1, "one temporary file while writing");
    assert!(temps[0] >= (old.len() / 2) as u64, "{temps:?}");
    kill(child);
    assert!(std::fs::read(&path).unwrap() == old, "the cache changed");
    assert!(read_cache(&path, KIND, VERSION, &hash()).unwrap()[..] == payload(1)[..]);
    let left = leftovers(dir.path(), "scene.bspvt");
    assert_eq!(left.len(), 1, "{left:?}");
    // Read as a cache, the half-written file is refused as truncated.
    match read_cache(&left[0], KIND, VERSION, &hash()) {
        Err(CacheError::Corrupt { reason, .. }) => assert!(reason.contains("truncated"), "{reason}"),
        other => panic!("the half-written file reads as {other:?}"),
    }
    // The next write replaces the cache, whatever was left behind.
    write_cache(&path, KIND, VERSION, &hash(), &payload(3)).unwrap();
    assert!(read_cache(&path, KIND, VERSION, &hash()).unwrap()[..] == payload(3)[..]);
}

/// Killed at arbitrary moments of a stream of complete cache writes
/// (`write_cache`), the file is always one whole valid generation.
#[test]
fn a_writer_killed_at_any_moment_leaves_one_whole_cache() {
    for delay_ms in [0, 40, 150, 400] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.bspvt");
        write_cache(&path, KIND, VERSION, &hash(), &payload(1)).unwrap();
        let child = spawn_child(&path, "loop");
        std::thread::sleep(Duration::from_millis(delay_ms));
        kill(child);
        let p = read_cache(&path, KIND, VERSION, &hash())
            .unwrap_or_else(|e| panic!("killed after {delay_ms} ms: the cache does not read: {e}"));
        let g = u64::from_le_bytes(p[..8].try_into().unwrap());
        assert!(p[..] == payload(g)[..], "killed after {delay_ms} ms: generation {g} is not whole");
        assert!(leftovers(dir.path(), "scene.bspvt").len() <= 1);
    }
}
