//! The files the vehicle serves, read-only, to the log protocol ([`super::logs`]) and MAVLink FTP ([`super::ftp`]):
//! the one tree both see, PX4 SITL's layout (`src/modules/mavlink/mavlink_ftp.cpp` serves the root file system;
//! `mavlink_log_handler.cpp` lists `log/`):
//!
//! ```text
//! /
//! ├── etc/extras/component_general.json   generated here (super::metadata)
//! ├── etc/extras/parameters.json          generated here
//! └── log/…                               the shell's log directory, through a FileStore (absent without one)
//! ```
//!
//! The protocol never touches a file itself: the shell hands it a [`FileStore`] (the daemon's is
//! [`crate::log_dir::LogDir`], over `--log-dir`) and the protocol asks it for listings and bytes, as it is asked.
//! Paths from the network are resolved here, inside the tree: a `..` is refused (as PX4 refuses it), so no path
//! reaches outside it whatever the store does; `@MAV_LOG` (the FTP spec's virtual log directory) is `/log`.
//!
//! Also here: MAVLink's CRC-32 (as PX4's `crc32part` and its `generate_crc.py` compute it) and the byte budget that
//! paces file data on a link.

use std::fmt;

use super::metadata::Metadata;

/// A path inside a [`FileStore`]: its components, none empty, `.` or `..` (the root is no components).
pub type StorePath = [String];

/// What a directory entry is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntryKind {
    /// A regular file.
    File {
        /// Its size (bytes).
        size: u64,
        /// When it was last written (seconds since 1970-01-01 UTC; 0 unknown).
        modified_s: u64,
    },
    /// A directory.
    Dir,
}

/// One entry of a directory listing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DirEntry {
    /// The name (no `/`).
    pub name: String,
    /// File or directory.
    pub kind: EntryKind,
}

/// Why a file operation failed: each becomes an FTP NAK (`super::ftp`) or ends a log transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FileError {
    /// No such file or directory (ENOENT).
    #[error("no such file or directory")]
    NotFound,
    /// A directory where a file was wanted (EISDIR).
    #[error("is a directory")]
    IsADirectory,
    /// A file where a directory was wanted (ENOTDIR).
    #[error("not a directory")]
    NotADirectory,
    /// The file may not be removed: the daemon is writing it.
    #[error("in use")]
    Protected,
    /// A path with a `..` component, refused.
    #[error("a path may not go up")]
    Traversal,
    /// Any other failure, with its errno.
    #[error("I/O error (errno {0})")]
    Io(u8),
}

impl FileError {
    /// The POSIX errno PX4 would send with FailErrno.
    pub fn errno(self) -> u8 {
        match self {
            FileError::NotFound => 2,
            FileError::IsADirectory => 21,
            FileError::NotADirectory => 20,
            FileError::Protected => 16,
            FileError::Traversal => 13,
            FileError::Io(e) => e,
        }
    }
}

/// The files below `log/`, read-only, as the shell provides them. Every method is called from the simulation
/// thread, so an implementation answers at once (a listing, a stat, one small read) and never blocks on anything
/// but the disk.
pub trait FileStore: Send + fmt::Debug {
    /// The entries of directory `dir`: regular files and directories only, in any order.
    ///
    /// # Errors
    ///
    /// `dir` missing, not a directory, or unreadable.
    fn list(&mut self, dir: &StorePath) -> Result<Vec<DirEntry>, FileError>;

    /// What `path` is.
    ///
    /// # Errors
    ///
    /// `path` missing, or neither a regular file nor a directory.
    fn stat(&mut self, path: &StorePath) -> Result<EntryKind, FileError>;

    /// Reads from `offset` of file `path` into `buf`; returns how many bytes were read (0 at the end).
    ///
    /// # Errors
    ///
    /// `path` missing, not a regular file, or unreadable.
    fn read(&mut self, path: &StorePath, offset: u64, buf: &mut [u8]) -> Result<usize, FileError>;

