//! Reader of the golden-cases file (layout: `exporter/src/golden.rs`).
//! Every read is bounds-checked; a short or malformed file is a
//! [`CasesError`], never a panic.

use interaug_runtime::{FrameSource, Latents};

/// Why a cases file was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CasesError {
    /// Not `IAGC`.
    Magic,
    /// A layout version this reader does not know.
    Version(u16),
    /// The file was made for another blob (CRC-32 of the blob header).
    OtherBlob {
        /// CRC the cases were made for.
        cases: u32,
        /// CRC of the blob at hand.
        blob: u32,
    },
    /// The file's joint count differs from the model's.
    Joints(u16),
    /// Ends inside case `index` (or its header, index 0).
    Truncated {
        /// Case index.
        index: u16,
    },
    /// An unknown task code in case `index`.
    Task {
        /// Case index.
        index: u16,
    },
}

impl core::fmt::Display for CasesError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            CasesError::Magic => write!(f, "not a golden-cases file (no IAGC magic)"),
            CasesError::Version(v) => write!(f, "golden-cases layout version {v}, this reads 1"),
            CasesError::OtherBlob { cases, blob } => write!(
                f,
                "cases made for the blob with CRC {cases:#010x}, this blob's is {blob:#010x}"
            ),
            CasesError::Joints(j) => write!(f, "cases for {j} joints, the model has another count"),
            CasesError::Truncated { index } => write!(f, "the file ends inside case {index}"),
            CasesError::Task { index } => write!(f, "case {index}: unknown task code"),
        }
    }
}

/// Task of a case.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// Generation.
    Generate,
    /// Retargeting.
    Retarget,
    /// Adaptation.
    Adapt,
}

/// One case, borrowing the file.
#[derive(Clone, Copy, Debug)]
pub struct Case<'a> {
    /// Name (UTF-8 bytes).
    pub name: &'a [u8],
    /// Task.
    pub task: Task,
    /// Template index.
    pub template: u16,
    /// Sampler seed (`None`: zero latents).
    pub seed: Option<u64>,
    /// `B_s` as LE `i16` bytes (retargeting).
    pub b_s: &'a [u8],
    /// Fraction bits of `B_s`.
    pub b_s_frac: u8,
    /// Adaptation input frames.
    pub frames: u32,
    /// Adaptation input, LE `i16` bytes.
    pub q_b: &'a [u8],
    /// Frames of A the host emitted.
    pub frames_a: u32,
    /// Frames of B the host emitted.
    pub frames_b: u32,
    /// The host's digest of the whole-clip task (`interaug_runtime::digest`).
    pub digest: u64,
}

impl Case<'_> {
    /// The latents.
    pub fn latents(&self) -> Latents<'static> {
        match self.seed {
            Some(s) => Latents::Seeded(s),
            None => Latents::Zero,
        }
    }

    /// The name as text (or `"?"` if it is not UTF-8).
    pub fn name_str(&self) -> &str {
        core::str::from_utf8(self.name).unwrap_or("?")
    }

    /// `B_s` into `out` (at most `out.len()` values); returns how many.
    pub fn b_s_into(&self, out: &mut [i16]) -> usize {
        let n = (self.b_s.len() / 2).min(out.len());
        for (i, v) in out.iter_mut().enumerate().take(n) {
            *v = le_i16(self.b_s, i);
        }
        n
    }
}

fn le_i16(b: &[u8], i: usize) -> i16 {
    match b.get(2 * i..2 * i + 2) {
        Some(&[lo, hi]) => i16::from_le_bytes([lo, hi]),
        _ => 0,
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let s = self.b.get(self.at..end)?;
        self.at = end;
        Some(s)
    }
    fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Some(a)
    }
    fn u8(&mut self) -> Option<u8> {
        self.array::<1>().map(|[b]| b)
    }
    fn u16(&mut self) -> Option<u16> {
        self.array().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Option<u32> {
        self.array().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Option<u64> {
        self.array().map(u64::from_le_bytes)
    }
}

/// A checked cases file.
#[derive(Clone, Copy, Debug)]
pub struct Cases<'a> {
    count: u16,
    joints: usize,
    body: &'a [u8],
}

