//! Flash and RAM of a firmware ELF, from its section headers (ELF32, little-endian): what GNU
//! `size` reports, without needing it.

use std::path::Path;

use serde::Serialize;

/// The allocated sections of a firmware, summed by kind (bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Footprint {
    /// Executable code (`.vector_table`, `.text`).
    pub text: u64,
    /// Read-only data (`.rodata`).
    pub rodata: u64,
    /// Initialised data (`.data`): in flash, copied to RAM at start-up.
    pub data: u64,
    /// Zeroed and uninitialised data (`.bss`, `.uninit`): RAM only.
    pub bss: u64,
}

impl Footprint {
    /// Flash: code, read-only data and the initial values of `.data`.
    pub fn flash(&self) -> u64 {
        self.text + self.rodata + self.data
    }

    /// Static RAM: `.data` and `.bss` (the stack comes on top).
    pub fn ram(&self) -> u64 {
        self.data + self.bss
    }
}

const SHF_WRITE: u32 = 0x1;
const SHF_ALLOC: u32 = 0x2;
const SHF_EXECINSTR: u32 = 0x4;
const SHT_NOBITS: u32 = 8;

/// Parses the section headers of a little-endian ELF32 image.
///
/// # Errors
/// A message when `bytes` is not a little-endian ELF32 file or its headers run past its end.
pub fn footprint_of(bytes: &[u8]) -> Result<Footprint, String> {
    let u16_at = |o: usize| -> Result<u64, String> {
        bytes
            .get(o..o + 2)
            .map(|b| u64::from(u16::from_le_bytes([b[0], b[1]])))
            .ok_or_else(|| "truncated ELF header".to_string())
    };
    let u32_at = |o: usize| -> Result<u64, String> {
        bytes
            .get(o..o + 4)
            .map(|b| u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
            .ok_or_else(|| "truncated ELF header".to_string())
    };
    if bytes.get(..6) != Some(&[0x7F, b'E', b'L', b'F', 1, 1]) {
        return Err("not a little-endian ELF32 file".into());
    }
    let shoff = usize::try_from(u32_at(0x20)?).map_err(|e| e.to_string())?;
    let shentsize = usize::try_from(u16_at(0x2E)?).map_err(|e| e.to_string())?;
    let shnum = usize::try_from(u16_at(0x30)?).map_err(|e| e.to_string())?;
    let mut f = Footprint::default();
    for i in 0..shnum {
        let h = shoff + i * shentsize;
        let kind = u32_at(h + 4)? as u32;
        let flags = u32_at(h + 8)? as u32;
        let size = u32_at(h + 20)?;
        if flags & SHF_ALLOC == 0 {
            continue;
        }
        if kind == SHT_NOBITS {
            f.bss += size;
        } else if flags & SHF_EXECINSTR != 0 {
            f.text += size;
        } else if flags & SHF_WRITE != 0 {
            f.data += size;
        } else {
            f.rodata += size;
        }
    }
    Ok(f)
}

/// [`footprint_of`] the file at `path`.
///
/// # Errors
/// An I/O error or a malformed file, as a message.
pub fn footprint(path: &Path) -> Result<Footprint, String> {
    let b = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    footprint_of(&b)
}