    /// Removes file `path` (LOG_ERASE), or directory `path` if it is empty.
    ///
    /// # Errors
    ///
    /// `path` missing, a file the daemon is writing ([`FileError::Protected`]), a directory not empty, or the
    /// removal refused.
    fn remove(&mut self, path: &StorePath) -> Result<(), FileError>;
}

/// A [`FileStore`] held in memory: for tests and the fuzz targets.
#[derive(Debug, Clone, Default)]
pub struct MemStore {
    /// The files: path (components joined with `/`), contents, modification time (s since 1970).
    files: Vec<(String, Vec<u8>, u64)>,
    /// Paths [`FileStore::remove`] refuses.
    protected: Vec<String>,
}

impl MemStore {
    /// An empty store.
    pub fn new() -> Self {
        MemStore::default()
    }

    /// Adds (or replaces) the file at `path` (`a/b.ulg`), written at `modified_s`.
    pub fn insert(&mut self, path: &str, contents: Vec<u8>, modified_s: u64) {
        self.files.retain(|(p, _, _)| p != path);
        self.files.push((path.to_string(), contents, modified_s));
    }

    /// Appends to the file at `path`, as a writer does to a growing log.
    pub fn append(&mut self, path: &str, bytes: &[u8]) {
        if let Some((_, c, _)) = self.files.iter_mut().find(|(p, _, _)| p == path) {
            c.extend_from_slice(bytes);
        }
    }

    /// Refuses to remove `path` from now on, as the daemon's store refuses the files it writes.
    pub fn protect(&mut self, path: &str) {
        self.protected.push(path.to_string());
    }

    /// The contents of `path`, if it is a file.
    pub fn get(&self, path: &str) -> Option<&[u8]> {
        self.files.iter().find(|(p, _, _)| p == path).map(|(_, c, _)| c.as_slice())
    }

    fn is_dir(&self, dir: &str) -> bool {
        dir.is_empty() || self.files.iter().any(|(p, _, _)| p.strip_prefix(dir).is_some_and(|r| r.starts_with('/')))
    }
}

impl FileStore for MemStore {
    fn list(&mut self, dir: &StorePath) -> Result<Vec<DirEntry>, FileError> {
        let dir = dir.join("/");
        if self.get(&dir).is_some() {
            return Err(FileError::NotADirectory);
        }
        if !self.is_dir(&dir) {
            return Err(FileError::NotFound);
        }
        let mut out: Vec<DirEntry> = Vec::new();
        for (p, c, m) in &self.files {
            let rest =
                if dir.is_empty() { Some(p.as_str()) } else { p.strip_prefix(&dir).and_then(|r| r.strip_prefix('/')) };
            let Some(rest) = rest else { continue };
            let entry = match rest.split_once('/') {
                Some((d, _)) => DirEntry { name: d.to_string(), kind: EntryKind::Dir },
                None => {
                    DirEntry { name: rest.to_string(), kind: EntryKind::File { size: c.len() as u64, modified_s: *m } }
                }
            };
            if !out.iter().any(|e| e.name == entry.name) {
                out.push(entry);
            }
        }
        Ok(out)
    }

    fn stat(&mut self, path: &StorePath) -> Result<EntryKind, FileError> {
        let p = path.join("/");
        match self.files.iter().find(|(f, _, _)| *f == p) {
            Some((_, c, m)) => Ok(EntryKind::File { size: c.len() as u64, modified_s: *m }),
            None if self.is_dir(&p) => Ok(EntryKind::Dir),
            None => Err(FileError::NotFound),
        }
    }

    fn read(&mut self, path: &StorePath, offset: u64, buf: &mut [u8]) -> Result<usize, FileError> {
        let p = path.join("/");
        let Some(c) = self.get(&p) else {
            return Err(if self.is_dir(&p) { FileError::IsADirectory } else { FileError::NotFound });
        };
        let start = usize::try_from(offset).unwrap_or(usize::MAX).min(c.len());
        let n = buf.len().min(c.len() - start);
        buf[..n].copy_from_slice(&c[start..start + n]);
        Ok(n)
    }

