// The symbols of a 32-bit little-endian ELF (the board's image before botlab-uf2 turns it
// into a UF2), to find a function to count cycles in.

/// The functions in `bytes` whose (demangled-enough) name contains `needle`: each as
/// { name, addr, size }. Throws naming the file on anything that is not an ELF32 LE.
export function functions(bytes, name, needle) {
  const dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.length);
  if (bytes.length < 52 || dv.getUint32(0, false) !== 0x7f454c46 || bytes[4] !== 1 || bytes[5] !== 1) {
    throw new Error(`${name}: not a 32-bit little-endian ELF`);
  }
  const shoff = dv.getUint32(32, true);
  const shentsize = dv.getUint16(46, true);
  const shnum = dv.getUint16(48, true);
  if (shentsize < 40 || shoff + shnum * shentsize > bytes.length) {
    throw new Error(`${name}: section headers outside the file`);
  }
  const section = (i) => {
    const o = shoff + i * shentsize;
    return {
      type: dv.getUint32(o + 4, true),
      offset: dv.getUint32(o + 16, true),
      size: dv.getUint32(o + 20, true),
      link: dv.getUint32(o + 24, true),
      entsize: dv.getUint32(o + 36, true),
    };
  };
  const out = [];
  for (let i = 0; i < shnum; i++) {
    const s = section(i);
    if (s.type !== 2 || s.entsize < 16) continue; // SHT_SYMTAB
    const strtab = section(s.link);
    for (let o = s.offset; o + 16 <= s.offset + s.size && o + 16 <= bytes.length; o += s.entsize) {
      const info = bytes[o + 12];
      if ((info & 0xf) !== 2) continue; // STT_FUNC
      const nameOff = strtab.offset + dv.getUint32(o, true);
      let end = nameOff;
      while (end < bytes.length && bytes[end] !== 0) end++;
      const sym = new TextDecoder().decode(bytes.subarray(nameOff, end));
      if (sym.includes(needle)) {
        out.push({ name: sym, addr: dv.getUint32(o + 4, true) & ~1, size: dv.getUint32(o + 8, true) });
      }
    }
  }
  return out;
}
