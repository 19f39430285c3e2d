//! Reading input files a user names (scenario and study files, CSV references) safely: only a
//! regular file (a FIFO would block forever, a device like `/dev/zero` would never end), checked
//! before it is opened, and read with a size limit (a file that grows while it is read is cut
//! off at the limit and refused), every error naming the file.

use std::io::Read as _;
use std::path::Path;

/// The largest CSV reference (`reference.kind = "csv"`) read: 256 MiB (about 10 million
/// `t,r` rows).
pub const MAX_CSV_BYTES: u64 = 256 << 20;

/// The largest scenario or study file read: 16 MiB.
pub const MAX_TEXT_BYTES: u64 = 16 << 20;

/// `n` bytes as the largest whole unit (`256 MiB`, `3 KiB`, `12 bytes`).
fn size_text(n: u64) -> String {
    if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else if n >= 1 << 10 && n.is_multiple_of(1 << 10) {
        format!("{} KiB", n >> 10)
    } else {
        format!("{n} bytes")
    }
}

/// Why `path` could not be read, without its name: the io error, or what the file is instead
/// of a regular file of at most `limit` bytes.
///
/// # Errors
/// The reason (`a directory`, `not a regular file ...`, `... more than the limit of 256 MiB`).
pub fn read_limited_bare(path: &Path, limit: u64) -> Result<Vec<u8>, String> {
    // `metadata` follows symbolic links: a link to a regular file is a regular file.
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err(if meta.is_dir() {
            "a directory".to_string()
        } else {
            "not a regular file (a FIFO, socket or device?)".to_string()
        });
    }
    if meta.len() > limit {
        return Err(format!(
            "{} bytes, more than the limit of {}",
            meta.len(),
            size_text(limit)
        ));
    }
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    f.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > limit {
        return Err(format!(
            "it grew beyond the limit of {} while being read",
            size_text(limit)
        ));
    }
    Ok(bytes)
}

/// The contents of `path`, a regular file of at most `limit` bytes.
///
/// # Errors
/// `cannot read <path>: <reason>` (see [`read_limited_bare`]).
pub fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>, String> {
    read_limited_bare(path, limit).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

/// The text of a regular UTF-8 file of at most `limit` bytes, the reason without the file's
/// name on failure (as [`read_limited_bare`]).
///
/// # Errors
/// As [`read_limited_bare`], and for a file that is not UTF-8.
pub fn read_text_bare(path: &Path, limit: u64) -> Result<String, String> {
    let bytes = read_limited_bare(path, limit)?;
    String::from_utf8(bytes)
        .map_err(|e| format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("pwlctl-input-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_small_file_is_read_whole() {
        let d = tmp("small");
        let p = d.join("a.csv");
        std::fs::write(&p, "t,r\n0,1\n").unwrap();
        assert_eq!(read_limited(&p, 8).unwrap(), b"t,r\n0,1\n");
        assert_eq!(read_text_bare(&p, 100).unwrap(), "t,r\n0,1\n");
    }

    #[test]
    fn a_file_over_the_limit_is_refused_by_name() {
        let d = tmp("big");
        let p = d.join("a.csv");
        std::fs::write(&p, "t,r\n0,1\n").unwrap();
        // 8 bytes against a limit of 7.
        let e = read_limited(&p, 7).unwrap_err();
        assert!(
            e.contains("a.csv") && e.contains("8 bytes") && e.contains("7 bytes"),
            "{e}"
        );
    }

    #[test]
    fn directories_and_devices_are_refused_before_opening() {
        let d = tmp("dir");
        let e = read_limited(&d, MAX_CSV_BYTES).unwrap_err();
        assert!(e.contains("a directory"), "{e}");
        #[cfg(unix)]
        {
            // /dev/zero never ends; it is a character device, refused from its metadata.
            let e = read_limited(Path::new("/dev/zero"), MAX_CSV_BYTES).unwrap_err();
            assert!(
                e.contains("/dev/zero") && e.contains("not a regular file"),
                "{e}"
            );
        }
    }

    #[test]
    fn limits_are_shown_in_whole_units() {
        assert_eq!(size_text(MAX_CSV_BYTES), "256 MiB");
        assert_eq!(size_text(MAX_TEXT_BYTES), "16 MiB");
        assert_eq!(size_text(3 << 10), "3 KiB");
        assert_eq!(size_text(1000), "1000 bytes");
    }
}
