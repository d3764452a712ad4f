//! Parameters in the last 4 KiB sector of flash, as the core's self-checking record
//! (`botlab_firmware::params::encode_record`): a blank or torn sector reads as nothing
//! stored, so the defaults apply.

use botlab_firmware::params::{decode_record, encode_record, ParamStore, RECORD_MAX};
use botlab_protocol::Params;

/// Offset of the parameter sector from the start of flash (2 MiB part, last sector);
/// memory.x keeps the program out of it.
pub const OFFSET: u32 = 2048 * 1024 - 4096;
const XIP_BASE: usize = 0x1000_0000;
/// Flash is programmed in 256-byte pages.
const PAGE: usize = 256;
/// And erased in 4 KiB sectors: the ROM's `flash_range_erase` takes whole sectors only.
const SECTOR: u32 = 4096;
const _: () = assert!(RECORD_MAX <= PAGE, "a parameter record fits one flash page");

/// The flash sector as a [`ParamStore`].
pub struct FlashStore;

impl ParamStore for FlashStore {
    type Error = core::convert::Infallible;

    fn load(&mut self) -> Option<Params> {
        // SAFETY: the sector is inside the memory-mapped flash and nothing writes it while
        // this reads (writes happen only in `save`, on this core, with interrupts off).
        let bytes = unsafe {
            core::slice::from_raw_parts((XIP_BASE + OFFSET as usize) as *const u8, RECORD_MAX)
        };
        decode_record(bytes)
    }

    fn save(&mut self, params: &Params) -> Result<(), Self::Error> {
        let mut record = [0xFF; RECORD_MAX];
        let n = encode_record(params, &mut record);
        let mut page = [0xFF; PAGE];
        page[..n].copy_from_slice(&record[..n]);
        // SAFETY: interrupts are off for the whole erase and program, the second core is
        // not started and no DMA reads flash; rp2040-flash runs the ROM routines from RAM
        // and restores XIP with a copy of boot2.
        // The sector is erased whole, then the page programmed: the ROM's erase wants a
        // count of whole sectors (the RP2040 datasheet, 2.8.3.1.3). Erasing the page's 256
        // bytes worked only because the ROM rounds each step up to a sector, which the
        // RP2040 bench showed.
        critical_section::with(|_| unsafe {
            rp2040_flash::flash::flash_range_erase(OFFSET, SECTOR, true);
            rp2040_flash::flash::flash_range_program(OFFSET, &page, true);
        });
        Ok(())
    }
}
