//! Folders that eoshape provably owns: the manifest of every output folder, the test that
//! a folder may be replaced, the leftovers of a killed run, and reading one consistent
//! version of a folder that another run may be republishing.
//!
//! Every output folder holds [`MANIFEST`], written by eoshape with the name, size and
//! SHA-256 of each file it wrote there. A folder may be replaced only when every entry in
//! it is the manifest itself or one of its files, unchanged (a listed file the user
//! removed is no loss and is allowed). Anything else (a file eoshape did not write, a
//! hidden file, a sub-folder, a file edited since, a folder without a manifest) is refused
//! with a line naming the first such entry, and nothing is touched.

// without the `io` feature only the reading side (the manifest, consistent reads) is used
#![cfg_attr(not(feature = "io"), allow(dead_code))]

use std::path::{Path, PathBuf};

use crate::provenance::file_sha256;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{io_err, Error, Result};

/// The name of the manifest in every output folder.
pub const MANIFEST: &str = "eoshape-manifest.json";

/// A manifest larger than this is not one eoshape wrote (a few hundred bytes per file).
const MANIFEST_MAX_BYTES: u64 = 16 << 20;

/// The files eoshape wrote into one output folder.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Manifest {
    /// `eoshape <version>`.
    pub(crate) written_by: String,
    /// Every file but the manifest, in the order written.
    pub(crate) files: Vec<ManifestEntry>,
}

/// One file of a [`Manifest`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct ManifestEntry {
    pub(crate) name: String,
    pub(crate) bytes: u64,
    pub(crate) sha256: String,
}

impl Manifest {
    /// The manifest of `files` (name, bytes).
    pub(crate) fn of(files: &[(String, Vec<u8>)]) -> Manifest {
        Manifest {
            written_by: format!("eoshape {}", env!("CARGO_PKG_VERSION")),
            files: files
                .iter()
                .map(|(name, bytes)| ManifestEntry {
                    name: name.clone(),
                    bytes: bytes.len() as u64,
                    sha256: sha256_hex(bytes),
                })
                .collect(),
        }
    }

    pub(crate) fn entry(&self, name: &str) -> Option<&ManifestEntry> {
        self.files.iter().find(|e| e.name == name)
    }

    /// The manifest's JSON (pretty, a line end last).
    pub(crate) fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut v = serde_json::to_vec_pretty(self)
            .map_err(|e| crate::error::encode_error("the folder manifest", e))?;
        v.push(b'\n');
        Ok(v)
    }

    /// The manifest in `dir`: `Ok(None)` when there is none, an error when it is not one
    /// eoshape wrote (too large, not its JSON, a name with a path in it).
    pub(crate) fn read(dir: &Path) -> Result<Option<Manifest>> {
        let path = dir.join(MANIFEST);
        let meta = match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(format!("cannot inspect {}", path.display()), e)),
            Ok(m) => m,
        };
        let not_ours = |why: &str| {
            Error::NotOwned(format!(
                "{} is not a manifest eoshape wrote ({why})",
                path.display()
            ))
        };
        if !meta.is_file() {
            return Err(not_ours("not a plain file"));
        }
        if meta.len() > MANIFEST_MAX_BYTES {
            return Err(not_ours("too large"));
        }
        let bytes = std::fs::read(&path)
            .map_err(|e| io_err(format!("cannot read {}", path.display()), e))?;
        let m: Manifest = serde_json::from_slice(&bytes).map_err(|_| not_ours("not its JSON"))?;
        if m.files.iter().any(|e| !plain_name(&e.name)) {
            return Err(not_ours("a file name with a path in it"));
        }
        Ok(Some(m))
    }
}

/// A file name eoshape may write: not empty, no separator, not hidden, not the manifest.
pub(crate) fn plain_name(name: &str) -> bool {
    !(name.is_empty() || name.contains(['/', '\\', '\0']) || name.starts_with('.'))
        && name != MANIFEST
}

/// Lower-case hex SHA-256 of `bytes`.
pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    crate::provenance::hex(&Sha256::digest(bytes))
}

/// What a folder eoshape may replace holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Owned {
    /// Nothing is there.
    Absent,
    /// An empty folder, with its mode bits.
    Empty { mode: Option<u32> },
    /// An earlier result: its manifest and the folder's mode bits.
    Result {
        manifest: Manifest,
        mode: Option<u32>,
    },
}

impl Owned {
    /// The mode bits of the folder there, if any.
    pub(crate) fn mode(&self) -> Option<u32> {
        match self {
            Owned::Absent => None,
            Owned::Empty { mode } | Owned::Result { mode, .. } => *mode,
        }
    }
}

