#!/usr/bin/env node
// botlab's RP2040 bench: the board's UF2 on Wokwi's rp2040js, the robot modelled around the
// chip (robot.mjs), and its USB CDC on a pseudo-terminal, so that `botlab link` and
// `botlab run` talk to the real image as to a Pico on a USB cable.
//
//   node src/bench.mjs --uf2 FILE [--bootrom FILE] [--link PATH] [--seconds S] [--events FILE] [--seed N]
//                      [--elf FILE --profile NAME]
//
// Everything is judged on emulated time: `--events` gets one JSON line per emulated
// millisecond (the drive's duty, STBY, wheel speeds and travel, the LED) and one per event
// (USB configured, a watchdog reset, a flash erase or program, each USB packet from the
// host as `rx`), each with `t_us` since power-up. `--profile NAME` counts the emulated
// cycles of each call of the function of the ELF whose symbol contains NAME (interrupts
// taken during a call count in it), logged at the end as a `profile` event. A line
// `power-cycle` on stdin turns the chip off and on: RAM and peripherals fresh, flash kept.

import { spawn } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { USBCDC } from 'rp2040js';

import { chip, flashChip, flashFromUf2 } from './boot.mjs';
import { functions } from './elf.mjs';
import { Drive, Mpu6050, battery, led } from './robot.mjs';

const USAGE = 'usage: bench.mjs --uf2 FILE [--bootrom FILE] [--link PATH] [--seconds S] [--events FILE] [--seed N] [--elf FILE --profile NAME]';
const MODEL_STEP_US = 20;
const SAMPLE_US = 1000;

function fail(msg) {
  process.stderr.write(`rp2040-bench: ${msg}\n`);
  process.exit(2);
}

function parseArgs(argv) {
  const data = process.env.BOTLAB_DATA ?? path.join(path.dirname(fileURLToPath(import.meta.url)), '../../../../shared/data');
  const a = { bootrom: path.join(data, 'rp2040/bootrom-b1.bin'), seconds: Infinity, link: null, events: null, uf2: null, seed: 1, elf: null, profile: null };
  for (let i = 0; i < argv.length; i++) {
    const key = argv[i];
    const value = argv[i + 1];
    if (!['--uf2', '--bootrom', '--link', '--seconds', '--events', '--seed', '--elf', '--profile'].includes(key) || value === undefined) {
      fail(`${key}: not an option with a value\n${USAGE}`);
    }
    i++;
    if (key === '--seconds') {
      const s = Number(value);
      if (!Number.isFinite(s) || s <= 0 || s > 86400) fail(`--seconds ${value}: not a number of seconds in (0, 86400]`);
      a.seconds = s;
    } else if (key === '--seed') {
      const s = Number(value);
      if (!Number.isInteger(s) || s < 0 || s > 0xffffffff) fail(`--seed ${value}: not an integer in [0, 2^32)`);
      a.seed = s;
    } else {
      a[key.slice(2)] = value;
    }
  }
  if (!a.uf2) fail(`--uf2 is needed\n${USAGE}`);
  if (!a.profile !== !a.elf) fail(`--profile and --elf go together\n${USAGE}`);
  return a;
}

function read(file, what) {
  try {
    return fs.readFileSync(file);
  } catch (e) {
    fail(`${file}: ${e.message} (${what})`);
  }
}

/// The host side of the chip's USB: rp2040js's CDC host for enumeration, bridged to a
/// pseudo-terminal through socat (its stdio is the other end). The pseudo-terminal lasts
/// the bench's life: after a reset the new chip enumerates again behind it, as a board
/// behind a USB-serial adapter would, and what the host sent meanwhile is lost.
///
/// The bulk OUT endpoint is served here, as a host serves it: a buffer the device arms
/// waits until the host has bytes for it. rp2040js's CDC host answers an arm at once, with
/// whatever its FIFO holds (an empty packet when nothing), and ignores an arm that comes
/// before it has read the configuration descriptor, which usb-device's RP2040 driver makes
/// at bus reset: that buffer then stays armed, unanswered, and the device never hears from
/// the host.
class Link {
  constructor(linkPath, onEvent) {
    this.onEvent = onEvent;
    this.linkPath = linkPath;
    this.queue = []; // Buffers from the host, the first from `this.at`
    this.at = 0;
    this.sent = 0;
    this.fromDevice = 0;
    this.socat = null;
    if (!linkPath) return;
    try {
      if (fs.lstatSync(linkPath).isSymbolicLink()) fs.unlinkSync(linkPath);
    } catch {
      // none there
    }
    this.socat = spawn('socat', ['-b', '4096', `PTY,link=${linkPath},raw,echo=0`, 'STDIO'], {
      stdio: ['pipe', 'pipe', 'inherit'],
    });
    this.socat.on('error', (e) => fail(`socat: ${e.message} (the Debian package socat)`));
    this.socat.stdin.on('error', () => {});
    this.socat.stdout.on('data', (b) => this.queue.push(b));
  }

