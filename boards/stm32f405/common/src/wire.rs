//! The messages the firmware sends over its USART, each one postcard
//! record framed with COBS (a `0x00` ends every message, and no `0x00`
//! occurs inside one), so a reader can resynchronise at any zero byte and
//! a lost or corrupted byte spoils one message, not the stream.
//!
//! Order on the wire: [`Msg::Hello`]; per case [`Msg::Start`], one
//! [`Msg::Frame`] per timer tick, [`Msg::End`] (or [`Msg::Failed`] if the
//! runtime refused the case); then [`Msg::Done`], the sentinel that ends a
//! run.

use serde::{Deserialize, Serialize};

use interaug_runtime::format::MAX_JOINTS;

/// Version of this message set; [`Msg::Hello`] carries it.
pub const WIRE_VERSION: u16 = 1;

/// Bytes of one character's frame on the wire at most (`i16` LE positions).
pub const MAX_FRAME_BYTES: usize = 2 * 3 * MAX_JOINTS;

/// Bytes of the largest encoded message, COBS overhead and the ending zero
/// included (two frames, the fixed fields, and one COBS byte per 254).
pub const MAX_MSG_BYTES: usize = 2 * MAX_FRAME_BYTES + 64 + (2 * MAX_FRAME_BYTES + 64) / 254 + 2;

/// One message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Msg<'a> {
    /// Sent once at boot, before any case.
    Hello {
        /// [`WIRE_VERSION`].
        version: u16,
        /// CRC-32 of the embedded blob (its header's).
        blob_crc: u32,
        /// Golden cases embedded.
        cases: u16,
        /// Joints of the model.
        joints: u16,
        /// Timer ticks per second the firmware asked the HAL for.
        tick_hz: u32,
        /// The system clock the HAL reports.
        sysclk_hz: u32,
    },
    /// Case `case`'s whole-clip run and the step API's start-up are done.
    Start {
        /// Case index.
        case: u16,
        /// Frames the step API will return.
        frames: u32,
        /// The board's whole-clip digest of this case.
        whole: u64,
    },
    /// Frame `t` of case `case` through the step API, sent at one tick.
    Frame {
        /// Case index.
        case: u16,
        /// Frame index.
        t: u32,
        /// Timer ticks counted since boot when the frame was started.
        tick: u32,
        /// The step digest after this frame (the start-up's outputs and
        /// A's frames `0..=t`).
        digest: u64,
        /// B's frame `t`: `J · 3` positions, `i16` LE at the model's
        /// `pos_frac` (empty if B has no frame `t`).
        b: &'a [u8],
        /// A's frame `t`, the same layout.
        a: &'a [u8],
    },
    /// Case `case` is done.
    End {
        /// Case index.
        case: u16,
        /// The step digest at the end.
        step: u64,
        /// Frames of A and B in the step digest.
        frames_a: u32,
        /// Frames of B.
        frames_b: u32,
        /// B's frames of `next` equal the start-up's.
        b_again: bool,
        /// The board's own verdict: whole-clip, step and the cases file's
        /// digest and frame counts all equal.
        ok: bool,
    },
    /// The runtime refused case `case` (`TaskError`, as text on the
    /// firmware's side is not sent: the host reruns the case and says why).
    Failed {
        /// Case index.
        case: u16,
    },
    /// The end of the run.
    Done {
        /// Cases the board found equal to the host's digests.
        passed: u16,
        /// Cases that differed or failed.
        failed: u16,
        /// Frames sent.
        frames: u32,
        /// Timer ticks counted since boot.
        ticks: u32,
        /// Ticks that came while a frame was still being computed (the
        /// frame then started late, at the next tick).
        overruns: u32,
    },
}

/// Writes `frame` (`i16` values) as LE bytes into `out`; the bytes used.
pub fn frame_bytes<'o>(frame: &[i16], out: &'o mut [u8; MAX_FRAME_BYTES]) -> &'o [u8] {
    let mut n = 0;
    for (v, o) in frame.iter().zip(out.chunks_exact_mut(2)) {
        o.copy_from_slice(&v.to_le_bytes());
        n += 2;
    }
    out.get(..n).unwrap_or(&[])
}

/// Bytes of the largest postcard record before COBS framing.
const MAX_RAW_BYTES: usize = 2 * MAX_FRAME_BYTES + 64;

