//! The corruption matrix of the blob loader (`runtime/FORMAT.md`,
//! "Corruption classes"): for the blob of every fixture model, each class of
//! damage gives its own error with the numbers the loader saw, never a
//! panic and never a silently different model where a check can tell.
//!
//! | class | what is done | expected |
//! |---|---|---|
//! | truncation, every length | `blob[..n]` for every `n < len` | `Truncated` (16 inside the header, else the full length) |
//! | truncation, resealed | cut at every structure boundary and at random, header length and CRC rewritten | `Malformed { Config }` inside the config, `Malformed { Tensors }` after it |
//! | trailing bytes | one byte appended / payload bytes appended and resealed | `TrailingBytes` / `PayloadTrailing` |
//! | header bit flips | every bit of the 16 header bytes | `BadMagic`, `NewerVersion` / `UnsupportedVersion`, `Reserved`, `Truncated` / `TrailingBytes`, `BadCrc` per field |
//! | payload bit flips | one bit at every structure boundary, and random bits | `BadCrc` with the CRC of the bytes as read |
//! | resealed flips in values | flips with the CRC rewritten, inside byte strings | exactly predicted: `Ok` for weights, biases, adjacencies, BN1 and positions; `BadRequant` for a multiplier's top bits; `BadParent`, `BadSize { Stride / ContactPair }`; `Malformed` or `BadSize { Templates }` for names |
//! | resealed flips in structure | three bits of every byte outside the byte strings (varints, sizes, formats) | an error, or a model that differs only in a fixed-point format field |
//! | targeted edits | magic, versions, capacities, each shape, length, size and format check | the exact variant with its `Where` and numbers |
//! | int4 layers | `bits = 4` layers with even and odd widths; other widths, int4 weights a byte short or long, int4 and int8 widths swapped, cuts inside the int4 weights | `Ok`; `BadWeightBits`, `WrongLength`, `Truncated`, `Malformed { Tensors }` |
//!
//! A failed `from_blob` cannot damage the blob it was given: it takes
//! `&[u8]`, an immutable borrow, so the type system guarantees the bytes
//! are unchanged (the runtime's only `unsafe`, in the Cortex-M4/M7 and
//! AVX-512 kernels, reads and never writes it). Nothing here tests that.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

use interaug_exporter::files::{Calibration, ModelDir, CALIBRATION_FILE};
use interaug_exporter::host::HostModel;
use interaug_exporter::quant::{self, folded::Folded, Policy};
use interaug_runtime::error::{Capacity, Error, Field, Module, Section, Where};
use interaug_runtime::format::{
    self, crc32, ConfigRecord, Linear, Tensors, FORMAT_VERSION, HEADER_LEN, MAX_BLOCKS,
    MAX_TEMPLATES,
};
use interaug_runtime::sampler::{mix, GAMMA};
use interaug_runtime::{kernels, Model};
use interaug_tests::model_dirs;

/// Calibration cases used for these blobs. The structure of a blob (what
/// this file tests) does not depend on how well it was calibrated, and a
/// full calibration of cmu25-paper takes most of a minute.
const CALIBRATION_CASES: usize = 4;

struct Fixture {
    name: String,
    blob: Vec<u8>,
}

/// Every fixture model with weights, quantized with the default int16
/// policy after a short calibration.
fn fixtures() -> &'static [Fixture] {
    static CELL: OnceLock<Vec<Fixture>> = OnceLock::new();
    CELL.get_or_init(|| {
        let dirs: Vec<_> = model_dirs()
            .into_iter()
            .filter(|d| d.join(CALIBRATION_FILE).is_file())
            .collect();
        assert!(!dirs.is_empty(), "no fixture model with calibration inputs");
        dirs.iter().map(|d| export(d)).collect()
    })
}

fn export(path: &Path) -> Fixture {
    let dir = ModelDir::load(path).unwrap_or_else(|e| panic!("{e}"));
    let mut cal = Calibration::load(&path.join(CALIBRATION_FILE), &dir.config, &dir.templates)
        .unwrap_or_else(|e| panic!("{e}"));
    cal.cases.truncate(CALIBRATION_CASES);
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(&dir, &folded, &cal, |_, _| {});
    let q = quant::quantize(&dir, &folded, ranges, &Policy::default_int16())
        .unwrap_or_else(|e| panic!("{e}"));
    let blob = q.to_blob().unwrap_or_else(|e| panic!("{e}"));
    assert!(HostModel::from_blob(&blob).is_ok(), "{}", dir.config.name);
    Fixture {
        name: dir.config.name.clone(),
        blob,
    }
}

/// cmu25-paper (0.9 MB): the matrices that compute a CRC per case take a
/// smaller sample of it.
fn heavy(f: &Fixture) -> bool {
    f.blob.len() > 500_000
}

fn load(blob: &[u8]) -> Result<HostModel<'_>, Error> {
    HostModel::from_blob(blob)
}

fn load_err(blob: &[u8]) -> Error {
    match load(blob) {
        Ok(_) => panic!("the blob should be rejected"),
        Err(e) => e,
    }
}

/// Rewrites the header's length and CRC for the bytes after it.
fn reseal(mut blob: Vec<u8>) -> Vec<u8> {
    let n = (blob.len() - HEADER_LEN) as u32;
    blob[8..12].copy_from_slice(&n.to_le_bytes());
    let crc = crc32(&blob[HEADER_LEN..]);
    blob[12..16].copy_from_slice(&crc.to_le_bytes());
    blob
}

/// Serializes records into a new, consistent blob.
fn write(config: &ConfigRecord<'_>, tensors: &Tensors<'_>) -> Vec<u8> {
    let mut out = vec![0u8; 1 << 21];
    let n = format::write(config, tensors, &mut out).unwrap();
    out.truncate(n);
    out
}

/// Deterministic positions and bits.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix(self.0)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// What a byte string of the payload holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// Weights, biases, adjacencies, BN1 parameters, template positions:
    /// every value is valid.
    Value,
    /// `[outputs] × (i32 multiplier, i8 shift)`.
    Requant,
    Parents,
    Strides,
    ContactPairs,
    /// A template name (UTF-8, non-empty, unique).
    Name(usize),
}

/// One byte string of the payload: its data's offsets in the blob.
#[derive(Clone, Debug)]
struct Span {
    what: String,
    at: Where,
    kind: Kind,
    start: usize,
    end: usize,
}

