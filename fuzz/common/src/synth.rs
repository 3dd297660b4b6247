//! A small, always-valid model built from fuzz bytes.
//!
//! The fixture blobs have one set of sizes (`J = 25`, `d_h = 64` or 256,
//! five encoder blocks) and rollouts of tens of milliseconds. A fuzzer
//! mutating them cannot reach other sizes (every size change breaks a
//! shape) and runs few rollouts per second. [`blob`] instead reads sizes,
//! fixed-point formats, weights, biases, requantizations and templates
//! from the input and writes a blob that satisfies every check of
//! `runtime/FORMAT.md`: `J` 2 … 16 (or 64), `d_h`, `d_z` 1 … 16, `d_c`
//! 1 … 8, any odd `k_t` up to 15, 1 … 8 blocks with strides 1 … 8, 1 … 3
//! templates of 1 … 8 frames, 8- or 16-bit weights per layer, any
//! requantization shift, any BN1 shift up to 62. Weights and values come
//! from the input as given, so saturation, relu and every activation
//! segment are reached. Past the end of the input every byte reads 0.

use heapless::Vec as HVec;
use interaug_runtime::format::{
    self, Adjacency, Affine, Block, ConfigRecord, GGru, Linear, Mlp2, Sizes, StGcn, Template,
    Tensors, GATE_FRAC, H_FRAC, MLP2_WIDTHS, REQUANT_BYTES,
};

/// Reads the fuzz bytes in order; 0 past the end.
pub struct Bytes<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Bytes<'a> {
    /// A reader over `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, at: 0 }
    }

    /// The next byte.
    pub fn u8(&mut self) -> u8 {
        let v = self.data.get(self.at).copied().unwrap_or(0);
        self.at = self.at.saturating_add(1);
        v
    }

    /// The next `n` bytes (zeros past the end).
    pub fn take(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.u8()).collect()
    }

    /// A value in `lo ..= hi` from one byte.
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        lo + usize::from(self.u8()) % (hi - lo + 1)
    }

    /// Four bytes, little endian.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
}

/// The owned bytes of one linear layer.
struct OwnedLinear {
    bits: u8,
    outputs: u16,
    inputs: u16,
    out_frac: u8,
    weight: Vec<u8>,
    bias: Vec<u8>,
    requant: Vec<u8>,
}

impl OwnedLinear {
    /// `[outputs, inputs]` with its out_frac (`None`: from the input).
    fn new(b: &mut Bytes<'_>, outputs: usize, inputs: usize, out_frac: Option<u8>) -> Self {
        let head = b.u8();
        let bits = if head & 1 == 0 { 8 } else { 16 };
        let out_frac = out_frac.unwrap_or((head >> 1) % 16);
        let weight = b.take(outputs * inputs * usize::from(bits / 8));
        // Biases as an i16 shifted left by 0 … 23 bits: small and large.
        let bias_shift = u32::from(b.u8() % 24);
        let mut bias = Vec::with_capacity(4 * outputs);
        let mut requant = Vec::with_capacity(REQUANT_BYTES * outputs);
        for _ in 0..outputs {
            let v = i32::from(i16::from_le_bytes([b.u8(), b.u8()])) << bias_shift;
            bias.extend_from_slice(&v.to_le_bytes());
            // A normalized multiplier ([2^30, 2^31)) and any shift.
            let m = (1u32 << 30) | (b.u32() & 0x3FFF_FFFF);
            requant.extend_from_slice(&m.to_le_bytes());
            requant.push(b.u8());
        }
        Self {
            bits,
            outputs: outputs as u16,
            inputs: inputs as u16,
            out_frac,
            weight,
            bias,
            requant,
        }
    }

    fn rec(&self) -> Linear<'_> {
        Linear {
            bits: self.bits,
            outputs: self.outputs,
            inputs: self.inputs,
            out_frac: self.out_frac,
            weight: &self.weight,
            bias: &self.bias,
            requant: &self.requant,
        }
    }
}

struct OwnedGgru {
    cond_frac: u8,
    delta_frac: u8,
    g_frac: u8,
    adj_frac: u8,
    adj: Vec<u8>,
    x: [OwnedLinear; 3],
    h: [OwnedLinear; 3],
    head: [OwnedLinear; 3],
}

