//! Writing files a user can trust: written under a temporary name in the same folder, flushed,
//! and renamed into place only when complete (an interrupted write never leaves a truncated file
//! under the final name); output folders with a manifest of what pwlctl wrote ([`OutDir`]); and
//! progress on stderr for long runs.

use std::collections::BTreeSet;
use std::io::{IsTerminal, Write};
use std::path::{Component, Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use pwlctl_sim::trace::{Recorder, Sample};

/// A file being written: `<name>.partial-<pid>` until [`AtomicFile::commit`] renames it.
pub struct AtomicFile {
    tmp: PathBuf,
    path: PathBuf,
    file: Option<std::fs::File>,
}

impl AtomicFile {
    /// Starts writing `path`.
    ///
    /// # Errors
    /// When the temporary file cannot be created.
    pub fn create(path: &Path) -> Result<Self> {
        let name = path
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        let file = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Self {
            tmp,
            path: path.to_path_buf(),
            file: Some(file),
        })
    }

    /// The file to write into.
    pub fn file(&self) -> &std::fs::File {
        // `file` is only taken by `commit`, which consumes `self`.
        self.file.as_ref().unwrap_or_else(|| unreachable!())
    }

    /// Flushes to disk and renames the file into place.
    ///
    /// # Errors
    /// The flush or rename error, naming the file.
    pub fn commit(mut self) -> Result<()> {
        if let Some(f) = self.file.take() {
            f.sync_all()
                .with_context(|| format!("cannot write {}", self.path.display()))?;
        }
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// A file written once from start to end (a long `trace.csv`), that does not fill the page
/// cache: every [`StreamedFile::WINDOW`] bytes it waits until what it wrote is on disk
/// (`fdatasync`, which also reports a write error early) and drops those pages from the cache
/// (`posix_fadvise(DONTNEED)`, on Linux), so the kernel reuses a few megabytes of page cache
/// for the whole file instead of taking a new page for every 4 KiB written. On a virtual
/// machine a page the guest has not touched recently costs a fault in the host: this is what
/// made writing a 2.4 GB trace cost seconds of system time.
pub struct StreamedFile<'a> {
    file: &'a std::fs::File,
    written: u64,
    synced: u64,
}

impl<'a> StreamedFile<'a> {
    /// Bytes written between two syncs (32 MiB).
    pub const WINDOW: u64 = 32 << 20;

    /// Writes into `file` from its start.
    pub fn new(file: &'a std::fs::File) -> Self {
        Self {
            file,
            written: 0,
            synced: 0,
        }
    }

    /// Syncs what was written since the last sync and drops it from the page cache.
    fn sync(&mut self) -> std::io::Result<()> {
        self.file.sync_data()?;
        #[cfg(target_os = "linux")]
        if let Some(len) = std::num::NonZeroU64::new(self.written - self.synced) {
            // Advice only: a failure changes nothing but the page cache.
            let _ = rustix::fs::fadvise(
                self.file,
                self.synced,
                Some(len),
                rustix::fs::Advice::DontNeed,
            );
        }
        self.synced = self.written;
        Ok(())
    }
}

impl Write for StreamedFile<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        if self.written - self.synced >= Self::WINDOW {
            self.sync()?;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// Writes `bytes` to `path` atomically.
///
/// # Errors
/// Any write error, naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let f = AtomicFile::create(path)?;
    f.file()
        .write_all(bytes)
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.commit()
}

/// Creates `dir` and checks that a file can be written in it, before any work is done.
///
/// # Errors
/// When the folder cannot be created or written.
pub fn ensure_writable(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let probe = dir.join(format!(".pwlctl-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").with_context(|| format!("cannot write into {}", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The manifest of an output folder: the files the last pwlctl command wrote there.
pub const MANIFEST: &str = ".pwlctl-manifest.json";

/// An output folder: a command writes its files into a staging folder inside it
/// (`.pwlctl-staging-<pid>`), then [`OutDir::commit`] moves them into place and records them in
/// [`MANIFEST`].
///
/// - A file to be written that exists in the folder but is not in the manifest (the user's own
///   `trace.csv`, say) is refused, naming it, unless `--force` was given; nothing is replaced
///   then.
/// - The files of the manifest that the command does not write again (an earlier `compare`'s
///   variants, the plots of an earlier run) are removed; every other file is left alone.
/// - A command that fails before the commit leaves the folder as it was (the staging folder is
///   removed).
pub struct OutDir {
    dir: PathBuf,
    stage: PathBuf,
    previous: BTreeSet<String>,
    force: bool,
    committed: bool,
}

/// A manifest entry as a path inside the folder: only plain components (never `..`, a root or
/// a drive), so that an edited manifest cannot make pwlctl touch a file elsewhere.
fn inside(rel: &str) -> Option<PathBuf> {
    let p = Path::new(rel);
    let plain = !rel.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)));
    plain.then(|| p.to_path_buf())
}

/// The files under `dir` (recursively), as `/`-separated paths relative to `dir`.
fn files_under(dir: &Path, prefix: &str, out: &mut Vec<String>) -> Result<()> {
    let rd = std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    for e in rd {
        let e = e.with_context(|| format!("cannot read {}", dir.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let rel = if prefix.is_empty() {
            name
        } else {
            format!("{prefix}/{name}")
        };
        let ty = e
            .file_type()
            .with_context(|| format!("cannot read {}", e.path().display()))?;
        if ty.is_dir() {
            files_under(&e.path(), &rel, out)?;
        } else {
            out.push(rel);
        }
    }
    Ok(())
}

impl OutDir {
    /// Creates `dir` if needed, checks that it can be written (before any work is done) and
    /// reads its manifest.
    ///
    /// # Errors
    /// A folder that cannot be created or written; a manifest that cannot be read (unless
    /// `force`, which starts a new one).
    pub fn open(dir: &Path, force: bool) -> Result<Self> {
        ensure_writable(dir)?;
        let manifest = dir.join(MANIFEST);
        let mut previous = BTreeSet::new();
        match std::fs::symlink_metadata(&manifest) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            _ => match read_manifest(&manifest) {
                Ok(files) => previous = files,
                Err(e) if !force => {
                    return Err(e.context(
                        "remove it, or pass --force to start a new manifest (and overwrite)",
                    ));
                }
                Err(_) => {}
            },
        }
        remove_stale_stages(dir);
        let stage = dir.join(format!(".pwlctl-staging-{}", std::process::id()));
        if stage.exists() {
            std::fs::remove_dir_all(&stage)
                .with_context(|| format!("cannot remove {}", stage.display()))?;
        }
        std::fs::create_dir(&stage)
            .with_context(|| format!("cannot write into {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            stage,
            previous,
            force,
            committed: false,
        })
    }

    /// The folder the files end up in.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The staging folder to write the files into (they keep their relative paths).
    pub fn stage(&self) -> &Path {
        &self.stage
    }

    /// `rel` in the staging folder, its parent folders created.
    ///
    /// # Errors
    /// When a folder cannot be created.
    pub fn path(&self, rel: &str) -> Result<PathBuf> {
        let p = self.stage.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        Ok(p)
    }

    /// Refuses, before the work is done, files that the command will write and that would
    /// replace a file pwlctl did not write.
    ///
    /// # Errors
    /// The first such file, with `--force` to overwrite it.
    pub fn check<S: AsRef<str>>(&self, files: &[S]) -> Result<()> {
        let mut foreign = Vec::new();
        for f in files {
            let f = f.as_ref();
            let target = self.dir.join(f);
            if let Ok(meta) = std::fs::symlink_metadata(&target) {
                if meta.is_dir() {
                    bail!(
                        "cannot write {}: a folder of that name is in the way",
                        target.display()
                    );
                }
                if !self.force && !self.previous.contains(f) {
                    foreign.push(target);
                }
            }
        }
        match foreign.as_slice() {
            [] => Ok(()),
            [first, rest @ ..] => bail!(
                "refusing to overwrite {}{}: pwlctl did not write {} ({}); move {} away, \
                 write to another --out, or pass --force to overwrite",
                first.display(),
                if rest.is_empty() {
                    String::new()
                } else {
                    format!(" and {} more file{}", rest.len(), plural(rest.len()))
                },
                if rest.is_empty() { "it" } else { "them" },
                if self.dir.join(MANIFEST).exists() {
                    format!("not in {}", self.dir.join(MANIFEST).display())
                } else {
                    format!("the folder has no {MANIFEST}")
                },
                if rest.is_empty() { "it" } else { "them" },
            ),
        }
    }

    /// Moves the staged files into the folder (each flushed to disk first), removes the files
    /// of the previous manifest that were not written again, and writes the new manifest.
    /// Returns the files written, sorted.
    ///
    /// # Errors
    /// A file that would replace one pwlctl did not write (see [`OutDir::check`]; nothing is
    /// replaced then), and any read, flush, rename or write error, naming the file.
    pub fn commit(mut self) -> Result<Vec<String>> {
        let mut files = Vec::new();
        files_under(&self.stage, "", &mut files)?;
        files.sort();
        self.check(&files)?;
        for f in &files {
            let p = self.stage.join(f);
            std::fs::File::open(&p)
                .and_then(|h| h.sync_all())
                .with_context(|| format!("cannot write {}", self.dir.join(f).display()))?;
        }
        let new: BTreeSet<String> = files.iter().cloned().collect();
        // First the union, so that a crash part way leaves every pwlctl file listed.
        let union: BTreeSet<String> = self.previous.union(&new).cloned().collect();
        self.write_manifest(&union)?;
        for f in &files {
            let target = self.dir.join(f);
            if let Some(parent) = target.parent() {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("cannot create {}", parent.display()))?;
            }
            std::fs::rename(self.stage.join(f), &target)
                .with_context(|| format!("cannot write {}", target.display()))?;
        }
        for f in self.previous.difference(&new) {
            let Some(rel) = inside(f) else { continue };
            let target = self.dir.join(&rel);
            let is_file = std::fs::symlink_metadata(&target).is_ok_and(|m| !m.is_dir());
            if is_file {
                std::fs::remove_file(&target)
                    .with_context(|| format!("cannot remove the earlier {}", target.display()))?;
            }
            // Folders pwlctl made for it (`eq45/figures`), if now empty.
            let mut parent = rel.parent();
            while let Some(p) = parent.filter(|p| !p.as_os_str().is_empty()) {
                if std::fs::remove_dir(self.dir.join(p)).is_err() {
                    break;
                }
                parent = p.parent();
            }
        }
        // Without earlier files that were not written again (a new folder, or the same
        // command run again) the union was already `new`: one manifest, one flush less.
        if union != new {
            self.write_manifest(&new)?;
        }
        self.committed = true;
        let _ = std::fs::remove_dir_all(&self.stage);
        Ok(files)
    }

    fn write_manifest(&self, files: &BTreeSet<String>) -> Result<()> {
        let command: Vec<String> = std::env::args_os()
            .skip(1)
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let doc = serde_json::json!({
            "written_by": format!("pwlctl {}", env!("CARGO_PKG_VERSION")),
            "command": command,
            "files": files,
        });
        let text = serde_json::to_string_pretty(&doc)? + "\n";
        write_atomic(&self.dir.join(MANIFEST), text.as_bytes())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.stage);
        }
    }
}

