//! Motion files other tools can load: CSV and NumPy `.npy`
//! (`docs/MOTION_FORMATS.md` has the layouts).
//!
//! The `write_*` functions stage their file in an [`OutputSet`]
//! ([`crate::safe_write`]): it appears at its path when the set is
//! committed.
//!
//! Positions are `f32` metres, y up, one row (CSV) or one `[J, 3]` slab
//! (`.npy`) per frame at the model's frame rate. BVH, which holds joint
//! rotations on a fixed skeleton, is [`crate::bvh`].
//!
//! - [`write_csv`]: one row per character and frame, `character, frame,
//!   time_s` and then `x, y, z` of every joint in joint order.
//! - [`write_npy`]: one array, little-endian `f32`, C order, NumPy format
//!   version 1.0.
//! - [`write_npy_dir`]: a run's `q_A`, `q_B` (`[T, J, 3]`) and `b_s`
//!   (`[J − 1]`) as three `.npy` files, named like the keys of
//!   `interaug run --out`.
//! - [`write_c3d`]: C3D point data (Intel floats, millimetres, as motion
//!   capture tools expect), both characters' joints as `2 · J` labelled
//!   points.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::host::RunOutput;
use crate::safe_write::OutputSet;
use crate::tensor::Clip;

/// The column names of one joint: `<name>.x`, `<name>.y`, `<name>.z`, or
/// `j<index>.x` … where no name is known.
fn joint_label(names: &[String], j: usize) -> String {
    names.get(j).cloned().unwrap_or_else(|| format!("j{j}"))
}

/// Both characters with the same joints, `names` empty or one per joint, a
/// positive frame rate.
fn csv_checks(q_a: &Clip, q_b: &Clip, names: &[String], fps: f32) -> Result<()> {
    if q_a.joints() != q_b.joints() {
        return Err(Error::BadInput {
            what: "motion",
            expected: format!("the same joints for A and B ({})", q_a.joints()),
            found: format!("{} for B", q_b.joints()),
        });
    }
    if !names.is_empty() && names.len() != q_a.joints() {
        return Err(Error::BadInput {
            what: "joint names",
            expected: format!("{} names", q_a.joints()),
            found: format!("{} names", names.len()),
        });
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::BadInput {
            what: "frame rate",
            expected: "a positive fps".into(),
            found: fps.to_string(),
        });
    }
    Ok(())
}

/// The CSV text of a two-character motion: a header line, then A's frames,
/// then B's. `names` are the joint names in joint order (may be empty: the
/// columns are then `j0.x`, …); `fps` gives `time_s = frame / fps`.
pub fn csv(q_a: &Clip, q_b: &Clip, names: &[String], fps: f32) -> Result<String> {
    csv_checks(q_a, q_b, names, fps)?;
    let mut s = String::from("character,frame,time_s");
    for j in 0..q_a.joints() {
        let n = joint_label(names, j);
        // Writing to a String cannot fail.
        let _ = write!(s, ",{n}.x,{n}.y,{n}.z");
    }
    s.push('\n');
    for (who, clip) in [("A", q_a), ("B", q_b)] {
        for t in 0..clip.frames() {
            let _ = write!(s, "{who},{t},{:.6}", t as f64 / f64::from(fps));
            for v in clip.frame(t) {
                // `{}` prints the shortest text that parses back to the same f32.
                let _ = write!(s, ",{v}");
            }
            s.push('\n');
        }
    }
    Ok(s)
}

/// Stages [`csv`] for `path`.
pub fn write_csv(
    out: &mut OutputSet,
    path: &Path,
    q_a: &Clip,
    q_b: &Clip,
    names: &[String],
    fps: f32,
) -> Result<()> {
    out.stage(path, csv(q_a, q_b, names, fps)?.as_bytes())
}

/// The bytes of a `.npy` file (format 1.0) holding `data` as a
/// little-endian `f32` array of `shape` in C order.
pub fn npy(shape: &[usize], data: &[f32]) -> Result<Vec<u8>> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(Error::BadInput {
            what: ".npy array",
            expected: format!("{n} values for shape {shape:?}"),
            found: format!("{} values", data.len()),
        });
    }
    let dims = match shape {
        [d] => format!("({d},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {dims}, }}");
    // Magic (6) + version (2) + header length (2) + header + '\n' is a
    // multiple of 64 bytes, as NumPy writes it.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let len = u16::try_from(header.len()).map_err(|_| Error::BadInput {
        what: ".npy header",
        expected: "at most 65535 bytes".into(),
        found: format!("{} bytes", header.len()),
    })?;
    let mut out = Vec::with_capacity(10 + header.len() + 4 * data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    Ok(out)
}