    fn remove(&mut self, path: &StorePath) -> Result<(), FileError> {
        let p = path.join("/");
        if self.protected.contains(&p) {
            return Err(FileError::Protected);
        }
        let before = self.files.len();
        self.files.retain(|(f, _, _)| *f != p);
        if self.files.len() < before {
            Ok(())
        } else if self.is_dir(&p) {
            Err(FileError::Io(39)) // ENOTEMPTY: a directory in memory exists only while it holds files
        } else {
            Err(FileError::NotFound)
        }
    }
}

/// A path of the served tree, resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Node {
    /// `/`.
    Root,
    /// `/etc`.
    Etc,
    /// `/etc/extras`.
    Extras,
    /// A file generated by the protocol, in `/etc/extras`.
    Generated(Generated),
    /// A path below `/log` (no components: `/log` itself).
    Log(Vec<String>),
}

/// The files the protocol generates (`super::metadata`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Generated {
    /// `component_general.json`: COMP_METADATA_TYPE_GENERAL.
    General,
    /// `parameters.json`: COMP_METADATA_TYPE_PARAMETER.
    Parameters,
}

impl Generated {
    /// Both, in listing order.
    pub const ALL: [Generated; 2] = [Generated::General, Generated::Parameters];

    /// The file's name in `/etc/extras`.
    pub fn name(self) -> &'static str {
        match self {
            Generated::General => "component_general.json",
            Generated::Parameters => "parameters.json",
        }
    }

    /// Its MAVLink FTP URI (PX4's form, `mftp://etc/extras/…`, a path from the root without the leading `/`).
    pub fn uri(self) -> String {
        format!("mftp://etc/extras/{}", self.name())
    }
}

/// The MAVLink FTP spec's virtual directory for the flight stack's logs (PX4's `_mav_log_prefix`): a path that
/// starts with it is a path below `/log`.
pub const MAV_LOG: &str = "@MAV_LOG";

/// Resolves `path` (as a client sends it: absolute or relative to the root, `/`-separated; `@MAV_LOG…` for the
/// logs) inside the tree: empty and `.` components are dropped.
///
/// # Errors
///
/// [`FileError::Traversal`] for a `..` component (PX4's `_validatePath` refuses any), [`FileError::NotFound`] for a
/// path to nothing (which includes `/log` when there is no log directory).
pub fn resolve(path: &str, has_log: bool) -> Result<Node, FileError> {
    let path = match path.strip_prefix('/').unwrap_or(path).strip_prefix(MAV_LOG) {
        Some(rest) if rest.is_empty() || rest.starts_with('/') => format!("log{rest}"),
        _ => path.to_string(),
    };
    let mut parts: Vec<&str> = Vec::new();
    for c in path.split('/') {
        match c {
            "" | "." => {}
            ".." => return Err(FileError::Traversal),
            c => parts.push(c),
        }
    }
    let node = match parts.as_slice() {
        [] => Some(Node::Root),
        ["etc"] => Some(Node::Etc),
        ["etc", "extras"] => Some(Node::Extras),
        ["etc", "extras", name] => Generated::ALL.into_iter().find(|g| g.name() == *name).map(Node::Generated),
        ["log", rest @ ..] if has_log => Some(Node::Log(rest.iter().map(|s| (*s).to_string()).collect())),
        _ => None,
    };
    node.ok_or(FileError::NotFound)
}

/// What a session reads: a generated file or a file of the store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A file the protocol generates.
    Generated(Generated),
    /// A file below `/log`.
    Log(Vec<String>),
}

/// The served tree: the shell's store (if any) under `/log` and the generated files under `/etc/extras`.
#[derive(Debug, Default)]
pub struct Tree {
    store: Option<Box<dyn FileStore>>,
    metadata: Option<Metadata>,
}

impl Tree {
    /// Serves `store` under `/log` from now on.
    pub fn set_store(&mut self, store: Box<dyn FileStore>) {
        self.store = Some(store);
    }

    /// The store, if there is one.
    pub fn store(&mut self) -> Option<&mut (dyn FileStore + 'static)> {
        self.store.as_deref_mut()
    }

