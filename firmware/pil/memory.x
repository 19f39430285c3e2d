/* QEMU's mps2-an386 (Arm MPS2+ with the AN386 Cortex-M4F image): code memory at 0x0000_0000,
   data RAM at 0x2000_0000. The board has 4 MiB of each; the firmware claims 256 KiB of code and
   64 KiB of RAM, the size of a mid-range Cortex-M4F part, so that what fits here fits there. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
