// The chip: a UF2 written into flash as the UF2 bootloader writes it, the B1 boot ROM at 0,
// and the start the ROM makes of a flash image.

import { BasePeripheral, RP2040 } from 'rp2040js';

const UF2_MAGIC = [0x0a324655, 0x9e5d5157];
const UF2_END = 0x0ab16f30;
const UF2_FLAG_FAMILY = 0x2000;
const RP2040_FAMILY = 0xe48bff56;
const FLASH_BASE = 0x10000000;
export const FLASH_SIZE = 2 * 1024 * 1024;

/// The flash image a UF2 file writes: every block checked (magics, family, a 256-byte
/// payload inside the 2 MiB flash, block numbers 0..n-1, each once), as the RP2040's
/// bootloader takes them. Throws naming the block and the field on anything else.
export function flashFromUf2(bytes, name) {
  if (bytes.length === 0 || bytes.length % 512 !== 0) {
    throw new Error(`${name}: ${bytes.length} bytes, not a whole number of 512-byte UF2 blocks`);
  }
  const flash = new Uint8Array(FLASH_SIZE).fill(0xff);
  const seen = new Set();
  let total = null;
  for (let off = 0; off < bytes.length; off += 512) {
    const k = off / 512;
    const dv = new DataView(bytes.buffer, bytes.byteOffset + off, 512);
    const word = (i) => dv.getUint32(i, true);
    if (word(0) !== UF2_MAGIC[0] || word(4) !== UF2_MAGIC[1] || word(508) !== UF2_END) {
      throw new Error(`${name}: block ${k}: bad magic`);
    }
    const flags = word(8);
    if (!(flags & UF2_FLAG_FAMILY) || word(28) !== RP2040_FAMILY) {
      throw new Error(`${name}: block ${k}: family is not the RP2040's (0x${RP2040_FAMILY.toString(16)})`);
    }
    const addr = word(12);
    const size = word(16);
    if (size !== 256 || addr % 256 !== 0 || addr < FLASH_BASE || addr + size > FLASH_BASE + FLASH_SIZE) {
      throw new Error(`${name}: block ${k}: ${size} bytes at 0x${addr.toString(16)}, not a flash page`);
    }
    const number = word(20);
    const count = word(24);
    if (total === null) total = count;
    if (count !== total || number >= count || seen.has(number)) {
      throw new Error(`${name}: block ${k}: number ${number} of ${count}`);
    }
    seen.add(number);
    flash.set(bytes.subarray(off + 32, off + 32 + size), addr - FLASH_BASE);
  }
  if (seen.size !== total) {
    throw new Error(`${name}: ${seen.size} of ${total} blocks`);
  }
  return flash;
}

/// The boot ROM's CRC-32 of a boot stage 2 (MSB first, polynomial 0x04c11db7, from
/// 0xffffffff, not inverted): the last of its 256 bytes' four.
export function boot2Crc(bytes) {
  let crc = 0xffffffff;
  for (const b of bytes) {
    crc ^= b << 24;
    for (let i = 0; i < 8; i++) {
      crc = crc & 0x80000000 ? ((crc << 1) ^ 0x04c11db7) >>> 0 : (crc << 1) >>> 0;
    }
  }
  return crc >>> 0;
}

/// VREG_AND_CHIP_RESET as after power-on: the chip-reset register says a power-on reset
/// (HAD_POR), not a debugger's restart. rp2040js leaves the block unimplemented and reads it
/// as all ones, and then the boot ROM takes PSM_RESTART_FLAG to be set and halts for a
/// debugger (a `wfi` loop at 0x30).
class ChipReset extends BasePeripheral {
  constructor(rp2040) {
    super(rp2040, 'VREG_AND_CHIP_RESET');
    this.vreg = 0xb1; // enabled, 1.10 V
    this.bod = 0x91; // enabled, 0.86 V
  }
  readUint32(offset) {
    switch (offset) {
      case 0x0:
        return this.vreg;
      case 0x4:
        return this.bod;
      case 0x8:
        return 1 << 8; // HAD_POR
      default:
        return 0;
    }
  }
  writeUint32(offset, value) {
    if (offset === 0x0) this.vreg = value;
    if (offset === 0x4) this.bod = value;
  }
}

/// The ring oscillator: stable at once, its random bit from a seeded generator (rp2040js
/// leaves it unimplemented: every bit reads 1, and every boot gets the same id).
class RingOscillator extends BasePeripheral {
  constructor(rp2040, seed) {
    super(rp2040, 'ROSC');
    this.state = (seed >>> 0) || 1;
    this.regs = new Uint32Array(9);
  }
  readUint32(offset) {
    switch (offset) {
      case 0x18:
        return (1 << 31) | (1 << 12); // STABLE, ENABLED
      case 0x1c: {
        // xorshift32
        let x = this.state;
        x ^= x << 13;
        x ^= x >>> 17;
        x ^= x << 5;
        this.state = x >>> 0;
        return this.state & 1;
      }
      default:
        return offset < 0x24 ? this.regs[offset / 4] : 0;
    }
  }
  writeUint32(offset, value) {
    if (offset < 0x24) this.regs[offset / 4] = value;
  }
}