    /// Serves `metadata` under `/etc/extras` from now on.
    pub fn set_metadata(&mut self, metadata: Metadata) {
        self.metadata = Some(metadata);
    }

    /// The generated files, made by `make` the first time they are needed.
    pub fn metadata(&mut self, make: impl FnOnce() -> Metadata) -> &Metadata {
        self.metadata.get_or_insert_with(make)
    }

    /// Resolves a client's `path` ([`resolve`]).
    ///
    /// # Errors
    ///
    /// As [`resolve`].
    pub fn resolve(&self, path: &str) -> Result<Node, FileError> {
        resolve(path, self.store.is_some())
    }

    /// The entries of directory `node`, sorted by name (the order FTP's ListDirectory offsets count in), without
    /// hidden ones (a name starting with `.`: partial files, editors' and tools' leftovers). The generated files
    /// must have been made ([`Tree::metadata`]).
    ///
    /// # Errors
    ///
    /// Not a directory, or the store's error.
    pub fn list(&mut self, node: &Node) -> Result<Vec<DirEntry>, FileError> {
        let dir = |name: &str| DirEntry { name: name.to_string(), kind: EntryKind::Dir };
        let mut entries = match node {
            Node::Root => {
                let mut v = vec![dir("etc")];
                if self.store.is_some() {
                    v.push(dir("log"));
                }
                v
            }
            Node::Etc => vec![dir("extras")],
            Node::Extras => Generated::ALL
                .iter()
                .map(|g| DirEntry {
                    name: g.name().to_string(),
                    kind: EntryKind::File { size: self.generated(*g).len() as u64, modified_s: 0 },
                })
                .collect(),
            Node::Generated(_) => return Err(FileError::NotADirectory),
            Node::Log(path) => match self.store.as_deref_mut() {
                Some(s) => s.list(path)?,
                None => return Err(FileError::NotFound),
            },
        };
        entries.retain(|e| !e.name.starts_with('.') && !e.name.is_empty() && !e.name.contains('/'));
        entries.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(entries)
    }

    /// The file `node` names, with its size.
    ///
    /// # Errors
    ///
    /// A directory, nothing there, or the store's error.
    pub fn open(&mut self, node: &Node) -> Result<(Source, u64), FileError> {
        match node {
            Node::Root | Node::Etc | Node::Extras => Err(FileError::IsADirectory),
            Node::Generated(g) => Ok((Source::Generated(*g), self.generated(*g).len() as u64)),
            Node::Log(path) => {
                if path.is_empty() || path.last().is_some_and(|n| n.starts_with('.')) {
                    return Err(if path.is_empty() { FileError::IsADirectory } else { FileError::NotFound });
                }
                let store = self.store.as_deref_mut().ok_or(FileError::NotFound)?;
                match store.stat(path)? {
                    EntryKind::File { size, .. } => Ok((Source::Log(path.clone()), size)),
                    EntryKind::Dir => Err(FileError::IsADirectory),
                }
            }
        }
    }

    /// Reads from `offset` of `source` into `buf`; returns the bytes read (0 at the end).
    ///
    /// # Errors
    ///
    /// The store's error.
    pub fn read(&mut self, source: &Source, offset: u64, buf: &mut [u8]) -> Result<usize, FileError> {
        match source {
            Source::Generated(g) => {
                let bytes = self.generated(*g);
                let start = usize::try_from(offset).unwrap_or(usize::MAX).min(bytes.len());
                let n = buf.len().min(bytes.len() - start);
                buf[..n].copy_from_slice(&bytes[start..start + n]);
                Ok(n)
            }
            Source::Log(path) => match self.store.as_deref_mut() {
                Some(s) => s.read(path, offset, buf),
                None => Err(FileError::NotFound),
            },
        }
    }

    fn generated(&self, g: Generated) -> &[u8] {
        self.metadata.as_ref().map_or(&[], |m| m.bytes(g))
    }
}