/// Removes the staging folders of pwlctl processes that no longer run (interrupted before they
/// committed), where that can be told (`/proc` on Linux); elsewhere they are left.
fn remove_stale_stages(dir: &Path) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix(".pwlctl-staging-")
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = Path::new(&format!("/proc/{pid}")).exists();
        if !alive && e.file_type().is_ok_and(|t| t.is_dir()) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The files listed in a manifest (entries that are not plain relative paths are dropped).
fn read_manifest(path: &Path) -> Result<BTreeSet<String>> {
    let bytes = pwlctl_sim::input::read_limited(path, pwlctl_sim::input::MAX_TEXT_BYTES)
        .map_err(anyhow::Error::msg)?;
    let v: serde_json::Value = serde_json::from_slice(&bytes)
        .with_context(|| format!("{}: not a pwlctl manifest", path.display()))?;
    let files = v
        .get("files")
        .and_then(serde_json::Value::as_array)
        .with_context(|| {
            format!(
                "{}: not a pwlctl manifest (no `files` list)",
                path.display()
            )
        })?;
    Ok(files
        .iter()
        .filter_map(serde_json::Value::as_str)
        .filter(|f| inside(f).is_some())
        .map(str::to_string)
        .collect())
}

/// A variant's label as a file name: letters, digits, `.` and `-` kept, anything else `_`
/// (`switch:identifier` -> `switch_identifier`).
pub fn file_label(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `v` with `prec` decimals, never `-0.000` (a negative value that rounds to zero prints
/// unsigned).
pub fn fixed(v: f64, prec: usize) -> String {
    let s = format!("{v:.prec$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// `"s"` unless `n == 1`: `1 change`, `2 changes`.
pub fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// What a command wrote, for its last line: the data files by name (or counted when there are
/// many), the figures counted by name (each is an SVG and a PNG).
pub fn wrote(files: &[String]) -> String {
    let is_fig = |f: &String| f.ends_with(".svg") || f.ends_with(".png");
    let data: Vec<&str> = files
        .iter()
        .filter(|f| !is_fig(f))
        .map(String::as_str)
        .collect();
    let figs: BTreeSet<&str> = files
        .iter()
        .filter(|f| is_fig(f))
        .map(|f| f.rsplit_once('.').map_or(f.as_str(), |(stem, _)| stem))
        .collect();
    let mut parts: Vec<String> = if data.len() <= 6 {
        data.iter().map(|s| (*s).to_string()).collect()
    } else {
        let csv = data.iter().filter(|f| f.ends_with(".csv")).count();
        let mut p = vec![format!("{csv} CSV file{}", plural(csv))];
        p.extend(
            data.iter()
                .filter(|f| !f.ends_with(".csv"))
                .map(|s| (*s).to_string()),
        );
        p
    };
    if !figs.is_empty() {
        parts.push(format!(
            "{} figure{} (SVG and PNG)",
            figs.len(),
            plural(figs.len())
        ));
    }
    match parts.as_slice() {
        [] => "no files".to_string(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} and {last}", init.join(", ")),
    }
}

/// A progress line on stderr (`45 % 1.2e6 samples/s, 3 s left`), only when stderr is a
/// terminal and the run lasts longer than about a second; the clock is read every 4096
/// samples, so it costs nothing measurable per sample.
pub struct Progress {
    total: usize,
    done: usize,
    start: Instant,
    last: Instant,
    shown: bool,
    on: bool,
}

impl Progress {
    /// Progress over `total` samples (off when stderr is not a terminal).
    pub fn new(total: usize) -> Self {
        let now = Instant::now();
        Self {
            total: total.max(1),
            done: 0,
            start: now,
            last: now,
            shown: false,
            on: std::io::stderr().is_terminal(),
        }
    }

    /// The number of samples recorded so far (the run's whole length once it has ended).
    pub fn samples(&self) -> usize {
        self.done
    }

    /// Clears the line if one was drawn.
    pub fn finish(&self) {
        if self.shown {
            eprint!("\r{:60}\r", "");
        }
    }
}

impl Recorder for Progress {
    fn record(&mut self, _s: &Sample<'_>) {
        self.done += 1;
        if !self.on || !self.done.is_multiple_of(4096) {
            return;
        }
        let now = Instant::now();
        let elapsed = now - self.start;
        if elapsed < Duration::from_secs(1) || now - self.last < Duration::from_millis(200) {
            return;
        }
        self.last = now;
        self.shown = true;
        let rate = self.done as f64 / elapsed.as_secs_f64();
        let left = (self.total.saturating_sub(self.done)) as f64 / rate;
        let pct = 100.0 * self.done as f64 / self.total as f64;
        eprint!("\r{pct:5.1} % {rate:.3e} samples/s, {left:.0} s left   ");
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn plurals_and_negative_zero() {
        assert_eq!(format!("1 change{}", plural(1)), "1 change");
        assert_eq!(format!("0 change{}", plural(0)), "0 changes");
        assert_eq!(format!("2 state{}", plural(2)), "2 states");
        // -0.0 == 0.0, but `{}` prints it as `-0`.
        assert_eq!(crate::report::g(-0.0, 3), "0");
        assert_eq!(crate::report::g(0.0, 3), "0");
        assert_eq!(crate::report::g(-1.5, 3), "-1.50");
        assert_eq!(crate::report::secs(-1e-12), "0");
        assert_eq!(fixed(-0.0001, 3), "0.000");
        assert_eq!(fixed(-0.0, 2), "0.00");
        assert_eq!(fixed(-0.0006, 3), "-0.001");
        assert_eq!(fixed(2.5, 1), "2.5");
    }

    #[test]
    fn wrote_names_data_files_and_counts_figures() {
        let f = |v: &[&str]| wrote(&v.iter().map(|s| (*s).to_string()).collect::<Vec<_>>());
        assert_eq!(f(&[]), "no files");
        assert_eq!(f(&["summary.json"]), "summary.json");
        assert_eq!(
            f(&[
                "a.png",
                "a.svg",
                "b.png",
                "b.svg",
                "summary.json",
                "trace.csv"
            ]),
            "summary.json, trace.csv and 2 figures (SVG and PNG)"
        );
        assert_eq!(f(&["x.png", "x.svg"]), "1 figure (SVG and PNG)");
        let many: Vec<String> = (0..7).map(|i| format!("c{i}.csv")).collect();
        assert_eq!(wrote(&many), "7 CSV files");
    }

    #[test]
    fn manifest_entries_stay_inside_the_folder() {
        assert!(inside("trace.csv").is_some());
        assert!(inside("eq43/figures/fig07.png").is_some());
        for bad in ["", "../x", "a/../../x", "/etc/passwd", "./x/.."] {
            assert!(inside(bad).is_none(), "{bad}");
        }
    }
}