#[cfg(unix)]
#[allow(
    clippy::unnecessary_wraps,
    reason = "None where the system has no mode bits"
)]
fn mode_of(meta: &std::fs::Metadata) -> Option<u32> {
    use std::os::unix::fs::PermissionsExt;
    Some(meta.permissions().mode() & 0o7777)
}

#[cfg(not(unix))]
fn mode_of(_: &std::fs::Metadata) -> Option<u32> {
    None
}

/// Whether eoshape may replace `dir` (see the module docs); the refusal names the first
/// entry, in name order, that eoshape did not write or that changed since. A check that a
/// concurrent run's republishing upset (the folder at `dir` is another one afterwards) is
/// made again on the new folder.
pub(crate) fn check_owned(dir: &Path) -> Result<Owned> {
    const ATTEMPTS: usize = 16;
    let mut last = None;
    for _ in 0..ATTEMPTS {
        let before = identity(dir);
        let r = check_owned_once(dir);
        if r.is_ok() || before.is_none() || identity(dir) == before {
            return r;
        }
        last = Some(r);
    }
    last.unwrap_or_else(|| check_owned_once(dir))
}

/// Which folder is at `dir` (device and inode): publishing puts another one there.
fn identity(dir: &Path) -> Option<(u64, u64)> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        std::fs::symlink_metadata(dir)
            .ok()
            .map(|m| (m.dev(), m.ino()))
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        None
    }
}

fn check_owned_once(dir: &Path) -> Result<Owned> {
    let meta = match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Owned::Absent),
        Err(e) => return Err(io_err(format!("cannot inspect {}", dir.display()), e)),
        Ok(m) => m,
    };
    if meta.file_type().is_symlink() {
        return Err(Error::NotOwned(format!(
            "--out {} is a symbolic link: give the folder itself",
            dir.display()
        )));
    }
    if !meta.is_dir() {
        return Err(Error::NotOwned(format!(
            "--out {} exists and is not a folder",
            dir.display()
        )));
    }
    let mode = mode_of(&meta);
    let read_fail = |e| io_err(format!("cannot read {}", dir.display()), e);
    let mut entries: Vec<(std::ffi::OsString, std::fs::FileType)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_fail)? {
        let entry = entry.map_err(read_fail)?;
        let kind = entry.file_type().map_err(read_fail)?;
        entries.push((entry.file_name(), kind));
    }
    if entries.is_empty() {
        return Ok(Owned::Empty { mode });
    }
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    let refuse = |name: &std::ffi::OsStr, why: &str| {
        Error::NotOwned(format!(
            "--out {} holds {}, {why}: nothing was changed; give a new or empty folder, or move that file out (eoshape replaces only folders it wrote, whole)",
            dir.display(),
            name.to_string_lossy()
        ))
    };
    let Some(manifest) = Manifest::read(dir)? else {
        return Err(refuse(
            &entries[0].0,
            &format!("and no {MANIFEST}: eoshape did not write this folder"),
        ));
    };
    for (name, kind) in &entries {
        if name == MANIFEST {
            continue;
        }
        let listed = name.to_str().and_then(|n| manifest.entry(n));
        let Some(listed) = listed else {
            return Err(refuse(name, "which eoshape did not write"));
        };
        if !kind.is_file() {
            return Err(refuse(name, "which is not the file eoshape wrote"));
        }
        let path = dir.join(name);
        let len = std::fs::symlink_metadata(&path)
            .map_err(|e| io_err(format!("cannot inspect {}", path.display()), e))?
            .len();
        let unchanged = len == listed.bytes
            && file_sha256(&path)
                .map_err(|e| io_err(format!("cannot read {}", path.display()), e))?
                == listed.sha256;
        if !unchanged {
            return Err(refuse(name, "which was changed since eoshape wrote it"));
        }
    }
    Ok(Owned::Result { manifest, mode })
}

/// The prefix of the staging folders of `name` written by the process `pid`, cut so that
/// a staging name stays within the 255 bytes a file name may have.
pub(crate) fn staging_prefix(name: &str, pid: u32) -> String {
    let mut cut = name.len().min(160);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    format!(".{}.eoshape-staging-{pid}-", &name[..cut])
}

/// The writer's process id in a staging folder's name, if it is one of `name`'s.
fn staging_pid(entry: &str, name: &str) -> Option<u32> {
    let stem = staging_prefix(name, 0);
    let stem = stem.strip_suffix("0-")?;
    let rest = entry.strip_prefix(stem)?;
    let (pid, tail) = rest.split_once('-')?;
    (!tail.is_empty()).then_some(())?;
    pid.parse().ok()
}