/// MAVLink's CRC-32 (the reflected IEEE polynomial 0xEDB88320, from `crc` with no final inversion), continued over
/// `bytes`: PX4's `crc32part` in CalcFileCRC32 (`mavlink_ftp.cpp`) and the `fileCrc` of its component metadata
/// (`Tools/component_general_json.py`), both started from 0.
pub fn crc32(crc: u32, bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut k = i as u32;
            let mut j = 0;
            while j < 8 {
                k = if k & 1 != 0 { (k >> 1) ^ 0xEDB8_8320 } else { k >> 1 };
                j += 1;
            }
            t[i] = k;
            i += 1;
        }
        t
    };
    bytes.iter().fold(crc, |c, &b| TABLE[((c ^ u32::from(b)) & 0xff) as usize] ^ (c >> 8))
}

/// File data a link may send per second of wall time (bytes): PX4 SITL runs both of its links at 4 Mbit/s
/// (`ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink`, `-r 4000000`) and its log handler and FTP server send in
/// what the streams leave of that; 400 kB/s is 3.2 Mbit/s, the rest left to telemetry.
pub const FILE_BYTES_PER_S: u64 = 400_000;

/// The most file data a link sends at once, after a pause (bytes): 16 KiB, 150 LOG_DATA or 60 FTP packets.
pub const FILE_BURST_BYTES: u64 = 16 * 1024;

/// A token bucket of bytes on the wall clock the protocol is given (µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Bytes that may go now.
    bytes: u64,
    /// The wall time `bytes` was brought up to date (µs).
    at_us: u64,
    /// Bytes added per second of wall time.
    rate_per_s: u64,
    /// Bytes held at most.
    burst: u64,
}

impl Default for Budget {
    /// A link's file data: [`FILE_BYTES_PER_S`], bursts of [`FILE_BURST_BYTES`].
    fn default() -> Self {
        Budget::new(FILE_BYTES_PER_S, FILE_BURST_BYTES)
    }
}

impl Budget {
    /// A full bucket of `burst` bytes refilled at `rate_per_s`.
    pub const fn new(rate_per_s: u64, burst: u64) -> Self {
        Budget { bytes: burst, at_us: 0, rate_per_s, burst }
    }

    /// Refills for the wall time since the last call (none if `wall_us` went back).
    pub fn refill(&mut self, wall_us: u64) {
        let dt = wall_us.saturating_sub(self.at_us);
        let add = dt.saturating_mul(self.rate_per_s) / 1_000_000;
        if add > 0 {
            self.bytes = self.bytes.saturating_add(add).min(self.burst);
            self.at_us = wall_us;
        } else if wall_us < self.at_us {
            self.at_us = wall_us;
        }
    }

    /// Takes `n` bytes if they are there.
    pub fn take(&mut self, n: u64) -> bool {
        if self.bytes >= n {
            self.bytes -= n;
            true
        } else {
            false
        }
    }

