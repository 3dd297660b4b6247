//! The host side of the STM32F405 firmware: reads what the board sent on
//! USART1 (COBS-framed postcard, `interaug_stm32_common::wire`), recomputes
//! every case with the host runtime from the same blob and cases file, and
//! fails on any difference: a frame's positions, a running digest, a
//! whole-clip or step digest, a missing, extra or reordered message, a
//! frame not on a later tick than the one before.
//!
//!     interaug-stm32-check <blob> <cases> <uart.bin>              # exit 0 equal, 1 not
//!     interaug-stm32-check <blob> <cases> <uart.bin> --self-test  # the negative controls
//!
//! On the host, every case must first agree with itself: the whole-clip
//! digest, the step API's digest and the digest in the cases file (which
//! the exporter computed when it wrote the file). Nothing is hard-coded:
//! a retrained model changes the blob, the cases and every number here.
use std::process::ExitCode;

use interaug_runtime::{Frame, Model, Workspace};
use interaug_stm32_common::cases::{Cases, Task};
use interaug_stm32_common::run::{self, Pace};
use interaug_stm32_common::wire::{self, Msg, WIRE_VERSION};

/// `i16` words of the host workspace (enough for `d_h = 1024`, `J = 25`,
/// as the exporter's host runtime).
const HOST_I16: usize = 1 << 18;
/// `i32` words of the host workspace.
const HOST_I32: usize = 1 << 14;
type HostModel<'a> = Model<'a, HOST_I16, HOST_I32>;
type HostWorkspace = Workspace<HOST_I16, HOST_I32>;

/// One case as the host runtime computes it.
struct Expected {
    name: String,
    task: Task,
    whole: u64,
    step: u64,
    frames_a: u32,
    frames_b: u32,
    /// Per frame: B's bytes, A's bytes, the step digest after it.
    frames: Vec<(Vec<u8>, Vec<u8>, u64)>,
}

#[derive(Default)]
struct Record {
    frames: Vec<(Vec<u8>, Vec<u8>, u64)>,
}

fn le(v: &[i16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl Pace for Record {
    fn started(&mut self, _frames: u32) {}
    fn tick(&mut self, _t: u32) {}
    fn frame(&mut self, f: &Frame<'_>, digest: u64) {
        self.frames.push((le(f.b), le(f.a), digest));
    }
}

/// Every case on the host, with the host's own three digests checked equal.
fn expected(model: &HostModel<'_>, cases: &Cases<'_>) -> Result<Vec<Expected>, String> {
    let mut ws = Box::new(HostWorkspace::new());
    let mut out = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let case = case.map_err(|e| format!("cases file: {e}"))?;
        let name = case.name_str().to_owned();
        let whole = run::whole_clip(model, &mut ws, &case)
            .map_err(|e| format!("case {i} ({name}): host whole-clip task refused: {e}"))?;
        let mut rec = Record::default();
        let played = run::play(model, &mut ws, &case, u32::MAX, &mut rec)
            .map_err(|e| format!("case {i} ({name}): host playback refused: {e}"))?;
        if whole.finish() != case.digest || !played.matches(&case) || played.digest != whole {
            return Err(format!(
                "case {i} ({name}): on the host the whole-clip digest {:016x}, the step digest {:016x} \
                 (B's second pass equal: {}) and the cases file's {:016x} differ",
                whole.finish(),
                played.digest.finish(),
                played.b_again,
                case.digest
            ));
        }
        out.push(Expected {
            name,
            task: case.task,
            whole: whole.finish(),
            step: played.digest.finish(),
            frames_a: played.digest.frames_a(),
            frames_b: played.digest.frames_b(),
            frames: rec.frames,
        });
    }
    Ok(out)
}

/// Splits the stream at its zero bytes and decodes every COBS frame.
fn messages(stream: &mut [u8]) -> Result<Vec<Msg<'_>>, String> {
    let ends_with_zero = stream.last() == Some(&0);
    let mut chunks: Vec<&mut [u8]> = stream.split_mut(|&b| b == 0).collect();
    if !ends_with_zero {
        if let Some(tail) = chunks.pop() {
            return Err(format!(
                "the stream ends inside a message ({} bytes after the last zero)",
                tail.len()
            ));
        }
    }
    let mut out = Vec::new();
    for (k, c) in chunks.into_iter().enumerate() {
        if c.is_empty() {
            continue;
        }
        let len = c.len();
        out.push(
            wire::decode(c)
                .map_err(|e| format!("message {k} ({len} bytes): not decodable: {e}"))?,
        );
    }
    Ok(out)
}