/// Stages [`npy`] for `path`.
pub fn write_npy(out: &mut OutputSet, path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    out.stage(path, &npy(shape, data)?)
}

/// The files [`write_npy_dir`] writes into `dir`: `q_A.npy`, `q_B.npy` and,
/// with bone scales, `b_s.npy`.
pub fn npy_dir_files(dir: &Path, with_b_s: bool) -> Vec<PathBuf> {
    let mut v = vec![dir.join("q_A.npy"), dir.join("q_B.npy")];
    if with_b_s {
        v.push(dir.join("b_s.npy"));
    }
    v
}

/// Stages a run's `q_A.npy`, `q_B.npy` (`[T, J, 3]`) and, when present,
/// `b_s.npy` (`[J − 1]`) in `dir` (created if missing). Returns their
/// paths ([`npy_dir_files`]).
pub fn write_npy_dir(out: &mut OutputSet, dir: &Path, run: &RunOutput) -> Result<Vec<PathBuf>> {
    let files = npy_dir_files(dir, run.b_s.is_some());
    let mut arrays = vec![
        (run.q_a.shape().to_vec(), run.q_a.data()),
        (run.q_b.shape().to_vec(), run.q_b.data()),
    ];
    if let Some(b_s) = &run.b_s {
        arrays.push((vec![b_s.len()], b_s));
    }
    for (path, (shape, data)) in files.iter().zip(arrays) {
        write_npy(out, path, &shape, data)?;
    }
    Ok(files)
}

/// C3D's 512-byte block.
const BLOCK: usize = 512;

/// One C3D parameter-section record: a group (`param = None`) or a
/// parameter of group `group` with its type, dimensions and data.
struct Record<'a> {
    group: i8,
    name: &'a str,
    param: Option<(i8, Vec<u8>, Vec<u8>)>,
    desc: &'a str,
}

impl Record<'_> {
    /// The bytes, with `next` as the offset field (0 for the last record).
    fn bytes(&self, last: bool) -> Vec<u8> {
        let mut rest = Vec::new();
        if let Some((kind, dims, data)) = &self.param {
            rest.extend_from_slice(&kind.to_le_bytes());
            rest.push(dims.len() as u8);
            rest.extend_from_slice(dims);
            rest.extend_from_slice(data);
        }
        rest.push(self.desc.len() as u8);
        rest.extend_from_slice(self.desc.as_bytes());
        let id = if self.param.is_some() {
            self.group
        } else {
            -self.group
        };
        let mut out = vec![self.name.len() as u8, id as u8];
        out.extend_from_slice(self.name.as_bytes());
        let offset = if last { 0 } else { 2 + rest.len() as i16 };
        out.extend_from_slice(&offset.to_le_bytes());
        out.extend_from_slice(&rest);
        out
    }
}

fn group<'a>(id: i8, name: &'a str, desc: &'a str) -> Record<'a> {
    Record {
        group: id,
        name,
        param: None,
        desc,
    }
}

fn param_i16<'a>(group: i8, name: &'a str, v: u16, desc: &'a str) -> Record<'a> {
    Record {
        group,
        name,
        param: Some((2, vec![], v.to_le_bytes().to_vec())),
        desc,
    }
}

fn param_f32<'a>(group: i8, name: &'a str, v: f32, desc: &'a str) -> Record<'a> {
    Record {
        group,
        name,
        param: Some((4, vec![], v.to_le_bytes().to_vec())),
        desc,
    }
}

/// A character array: `strings` padded with spaces to one width.
fn param_text<'a>(
    group: i8,
    name: &'a str,
    strings: &[String],
    desc: &'a str,
) -> Result<Record<'a>> {
    let width = strings.iter().map(String::len).max().unwrap_or(0).max(1);
    let bad = |what: &str| Error::BadInput {
        what: "C3D parameter",
        expected: format!("{name}: at most 255 {what}"),
        found: format!("{} strings of up to {width} bytes", strings.len()),
    };
    let w = u8::try_from(width).map_err(|_| bad("bytes per string"))?;
    let n = u8::try_from(strings.len()).map_err(|_| bad("strings"))?;
    let mut data = Vec::with_capacity(width * strings.len());
    for s in strings {
        data.extend_from_slice(s.as_bytes());
        data.extend(std::iter::repeat_n(b' ', width - s.len()));
    }
    Ok(Record {
        group,
        name,
        param: Some((-1, vec![w, n], data)),
        desc,
    })
}