impl<'a> Cases<'a> {
    /// Checks the header against the blob's CRC and joint count, and that
    /// every case parses.
    pub fn parse(bytes: &'a [u8], blob_crc: u32, joints: usize) -> Result<Self, CasesError> {
        let mut r = Reader { b: bytes, at: 0 };
        let t = CasesError::Truncated { index: 0 };
        if r.take(4) != Some(b"IAGC".as_slice()) {
            return Err(CasesError::Magic);
        }
        let version = r.u16().ok_or(t)?;
        if version != 1 {
            return Err(CasesError::Version(version));
        }
        let count = r.u16().ok_or(t)?;
        let crc = r.u32().ok_or(t)?;
        if crc != blob_crc {
            return Err(CasesError::OtherBlob {
                cases: crc,
                blob: blob_crc,
            });
        }
        let j = r.u16().ok_or(t)?;
        if usize::from(j) != joints {
            return Err(CasesError::Joints(j));
        }
        let cases = Self {
            count,
            joints,
            body: bytes.get(r.at..).unwrap_or(&[]),
        };
        let mut it = cases.iter();
        for _ in 0..count {
            match it.next() {
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e),
                None => return Err(t),
            }
        }
        Ok(cases)
    }

    /// Number of cases.
    pub fn len(&self) -> u16 {
        self.count
    }

    /// No cases.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The cases in order.
    pub fn iter(&self) -> CaseIter<'a> {
        CaseIter {
            r: Reader {
                b: self.body,
                at: 0,
            },
            index: 0,
            count: self.count,
            joints: self.joints,
        }
    }
}

/// Iterator over [`Cases`].
pub struct CaseIter<'a> {
    r: Reader<'a>,
    index: u16,
    count: u16,
    joints: usize,
}

impl<'a> CaseIter<'a> {
    fn case(&mut self) -> Option<Case<'a>> {
        let r = &mut self.r;
        let n = r.u8()?;
        let name = r.take(usize::from(n))?;
        let task = match r.u8()? {
            0 => Task::Generate,
            1 => Task::Retarget,
            2 => Task::Adapt,
            _ => return None,
        };
        let template = r.u16()?;
        let seeded = r.u8()?;
        let seed = r.u64()?;
        let nb = r.u16()?;
        let b_s_frac = r.u8()?;
        let b_s = r.take(2 * usize::from(nb))?;
        let frames = r.u32()?;
        let q_len = usize::try_from(frames).ok()?.checked_mul(6 * self.joints)?;
        let q_b = r.take(q_len)?;
        let frames_a = r.u32()?;
        let frames_b = r.u32()?;
        let digest = r.u64()?;
        Some(Case {
            name,
            task,
            template,
            seed: (seeded != 0).then_some(seed),
            b_s,
            b_s_frac,
            frames,
            q_b,
            frames_a,
            frames_b,
            digest,
        })
    }
}

impl<'a> Iterator for CaseIter<'a> {
    type Item = Result<Case<'a>, CasesError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.index >= self.count {
            return None;
        }
        let index = self.index;
        let at = self.r.at;
        let c = self.case().ok_or_else(|| {
            // Tell an unknown task code from a short file.
            let mut r = Reader { b: self.r.b, at };
            let task_code = r
                .u8()
                .and_then(|n| r.take(usize::from(n)))
                .and_then(|_| r.u8());
            match task_code {
                Some(code) if code > 2 => CasesError::Task { index },
                _ => CasesError::Truncated { index },
            }
        });
        self.index += 1;
        if c.is_err() {
            // Stop after an error: the rest cannot be found.
            self.index = self.count;
        }
        Some(c)
    }
}

/// The adaptation input of a case as a [`FrameSource`].
#[derive(Clone, Copy, Debug)]
pub struct CaseFrames<'a> {
    q_b: &'a [u8],
    frames: u32,
    frame_len: usize,
}

impl<'a> CaseFrames<'a> {
    /// Frames of `case` for a model with `joints` joints.
    pub fn new(case: &Case<'a>, joints: usize) -> Self {
        Self {
            q_b: case.q_b,
            frames: case.frames,
            frame_len: 3 * joints,
        }
    }
}

impl FrameSource for CaseFrames<'_> {
    fn frames(&self) -> u32 {
        self.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let base = (t as usize).saturating_mul(self.frame_len);
        for (k, o) in out.iter_mut().enumerate().take(self.frame_len) {
            *o = le_i16(self.q_b, base.saturating_add(k));
        }
    }
}
