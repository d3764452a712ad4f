/* RP2040 with 2 MiB of QSPI flash (Raspberry Pi Pico and most RP2040 boards).
   The last 4 KiB sector of flash holds the stored parameters (src/store.rs) and is kept
   out of the program's region. */
MEMORY {
    BOOT2 : ORIGIN = 0x10000000, LENGTH = 0x100
    FLASH : ORIGIN = 0x10000100, LENGTH = 2048K - 0x100 - 4K
    RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}

EXTERN(BOOT2_FIRMWARE)

SECTIONS {
    /* The second-stage bootloader must be the first 256 bytes of flash. */
    .boot2 ORIGIN(BOOT2) :
    {
        KEEP(*(.boot2));
    } > BOOT2
} INSERT BEFORE .text;