fn cfg_where() -> Where {
    Where {
        module: Module::Template,
        layer: 0xFF,
    }
}

/// The byte strings of a parsed blob, located by their addresses (the
/// records borrow the blob).
fn spans(blob: &[u8]) -> Vec<Span> {
    let (config, t) = format::parse(blob).unwrap();
    let base = blob.as_ptr() as usize;
    let mut out = Vec::new();
    let mut add = |what: String, at: Where, kind: Kind, bytes: &[u8]| {
        if !bytes.is_empty() {
            let start = bytes.as_ptr() as usize - base;
            out.push(Span {
                what,
                at,
                kind,
                start,
                end: start + bytes.len(),
            });
        }
    };
    let mut linear = |name: &str, at: Where, l: &Linear<'_>| {
        add(format!("{name}.weight"), at, Kind::Value, l.weight);
        add(format!("{name}.bias"), at, Kind::Value, l.bias);
        add(format!("{name}.requant"), at, Kind::Requant, l.requant);
    };
    let w = |module, layer: usize| Where {
        module,
        layer: layer as u8,
    };
    for (i, l) in t.mlp2.layers.iter().enumerate() {
        linear(&format!("mlp2.{i}"), w(Module::Mlp2, i), l);
    }
    for (name, module, g) in [
        ("ggru1", Module::Ggru1, &t.ggru1),
        ("ggru2", Module::Ggru2, &t.ggru2),
    ] {
        for (i, l) in g.x.iter().chain(&g.h).chain(&g.head).enumerate() {
            linear(&format!("{name}.{}", 1 + i), w(module, 1 + i), l);
        }
    }
    for (i, b) in t.stgcn3.blocks.iter().enumerate() {
        linear(
            &format!("stgcn3.blocks.{i}.graph"),
            w(Module::Stgcn3, 1 + 3 * i),
            &b.graph,
        );
        linear(
            &format!("stgcn3.blocks.{i}.tconv"),
            w(Module::Stgcn3, 3 + 3 * i),
            &b.tconv,
        );
    }
    add("parents".into(), cfg_where(), Kind::Parents, config.parents);
    add("strides".into(), cfg_where(), Kind::Strides, config.strides);
    add(
        "contact_pairs".into(),
        cfg_where(),
        Kind::ContactPairs,
        config.contact_pairs,
    );
    add(
        "ggru1.adjacency".into(),
        w(Module::Ggru1, 0),
        Kind::Value,
        t.ggru1.adjacency.values,
    );
    add(
        "ggru2.adjacency".into(),
        w(Module::Ggru2, 0),
        Kind::Value,
        t.ggru2.adjacency.values,
    );
    add(
        "stgcn3.adjacency".into(),
        w(Module::Stgcn3, 0),
        Kind::Value,
        t.stgcn3.adjacency.values,
    );
    for (i, b) in t.stgcn3.blocks.iter().enumerate() {
        let at = w(Module::Stgcn3, 2 + 3 * i);
        add(
            format!("stgcn3.blocks.{i}.bn1.mult"),
            at,
            Kind::Value,
            b.bn1.mult,
        );
        add(
            format!("stgcn3.blocks.{i}.bn1.offset"),
            at,
            Kind::Value,
            b.bn1.offset,
        );
    }
    for (i, tpl) in t.templates.iter().enumerate() {
        let at = w(Module::Template, i);
        add(
            format!("template {i} name"),
            at,
            Kind::Name(i),
            tpl.name.as_bytes(),
        );
        add(format!("template {i} q_a"), at, Kind::Value, tpl.q_a);
        add(format!("template {i} q_b"), at, Kind::Value, tpl.q_b);
    }
    out.sort_by_key(|s| s.start);
    out
}

fn varint_len(mut v: u64) -> usize {
    let mut n = 1;
    while v >= 0x80 {
        v >>= 7;
        n += 1;
    }
    n
}

/// Offset (in the blob) of the end of the config section.
fn config_end(blob: &[u8]) -> usize {
    let (config, _) = format::parse(blob).unwrap();
    let base = blob.as_ptr() as usize;
    let strides_end = config.strides.as_ptr() as usize - base + config.strides.len();
    strides_end
        + varint_len(config.contact_pairs.len() as u64)
        + config.contact_pairs.len()
        + varint_len(u64::from(config.templates))
        + varint_len(u64::from(config.workspace_bytes))
        + 1 // zero_bone_scale, a u8
}

/// Every structure boundary: the header fields, the end of the config,
/// and each byte string's first and last byte and the bytes around them
/// (its length prefix before, the next field after).
fn boundaries(blob: &[u8]) -> Vec<usize> {
    let mut at = vec![0, 3, 4, 5, 6, 7, 8, 11, 12, 15, 16, 17];
    let c = config_end(blob);
    at.extend([c - 1, c, c + 1]);
    for s in spans(blob) {
        at.extend([s.start - 1, s.start, s.end - 1, s.end]);
    }
    at.push(blob.len() - 1);
    at.retain(|&p| p < blob.len());
    at.sort_unstable();
    at.dedup();
    at
}

/// Records with every fixed-point format field (fracs, shifts, fps) and the
/// zero-length bone rule set to one value: two blobs that differ only in
/// such fields compare equal.
fn formats_masked<'a>(
    mut c: ConfigRecord<'a>,
    mut t: Tensors<'a>,
) -> (ConfigRecord<'a>, Tensors<'a>) {
    c.fps = 1.0;
    c.pos_frac = 0;
    // the zero-length bone rule: either value is a valid model
    c.zero_bone_scale = 0;
    t.mlp2.in_frac = 0;
    for l in t.mlp2.layers.iter_mut() {
        l.out_frac = 0;
    }
    for g in [&mut t.ggru1, &mut t.ggru2] {
        g.cond_frac = 0;
        g.delta_frac = 0;
        g.g_frac = 0;
        g.adjacency.frac = 0;
        for l in
            g.x.iter_mut()
                .chain(g.h.iter_mut())
                .chain(g.head.iter_mut())
        {
            l.out_frac = 0;
        }
    }
    t.stgcn3.adjacency.frac = 0;
    for b in t.stgcn3.blocks.iter_mut() {
        b.ax_frac = 0;
        b.bn1.shift = 0;
        b.bn1.out_frac = 0;
        b.graph.out_frac = 0;
        b.tconv.out_frac = 0;
    }
    (c, t)
}

/// Failures collected over a matrix, reported together.
#[derive(Default)]
struct Report {
    failures: Vec<String>,
    checked: usize,
}