/// Encodes `msg` as postcard framed with COBS, the ending zero included.
///
/// The record is written with postcard's plain slice serializer and framed
/// by [`cobs_encode`], not by postcard's COBS flavor, whose index asserts
/// are panic paths the firmware's link check refuses.
pub fn encode<'b>(msg: &Msg<'_>, buf: &'b mut [u8]) -> Result<&'b [u8], postcard::Error> {
    let mut raw = [0u8; MAX_RAW_BYTES];
    let n = postcard::to_slice(msg, &mut raw)?.len();
    let full = || postcard::Error::SerializeBufferFull;
    let m = cobs_encode(raw.get(..n).ok_or_else(full)?, buf).ok_or_else(full)?;
    buf.get(..m).ok_or_else(full)
}

/// COBS (Cheshire and Baker, 1999): `data` into `out` as blocks of a code
/// byte `n` and `n − 1` non-zero bytes (a zero implied after each block but
/// the last and any of code `0xFF`), then the ending zero. Returns the
/// bytes written, or `None` if `out` is too small (at most
/// `data.len() + data.len() / 254 + 2` are needed).
pub fn cobs_encode(data: &[u8], out: &mut [u8]) -> Option<usize> {
    let mut code_at = 0usize;
    let mut w = 1usize;
    let mut code = 1u8;
    for (i, &b) in data.iter().enumerate() {
        if b == 0 {
            *out.get_mut(code_at)? = code;
            code_at = w;
            w += 1;
            code = 1;
        } else {
            *out.get_mut(w)? = b;
            w += 1;
            code += 1;
            if code == 0xFF && i + 1 < data.len() {
                *out.get_mut(code_at)? = code;
                code_at = w;
                w += 1;
                code = 1;
            }
        }
    }
    *out.get_mut(code_at)? = code;
    *out.get_mut(w)? = 0;
    Some(w + 1)
}

/// Decodes one COBS frame (without its ending zero) in place.
pub fn decode(frame: &mut [u8]) -> Result<Msg<'_>, postcard::Error> {
    postcard::from_bytes_cobs(frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_no_zero_inside() {
        let a = [0u8, 1, 0, 255, 0, 0];
        let msg = Msg::Frame {
            case: 3,
            t: 70_000,
            tick: 9,
            digest: 0xcbf2_9ce4_8422_2325,
            b: &[],
            a: &a,
        };
        let mut buf = [0u8; MAX_MSG_BYTES];
        let enc = encode(&msg, &mut buf).unwrap();
        assert_eq!(enc.last(), Some(&0));
        assert!(!enc[..enc.len() - 1].contains(&0));
        let mut copy = enc[..enc.len() - 1].to_vec();
        assert_eq!(decode(&mut copy).unwrap(), msg);
    }

    /// The framing against the `cobs` crate's decoder (through postcard):
    /// every length around the 254-byte block boundary, zeros anywhere.
    #[test]
    fn cobs_against_an_independent_decoder() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        for len in (0..600).chain([253, 254, 255, 508, 509, 510]) {
            for zeros in [0u64, 1, 8, 255] {
                let data: Vec<u8> = (0..len)
                    .map(|_| {
                        seed ^= seed << 13;
                        seed ^= seed >> 7;
                        seed ^= seed << 17;
                        if zeros > 0 && seed % 256 < zeros {
                            0
                        } else {
                            (seed >> 8) as u8 | 1
                        }
                    })
                    .collect();
                let mut out = vec![0u8; len + len / 254 + 2];
                let n = cobs_encode(&data, &mut out).unwrap();
                assert_eq!(out[n - 1], 0);
                assert!(!out[..n - 1].contains(&0), "len {len}");
                let mut enc = out[..n - 1].to_vec();
                let dec = cobs::decode_in_place(&mut enc).unwrap();
                assert_eq!(&enc[..dec], &data[..], "len {len} zeros {zeros}");
                assert!(cobs_encode(&data, &mut out[..n - 1]).is_none());
            }
        }
    }

    #[test]
    fn largest_message_fits() {
        let full = [0xa5u8; MAX_FRAME_BYTES];
        let msg = Msg::Frame {
            case: u16::MAX,
            t: u32::MAX,
            tick: u32::MAX,
            digest: u64::MAX,
            b: &full,
            a: &full,
        };
        let mut buf = [0u8; MAX_MSG_BYTES];
        assert!(encode(&msg, &mut buf).is_ok());
    }
}