/// Whether the process `pid` is alive (taken as alive where it cannot be told).
fn alive(pid: u32) -> bool {
    #[cfg(target_os = "linux")]
    {
        let Ok(pid) = libc::pid_t::try_from(pid) else {
            return false;
        };
        // SAFETY: signal 0 only asks whether the process exists
        let r = unsafe { libc::kill(pid, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = pid;
        true
    }
}

/// Removes from `parent` the staging folders of `name` that a killed run left: named as
/// eoshape names them, their writer no longer running, and holding nothing but a manifest
/// and files it lists (a file cut short by the kill included). Anything else stays.
/// Returns the folders removed.
pub(crate) fn remove_leftovers(parent: &Path, name: &str) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    let Ok(entries) = std::fs::read_dir(parent) else {
        return removed;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let Some(pid) = file_name.to_str().and_then(|f| staging_pid(f, name)) else {
            continue;
        };
        if pid == std::process::id() || alive(pid) {
            continue;
        }
        let path = entry.path();
        if remove_staging(&path, None) {
            removed.push(path);
        }
    }
    removed
}

/// Removes the staging folder `path` if it holds only eoshape's files: those `names` when
/// given, else a manifest and the files it lists (no larger than listed). The folder is
/// removed by name, file by file, never recursively; returns whether it is gone.
pub(crate) fn remove_staging(path: &Path, names: Option<&[String]>) -> bool {
    let Ok(meta) = std::fs::symlink_metadata(path) else {
        return false;
    };
    if !meta.is_dir() {
        return false;
    }
    let listed: Vec<(String, Option<u64>)> = match names {
        Some(n) => n.iter().map(|s| (s.clone(), None)).collect(),
        None => match Manifest::read(path) {
            Ok(Some(m)) => m
                .files
                .iter()
                .map(|e| (e.name.clone(), Some(e.bytes)))
                .collect(),
            // a manifest cut short by the kill, or none yet: only it may be there
            _ => Vec::new(),
        },
    };
    let Ok(entries) = std::fs::read_dir(path) else {
        return false;
    };
    let mut doomed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else {
            return false;
        };
        let Ok(kind) = entry.file_type() else {
            return false;
        };
        let ok = kind.is_file()
            && (name == MANIFEST
                || listed.iter().any(|(n, max)| {
                    n == name && max.is_none_or(|m| entry.metadata().is_ok_and(|md| md.len() <= m))
                }));
        if !ok {
            return false;
        }
        doomed.push(entry.path());
    }
    for f in doomed {
        let _ = std::fs::remove_file(f);
    }
    std::fs::remove_dir(path).is_ok()
}

/// Reads `dir` by `read`, in one consistent version: when the folder has a manifest and it
/// changed during the read (another run republished the folder), the read is repeated; when
/// it did not but the files `names` no longer match it, they are checked again after one
/// more read, and a mismatch that stays with the manifest unchanged is a hand edit, read as
/// it is. A folder without a manifest (written by hand or by an earlier eoshape) is read
/// once.
pub(crate) fn read_consistent<T>(
    dir: &Path,
    names: &[&str],
    read: impl Fn() -> Result<T>,
) -> Result<T> {
    const ATTEMPTS: usize = 8;
    let mut mismatched: Option<Manifest> = None;
    for _ in 0..ATTEMPTS {
        let Some(before) = Manifest::read(dir)? else {
            return read();
        };
        let value = read();
        let stable = Manifest::read(dir).ok().flatten().as_ref() == Some(&before);
        if !stable {
            mismatched = None;
            continue;
        }
        let same = names.iter().all(|n| {
            let path = dir.join(n);
            match (before.entry(n), std::fs::symlink_metadata(&path)) {
                (Some(e), Ok(m)) => {
                    m.len() == e.bytes && file_sha256(&path).is_ok_and(|h| h == e.sha256)
                }
                // not listed: no version vouches for it either way
                (None, _) => true,
                (Some(_), Err(_)) => false,
            }
        });
        // the same manifest twice over a file that does not match it: edited by hand
        if same || mismatched.as_ref() == Some(&before) {
            return value;
        }
        mismatched = Some(before);
    }
    Err(Error::NotOwned(format!(
        "{} changed while it was being read ({ATTEMPTS} times): another run is rewriting it; read it when that run has finished",
        dir.display()
    )))
}