impl Report {
    fn expect(
        &mut self,
        what: impl FnOnce() -> String,
        got: Result<(), Error>,
        want: Result<(), Error>,
    ) {
        self.checked += 1;
        if got != want {
            self.failures
                .push(format!("{}: got {got:?}, expected {want:?}", what()));
        }
    }

    fn finish(self, name: &str, matrix: &str) {
        println!("{name}: {matrix}: {} cases", self.checked);
        assert!(
            self.failures.is_empty(),
            "{name}: {matrix}: {} of {} cases failed:\n{}",
            self.failures.len(),
            self.checked,
            self.failures[..self.failures.len().min(20)].join("\n")
        );
    }
}

fn verdict(blob: &[u8]) -> Result<(), Error> {
    load(blob).map(|_| ())
}

#[test]
fn every_truncation_is_truncated() {
    for f in fixtures() {
        let len = f.blob.len() as u32;
        let mut r = Report::default();
        for n in 0..f.blob.len() {
            let needed = if n < HEADER_LEN {
                HEADER_LEN as u32
            } else {
                len
            };
            r.expect(
                || format!("blob[..{n}]"),
                verdict(&f.blob[..n]),
                Err(Error::Truncated {
                    needed,
                    got: n as u32,
                }),
            );
        }
        r.finish(&f.name, "every truncation length");
    }
}

#[test]
fn resealed_truncation_is_malformed_in_its_section() {
    for f in fixtures() {
        let cfg_end = config_end(&f.blob);
        let mut cuts = boundaries(&f.blob);
        if heavy(f) {
            // Every 4th boundary: each check is a CRC of the cut blob.
            cuts = cuts.into_iter().step_by(4).collect();
        }
        let mut mix = Mix(11);
        let random = if heavy(f) { 20 } else { 100 };
        cuts.extend((0..random).map(|_| HEADER_LEN + mix.below(f.blob.len() - HEADER_LEN)));
        let mut r = Report::default();
        for n in cuts.into_iter().filter(|&n| n >= HEADER_LEN) {
            let section = if n < cfg_end {
                Section::Config
            } else {
                Section::Tensors
            };
            r.expect(
                || format!("blob[..{n}] resealed (config ends at {cfg_end})"),
                verdict(&reseal(f.blob[..n].to_vec())),
                Err(Error::Malformed { section }),
            );
        }
        r.finish(&f.name, "resealed truncations");
    }
}

#[test]
fn trailing_bytes_are_reported() {
    for f in fixtures() {
        let len = f.blob.len() as u32;
        let mut longer = f.blob.clone();
        longer.extend_from_slice(&[0, 1, 2]);
        assert_eq!(
            load_err(&longer),
            Error::TrailingBytes {
                expected: len,
                got: len + 3
            }
        );
        assert_eq!(
            load_err(&reseal(longer)),
            Error::PayloadTrailing { extra: 3 },
            "{}",
            f.name
        );
    }
}

#[test]
fn every_header_bit_flip_names_its_field() {
    for f in fixtures() {
        let len = f.blob.len() as u32;
        let crc = crc32(&f.blob[HEADER_LEN..]);
        let payload = len - HEADER_LEN as u32;
        let mut r = Report::default();
        for byte in 0..HEADER_LEN {
            for bit in 0..8 {
                let mut b = f.blob.clone();
                b[byte] ^= 1 << bit;
                let want = match byte {
                    0..=3 => Error::BadMagic {
                        found: [b[0], b[1], b[2], b[3]],
                    },
                    4 | 5 => {
                        // The header is outside the CRC: a flipped version
                        // must never be read as another version.
                        let v = FORMAT_VERSION ^ (1 << (8 * (byte - 4) + bit));
                        if v < FORMAT_VERSION {
                            Error::UnsupportedVersion { found: v }
                        } else {
                            Error::NewerVersion {
                                found: v,
                                supported: FORMAT_VERSION,
                            }
                        }
                    }
                    6 | 7 => Error::Reserved {
                        found: 1 << (8 * (byte - 6) + bit),
                    },
                    8..=11 => {
                        let n = payload ^ (1 << (8 * (byte - 8) + bit));
                        let total = u64::from(n) + HEADER_LEN as u64;
                        let total32 = u32::try_from(total).unwrap_or(u32::MAX);
                        if total > u64::from(len) {
                            Error::Truncated {
                                needed: total32,
                                got: len,
                            }
                        } else {
                            Error::TrailingBytes {
                                expected: total32,
                                got: len,
                            }
                        }
                    }
                    _ => Error::BadCrc {
                        stored: crc ^ (1 << (8 * (byte - 12) + bit)),
                        computed: crc,
                    },
                };
                r.expect(
                    || format!("header byte {byte} bit {bit}"),
                    verdict(&b),
                    Err(want),
                );
            }
        }
        r.finish(&f.name, "header bit flips");
    }
}

/// A CRC-32 detects every single-bit error, so no flip anywhere in the
/// payload may load: each is `BadCrc` with the CRC of the bytes as read.
#[test]
fn every_payload_bit_flip_fails_the_crc() {
    for f in fixtures() {
        let stored = crc32(&f.blob[HEADER_LEN..]);
        // One bit at every boundary (rotating through the 8), then random
        // positions; every check is a CRC of the whole blob.
        let mut at: Vec<(usize, u8)> = boundaries(&f.blob)
            .into_iter()
            .filter(|&p| p >= HEADER_LEN)
            .enumerate()
            .map(|(i, p)| (p, (i % 8) as u8))
            .collect();
        let mut mix = Mix(17);
        let random = if heavy(f) { 60 } else { 300 };
        at.extend((0..random).map(|_| {
            (
                HEADER_LEN + mix.below(f.blob.len() - HEADER_LEN),
                mix.below(8) as u8,
            )
        }));
        let mut r = Report::default();
        let mut b = f.blob.clone();
        for (i, (p, bit)) in at.into_iter().enumerate() {
            b[p] ^= 1 << bit;
            let got = verdict(&b);
            // The exact CRC the loader reports, on every 8th case.
            let want = if i % 8 == 0 {
                let computed = crc32(&b[HEADER_LEN..]);
                assert_ne!(computed, stored, "a single-bit flip kept the CRC");
                Err(Error::BadCrc { stored, computed })
            } else {
                match got {
                    Err(Error::BadCrc {
                        stored: s,
                        computed,
                    }) if s == stored && computed != stored => got,
                    _ => Err(Error::BadCrc {
                        stored,
                        computed: stored ^ 1,
                    }),
                }
            };
            b[p] ^= 1 << bit;
            r.expect(|| format!("byte {p} bit {bit}"), got, want);
        }
        r.finish(&f.name, "payload bit flips");
    }
}

