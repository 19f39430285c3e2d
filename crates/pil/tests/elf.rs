//! Flash and RAM from ELF section headers, on a hand-built ELF32 image.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_pil::elf::footprint_of;

/// A little-endian ELF32 file header followed by section headers `(type, flags, size)`.
fn elf(sections: &[(u32, u32, u32)]) -> Vec<u8> {
    let mut b = vec![0u8; 52];
    b[..6].copy_from_slice(&[0x7F, b'E', b'L', b'F', 1, 1]);
    b[0x20..0x24].copy_from_slice(&52u32.to_le_bytes()); // e_shoff
    b[0x2E..0x30].copy_from_slice(&40u16.to_le_bytes()); // e_shentsize
    b[0x30..0x32].copy_from_slice(&(sections.len() as u16).to_le_bytes()); // e_shnum
    for &(kind, flags, size) in sections {
        let mut h = [0u8; 40];
        h[4..8].copy_from_slice(&kind.to_le_bytes());
        h[8..12].copy_from_slice(&flags.to_le_bytes());
        h[20..24].copy_from_slice(&size.to_le_bytes());
        b.extend_from_slice(&h);
    }
    b
}

#[test]
fn sections_are_summed_by_kind() {
    // (SHT_PROGBITS = 1, SHT_NOBITS = 8; SHF_WRITE = 1, SHF_ALLOC = 2, SHF_EXECINSTR = 4.)
    let f = footprint_of(&elf(&[
        (0, 0, 0),       // the null section
        (1, 2 | 4, 100), // .vector_table / .text
        (1, 2 | 4, 24),  // more code
        (1, 2, 20),      // .rodata
        (1, 2 | 1, 8),   // .data
        (8, 2 | 1, 64),  // .bss
        (1, 0, 1000),    // .debug_info: not loaded
    ]))
    .unwrap();
    assert_eq!((f.text, f.rodata, f.data, f.bss), (124, 20, 8, 64));
    assert_eq!(f.flash(), 124 + 20 + 8);
    assert_eq!(f.ram(), 8 + 64);
}

#[test]
fn other_files_are_refused() {
    assert!(footprint_of(b"#!/bin/sh\n").is_err());
    let mut b = elf(&[(1, 2, 4)]);
    b.truncate(60);
    assert!(footprint_of(&b).is_err());
}