/// The bytes of a C3D file holding A's and B's joints as `2 · J` points
/// (`A_<joint>`, then `B_<joint>`), in millimetres, y up, at `fps`.
///
/// Floating-point point data, Intel byte order (processor type 84), no
/// analog channels. Every point has residual 0 (valid); when A and B have
/// different frame counts the frames past the shorter clip are marked
/// invalid (residual −1), as C3D marks gaps. Labels use `names` (joint
/// order) or `j0`, `j1`, … when `names` is empty.
pub fn c3d(q_a: &Clip, q_b: &Clip, names: &[String], fps: f32) -> Result<Vec<u8>> {
    // The same checks as the CSV.
    csv_checks(q_a, q_b, names, fps)?;
    let j = q_a.joints();
    let frames = q_a.frames().max(q_b.frames());
    let frames16 = u16::try_from(frames).map_err(|_| Error::BadInput {
        what: "C3D frames",
        expected: "at most 65535 frames".into(),
        found: frames.to_string(),
    })?;
    let points = u16::try_from(2 * j).map_err(|_| Error::BadInput {
        what: "C3D points",
        expected: "at most 65535 points".into(),
        found: (2 * j).to_string(),
    })?;
    let mut labels = Vec::with_capacity(2 * j);
    let mut descriptions = Vec::with_capacity(2 * j);
    for who in ["A", "B"] {
        for k in 0..j {
            let n = joint_label(names, k);
            labels.push(format!("{who}_{n}"));
            descriptions.push(format!("{who} joint {k} {n}"));
        }
    }
    // Float data: a negative scale (its magnitude scales the residuals).
    let scale = -1.0f32;
    let records = |data_start: u16| -> Result<Vec<Record<'static>>> {
        Ok(vec![
            group(1, "POINT", "3D joint positions"),
            param_i16(1, "USED", points, "number of points"),
            param_f32(1, "SCALE", scale, "negative: float data"),
            param_f32(1, "RATE", fps, "frames per second"),
            param_i16(1, "DATA_START", data_start, "first data block"),
            param_i16(1, "FRAMES", frames16, "number of frames"),
            param_text(1, "LABELS", &labels, "A_ and B_ joints")?,
            param_text(1, "DESCRIPTIONS", &descriptions, "")?,
            param_text(1, "UNITS", &["mm".to_owned()], "millimetres, y up")?,
            group(2, "ANALOG", "no analog channels"),
            param_i16(2, "USED", 0, "number of analog channels"),
            param_f32(2, "RATE", 0.0, "no analog data"),
        ])
    };
    // The parameter section's size does not depend on DATA_START's value.
    let section = |data_start: u16| -> Result<Vec<u8>> {
        let recs = records(data_start)?;
        let mut body = Vec::new();
        for (i, r) in recs.iter().enumerate() {
            body.extend(r.bytes(i + 1 == recs.len()));
        }
        Ok(body)
    };
    let param_blocks = (4 + section(0)?.len()).div_ceil(BLOCK);
    let data_start = u16::try_from(2 + param_blocks).map_err(|_| Error::BadInput {
        what: "C3D parameters",
        expected: "a parameter section under 32 MB".into(),
        found: format!("{param_blocks} blocks"),
    })?;
    let mut out = Vec::with_capacity((2 + param_blocks) * BLOCK + frames * 2 * j * 16);
    // Header block.
    let mut header = vec![0u8; BLOCK];
    header[0] = 2; // parameter section at block 2
    header[1] = 0x50;
    let words: [(usize, u16); 6] = [
        (2, points),
        (4, 0),        // analog measurements per frame
        (6, 1),        // first frame
        (8, frames16), // last frame
        (10, 0),       // max interpolation gap
        (16, data_start),
    ];
    for (at, v) in words {
        header[at..at + 2].copy_from_slice(&v.to_le_bytes());
    }
    header[12..16].copy_from_slice(&scale.to_le_bytes());
    header[18..20].copy_from_slice(&0u16.to_le_bytes()); // analog samples per frame
    header[20..24].copy_from_slice(&fps.to_le_bytes());
    out.extend_from_slice(&header);
    // Parameter section: its own 4-byte header, then the records.
    let blocks = u8::try_from(param_blocks).map_err(|_| Error::BadInput {
        what: "C3D parameters",
        expected: "at most 255 parameter blocks".into(),
        found: param_blocks.to_string(),
    })?;
    out.extend_from_slice(&[1, 0x50, blocks, 84]);
    out.extend(section(data_start)?);
    out.resize((1 + param_blocks) * BLOCK, 0);
    // Data: per frame, x, y, z, residual of every point.
    for t in 0..frames {
        for clip in [q_a, q_b] {
            let valid = t < clip.frames();
            for k in 0..j {
                let p = if valid { clip.position(t, k) } else { [0.0; 3] };
                for v in p {
                    out.extend_from_slice(&(1000.0 * v).to_le_bytes());
                }
                let residual: f32 = if valid { 0.0 } else { -1.0 };
                out.extend_from_slice(&residual.to_le_bytes());
            }
        }
    }
    out.resize(out.len().div_ceil(BLOCK) * BLOCK, 0);
    Ok(out)
}