/// The loader's verdict on a flip inside a byte string, with the CRC
/// rewritten, predicted from the kind of string.
fn predicted(s: &Span, blob: &[u8], p: usize, flipped: u8, joints: usize) -> Result<(), Error> {
    let k = p - s.start;
    match s.kind {
        Kind::Value => Ok(()),
        Kind::Requant => {
            // Byte 3 of a (multiplier i32 LE, shift i8) entry holds the
            // multiplier's top bits: it must stay in [2^30, 2^31).
            if k % 5 == 3 && flipped & 0xC0 != 0x40 {
                Err(Error::BadRequant {
                    at: s.at,
                    channel: (k / 5) as u16,
                })
            } else {
                Ok(())
            }
        }
        Kind::Parents => {
            let ok = if k == 0 {
                flipped == 0xFF
            } else {
                usize::from(flipped) < k
            };
            if ok {
                Ok(())
            } else {
                Err(Error::BadParent {
                    joint: k as u16,
                    parent: flipped,
                })
            }
        }
        Kind::Strides => {
            if (1..=8).contains(&flipped) {
                Ok(())
            } else {
                Err(Error::BadSize {
                    field: Field::Stride,
                    value: u32::from(flipped),
                })
            }
        }
        Kind::ContactPairs => {
            if usize::from(flipped) < joints {
                Ok(())
            } else {
                Err(Error::BadSize {
                    field: Field::ContactPair,
                    value: u32::from(flipped),
                })
            }
        }
        Kind::Name(i) => {
            let mut name = blob[s.start..s.end].to_vec();
            name[k] = flipped;
            match String::from_utf8(name) {
                Err(_) => Err(Error::Malformed {
                    section: Section::Tensors,
                }),
                Ok(n) => {
                    let (_, t) = format::parse(blob).unwrap();
                    if t.templates[..i].iter().any(|o| o.name == n) {
                        Err(Error::BadSize {
                            field: Field::Templates,
                            value: i as u32,
                        })
                    } else if t.templates[i + 1..].iter().any(|o| o.name == n) {
                        // The later template is the duplicate.
                        let j = t.templates.iter().position(|o| o.name == n).unwrap();
                        Err(Error::BadSize {
                            field: Field::Templates,
                            value: j as u32,
                        })
                    } else {
                        Ok(())
                    }
                }
            }
        }
    }
}

/// Flips with the CRC rewritten inside the byte strings: the CRC can no
/// longer help, so the loader must catch exactly what its checks cover and
/// accept every value the format allows.
#[test]
fn resealed_flips_in_values_are_predicted_exactly() {
    for f in fixtures() {
        let joints = usize::from(format::parse(&f.blob).unwrap().0.joints);
        let spans = spans(&f.blob);
        let mut at: Vec<(usize, u8)> = Vec::new();
        let all_bits = |p: usize| (0..8).map(move |b| (p, b));
        for (i, s) in spans.iter().enumerate() {
            let rot = (i % 8) as u8;
            match s.kind {
                // The first and last byte of weights, biases, positions.
                Kind::Value => at.extend([(s.start, rot), (s.end - 1, 7 - rot)]),
                // The first multiplier's top byte (every bit; bits 6 and 7
                // are the range check) and its shift; one range bit for
                // the large blob.
                Kind::Requant if heavy(f) => at.push((s.start + 3, 6 + (i % 2) as u8)),
                Kind::Requant => {
                    at.extend(all_bits(s.start + 3));
                    at.push((s.start + 4, rot));
                }
                // Config strings and names: every bit of every byte (one
                // bit per byte for the large blob).
                _ if heavy(f) => at.extend((s.start..s.end).map(|p| (p, (p % 8) as u8))),
                _ => at.extend((s.start..s.end).flat_map(all_bits)),
            }
        }
        let mut mix = Mix(23);
        for _ in 0..if heavy(f) { 40 } else { 200 } {
            let s = &spans[mix.below(spans.len())];
            at.push((s.start + mix.below(s.end - s.start), mix.below(8) as u8));
        }
        let mut r = Report::default();
        let mut b = f.blob.clone();
        for (p, bit) in at {
            let s = spans.iter().find(|s| s.start <= p && p < s.end).unwrap();
            let flipped = f.blob[p] ^ (1 << bit);
            let want = predicted(s, &f.blob, p, flipped, joints);
            b[p] = flipped;
            let got = verdict(&reseal(b.clone()));
            b[p] = f.blob[p];
            r.expect(
                || format!("{} byte {} bit {bit}", s.what, p - s.start),
                got,
                want,
            );
        }
        r.finish(&f.name, "resealed flips in byte strings");
    }
}

/// Flips with the CRC rewritten in every byte that is not inside a byte
/// string (length prefixes, sizes, shapes, widths, formats): never a panic;
/// an error, or (for a fixed-point format field, which any value in range
/// makes valid) a model whose records differ from the original only there.
#[test]
fn resealed_flips_in_structure_are_errors_or_format_changes() {
    for f in fixtures() {
        let spans = spans(&f.blob);
        let original = format::parse(&f.blob).unwrap();
        let masked = formats_masked(original.0, original.1.clone());
        let mut structural: Vec<usize> = (HEADER_LEN..f.blob.len())
            .filter(|&p| !spans.iter().any(|s| s.start <= p && p < s.end))
            .collect();
        // Each check computes the CRC of the whole blob twice: three bits
        // of every structural byte (the low bit, a varint's continuation
        // bit, one more), a sample of the bytes for the large blob.
        if heavy(f) {
            let mut mix = Mix(29);
            structural = (0..60)
                .map(|_| structural[mix.below(structural.len())])
                .collect();
        }
        let mut outcomes: BTreeMap<String, usize> = BTreeMap::new();
        let mut failures = Vec::new();
        let mut b = f.blob.clone();
        for &p in &structural {
            for bit in [0, 7, 1 + (p % 6) as u8] {
                b[p] ^= 1 << bit;
                let sealed = reseal(b.clone());
                b[p] ^= 1 << bit;
                let key = match load(&sealed) {
                    Err(e) => format!("{e:?}")
                        .split([' ', '('])
                        .next()
                        .unwrap_or("")
                        .to_owned(),
                    Ok(m) => {
                        let again = formats_masked(*m.config(), m.tensors().clone());
                        if again != masked {
                            failures.push(format!(
                                "byte {p} bit {bit}: accepted with a change outside the format fields"
                            ));
                        }
                        "accepted (format field changed)".to_owned()
                    }
                };
                *outcomes.entry(key).or_default() += 1;
            }
        }
        println!(
            "{}: {} structural bytes flipped (3 bits each): {outcomes:?}",
            f.name,
            structural.len()
        );
        assert!(failures.is_empty(), "{}: {failures:?}", f.name);
        assert!(outcomes.len() > 3, "{}: {outcomes:?}", f.name);
    }
}