  /// Plugs a (new) chip in.
  attach(mcu) {
    this.usb = mcu.usbCtrl;
    this.cdc = new USBCDC(this.usb);
    this.armed = new Map(); // endpoint -> the size of the buffer the device armed
    this.queue = [];
    this.at = 0;
    this.usb.onEndpointRead = (endpoint, size) => {
      this.armed.set(endpoint, size);
      this.pump();
    };
    this.cdc.onDeviceConnected = () => {
      this.onEvent('usb-configured');
      if (this.linkPath) process.stderr.write(`rp2040-bench: the board is up on ${this.linkPath}\n`);
    };
    this.cdc.onSerialData = (bytes) => {
      this.fromDevice += bytes.length;
      if (this.socat) this.socat.stdin.write(Buffer.from(bytes));
    };
  }

  /// Hands what the host sent to the device's armed OUT buffer, one packet at a time, and
  /// logs each packet (`rx`, hex) at the emulated time it reaches the device.
  pump() {
    const ep = this.cdc.outEndpoint;
    if (!this.cdc.initialized || ep <= 0 || this.queue.length === 0 || !this.armed.has(ep)) return;
    const size = this.armed.get(ep);
    this.armed.delete(ep);
    const packet = new Uint8Array(size);
    let n = 0;
    while (n < size && this.queue.length > 0) {
      const head = this.queue[0];
      const take = Math.min(size - n, head.length - this.at);
      packet.set(head.subarray(this.at, this.at + take), n);
      n += take;
      this.at += take;
      if (this.at === head.length) {
        this.queue.shift();
        this.at = 0;
      }
    }
    this.sent += n;
    this.onEvent('rx', { rx: Buffer.from(packet.subarray(0, n)).toString('hex') });
    this.usb.endpointReadDone(ep, packet.subarray(0, n));
  }

  close() {
    if (this.socat) this.socat.kill();
  }
}