/// Stages [`c3d`] for `path`.
pub fn write_c3d(
    out: &mut OutputSet,
    path: &Path,
    q_a: &Clip,
    q_b: &Clip,
    names: &[String],
    fps: f32,
) -> Result<()> {
    out.stage(path, &c3d(q_a, q_b, names, fps)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_padded_and_parses() {
        let b = npy(&[2, 1, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]).unwrap();
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00");
        let hl = usize::from(u16::from_le_bytes([b[8], b[9]]));
        assert_eq!((10 + hl) % 64, 0);
        let header = std::str::from_utf8(&b[10..10 + hl]).unwrap();
        assert!(header.contains("'shape': (2, 1, 3)"), "{header}");
        assert!(header.ends_with('\n'));
        let last = &b[b.len() - 4..];
        assert_eq!(f32::from_le_bytes(last.try_into().unwrap()), -6.5);
        assert!(npy(&[2, 2], &[1.0]).is_err());
        let one = npy(&[4], &[0.0; 4]).unwrap();
        assert!(std::str::from_utf8(&one[10..74]).unwrap().contains("(4,)"));
    }

    #[test]
    fn c3d_marks_the_shorter_clip_invalid() {
        let a = Clip::from_vec(2, 1, vec![0.001, 0.002, 0.003, 0.004, 0.005, 0.006]).unwrap();
        let b = Clip::from_vec(1, 1, vec![1.0, 2.0, 3.0]).unwrap();
        let c = c3d(&a, &b, &["Hips".to_owned()], 30.0).unwrap();
        assert_eq!(c.len() % BLOCK, 0);
        let word = |i: usize| u16::from_le_bytes([c[2 * i - 2], c[2 * i - 1]]);
        assert_eq!((word(2), word(5)), (2, 2));
        let data = BLOCK * usize::from(word(9) - 1);
        let f =
            |k: usize| f32::from_le_bytes(c[data + 4 * k..data + 4 * k + 4].try_into().unwrap());
        // Frame 0: A (1, 2, 3) mm valid, B (1000, 2000, 3000) mm valid.
        assert_eq!([f(0), f(1), f(2), f(3)], [1.0, 2.0, 3.0, 0.0]);
        assert_eq!([f(4), f(5), f(6), f(7)], [1000.0, 2000.0, 3000.0, 0.0]);
        // Frame 1: A valid, B past its end: residual −1.
        assert_eq!(f(11), 0.0);
        assert_eq!(f(15), -1.0);
        let params = String::from_utf8_lossy(&c[BLOCK..data]);
        assert!(params.contains("A_Hips") && params.contains("B_Hips"));
        assert!(c3d(&a, &b, &[], f32::NAN).is_err());
    }

    #[test]
    fn csv_rows_and_columns() {
        let a = Clip::from_vec(
            2,
            2,
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0],
        )
        .unwrap();
        let b = Clip::from_vec(1, 2, vec![0.1; 6]).unwrap();
        let names = vec!["Hips".to_string(), "Head".to_string()];
        let s = csv(&a, &b, &names, 30.0).unwrap();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(
            lines[0],
            "character,frame,time_s,Hips.x,Hips.y,Hips.z,Head.x,Head.y,Head.z"
        );
        assert_eq!(lines.len(), 1 + 2 + 1);
        assert_eq!(lines[2], "A,1,0.033333,6,7,8,9,10,11");
        assert_eq!(lines[3], "B,0,0.000000,0.1,0.1,0.1,0.1,0.1,0.1");
        assert!(csv(&a, &b, &names[..1], 30.0).is_err());
        assert!(csv(&a, &b, &names, 0.0).is_err());
        let unnamed = csv(&a, &b, &[], 30.0).unwrap();
        assert!(unnamed.starts_with("character,frame,time_s,j0.x"));
    }
}