#[test]
fn wrong_magic_and_versions() {
    for f in fixtures() {
        let mut b = f.blob.clone();
        b[..4].copy_from_slice(b"IAUF");
        assert_eq!(load_err(&b), Error::BadMagic { found: *b"IAUF" });
        let mut b = f.blob.clone();
        b[..4].copy_from_slice(b"\x7fELF");
        assert_eq!(load_err(&b), Error::BadMagic { found: *b"\x7fELF" });
        for v in [FORMAT_VERSION + 1, 0x100, u16::MAX] {
            let mut b = f.blob.clone();
            b[4..6].copy_from_slice(&v.to_le_bytes());
            let e = load_err(&b);
            assert_eq!(
                e,
                Error::NewerVersion {
                    found: v,
                    supported: FORMAT_VERSION
                }
            );
            assert!(e.to_string().contains("newer"), "{e}");
        }
        // Older versions: 0 was never used; this runtime reads only its
        // own version (re-export an older blob).
        for v in [0, FORMAT_VERSION - 1] {
            let mut b = f.blob.clone();
            b[4..6].copy_from_slice(&v.to_le_bytes());
            assert_eq!(load_err(&b), Error::UnsupportedVersion { found: v });
        }
        let mut b = f.blob.clone();
        b[6..8].copy_from_slice(&0x8000u16.to_le_bytes());
        assert_eq!(load_err(&b), Error::Reserved { found: 0x8000 });
    }
}

/// A firmware built for the small model: `Workspace<24_000, 400>`.
type SmallCapacity<'a> = Model<'a, 24_000, 400>;

#[test]
fn a_model_larger_than_the_compiled_capacity_is_rejected() {
    for f in fixtures() {
        let (config, tensors) = format::parse(&f.blob).unwrap();
        let s = format::validate(&config, &tensors, usize::MAX, usize::MAX).unwrap();
        let r = SmallCapacity::from_blob(&f.blob).map(|_| ());
        if s.workspace_i16() <= 24_000 {
            assert_eq!(r, Ok(()), "{}", f.name);
        } else {
            assert_eq!(
                r,
                Err(Error::Capacity {
                    what: Capacity::WorkspaceI16,
                    needed: s.workspace_i16() as u32,
                    capacity: 24_000
                }),
                "{}",
                f.name
            );
        }
        let needed32 = s.workspace_i32() as u32;
        assert_eq!(
            Model::<{ 1 << 18 }, 16>::from_blob(&f.blob).map(|_| ()),
            Err(Error::Capacity {
                what: Capacity::WorkspaceI32,
                needed: needed32,
                capacity: 16
            })
        );
        // Compiled-in list capacities: templates and blocks.
        let mut c = config;
        c.templates = MAX_TEMPLATES as u16 + 1;
        assert_eq!(
            load_err(&write(&c, &tensors)),
            Error::Capacity {
                what: Capacity::Templates,
                needed: MAX_TEMPLATES as u32 + 1,
                capacity: MAX_TEMPLATES as u32
            }
        );
        let strides = [1u8; MAX_BLOCKS + 1];
        let mut c = config;
        c.strides = &strides;
        assert_eq!(
            load_err(&write(&c, &tensors)),
            Error::Capacity {
                what: Capacity::Blocks,
                needed: MAX_BLOCKS as u32 + 1,
                capacity: MAX_BLOCKS as u32
            }
        );
    }
    // The paper model does not fit the small firmware.
    let paper = fixtures().iter().find(|f| f.name == "cmu25-paper");
    if let Some(p) = paper {
        assert!(matches!(
            SmallCapacity::from_blob(&p.blob),
            Err(Error::Capacity {
                what: Capacity::WorkspaceI16,
                ..
            })
        ));
    }
}