/// A chip with `flash` (kept, as the flash chip keeps it across resets; RAM and every
/// peripheral fresh, with its own clock from 0) and the boot ROM,
/// started as the ROM starts a flash image: it checks boot stage 2's CRC, copies its 256
/// bytes to the top of SRAM (0x20041f00) and enters them with lr = 0, so that stage 2 goes
/// on through the image's vector table. rp2040js's SSI does not serve the ROM's own reads of
/// the flash (the ROM then falls back to USB boot), so this one step is ours; everything
/// after it, stage 2 included, is the image's.
export function chip(flash, bootrom, seed = 1) {
  const mcu = new RP2040();
  mcu.loadBootrom(new Uint32Array(bootrom.buffer, bootrom.byteOffset, bootrom.length / 4));
  mcu.peripherals[0x40064] = new ChipReset(mcu);
  mcu.peripherals[0x40060] = new RingOscillator(mcu, seed);
  mcu.flash.set(flash);
  const boot2 = flash.subarray(0, 256);
  const want = new DataView(boot2.buffer, boot2.byteOffset + 252, 4).getUint32(0, true);
  const got = boot2Crc(boot2.subarray(0, 252));
  if (want !== got) {
    throw new Error(`boot stage 2's CRC is 0x${got.toString(16)}, its last word 0x${want.toString(16)}: the ROM would not boot it`);
  }
  // Boot stage 2 into SRAM, entered as the ROM enters it.
  mcu.sram.set(mcu.flash.subarray(0, 256), 0x41f00);
  // The ROM's own stack (its vector table's first word: 0x20041f00, just below stage 2).
  mcu.core.SP = mcu.bootrom[0];
  mcu.core.LR = 0;
  mcu.core.PC = 0x20041f00;
  return mcu;
}

/// The boot ROM's functions by their two-letter codes ('RE', 'RP', ...), from its table at
/// 0x14 (pairs of a 16-bit code and a 16-bit address, ending in a zero code).
export function romFunctions(bootrom) {
  const half = (a) => bootrom[a] | (bootrom[a + 1] << 8);
  const out = new Map();
  for (let a = half(0x14); half(a) !== 0 && a + 4 <= bootrom.length; a += 4) {
    const code = half(a);
    out.set(String.fromCharCode(code & 0xff, code >> 8), half(a + 2) & ~1);
  }
  return out;
}

/// The flash chip behind the ROM's flash functions. rp2040js's SSI is a stub (it answers
/// any status read with "done" and moves no data), so the ROM's own erase and program,
/// which speak SPI through it, would change nothing. Each of the ROM's flash entry points
/// gets a breakpoint here, and the breakpoint does what the function does to a NOR flash:
/// erase sets whole 4 KiB sectors to 0xff, program clears bits (it can only turn 1s into
/// 0s); the XIP and cache functions have nothing to do. Everything around them (the board's
/// store, rp2040-flash's RAM-resident sequence with interrupts off, boot stage 2's return to
/// XIP) is the image's own code. `onEvent(name, fields)` hears each erase and program.
export function flashChip(mcu, bootrom, onEvent) {
  const funcs = romFunctions(bootrom);
  const handlers = new Map();
  const regs = mcu.core.registers;
  const done = () => {
    mcu.core.PC = regs[14] & ~1;
  };
  for (const code of ['IF', 'EX', 'FC', 'CX']) {
    handlers.set(funcs.get(code), done);
  }
  handlers.set(funcs.get('RE'), () => {
    // As the ROM does it: a sector erase at each 4 KiB step from `addr` until `count` is
    // covered (the datasheet asks for whole sectors; a shorter count still erases one).
    const [addr, count] = [regs[0] >>> 0, regs[1] >>> 0];
    for (let a = addr; a < addr + count; a += 4096) {
      const sector = a & ~4095;
      if (sector + 4096 <= mcu.flash.length) mcu.flash.fill(0xff, sector, sector + 4096);
    }
    onEvent('flash-erase', { addr, count });
    done();
  });
  handlers.set(funcs.get('RP'), () => {
    const [addr, data, count] = [regs[0] >>> 0, regs[1] >>> 0, regs[2] >>> 0];
    if (addr % 256 === 0 && count % 256 === 0 && addr + count <= mcu.flash.length) {
      for (let i = 0; i < count; i++) {
        mcu.flash[addr + i] &= mcu.readUint8(data + i);
      }
    }
    onEvent('flash-program', { addr, count });
    done();
  });
  // bkpt #0x42 at each entry (the ROM is Thumb: patch the first halfword).
  for (const addr of handlers.keys()) {
    const word = addr >> 2;
    const shift = (addr & 2) * 8;
    mcu.bootrom[word] = (mcu.bootrom[word] & ~(0xffff << shift)) | (0xbe42 << shift);
  }
  mcu.onBreak = () => {
    const pc = (mcu.core.PC - 2) & ~1;
    const h = handlers.get(pc);
    if (!h) throw new Error(`breakpoint at 0x${pc.toString(16)}, not a flash function`);
    h();
  };
}