impl OwnedGgru {
    fn new(b: &mut Bytes<'_>, j: usize, h: usize, d_in: usize, cond_frac: Option<u8>) -> Self {
        let adj_frac = b.u8() % 16;
        // The A·H shift adj_frac + 12 − g_frac must be ≥ 0.
        let g_frac = (b.u8() % 16).min(adj_frac + H_FRAC);
        let delta_frac = b.u8() % 16;
        let cond_frac = cond_frac.unwrap_or(b.u8() % 16);
        let adj = b.take(2 * j * j);
        let gate = Some(GATE_FRAC);
        let x = [
            OwnedLinear::new(b, h, d_in, gate),
            OwnedLinear::new(b, h, d_in, gate),
            OwnedLinear::new(b, h, d_in, gate),
        ];
        let hh = [
            OwnedLinear::new(b, h, h, gate),
            OwnedLinear::new(b, h, h, gate),
            OwnedLinear::new(b, h, h, gate),
        ];
        let head = [
            OwnedLinear::new(b, h, h, None),
            OwnedLinear::new(b, h, h, None),
            OwnedLinear::new(b, 3, h, Some(delta_frac)),
        ];
        Self {
            cond_frac,
            delta_frac,
            g_frac,
            adj_frac,
            adj,
            x,
            h: hh,
            head,
        }
    }

    fn rec(&self) -> GGru<'_> {
        GGru {
            cond_frac: self.cond_frac,
            delta_frac: self.delta_frac,
            g_frac: self.g_frac,
            adjacency: Adjacency {
                frac: self.adj_frac,
                values: &self.adj,
            },
            x: [self.x[0].rec(), self.x[1].rec(), self.x[2].rec()],
            h: [self.h[0].rec(), self.h[1].rec(), self.h[2].rec()],
            head: [self.head[0].rec(), self.head[1].rec(), self.head[2].rec()],
        }
    }
}

struct OwnedBlock {
    ax_frac: u8,
    graph: OwnedLinear,
    bn_shift: u8,
    bn_frac: u8,
    mult: Vec<u8>,
    offset: Vec<u8>,
    tconv: OwnedLinear,
}

struct OwnedTemplate {
    name: String,
    frames: u32,
    q_a: Vec<u8>,
    q_b: Vec<u8>,
}