/// Edits of the parsed records, written again with a valid header and
/// CRC, so each reaches one validation check.
#[test]
fn inconsistent_records_give_the_specific_error() {
    for f in fixtures() {
        let (config, tensors) = format::parse(&f.blob).unwrap();
        let s = format::validate(&config, &tensors, usize::MAX, usize::MAX).unwrap();
        let (j, h, c) = (config.joints, config.hidden, config.condition);
        let at = |module, layer| Where { module, layer };
        let mut r = Report::default();
        let mut case = |what: &str, blob: Vec<u8>, want: Error| {
            r.expect(|| what.to_owned(), verdict(&blob), Err(want));
        };

        // Sizes in the config.
        for (what, edit, want) in [
            (
                "joints 1",
                (|c: &mut ConfigRecord<'_>| c.joints = 1) as fn(&mut ConfigRecord<'_>),
                (Field::Joints, 1),
            ),
            ("joints 65", |c| c.joints = 65, (Field::Joints, 65)),
            ("hidden 0", |c| c.hidden = 0, (Field::Hidden, 0)),
            ("hidden 1025", |c| c.hidden = 1025, (Field::Hidden, 1025)),
            (
                "skeleton_latent 0",
                |c| c.skeleton_latent = 0,
                (Field::SkeletonLatent, 0),
            ),
            ("condition 0", |c| c.condition = 0, (Field::Condition, 0)),
            ("condition 69", |c| c.condition = 69, (Field::Condition, 69)),
            (
                "temporal_kernel even",
                |c| c.temporal_kernel = 4,
                (Field::TemporalKernel, 4),
            ),
            (
                "temporal_kernel 17",
                |c| c.temporal_kernel = 17,
                (Field::TemporalKernel, 17),
            ),
            ("fps 0", |c| c.fps = 0.0, (Field::Fps, 0)),
            (
                "fps -30",
                |c| c.fps = -30.0,
                (Field::Fps, (-30f32).to_bits()),
            ),
            (
                "fps NaN",
                |c| c.fps = f32::NAN,
                (Field::Fps, f32::NAN.to_bits()),
            ),
            (
                "fps inf",
                |c| c.fps = f32::INFINITY,
                (Field::Fps, f32::INFINITY.to_bits()),
            ),
            (
                "zero_bone_scale 2",
                |c| c.zero_bone_scale = 2,
                (Field::ZeroBoneScale, 2),
            ),
            (
                "zero_bone_scale 255",
                |c| c.zero_bone_scale = 0xFF,
                (Field::ZeroBoneScale, 255),
            ),
        ] {
            let mut cc = config;
            edit(&mut cc);
            case(
                what,
                write(&cc, &tensors),
                Error::BadSize {
                    field: want.0,
                    value: want.1,
                },
            );
        }
        // A size that passes its range check but disagrees with the tensors.
        let mut cc = config;
        cc.hidden = h + 1;
        case(
            "hidden + 1",
            write(&cc, &tensors),
            Error::WrongShape {
                at: at(Module::Ggru1, 1),
                expected: [h + 1, 10],
                found: [h, 10],
            },
        );
        let mut cc = config;
        cc.joints = j - 1;
        case(
            "joints − 1",
            write(&cc, &tensors),
            Error::WrongLength {
                at: cfg_where(),
                expected: u32::from(j) - 1,
                got: u32::from(j),
            },
        );
        let zero_stride: Vec<u8> = config.strides.iter().map(|_| 0).collect();
        let mut cc = config;
        cc.strides = &zero_stride;
        case(
            "stride 0",
            write(&cc, &tensors),
            Error::BadSize {
                field: Field::Stride,
                value: 0,
            },
        );
        let mut cc = config;
        cc.strides = &config.strides[..config.strides.len() - 1];
        case(
            "one block fewer in the config",
            write(&cc, &tensors),
            Error::BadSize {
                field: Field::Blocks,
                value: tensors.stgcn3.blocks.len() as u32,
            },
        );
        let mut cc = config;
        cc.pos_frac = 16;
        case(
            "pos_frac 16",
            write(&cc, &tensors),
            Error::BadFormat {
                at: cfg_where(),
                field: Field::FracBits,
                value: 16,
            },
        );
        let mut parents = config.parents.to_vec();
        parents[0] = 0;
        let mut cc = config;
        cc.parents = &parents;
        case(
            "root parent 0",
            write(&cc, &tensors),
            Error::BadParent {
                joint: 0,
                parent: 0,
            },
        );
        let mut parents = config.parents.to_vec();
        parents[5] = 5;
        let mut cc = config;
        cc.parents = &parents;
        case(
            "parent = self",
            write(&cc, &tensors),
            Error::BadParent {
                joint: 5,
                parent: 5,
            },
        );
        let odd = [0u8; 3];
        let mut cc = config;
        cc.contact_pairs = &odd;
        case(
            "contact pairs of odd length",
            write(&cc, &tensors),
            Error::BadSize {
                field: Field::ContactPair,
                value: 3,
            },
        );
        let far = [0u8, j as u8];
        let mut cc = config;
        cc.contact_pairs = &far;
        case(
            "contact joint J",
            write(&cc, &tensors),
            Error::BadSize {
                field: Field::ContactPair,
                value: u32::from(j),
            },
        );
        let mut cc = config;
        cc.templates -= 1;
        case(
            "template count",
            write(&cc, &tensors),
            Error::WrongLength {
                at: cfg_where(),
                expected: u32::from(config.templates) - 1,
                got: u32::from(config.templates),
            },
        );
        let mut cc = config;
        cc.workspace_bytes += 4;
        case(
            "workspace bytes",
            write(&cc, &tensors),
            Error::WorkspaceMismatch {
                declared: config.workspace_bytes + 4,
                computed: s.workspace_bytes() as u32,
            },
        );

        // Layers: width, shape, each byte string's length, requant, formats.
        let mut t = tensors.clone();
        t.mlp2.layers[2].bits = 12;
        case(
            "bits 12",
            write(&config, &t),
            Error::BadWeightBits {
                at: at(Module::Mlp2, 2),
                bits: 12,
            },
        );
        let mut t = tensors.clone();
        t.ggru2.h[1].inputs += 1;
        case(
            "inputs + 1",
            write(&config, &t),
            Error::WrongShape {
                at: at(Module::Ggru2, 5),
                expected: [h, h],
                found: [h, h + 1],
            },
        );
        let mut t = tensors.clone();
        t.ggru1.head[2].outputs = 4;
        case(
            "head.2 outputs 4",
            write(&config, &t),
            Error::WrongShape {
                at: at(Module::Ggru1, 9),
                expected: [3, h],
                found: [4, h],
            },
        );
        let l = tensors.ggru2.x[0];
        let mut t = tensors.clone();
        t.ggru2.x[0].weight = &l.weight[..l.weight.len() - 1];
        case(
            "weight one byte short",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Ggru2, 1),
                expected: l.weight.len() as u32,
                got: l.weight.len() as u32 - 1,
            },
        );
        // An int16 layer declared int8: its weights are twice too long.
        let l = tensors.stgcn3.blocks[0].graph;
        let mut t = tensors.clone();
        t.stgcn3.blocks[0].graph.bits = 24 - l.bits;
        case(
            "weight width flipped",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Stgcn3, 1),
                expected: (l.weight.len() * usize::from(24 - l.bits) / usize::from(l.bits)) as u32,
                got: l.weight.len() as u32,
            },
        );
        let l = tensors.mlp2.layers[0];
        let mut t = tensors.clone();
        t.mlp2.layers[0].bias = &l.bias[4..];
        case(
            "bias one channel short",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Mlp2, 0),
                expected: 4 * 128,
                got: 4 * 127,
            },
        );
        let mut t = tensors.clone();
        t.mlp2.layers[0].requant = &l.requant[..l.requant.len() - 5];
        case(
            "requant one channel short",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Mlp2, 0),
                expected: 5 * 128,
                got: 5 * 127,
            },
        );
        let mut rq = tensors.ggru1.h[2].requant.to_vec();
        let ch = 7;
        rq[5 * ch..5 * ch + 4].copy_from_slice(&((1i32 << 30) - 1).to_le_bytes());
        let mut t = tensors.clone();
        t.ggru1.h[2].requant = &rq;
        case(
            "requant multiplier below 2^30",
            write(&config, &t),
            Error::BadRequant {
                at: at(Module::Ggru1, 6),
                channel: ch as u16,
            },
        );
        let mut rq2 = tensors.ggru1.h[2].requant.to_vec();
        rq2[5 * ch..5 * ch + 4].copy_from_slice(&i32::MIN.to_le_bytes());
        let mut t = tensors.clone();
        t.ggru1.h[2].requant = &rq2;
        case(
            "negative requant multiplier",
            write(&config, &t),
            Error::BadRequant {
                at: at(Module::Ggru1, 6),
                channel: ch as u16,
            },
        );
        let mut t = tensors.clone();
        t.ggru1.adjacency.values = &tensors.ggru1.adjacency.values[2..];
        let jj = 2 * u32::from(j) * u32::from(j);
        case(
            "adjacency short",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Ggru1, 0),
                expected: jj,
                got: jj - 2,
            },
        );
        let mut long = tensors.stgcn3.adjacency.values.to_vec();
        long.extend_from_slice(&[0, 0]);
        let mut t = tensors.clone();
        t.stgcn3.adjacency.values = &long;
        case(
            "encoder adjacency long",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Stgcn3, 0),
                expected: jj,
                got: jj + 2,
            },
        );
        let b1 = tensors.stgcn3.blocks[1].bn1;
        let mut t = tensors.clone();
        t.stgcn3.blocks[1].bn1.offset = &b1.offset[..4];
        case(
            "BN1 offset short",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Stgcn3, 5),
                expected: 4 * u32::from(c),
                got: 4,
            },
        );
        let mut t = tensors.clone();
        t.stgcn3.blocks[1].bn1.shift = 63;
        case(
            "BN1 shift 63",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Stgcn3, 5),
                field: Field::Shift,
                value: 63,
            },
        );
        let mut t = tensors.clone();
        t.ggru2.x[2].out_frac = 12;
        case(
            "gate output not Q4.11",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Ggru2, 3),
                field: Field::FracBits,
                value: 12,
            },
        );
        let mut t = tensors.clone();
        t.mlp2.layers[1].out_frac = 16;
        case(
            "out_frac 16",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Mlp2, 1),
                field: Field::FracBits,
                value: 16,
            },
        );
        let mut t = tensors.clone();
        t.ggru1.head[2].out_frac = tensors.ggru1.delta_frac ^ 1;
        case(
            "L_o not in delta_frac",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Ggru1, 9),
                field: Field::FracBits,
                value: i32::from(tensors.ggru1.delta_frac ^ 1),
            },
        );
        let mut t = tensors.clone();
        t.ggru1.adjacency.frac = 0;
        t.ggru1.g_frac = 15;
        case(
            "negative A·H shift",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Ggru1, 0),
                field: Field::Shift,
                value: -3,
            },
        );
        let mut t = tensors.clone();
        t.stgcn3.blocks[0].ax_frac = 15;
        t.stgcn3.adjacency.frac = 0;
        assert!(config.pos_frac < 15, "the shift below must be negative");
        case(
            "negative A_n·X shift",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Stgcn3, 1),
                field: Field::Shift,
                value: i32::from(config.pos_frac) - 15,
            },
        );
        let last = tensors.stgcn3.blocks.last().unwrap().tconv.out_frac;
        let mut t = tensors.clone();
        t.ggru2.cond_frac = last ^ 1;
        case(
            "G-GRU2 reads c_B in another format",
            write(&config, &t),
            Error::BadFormat {
                at: at(Module::Ggru2, 0),
                field: Field::FracBits,
                value: i32::from(last ^ 1),
            },
        );
        let mut t = tensors.clone();
        let _ = t.stgcn3.blocks.pop();
        case(
            "one block fewer in the tensors",
            write(&config, &t),
            Error::BadSize {
                field: Field::Blocks,
                value: tensors.stgcn3.blocks.len() as u32 - 1,
            },
        );

        // Templates.
        let tp = tensors.templates[1];
        let mut t = tensors.clone();
        t.templates[1].q_b = &tp.q_b[..tp.q_b.len() - 6];
        case(
            "template q_b one frame short",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Template, 1),
                expected: tp.q_b.len() as u32,
                got: tp.q_b.len() as u32 - 6,
            },
        );
        let mut t = tensors.clone();
        t.templates[1].frames += 1;
        case(
            "template frames + 1",
            write(&config, &t),
            Error::WrongLength {
                at: at(Module::Template, 1),
                expected: tp.q_a.len() as u32 + 6 * u32::from(j),
                got: tp.q_a.len() as u32,
            },
        );
        let mut t = tensors.clone();
        t.templates[1].frames = 0;
        case(
            "template of 0 frames",
            write(&config, &t),
            Error::BadSize {
                field: Field::Frames,
                value: 0,
            },
        );
        let mut t = tensors.clone();
        t.templates[2].name = tensors.templates[0].name;
        case(
            "duplicate template name",
            write(&config, &t),
            Error::BadSize {
                field: Field::Templates,
                value: 2,
            },
        );
        let mut t = tensors.clone();
        t.templates[0].name = "";
        case(
            "empty template name",
            write(&config, &t),
            Error::BadSize {
                field: Field::Templates,
                value: 0,
            },
        );

        // Postcard-level damage, resealed.
        let mut b = f.blob.clone();
        b.truncate(HEADER_LEN);
        b.extend_from_slice(&[0xFF; 12]);
        case(
            "a config of 0xFF bytes",
            reseal(b),
            Error::Malformed {
                section: Section::Config,
            },
        );
        let spans = spans(&f.blob);
        let name0 = spans.iter().find(|s| s.kind == Kind::Name(0)).unwrap();
        let mut b = f.blob.clone();
        // Before the first name: its length prefix, then the list count.
        assert_eq!(usize::from(b[name0.start - 2]), tensors.templates.len());
        b[name0.start - 2] = MAX_TEMPLATES as u8 + 1;
        case(
            "17 templates in the list",
            reseal(b),
            Error::Malformed {
                section: Section::Tensors,
            },
        );
        let mut b = f.blob.clone();
        b[name0.start] = 0xC3; // a UTF-8 lead byte without its continuation
        case(
            "name not UTF-8",
            reseal(b),
            Error::Malformed {
                section: Section::Tensors,
            },
        );
        let mut b = f.blob.clone();
        b[name0.start - 1] = 0xFF; // name length: a varint of > 32 bits
        b[name0.start] = 0xFF;
        b[name0.start + 1] = 0xFF;
        b[name0.start + 2] = 0xFF;
        b[name0.start + 3] = 0xFF;
        case(
            "name length: an overlong varint",
            reseal(b),
            Error::Malformed {
                section: Section::Tensors,
            },
        );

        r.finish(&f.name, "inconsistent records");
    }
}