/// What a passing run showed.
#[derive(Debug)]
struct Summary {
    cases: usize,
    frames: usize,
    tick_hz: u32,
    sysclk_hz: u32,
    ticks: u32,
    overruns: u32,
    per_task: [(usize, usize); 3],
}

fn compare(
    crc: u32,
    joints: usize,
    expected: &[Expected],
    msgs: &[Msg<'_>],
) -> Result<Summary, String> {
    let mut it = msgs.iter().enumerate();
    let mut next = |what: &str| {
        it.next()
            .ok_or_else(|| format!("the stream ends where {what} was due"))
    };
    let (tick_hz, sysclk_hz) = match next("Hello")? {
        (
            _,
            &Msg::Hello {
                version,
                blob_crc,
                cases,
                joints: j,
                tick_hz,
                sysclk_hz,
            },
        ) => {
            if version != WIRE_VERSION {
                return Err(format!(
                    "wire version {version}, this checker reads {WIRE_VERSION}"
                ));
            }
            if blob_crc != crc {
                return Err(format!(
                    "the board's blob has CRC {blob_crc:#010x}, this one {crc:#010x}"
                ));
            }
            if usize::from(cases) != expected.len() || usize::from(j) != joints {
                return Err(format!(
                    "the board has {cases} cases of {j} joints, the cases file {} of {joints}",
                    expected.len()
                ));
            }
            (tick_hz, sysclk_hz)
        }
        (k, m) => return Err(format!("message {k}: expected Hello, got {m:?}")),
    };
    let mut frames_total = 0usize;
    let mut last_tick: Option<u32> = None;
    let mut per_task = [(0usize, 0usize); 3];
    for (ci, e) in expected.iter().enumerate() {
        let ctx = |k: usize| format!("message {k}, case {ci} ({})", e.name);
        let n = match next("a Start")? {
            (
                k,
                &Msg::Start {
                    case,
                    frames,
                    whole,
                },
            ) => {
                if usize::from(case) != ci || frames as usize != e.frames.len() {
                    return Err(format!(
                        "{}: Start of case {case} with {frames} frames, expected case {ci} with {}",
                        ctx(k),
                        e.frames.len()
                    ));
                }
                if whole != e.whole {
                    return Err(format!(
                        "{}: the board's whole-clip digest {whole:016x}, the host's {:016x}",
                        ctx(k),
                        e.whole
                    ));
                }
                frames as usize
            }
            (k, Msg::Failed { case }) => {
                return Err(format!(
                    "{}: the board's runtime refused case {case}",
                    ctx(k)
                ))
            }
            (k, m) => return Err(format!("{}: expected Start, got {m:?}", ctx(k))),
        };
        for (t, (b, a, digest)) in e.frames.iter().enumerate().take(n) {
            match next("a Frame")? {
                (
                    k,
                    &Msg::Frame {
                        case,
                        t: ft,
                        tick,
                        digest: fd,
                        b: fb,
                        a: fa,
                    },
                ) => {
                    if usize::from(case) != ci || ft as usize != t {
                        return Err(format!(
                            "{}: frame {ft} of case {case} where frame {t} of case {ci} was due",
                            ctx(k)
                        ));
                    }
                    if fb != b.as_slice() || fa != a.as_slice() {
                        let which = if fb != b.as_slice() { "B" } else { "A" };
                        return Err(format!(
                            "{}: frame {t}: {which}'s positions differ from the host's",
                            ctx(k)
                        ));
                    }
                    if fd != *digest {
                        return Err(format!(
                            "{}: frame {t}: running digest {fd:016x}, the host's {digest:016x}",
                            ctx(k)
                        ));
                    }
                    if last_tick.is_some_and(|l| tick <= l) {
                        return Err(format!(
                            "{}: frame {t} started at tick {tick}, not after the previous frame's",
                            ctx(k)
                        ));
                    }
                    last_tick = Some(tick);
                }
                (k, m) => return Err(format!("{}: expected frame {t}, got {m:?}", ctx(k))),
            }
        }
        match next("an End")? {
            (
                k,
                &Msg::End {
                    case,
                    step,
                    frames_a,
                    frames_b,
                    b_again,
                    ok,
                },
            ) => {
                if usize::from(case) != ci {
                    return Err(format!("{}: End of case {case}", ctx(k)));
                }
                if step != e.step || frames_a != e.frames_a || frames_b != e.frames_b {
                    return Err(format!(
                        "{}: the board's step digest {step:016x} ({frames_a}+{frames_b} frames), \
                         the host's {:016x} ({}+{})",
                        ctx(k),
                        e.step,
                        e.frames_a,
                        e.frames_b
                    ));
                }
                if !b_again || !ok {
                    return Err(format!(
                        "{}: the board's verdict: B's second pass equal {b_again}, case ok {ok}",
                        ctx(k)
                    ));
                }
            }
            (k, m) => return Err(format!("{}: expected End, got {m:?}", ctx(k))),
        }
        frames_total += n;
        let slot = match e.task {
            Task::Generate => 0,
            Task::Retarget => 1,
            Task::Adapt => 2,
        };
        per_task[slot].0 += 1;
        per_task[slot].1 += n;
    }
    let (ticks, overruns) = match next("Done")? {
        (
            k,
            &Msg::Done {
                passed,
                failed,
                frames,
                ticks,
                overruns,
            },
        ) => {
            if usize::from(passed) != expected.len()
                || failed != 0
                || frames as usize != frames_total
            {
                return Err(format!(
                    "message {k}: Done says {passed} passed, {failed} failed, {frames} frames; \
                     expected {} passed, {frames_total} frames",
                    expected.len()
                ));
            }
            (ticks, overruns)
        }
        (k, m) => return Err(format!("message {k}: expected Done, got {m:?}")),
    };
    if let Some((k, m)) = it.next() {
        return Err(format!("message {k}: {m:?} after Done"));
    }
    Ok(Summary {
        cases: expected.len(),
        frames: frames_total,
        tick_hz,
        sysclk_hz,
        ticks,
        overruns,
        per_task,
    })
}

/// Decodes and compares a whole stream.
fn check(crc: u32, joints: usize, expected: &[Expected], stream: &[u8]) -> Result<Summary, String> {
    let mut s = stream.to_vec();
    let msgs = messages(&mut s)?;
    compare(crc, joints, expected, &msgs)
}

/// The negative controls: each corruption of a passing stream must fail.
fn self_test(crc: u32, joints: usize, expected: &[Expected], stream: &[u8]) -> Result<(), String> {
    check(crc, joints, expected, stream)
        .map_err(|e| format!("the unmodified stream fails: {e}"))?;
    let mut s = stream.to_vec();
    let msgs = messages(&mut s)?;
    let frame_at = |skip: usize| {
        msgs.iter()
            .enumerate()
            .filter(|(_, m)| matches!(m, Msg::Frame { .. }))
            .nth(skip)
            .map(|(k, _)| k)
            .ok_or("the stream has too few frames for the self-test")
    };
    let first = frame_at(0)?;
    let middle = frame_at(expected.iter().map(|e| e.frames.len()).sum::<usize>() / 2)?;
    let mut controls: Vec<(&str, Result<Summary, String>)> = Vec::new();

    // One bit of one position of A in the first frame.
    let mut m = msgs.clone();
    let mut flipped = Vec::new();
    if let Msg::Frame { a, .. } = &m[first] {
        flipped = a.to_vec();
        if let Some(v) = flipped.first_mut() {
            *v ^= 1;
        }
    }
    if let Msg::Frame { a, .. } = &mut m[first] {
        *a = &flipped;
    }
    controls.push((
        "one bit of A's first frame flipped",
        compare(crc, joints, expected, &m),
    ));

    // One running digest off by one bit.
    let mut m = msgs.clone();
    if let Msg::Frame { digest, .. } = &mut m[middle] {
        *digest ^= 1 << 17;
    }
    controls.push((
        "one running digest changed",
        compare(crc, joints, expected, &m),
    ));

    // A frame lost.
    let mut m = msgs.clone();
    m.remove(middle);
    controls.push(("one frame removed", compare(crc, joints, expected, &m)));

    // A frame sent twice (one tick, two frames).
    let mut m = msgs.clone();
    m.insert(middle, msgs[middle]);
    controls.push(("one frame duplicated", compare(crc, joints, expected, &m)));

    // The last case's step digest changed.
    let mut m = msgs.clone();
    if let Some(Msg::End { step, .. }) = m.iter_mut().rev().find(|m| matches!(m, Msg::End { .. })) {
        *step ^= 1;
    }
    controls.push((
        "the last step digest changed",
        compare(crc, joints, expected, &m),
    ));

    // The sentinel lost.
    let mut m = msgs.clone();
    m.pop();
    controls.push((
        "the Done sentinel removed",
        compare(crc, joints, expected, &m),
    ));

    // One raw byte of the stream changed (inside the middle of it).
    let mut raw = stream.to_vec();
    let at = raw.len() / 2;
    raw[at] = raw[at].wrapping_add(1).max(1);
    controls.push((
        "one raw UART byte changed",
        check(crc, joints, expected, &raw),
    ));

    let mut all_failed = true;
    for (what, r) in controls {
        match r {
            Err(e) => println!("self-test: {what}: fails as it must ({e})"),
            Ok(_) => {
                println!("self-test: {what}: PASSED, so the comparison cannot see it");
                all_failed = false;
            }
        }
    }
    if all_failed {
        Ok(())
    } else {
        Err("a corrupted stream passed the comparison".into())
    }
}

fn read(path: &str, what: &str) -> Result<Vec<u8>, String> {
    std::fs::read(path).map_err(|e| format!("{what} {path}: {e}"))
}

fn main_inner(args: &[String]) -> Result<(), String> {
    let (Some(blob), Some(cases), Some(uart)) = (args.first(), args.get(1), args.get(2)) else {
        return Err("usage: interaug-stm32-check <blob> <cases> <uart.bin> [--self-test]".into());
    };
    let self_testing = match args.get(3).map(String::as_str) {
        None => false,
        Some("--self-test") => true,
        Some(other) => return Err(format!("unknown argument {other:?}")),
    };
    let blob_bytes = read(blob, "blob")?;
    let case_bytes = read(cases, "cases file")?;
    let stream = read(uart, "UART capture")?;
    let model = HostModel::from_blob(&blob_bytes).map_err(|e| format!("blob {blob}: {e}"))?;
    let crc = model.header().crc;
    let joints = model.sizes().joints;
    let cases =
        Cases::parse(&case_bytes, crc, joints).map_err(|e| format!("cases file {cases}: {e}"))?;
    let expected = expected(&model, &cases)?;
    println!(
        "host: {} cases; for each, whole-clip digest = step-API digest = the cases file's",
        expected.len()
    );
    if self_testing {
        return self_test(crc, joints, &expected, &stream);
    }
    let s = check(crc, joints, &expected, &stream)?;
    println!(
        "board: {} cases ({} generation, {} retargeting, {} adaptation), {} frames \
         ({} + {} + {}), every frame's positions and running digest and every case's \
         whole-clip and step digest equal to the host's",
        s.cases,
        s.per_task[0].0,
        s.per_task[1].0,
        s.per_task[2].0,
        s.frames,
        s.per_task[0].1,
        s.per_task[1].1,
        s.per_task[2].1
    );
    println!(
        "board: sysclk {} Hz, {} ticks at {} Hz, every frame on a later tick than the last, \
         {} ticks overrun (a frame still being computed when its tick came)",
        s.sysclk_hz, s.ticks, s.tick_hz, s.overruns
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match main_inner(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("interaug-stm32-check: error: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_cut_inside_a_message_is_refused() {
        let msg = Msg::Failed { case: 0 };
        let mut buf = [0u8; 16];
        let enc = wire::encode(&msg, &mut buf).unwrap().to_vec();
        let mut cut = enc[..enc.len() - 1].to_vec();
        assert!(messages(&mut cut).is_err());
        let mut whole = enc.clone();
        assert_eq!(messages(&mut whole).unwrap(), vec![msg]);
    }

    #[test]
    fn an_empty_stream_is_refused() {
        assert!(compare(0, 25, &[], &[]).is_err());
    }
}
