//! Writing files a user can trust: written under a temporary name in the same folder, flushed,
//! and renamed into place only when complete (an interrupted write never leaves a truncated file
//! under the final name); and progress on stderr for long runs.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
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