function main() {
  const args = parseArgs(process.argv.slice(2));
  const flash = (() => {
    try {
      return flashFromUf2(read(args.uf2, 'the board image'), args.uf2);
    } catch (e) {
      fail(e.message);
    }
  })();
  const bootrom = read(args.bootrom, 'the RP2040 B1 boot ROM: ../shared/data/rp2040/ or BOTLAB_DATA');
  if (bootrom.length !== 16384) fail(`${args.bootrom}: ${bootrom.length} bytes, not the 16 KiB boot ROM`);
  let profile = null;
  if (args.profile) {
    const found = (() => {
      try {
        return functions(read(args.elf, 'the board image as an ELF'), args.elf, args.profile);
      } catch (e) {
        fail(e.message);
      }
    })();
    if (found.length !== 1) {
      fail(`${args.elf}: ${found.length} functions named like ${args.profile}: ${found.map((f) => f.name).join(', ')}`);
    }
    profile = { entry: found[0].addr, ret: -1, start: 0, calls: 0, total: 0, max: 0, name: found[0].name };
  }
  const events = args.events ? fs.createWriteStream(args.events, { flags: 'wx' }) : null;
  const log = (o) => events?.write(JSON.stringify(o) + '\n');

  let offsetUs = 0; // emulated time of earlier chips (before a reset)
  let mcu;
  let drive;
  const now = () => offsetUs + mcu.clock.nanos / 1000;
  const onEvent = (event, more = {}) => log({ t_us: Math.round(now()), event, ...more });

  const power = () => {
    mcu = (() => {
      try {
        // The flash as the last chip left it (a reset or power cycle keeps it).
        return chip(mcu ? mcu.flash.slice() : flash, bootrom, args.seed + resets);
      } catch (e) {
        fail(`${args.uf2}: ${e.message}`);
      }
    })();
    mcu.logger.currentLogLevel = 3; // errors only: rp2040js warns of every register it lacks
    flashChip(mcu, bootrom, onEvent);
    drive = new Drive(mcu);
    new Mpu6050(mcu.i2c[0], drive);
    battery(mcu);
    link.attach(mcu);
    const watchdog = mcu.peripherals[0x40058];
    watchdog.onWatchdogTrigger = () => {
      // This chip is done: its watchdog's alarm (at a count of 0) would fire again at
      // once, for ever, inside rp2040js's clock.
      watchdog.alarm.enable = false;
      watchdog.timer.enable = false;
      resetPending = true;
    };
  };
  const link = new Link(args.link, onEvent);
  let resetPending = false;
  let powerCycle = false;
  let resets = 0;
  process.stdin.setEncoding('utf8');
  let pendingInput = '';
  process.stdin.on('data', (text) => {
    pendingInput += text;
    let nl;
    while ((nl = pendingInput.indexOf('\n')) >= 0) {
      const line = pendingInput.slice(0, nl).trim();
      pendingInput = pendingInput.slice(nl + 1);
      if (line === 'power-cycle') powerCycle = true;
      else if (line) process.stderr.write(`rp2040-bench: stdin: ${line}: not a command (power-cycle)\n`);
    }
  });
  process.stdin.on('end', () => {});
  power();

  let nextModelUs = 0;
  let nextSampleUs = 0;
  const cycleNanos = 1e9 / 125e6;
  let cycles = 0;
  let stopping = false;
  const run = () => {
    const clock = mcu.clock;
    for (let i = 0; i < 200000; i++) {
      if (mcu.core.waiting) {
        const nanos = Math.max(clock.nanosToNextAlarm, 1000);
        clock.tick(nanos);
        cycles += nanos / cycleNanos;
      } else {
        if (profile) {
          const pc = mcu.core.PC;
          if (pc === profile.entry && profile.ret === -1) {
            profile.ret = mcu.core.LR & ~1;
            profile.start = cycles;
          } else if (pc === profile.ret) {
            const c = cycles - profile.start;
            profile.calls++;
            profile.total += c;
            profile.max = Math.max(profile.max, c);
            profile.ret = -1;
          }
        }
        const c = mcu.core.executeInstruction();
        clock.tick(c * cycleNanos);
        cycles += c;
      }
      const t = now();
      if (t >= nextModelUs) {
        drive.step(MODEL_STEP_US * 1e-6);
        nextModelUs += MODEL_STEP_US;
      }
      if (t >= nextSampleUs) {
        const { duty, stby } = drive.inputs();
        log({
          t_us: Math.round(t),
          duty: duty.map((d) => +d.toFixed(4)),
          stby,
          v: drive.speed.map((v) => +v.toFixed(5)),
          d: drive.distance.map((d) => +d.toFixed(6)),
          led: led(mcu),
        });
        nextSampleUs += SAMPLE_US;
        link.pump();
      }
      if (resetPending || powerCycle) {
        // The hardware watchdog resets the chip, or the power goes off and on: RAM and
        // peripherals fresh, the flash kept, the wheels rolling on.
        onEvent(resetPending ? 'watchdog-reset' : 'power-cycle');
        resetPending = false;
        powerCycle = false;
        if (profile) profile.ret = -1;
        const keep = { speed: drive.speed, distance: drive.distance, edges: drive.edges };
        offsetUs = now();
        resets++;
        power();
        Object.assign(drive, keep);
        break;
      }
      if (stopping || t >= args.seconds * 1e6) {
        // The end (the time is up, or SIGTERM): the last events, then out.
        logProfile();
        link.close();
        process.stdout.write(`rp2040-bench: ${(t / 1e6).toFixed(3)} s emulated; ${link.sent} bytes to the chip, ${link.fromDevice} from it\n`);
        if (events) events.end(() => process.exit(0));
        else process.exit(0);
        return;
      }
    }
    setImmediate(run);
  };
  const logProfile = () => {
    if (profile && profile.calls > 0) {
      onEvent('profile', {
        function: profile.name,
        calls: profile.calls,
        mean_cycles: Math.round(profile.total / profile.calls),
        max_cycles: profile.max,
      });
    }
  };
  process.on('SIGTERM', () => {
    stopping = true;
  });
  run();
}

main();