/// Refuses an `out` folder that holds (or is) one of a run's `inputs`: replacing it would
/// delete what the run reads.
pub fn refuse_inputs_inside(out: &Path, inputs: &[&Path]) -> Result<()> {
    let Some(out_abs) = resolved(out) else {
        return Ok(());
    };
    for input in inputs.iter().filter(|p| p.exists()) {
        let Some(input_abs) = resolved(input) else {
            continue;
        };
        if input_abs.starts_with(&out_abs) {
            return Err(Error::NotOwned(format!(
                "--out {} holds the input {}: the run would replace what it reads; give another --out",
                out.display(),
                input.display()
            )));
        }
    }
    Ok(())
}

/// `path` absolute, component by component: links resolved as far as the path exists
/// (`..` then goes to the physical parent, as the system does), the rest taken as written.
fn resolved(path: &Path) -> Option<PathBuf> {
    use std::path::Component;
    let abs = std::path::absolute(path).ok()?;
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => {
                out.push(other);
                if let Ok(real) = out.canonicalize() {
                    out = real;
                }
            }
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, files: &[(&str, &str)]) -> Manifest {
        std::fs::create_dir_all(dir).unwrap();
        let owned: Vec<(String, Vec<u8>)> = files
            .iter()
            .map(|(n, b)| (n.to_string(), b.as_bytes().to_vec()))
            .collect();
        let m = Manifest::of(&owned);
        for (n, b) in &owned {
            std::fs::write(dir.join(n), b).unwrap();
        }
        std::fs::write(dir.join(MANIFEST), m.to_bytes().unwrap()).unwrap();
        m
    }

    #[test]
    fn a_folder_is_ours_only_when_every_entry_is_an_unchanged_manifest_file() {
        let t = tempfile::tempdir().unwrap();
        let dir = t.path().join("out");
        assert_eq!(check_owned(&dir).unwrap(), Owned::Absent);
        std::fs::create_dir(&dir).unwrap();
        assert!(matches!(check_owned(&dir).unwrap(), Owned::Empty { .. }));
        let m = write(&dir, &[("report.json", "{}"), ("a.csv", "1,2\n")]);
        match check_owned(&dir).unwrap() {
            Owned::Result { manifest, .. } => assert_eq!(manifest, m),
            other => panic!("{other:?}"),
        }
        // a removed file loses nothing
        std::fs::remove_file(dir.join("a.csv")).unwrap();
        assert!(check_owned(&dir).is_ok());
        // an edited file, a foreign file, a hidden file, a sub-folder: refused by name
        std::fs::write(dir.join("report.json"), "{\"x\":1}").unwrap();
        let e = check_owned(&dir).unwrap_err().to_string();
        assert!(e.contains("report.json") && e.contains("changed"), "{e}");
        write(&dir, &[("report.json", "{}")]);
        for (foreign, is_dir) in [
            ("measurements.csv", false),
            (".secret.csv", false),
            ("sub", true),
        ] {
            let p = dir.join(foreign);
            if is_dir {
                std::fs::create_dir(&p).unwrap();
            } else {
                std::fs::write(&p, "mine").unwrap();
            }
            let e = check_owned(&dir).unwrap_err().to_string();
            assert!(e.contains(foreign) && e.contains("did not write"), "{e}");
            if is_dir {
                std::fs::remove_dir(&p).unwrap();
            } else {
                std::fs::remove_file(&p).unwrap();
            }
        }
        // no manifest: a folder of eoshape-looking files is still not provably ours
        std::fs::remove_file(dir.join(MANIFEST)).unwrap();
        let e = check_owned(&dir).unwrap_err().to_string();
        assert!(e.contains(MANIFEST), "{e}");
        // a manifest naming a path is not one eoshape wrote
        std::fs::write(
            dir.join(MANIFEST),
            r#"{"written_by":"x","files":[{"name":"../x","bytes":0,"sha256":""}]}"#,
        )
        .unwrap();
        assert!(check_owned(&dir).is_err());
    }

    #[test]
    fn staging_names_carry_the_writer_and_fit_a_file_name() {
        let long = "é".repeat(120); // 240 bytes
        let p = staging_prefix(&long, 4_294_967_295);
        assert!(p.len() + 6 <= 255, "{}", p.len());
        assert_eq!(
            staging_pid(&format!("{p}abc123"), &long),
            Some(4_294_967_295)
        );
        let p = staging_prefix("out", 77);
        assert_eq!(staging_pid(&format!("{p}xY9"), "out"), Some(77));
        assert_eq!(staging_pid(&format!("{p}xY9"), "other"), None);
        assert_eq!(staging_pid(".out.eoshape-staging-77-", "out"), None);
        assert_eq!(staging_pid(".out.eoshape-abc", "out"), None);
    }

    #[test]
    fn leftovers_of_a_dead_writer_go_and_anything_holding_a_user_file_stays() {
        let t = tempfile::tempdir().unwrap();
        // a pid far above any the kernel hands out is not alive
        let dead = 2_000_000_000;
        let a = t.path().join(format!("{}a1", staging_prefix("out", dead)));
        write(&a, &[("report.json", "{}"), ("x.npy", "12345")]);
        // cut short by the kill
        std::fs::write(a.join("x.npy"), "12").unwrap();
        let b = t.path().join(format!("{}b2", staging_prefix("out", dead)));
        write(&b, &[("report.json", "{}")]);
        std::fs::write(b.join("notes.txt"), "mine").unwrap();
        let c = t.path().join(format!("{}c3", staging_prefix("out", dead)));
        std::fs::create_dir(&c).unwrap();
        std::fs::write(c.join(MANIFEST), "{\"writt").unwrap();
        let live = t
            .path()
            .join(format!("{}d4", staging_prefix("out", std::process::id())));
        write(&live, &[("report.json", "{}")]);
        let mut gone = remove_leftovers(t.path(), "out");
        gone.sort();
        assert_eq!(gone, vec![a.clone(), c.clone()]);
        assert!(!a.exists() && !c.exists());
        assert!(b.join("notes.txt").exists() && live.exists());
    }

    #[test]
    fn inputs_inside_the_output_folder_are_refused() {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("design");
        write(&out, &[("report.json", "{}")]);
        let inside = out.join("report.json");
        let e = refuse_inputs_inside(&out, &[&inside])
            .unwrap_err()
            .to_string();
        assert!(e.contains("holds the input"), "{e}");
        assert!(refuse_inputs_inside(&out, &[&out]).is_err());
        // through a relative path with .. and a link
        let link = t.path().join("link");
        #[cfg(unix)]
        std::os::unix::fs::symlink(&out, &link).unwrap();
        #[cfg(unix)]
        assert!(refuse_inputs_inside(&link.join("..").join("design"), &[&inside]).is_err());
        let elsewhere = t.path().join("target.png");
        std::fs::write(&elsewhere, "x").unwrap();
        assert!(refuse_inputs_inside(&out, &[&elsewhere]).is_ok());
        // a new folder that does not exist yet holds nothing
        assert!(refuse_inputs_inside(&t.path().join("new").join("deeper"), &[&elsewhere]).is_ok());
    }

    #[test]
    fn a_consistent_read_repeats_while_the_folder_changes_and_refuses_in_the_end() {
        let t = tempfile::tempdir().unwrap();
        let dir = t.path().join("d");
        write(&dir, &[("a.json", "1"), ("b.json", "1")]);
        let calls = std::cell::Cell::new(0);
        let read = || {
            calls.set(calls.get() + 1);
            let a = std::fs::read_to_string(dir.join("a.json")).unwrap();
            if calls.get() == 1 {
                // republished between reading a.json and b.json
                write(&dir, &[("a.json", "2"), ("b.json", "2")]);
            }
            let b = std::fs::read_to_string(dir.join("b.json")).unwrap();
            Ok(format!("{a}{b}"))
        };
        // the mixed "12" is never returned: the second read is of one version
        assert_eq!(
            read_consistent(&dir, &["a.json", "b.json"], read).unwrap(),
            "22"
        );
        assert_eq!(calls.get(), 2);
        // a file edited by hand (its manifest stays): read as it is, after a second look
        std::fs::write(dir.join("a.json"), "3").unwrap();
        calls.set(0);
        let v = read_consistent(&dir, &["a.json"], || {
            calls.set(calls.get() + 1);
            Ok(std::fs::read_to_string(dir.join("a.json")).unwrap())
        });
        assert_eq!((v.unwrap().as_str(), calls.get()), ("3", 2));
        // a folder republished under every read is refused in the end
        let n = std::cell::Cell::new(0);
        let e = read_consistent(&dir, &["a.json"], || {
            n.set(n.get() + 1);
            write(&dir, &[("a.json", &n.get().to_string())]);
            Ok(())
        })
        .unwrap_err();
        assert!(
            e.to_string().contains("changed while it was being read"),
            "{e}"
        );
        // a folder without a manifest is read once, as it is
        std::fs::remove_file(dir.join(MANIFEST)).unwrap();
        assert!(read_consistent(&dir, &["a.json"], || Ok(())).is_ok());
    }
}