    /// Bytes that may go now.
    pub fn available(&self) -> u64 {
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts(p: &str) -> Vec<String> {
        p.split('/').filter(|s| !s.is_empty()).map(str::to_string).collect()
    }

    #[test]
    fn paths_resolve_inside_the_tree_and_never_go_up() {
        assert_eq!(resolve("/", true), Ok(Node::Root));
        assert_eq!(resolve("", true), Ok(Node::Root));
        assert_eq!(resolve("etc/extras", true), Ok(Node::Extras));
        assert_eq!(resolve("/etc/extras/", true), Ok(Node::Extras));
        assert_eq!(resolve("etc/extras/parameters.json", true), Ok(Node::Generated(Generated::Parameters)));
        assert_eq!(resolve("//etc/./extras/component_general.json", true), Ok(Node::Generated(Generated::General)));
        assert_eq!(resolve("/log", true), Ok(Node::Log(vec![])));
        assert_eq!(resolve("/log", false), Err(FileError::NotFound));
        assert_eq!(resolve("/log/2024-01-01/a.ulg", true), Ok(Node::Log(parts("2024-01-01/a.ulg"))));
        assert_eq!(resolve("@MAV_LOG", true), Ok(Node::Log(vec![])));
        assert_eq!(resolve("@MAV_LOG/2024-01-01/a.ulg", true), Ok(Node::Log(parts("2024-01-01/a.ulg"))));
        assert_eq!(resolve("/@MAV_LOG/x.ulg", true), Ok(Node::Log(parts("x.ulg"))));
        assert_eq!(resolve("@MAV_LOGS", true), Err(FileError::NotFound));
        // No `..`, wherever it is (PX4's `_validatePath`): the store is asked only for paths below its root.
        for up in ["/log/../../../etc/passwd", "/log/..", "..", "@MAV_LOG/../etc", "/etc/extras/../extras"] {
            assert_eq!(resolve(up, true), Err(FileError::Traversal), "{up}");
        }
        assert_eq!(resolve("/log/..hidden", true), Ok(Node::Log(parts("..hidden"))), "not a `..` component");
        assert_eq!(resolve("/etc/extras/other.json", true), Err(FileError::NotFound));
        assert_eq!(resolve("/fs/microsd", true), Err(FileError::NotFound));
    }

    #[test]
    fn the_crc_is_mavlinks_as_px4_computes_it() {
        assert_eq!(crc32(0, b""), 0);
        // The standard CRC-32 of "123456789" is 0xCBF43926 with the initial and final inversion PX4 leaves out:
        // from 0xFFFFFFFF and inverted at the end, this is that CRC.
        assert_eq!(!crc32(0xFFFF_FFFF, b"123456789"), 0xCBF4_3926);
        // Continued in pieces it is the same.
        let whole = crc32(0, b"hello, world");
        assert_eq!(crc32(crc32(0, b"hello"), b", world"), whole);
    }

    #[test]
    fn the_budget_refills_at_its_rate_up_to_its_burst() {
        let mut b = Budget::default();
        assert!(b.take(FILE_BURST_BYTES));
        assert!(!b.take(1));
        b.refill(1_000); // 1 ms: 400 bytes
        assert!(b.take(400));
        assert!(!b.take(1));
        b.refill(10_000_000);
        assert!(b.take(FILE_BURST_BYTES));
        assert!(!b.take(1));
        b.refill(5_000_000); // back in time: nothing added, and no underflow later
        assert!(!b.take(1));
        b.refill(5_001_000);
        assert!(b.take(400));
    }

    #[test]
    fn the_memory_store_lists_reads_and_removes() {
        let mut s = MemStore::new();
        s.insert("flight.ulg", vec![1, 2, 3], 10);
        s.insert("2024-01-01/12_00_00.ulg", vec![4; 5], 5);
        s.protect("flight.ulg");
        let mut root = s.list(&[]).unwrap();
        root.sort_by(|a, b| a.name.cmp(&b.name));
        assert_eq!(root[0], DirEntry { name: "2024-01-01".into(), kind: EntryKind::Dir });
        assert_eq!(root[1].kind, EntryKind::File { size: 3, modified_s: 10 });
        assert_eq!(s.list(&parts("flight.ulg")), Err(FileError::NotADirectory));
        assert_eq!(s.list(&parts("nope")), Err(FileError::NotFound));
        assert_eq!(s.stat(&parts("2024-01-01")), Ok(EntryKind::Dir));
        let mut buf = [0u8; 4];
        assert_eq!(s.read(&parts("flight.ulg"), 1, &mut buf), Ok(2));
        assert_eq!(&buf[..2], &[2, 3]);
        assert_eq!(s.read(&parts("flight.ulg"), 99, &mut buf), Ok(0));
        assert_eq!(s.read(&parts("2024-01-01"), 0, &mut buf), Err(FileError::IsADirectory));
        assert_eq!(s.remove(&parts("flight.ulg")), Err(FileError::Protected));
        assert_eq!(s.remove(&parts("2024-01-01")), Err(FileError::Io(39)));
        assert_eq!(s.remove(&parts("2024-01-01/12_00_00.ulg")), Ok(()));
        assert_eq!(s.stat(&parts("2024-01-01")), Err(FileError::NotFound));
    }
}