// --- reading a B motion ------------------------------------------------------

fn motion_error(path: &Path, expected: impl Into<String>, found: impl Into<String>) -> Error {
    Error::BadInput {
        what: "B motion",
        expected: format!("{}: {}", path.display(), expected.into()),
        found: found.into(),
    }
}

/// The `.npy` file a B motion folder holds (`run --npy`'s, `augment
/// --format npy`'s).
pub const MOTION_B_NPY: &str = "q_B.npy";

/// Reads a B motion (`[T ≥ 1, J, 3]`, `f32` metres) for adaptation from
/// `path`, by its kind:
///
/// - `.safetensors`: the tensor `q_B` (`interaug run --out`'s files);
/// - `.npy`: one little-endian `f32` (or `f64`) array `[T, J, 3]`, C order;
/// - `.csv`: B's rows (`character` `B`, frames `0 … T−1` in order) of the
///   layout [`csv`] writes, `3 + 3 · J` columns;
/// - a folder: its `q_B.npy` (`interaug run --npy`'s folders).
///
/// Every value must be finite; the shape is checked against `joints`.
pub fn read_motion_b(path: &Path, joints: usize) -> Result<Clip> {
    if path.is_dir() {
        return read_motion_b(&path.join(MOTION_B_NPY), joints);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "npy" => read_npy_motion(path, joints),
        "csv" => read_csv_motion(path, joints),
        "safetensors" => {
            let (shape, v) = crate::host::read_f32_tensors(path, &[("q_B", &[0, joints, 3])])?
                .pop()
                .unwrap_or_default();
            Clip::from_vec(shape.first().copied().unwrap_or(0), joints, v)
        }
        _ => Err(motion_error(
            path,
            "a .safetensors (q_B), .npy or .csv file, or a folder with q_B.npy",
            if ext.is_empty() {
                "no extension".to_owned()
            } else {
                format!(".{ext}")
            },
        )),
    }
}

fn shape_text(joints: usize) -> String {
    format!("[T ≥ 1, {joints}, 3]")
}

fn read_npy_motion(path: &Path, joints: usize) -> Result<Clip> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_owned(),
        source,
    })?;
    let bad = |what: &str| motion_error(path, "a NumPy .npy file", what.to_owned());
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("no .npy magic bytes (0x93 'NUMPY')"));
    }
    let (len, start): (usize, usize) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(bad(&format!(".npy format version {v}"))),
    };
    let header = bytes
        .get(start..start.saturating_add(len))
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| bad("a header cut short"))?;
    let field = |key: &str| -> Option<&str> {
        let at = header.find(&format!("'{key}'"))? + key.len() + 2;
        let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
        Some(rest)
    };
    let descr = field("descr")
        .and_then(|r| r.strip_prefix('\''))
        .and_then(|r| r.split('\'').next())
        .ok_or_else(|| bad("no 'descr' in the header"))?;
    let width = match descr {
        "<f4" => 4,
        "<f8" => 8,
        other => {
            return Err(motion_error(
                path,
                "little-endian float32 ('<f4') or float64 ('<f8') values",
                format!("dtype {other:?}"),
            ))
        }
    };
    if field("fortran_order").is_some_and(|r| r.starts_with("True")) {
        return Err(motion_error(path, "C order", "fortran_order True"));
    }
    let dims = field("shape")
        .and_then(|r| r.strip_prefix('('))
        .and_then(|r| r.split(')').next())
        .ok_or_else(|| bad("no 'shape' in the header"))?;
    let shape: Vec<usize> = dims
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse::<usize>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad(&format!("shape ({dims})")))?;
    if shape.len() != 3 || shape[0] == 0 || shape[1] != joints || shape[2] != 3 {
        return Err(Error::InputShape {
            path: path.to_owned(),
            key: MOTION_B_NPY.trim_end_matches(".npy").to_owned(),
            expected: shape_text(joints),
            found: shape,
        });
    }
    let n = shape[0] * joints * 3;
    let data = bytes
        .get(start + len..)
        .filter(|d| d.len() == n * width)
        .ok_or_else(|| {
            motion_error(
                path,
                format!("{} bytes of data for shape {shape:?}", n * width),
                format!("{} bytes", bytes.len().saturating_sub(start + len)),
            )
        })?;
    let values: Vec<f32> = if width == 4 {
        data.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        data.chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b) as f32
            })
            .collect()
    };
    check_finite(path, &values, joints)?;
    Clip::from_vec(shape[0], joints, values)
}