/// `i4` weights of a layer in the packed layout (`runtime/FORMAT.md`,
/// `bits = 4`): the layer's `i8` weights, each divided by 16 (rounded
/// down), so every nibble value occurs.
fn as_int4(l: &Linear<'_>) -> Vec<u8> {
    let (o, i) = (usize::from(l.outputs), usize::from(l.inputs));
    let rb = kernels::i4_row_bytes(i);
    let mut out = vec![0u8; o * rb];
    for r in 0..o {
        let nat: Vec<i8> = (0..i)
            .map(|k| match l.bits {
                16 => (format::read_i16(l.weight, r * i + k) >> 12) as i8,
                _ => (l.weight[r * i + kernels::packed_index(k, i)] as i8) >> 4,
            })
            .collect();
        assert!(kernels::pack_i4_row(&nat, &mut out[r * rb..(r + 1) * rb]));
    }
    out
}

/// The `bits = 4` layout through the loader: an int4 layer with an even
/// (`h_r`) and an odd (`ggru2.x_r`, `d_c + 9` inputs) row width loads, and
/// each damage to it gives its own error: a width other than 4, 8 or 16,
/// the int4 weights one byte short or long (truncated), an int4 layer
/// declared int8 or an int8 one declared int4, and the blob cut or
/// resealed inside the int4 weights.
#[test]
fn int4_layers_are_checked() {
    for f in fixtures() {
        let (config, tensors) = format::parse(&f.blob).unwrap();
        let at = |module, layer| Where { module, layer };
        let mut r = Report::default();
        let mut case = |what: &str, blob: &[u8], want: Result<(), Error>| {
            r.expect(|| what.to_owned(), verdict(blob), want);
        };
        let h_r = as_int4(&tensors.ggru1.h[0]);
        let x_r = as_int4(&tensors.ggru2.x[0]);
        let mut t = tensors.clone();
        (t.ggru1.h[0].bits, t.ggru1.h[0].weight) = (4, &h_r);
        (t.ggru2.x[0].bits, t.ggru2.x[0].weight) = (4, &x_r);
        let good = write(&config, &t);
        case("int4 h_r and x_r", &good, Ok(()));
        let (o, i) = (config.hidden as u32, u32::from(config.condition) + 9);
        assert_eq!(i % 2, 1, "{}: ggru2.x_r should have an odd width", f.name);
        assert_eq!(x_r.len() as u32, o * i.div_ceil(2));
        assert_eq!(2 * h_r.len(), tensors.ggru1.h[0].weight.len());

        for bits in [0u8, 1, 2, 3, 5, 6, 7, 9, 12, 32, 255] {
            let mut tb = t.clone();
            tb.ggru1.h[0].bits = bits;
            case(
                &format!("bits {bits}"),
                &write(&config, &tb),
                Err(Error::BadWeightBits {
                    at: at(Module::Ggru1, 4),
                    bits,
                }),
            );
        }
        for (what, cut) in [
            ("one byte short", 1usize),
            ("one row short", x_r.len() / 256),
        ] {
            let mut tb = t.clone();
            tb.ggru2.x[0].weight = &x_r[..x_r.len() - cut];
            case(
                &format!("odd-width int4 weights {what}"),
                &write(&config, &tb),
                Err(Error::WrongLength {
                    at: at(Module::Ggru2, 1),
                    expected: x_r.len() as u32,
                    got: (x_r.len() - cut) as u32,
                }),
            );
        }
        let mut tb = t.clone();
        tb.ggru1.h[0].weight = &h_r[..h_r.len() - 1];
        case(
            "int4 weights one byte short",
            &write(&config, &tb),
            Err(Error::WrongLength {
                at: at(Module::Ggru1, 4),
                expected: h_r.len() as u32,
                got: h_r.len() as u32 - 1,
            }),
        );
        let mut longer = h_r.clone();
        longer.push(0);
        let mut tb = t.clone();
        tb.ggru1.h[0].weight = &longer;
        case(
            "int4 weights one byte long",
            &write(&config, &tb),
            Err(Error::WrongLength {
                at: at(Module::Ggru1, 4),
                expected: h_r.len() as u32,
                got: h_r.len() as u32 + 1,
            }),
        );
        let mut tb = t.clone();
        tb.ggru1.h[0].bits = 8;
        case(
            "int4 layer declared int8",
            &write(&config, &tb),
            Err(Error::WrongLength {
                at: at(Module::Ggru1, 4),
                expected: 2 * h_r.len() as u32,
                got: h_r.len() as u32,
            }),
        );
        let mut tb = t.clone();
        tb.ggru1.h[1].bits = 4;
        case(
            "int8 layer declared int4",
            &write(&config, &tb),
            Err(Error::WrongLength {
                at: at(Module::Ggru1, 5),
                expected: h_r.len() as u32,
                got: 2 * h_r.len() as u32,
            }),
        );
        // The blob cut inside the int4 weights: plain, and resealed.
        let start = good
            .windows(64)
            .position(|w| w == &h_r[..64])
            .expect("the int4 weights are in the blob");
        for cut in [
            start,
            start + 1,
            start + h_r.len() / 2,
            start + h_r.len() - 1,
        ] {
            case(
                &format!("cut at {cut} (int4 weights from {start})"),
                &good[..cut],
                Err(Error::Truncated {
                    needed: good.len() as u32,
                    got: cut as u32,
                }),
            );
            case(
                &format!("cut at {cut}, resealed"),
                &reseal(good[..cut].to_vec()),
                Err(Error::Malformed {
                    section: Section::Tensors,
                }),
            );
        }
        r.finish(&f.name, "int4 layers");
    }
}

/// A rejected blob gives the same error every time, also after a good blob
/// loaded (the loader keeps no state between calls).
#[test]
fn errors_are_repeatable() {
    for f in fixtures() {
        let mut b = f.blob.clone();
        let mid = b.len() / 2;
        b[mid] ^= 4;
        let first = load_err(&b);
        for _ in 0..3 {
            assert_eq!(load_err(&b), first);
        }
        assert!(load(&f.blob).is_ok());
        assert_eq!(load_err(&b), first);
    }
}