/// A valid blob (header included) from `data`. Every blob it returns
/// loads with [`crate::FuzzModel::from_blob`].
pub fn blob(data: &[u8]) -> Vec<u8> {
    let mut b = Bytes::new(data);
    let j = match b.u8() {
        255 => format::MAX_JOINTS,
        v => 2 + usize::from(v) % 15,
    };
    let h = b.range(1, 16);
    let z = b.range(1, 16);
    let c = b.range(1, 8);
    let mut k = 2 * b.range(0, 7) + 1;
    let mut blocks = b.range(1, format::MAX_BLOCKS);
    let mut strides: Vec<u8> = (0..blocks).map(|_| b.range(1, 8) as u8).collect();
    // Fit the fuzz workspace: fewer blocks, then a shorter kernel.
    let mut c = c;
    loop {
        let s = Sizes {
            joints: j,
            hidden: h,
            skeleton_latent: z,
            condition: c,
            kernel: k,
            blocks,
        };
        if s.workspace_i16() <= crate::N16 && s.workspace_i32() <= crate::N32 {
            break;
        }
        if blocks > 1 {
            blocks -= 1;
            strides.pop();
        } else if k > 1 {
            k -= 2;
        } else {
            c -= 1;
        }
    }
    let pos_frac = b.u8() % 16;
    let parents: Vec<u8> = (0..j)
        .map(|jj| {
            if jj == 0 {
                0xFF
            } else {
                (usize::from(b.u8()) % jj) as u8
            }
        })
        .collect();
    let pairs = b.range(0, 2);
    let contact: Vec<u8> = (0..2 * pairs).map(|_| b.range(0, j - 1) as u8).collect();

    let mlp_in_frac = b.u8() % 16;
    let mut inputs = z;
    let mut mlp = Vec::new();
    let [w0, w1, w2] = MLP2_WIDTHS.map(usize::from);
    for o in [w0, w1, w2, j - 1] {
        mlp.push(OwnedLinear::new(&mut b, o, inputs, None));
        inputs = o;
    }

    let enc_adj_frac = b.u8() % 16;
    let enc_adj = b.take(2 * j * j);
    let mut in_frac = pos_frac;
    let mut enc = Vec::new();
    for i in 0..blocks {
        let c_in = if i == 0 { 3 } else { c };
        // The A_n·X shift enc_adj_frac + in_frac − ax_frac must be ≥ 0.
        let ax_frac = (b.u8() % 16).min(enc_adj_frac + in_frac);
        let graph = OwnedLinear::new(&mut b, c, 2 * c_in, None);
        let bn_shift = b.u8() % 63;
        let bn_frac = b.u8() % 16;
        let mult = b.take(4 * c);
        let offset = b.take(4 * c);
        let tconv = OwnedLinear::new(&mut b, c, k * c, None);
        in_frac = tconv.out_frac;
        enc.push(OwnedBlock {
            ax_frac,
            graph,
            bn_shift,
            bn_frac,
            mult,
            offset,
            tconv,
        });
    }

    let g1 = OwnedGgru::new(&mut b, j, h, 10, None);
    // G-GRU2 reads c_B in the last block's output format.
    let g2 = OwnedGgru::new(&mut b, j, h, c + 9, Some(in_frac));

    let n_templates = b.range(1, 3);
    let templates: Vec<OwnedTemplate> = (0..n_templates)
        .map(|i| {
            let frames = b.range(1, 8);
            OwnedTemplate {
                name: format!("t{i}"),
                frames: frames as u32,
                q_a: b.take(frames * j * 6),
                q_b: b.take(frames * j * 6),
            }
        })
        .collect();

    let sizes = Sizes {
        joints: j,
        hidden: h,
        skeleton_latent: z,
        condition: c,
        kernel: k,
        blocks,
    };
    let config = ConfigRecord {
        joints: j as u16,
        hidden: h as u16,
        skeleton_latent: z as u16,
        condition: c as u16,
        temporal_kernel: k as u8,
        fps: 30.0,
        pos_frac,
        parents: &parents,
        strides: &strides,
        contact_pairs: &contact,
        templates: n_templates as u16,
        workspace_bytes: sizes.workspace_bytes() as u32,
        zero_bone_scale: interaug_runtime::format::ZERO_BONE_ONE,
    };
    let mut block_recs = HVec::new();
    for blk in &enc {
        let _ = block_recs.push(Block {
            ax_frac: blk.ax_frac,
            graph: blk.graph.rec(),
            bn1: Affine {
                shift: blk.bn_shift,
                out_frac: blk.bn_frac,
                mult: &blk.mult,
                offset: &blk.offset,
            },
            tconv: blk.tconv.rec(),
        });
    }
    let mut template_recs = HVec::new();
    for t in &templates {
        let _ = template_recs.push(Template {
            name: &t.name,
            frames: t.frames,
            q_a: &t.q_a,
            q_b: &t.q_b,
        });
    }
    let tensors = Tensors {
        mlp2: Mlp2 {
            in_frac: mlp_in_frac,
            layers: [mlp[0].rec(), mlp[1].rec(), mlp[2].rec(), mlp[3].rec()],
        },
        ggru1: g1.rec(),
        ggru2: g2.rec(),
        stgcn3: StGcn {
            adjacency: Adjacency {
                frac: enc_adj_frac,
                values: &enc_adj,
            },
            blocks: block_recs,
        },
        templates: template_recs,
    };
    write(&config, &tensors)
}

/// [`format::write`] into a buffer that grows until the blob fits.
pub fn write(config: &ConfigRecord<'_>, tensors: &Tensors<'_>) -> Vec<u8> {
    let mut out = vec![0u8; 1 << 16];
    loop {
        match format::write(config, tensors, &mut out) {
            Ok(n) => {
                out.truncate(n);
                return out;
            }
            Err(postcard::Error::SerializeBufferFull) if out.len() < 1 << 30 => {
                out.resize(2 * out.len(), 0);
            }
            Err(e) => panic!("a parsed or synthetic blob does not serialize: {e:?}"),
        }
    }
}