fn check_finite(path: &Path, values: &[f32], joints: usize) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(motion_error(
            path,
            "finite positions",
            format!(
                "{} at frame {}, joint {}",
                values[i],
                i / (3 * joints),
                i % (3 * joints) / 3
            ),
        )),
    }
}

fn read_csv_motion(path: &Path, joints: usize) -> Result<Clip> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut lines = text.lines().enumerate();
    let columns = 3 + 3 * joints;
    let header = lines.next().map(|(_, l)| l).unwrap_or("");
    let head: Vec<&str> = header.split(',').collect();
    if head.len() != columns || head[..3] != ["character", "frame", "time_s"] {
        return Err(motion_error(
            path,
            format!(
                "interaug's CSV layout: a header `character,frame,time_s` and x, y, z of {joints} joints ({columns} columns)"
            ),
            format!("a header of {} columns starting {:?}", head.len(), head.first().copied().unwrap_or("")),
        ));
    }
    let mut values = Vec::new();
    let mut frames = 0usize;
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.first() != Some(&"B") {
            continue;
        }
        let row = i + 1;
        if f.len() != columns {
            return Err(motion_error(
                path,
                format!("{columns} columns in every row"),
                format!("{} in line {row}", f.len()),
            ));
        }
        if f[1].trim().parse::<usize>().ok() != Some(frames) {
            return Err(motion_error(
                path,
                format!("B's frames 0, 1, … in order (frame {frames} at line {row})"),
                format!("frame {:?}", f[1]),
            ));
        }
        for v in &f[3..] {
            values.push(
                v.trim()
                    .parse::<f32>()
                    .map_err(|_| motion_error(path, "numbers", format!("{v:?} in line {row}")))?,
            );
        }
        frames += 1;
    }
    if frames == 0 {
        return Err(Error::InputShape {
            path: path.to_owned(),
            key: "B rows".into(),
            expected: shape_text(joints),
            found: vec![0, joints, 3],
        });
    }
    check_finite(path, &values, joints)?;
    Clip::from_vec(frames, joints, values)
}

#[cfg(test)]
mod read_tests {
    use super::*;

    #[test]
    fn a_b_motion_reads_back_from_npy_and_csv() {
        let d = std::env::temp_dir().join(format!("interaug-motion-b-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let q_a = Clip::from_vec(1, 2, vec![0.0; 6]).unwrap();
        let q_b = Clip::from_vec(
            2,
            2,
            vec![
                0.1, -0.2, 0.3, 1.5, 2.25, -3.0, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2,
            ],
        )
        .unwrap();
        std::fs::write(d.join("q_B.npy"), npy(&[2, 2, 3], q_b.data()).unwrap()).unwrap();
        std::fs::write(d.join("m.csv"), csv(&q_a, &q_b, &[], 30.0).unwrap()).unwrap();
        for p in [d.join("q_B.npy"), d.clone(), d.join("m.csv")] {
            let got = read_motion_b(&p, 2).unwrap();
            assert_eq!(got.shape(), q_b.shape(), "{}", p.display());
            assert_eq!(got.data(), q_b.data(), "{}", p.display());
        }
        let e = read_motion_b(&d.join("q_B.npy"), 3)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[T ≥ 1, 3, 3]") && e.contains("[2, 2, 3]"),
            "{e}"
        );
        let e = read_motion_b(&d.join("m.bvh"), 2).unwrap_err().to_string();
        assert!(e.contains(".bvh") && e.contains("q_B.npy"), "{e}");
        std::fs::write(
            d.join("nan.npy"),
            npy(&[1, 2, 3], &[0.0, f32::NAN, 0.0, 0.0, 0.0, 0.0]).unwrap(),
        )
        .unwrap();
        let e = read_motion_b(&d.join("nan.npy"), 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("finite") && e.contains("frame 0, joint 0"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
