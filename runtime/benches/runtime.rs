//! Host benchmarks of the runtime's kernels, one G-GRU step's layers and
//! whole rollouts (divan; `cargo bench -p interaug-runtime`).
//!
//! The model is synthetic: the shapes of `cmu25-paper` (`J = 25`,
//! `d_h = d_z = 256`, `d_c = 16`, `k_t = 5`, strides `1,2,2,2,1`, the
//! default int16 policy: encoder, `x_*` and `head.2` at 16 bits) with
//! seeded random weights and one template of 148 frames (the length of the
//! fixture's longest, `pull`). Every kernel is exact integer arithmetic, so
//! the time does not depend on the values beyond the zero entries the
//! adjacency product skips (the synthetic adjacencies have the skeleton's
//! sparsity). `INTERAUG_BENCH_BLOB=<blob>` runs the rollouts on a real
//! blob instead (e.g. `interaug export fixtures/cmu25-paper -o …`).
//!
//! Compare builds with `RUSTFLAGS` (see `BENCHMARKS.md`): the default
//! x86-64 target is SSE2 only, `-C target-cpu=native` lets LLVM use AVX2 /
//! AVX-512.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use interaug_runtime::fixed::Requant;
use interaug_runtime::format::{
    self, Adjacency, Affine, Block, ConfigRecord, GGru, Linear, Mlp2, Sizes, StGcn, Template,
    Tensors, GATE_FRAC, H_FRAC, LINEAR_CHUNK,
};
use interaug_runtime::kernels::parts::dot_w8;
use interaug_runtime::kernels::{matmul_adjacency, pack_i8_row, unpack_i8_row};
use interaug_runtime::layers::linear_range;
use interaug_runtime::sampler::{mix, GAMMA};
use interaug_runtime::{Character, Latents, Model, Workspace};

fn main() {
    divan::main();
}

const J: usize = 25;
const D_H: usize = 256;
const D_Z: usize = 256;
const D_C: usize = 16;
const K_T: usize = 5;
const STRIDES: [u8; 5] = [1, 2, 2, 2, 1];
const FRAMES: usize = 148;
/// Workspace capacity (the paper's need is about 31 600 `i16` words).
const N16: usize = 1 << 16;
const N32: usize = 1 << 10;

/// A SplitMix64 stream.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GAMMA);
        mix(self.0)
    }
    /// Uniform in `[-m, m]`.
    fn int(&mut self, m: i64) -> i64 {
        (self.next() % (2 * m as u64 + 1)) as i64 - m
    }
}

/// An owned linear layer in the blob layout.
struct OwnedLinear {
    bits: u8,
    outputs: usize,
    inputs: usize,
    out_frac: u8,
    weight: Vec<u8>,
    bias: Vec<u8>,
    requant: Vec<u8>,
}

impl OwnedLinear {
    /// Random weights of `bits`, output scale so that the outputs stay in
    /// range for inputs of a few thousand LSB.
    fn random(rng: &mut Rng, bits: u8, outputs: usize, inputs: usize, out_frac: u8) -> Self {
        let mut weight = Vec::new();
        for _ in 0..outputs {
            if bits == 16 {
                for _ in 0..inputs {
                    weight.extend_from_slice(&(rng.int(20_000) as i16).to_le_bytes());
                }
            } else {
                let row: Vec<i8> = (0..inputs).map(|_| rng.int(100) as i8).collect();
                let mut packed = vec![0u8; inputs];
                pack_i8_row(&row, &mut packed);
                weight.extend_from_slice(&packed);
            }
        }
        let w_max = if bits == 16 { 20_000.0 } else { 100.0 };
        let scale = 4096.0 / (w_max * 3000.0 * (inputs as f64).sqrt());
        let rq = Requant::from_f64(scale).expect("a representable scale");
        let mut requant = Vec::new();
        let mut bias = Vec::new();
        for _ in 0..outputs {
            requant.extend_from_slice(&rq.multiplier.to_le_bytes());
            requant.push(rq.shift as u8);
            bias.extend_from_slice(&(rng.int(1 << 16) as i32).to_le_bytes());
        }
        Self {
            bits,
            outputs,
            inputs,
            out_frac,
            weight,
            bias,
            requant,
        }
    }

    fn record(&self) -> Linear<'_> {
        Linear {
            bits: self.bits,
            outputs: self.outputs as u16,
            inputs: self.inputs as u16,
            out_frac: self.out_frac,
            weight: &self.weight,
            bias: &self.bias,
            requant: &self.requant,
        }
    }
}

/// The skeleton of the CMU fixtures (25 joints).
const PARENTS: [u8; J] = [
    0xFF, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 13, 17, 18, 19, 13, 21, 22, 23,
];

/// A normalised skeleton adjacency (self loops and bones) at `frac` bits.
fn adjacency(frac: u8) -> Vec<u8> {
    let mut a = [[0i16; J]; J];
    let one = 1i16 << (frac - 2);
    for (j, &p) in PARENTS.iter().enumerate() {
        a[j][j] = one;
        if p != 0xFF {
            a[j][usize::from(p)] = one;
            a[usize::from(p)][j] = one;
        }
    }
    a.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
}

struct OwnedGGru {
    x: [OwnedLinear; 3],
    h: [OwnedLinear; 3],
    head: [OwnedLinear; 3],
    adjacency: Vec<u8>,
    cond_frac: u8,
}

impl OwnedGGru {
    fn random(rng: &mut Rng, d_in: usize, cond_frac: u8) -> Self {
        let gate =
            |rng: &mut Rng, bits, inputs| OwnedLinear::random(rng, bits, D_H, inputs, GATE_FRAC);
        Self {
            x: [
                gate(rng, 16, d_in),
                gate(rng, 16, d_in),
                gate(rng, 16, d_in),
            ],
            h: [gate(rng, 8, D_H), gate(rng, 8, D_H), gate(rng, 8, D_H)],
            head: [
                OwnedLinear::random(rng, 8, D_H, D_H, 11),
                OwnedLinear::random(rng, 8, D_H, D_H, 11),
                OwnedLinear::random(rng, 16, 3, D_H, 15),
            ],
            adjacency: adjacency(14),
            cond_frac,
        }
    }

    fn record(&self) -> GGru<'_> {
        GGru {
            cond_frac: self.cond_frac,
            delta_frac: 15,
            g_frac: 12,
            adjacency: Adjacency {
                frac: 14,
                values: &self.adjacency,
            },
            x: [self.x[0].record(), self.x[1].record(), self.x[2].record()],
            h: [self.h[0].record(), self.h[1].record(), self.h[2].record()],
            head: [
                self.head[0].record(),
                self.head[1].record(),
                self.head[2].record(),
            ],
        }
    }
}

/// The synthetic paper-shaped blob.
fn synthetic_blob() -> Vec<u8> {
    let mut rng = Rng(0x1A06);
    let mlp = [
        OwnedLinear::random(&mut rng, 8, 128, D_Z, 12),
        OwnedLinear::random(&mut rng, 8, 64, 128, 12),
        OwnedLinear::random(&mut rng, 8, 32, 64, 12),
        OwnedLinear::random(&mut rng, 8, J - 1, 32, 14),
    ];
    let g1 = OwnedGGru::random(&mut rng, 10, 14);
    let g2 = OwnedGGru::random(&mut rng, D_C + 9, 11);
    let blocks_l: Vec<(OwnedLinear, OwnedLinear)> = (0..STRIDES.len())
        .map(|b| {
            let c_in = if b == 0 { 3 } else { D_C };
            (
                OwnedLinear::random(&mut rng, 16, D_C, 2 * c_in, 11),
                OwnedLinear::random(&mut rng, 16, D_C, K_T * D_C, 11),
            )
        })
        .collect();
    let mult: Vec<u8> = (0..D_C).flat_map(|_| (3i32 << 14).to_le_bytes()).collect();
    let offset: Vec<u8> = (0..D_C).flat_map(|_| (1i32 << 20).to_le_bytes()).collect();
    let enc_adj = adjacency(14);
    let mut rng_t = Rng(7);
    let tpl: Vec<u8> = (0..FRAMES * J * 3)
        .flat_map(|_| (rng_t.int(12_000) as i16).to_le_bytes())
        .collect();
    let mut blocks = heapless::Vec::new();
    for (b, (graph, tconv)) in blocks_l.iter().enumerate() {
        let ax_frac = if b == 0 { 13 } else { 11 };
        let block = Block {
            ax_frac,
            graph: graph.record(),
            bn1: Affine {
                shift: 16,
                out_frac: 11,
                mult: &mult,
                offset: &offset,
            },
            tconv: tconv.record(),
        };
        assert!(blocks.push(block).is_ok());
    }
    let mut templates = heapless::Vec::new();
    let template = Template {
        name: "synthetic",
        frames: FRAMES as u32,
        q_a: &tpl,
        q_b: &tpl,
    };
    assert!(templates.push(template).is_ok());
    let tensors = Tensors {
        mlp2: Mlp2 {
            in_frac: H_FRAC,
            layers: [
                mlp[0].record(),
                mlp[1].record(),
                mlp[2].record(),
                mlp[3].record(),
            ],
        },
        ggru1: g1.record(),
        ggru2: g2.record(),
        stgcn3: StGcn {
            adjacency: Adjacency {
                frac: 14,
                values: &enc_adj,
            },
            blocks,
        },
        templates,
    };
    let sizes = Sizes {
        joints: J,
        hidden: D_H,
        skeleton_latent: D_Z,
        condition: D_C,
        kernel: K_T,
        blocks: STRIDES.len(),
    };
    let config = ConfigRecord {
        joints: J as u16,
        hidden: D_H as u16,
        skeleton_latent: D_Z as u16,
        condition: D_C as u16,
        temporal_kernel: K_T as u8,
        fps: 30.0,
        pos_frac: 13,
        parents: &PARENTS,
        strides: &STRIDES,
        contact_pairs: &[24, 24],
        templates: 1,
        workspace_bytes: sizes.workspace_bytes() as u32,
        zero_bone_scale: interaug_runtime::format::ZERO_BONE_ONE,
    };
    let mut out = vec![0u8; 4 << 20];
    let n = format::write(&config, &tensors, &mut out).expect("the blob fits");
    out.truncate(n);
    out
}

/// The blob of `INTERAUG_BENCH_BLOB`, or the synthetic one.
fn blob() -> Vec<u8> {
    match std::env::var_os("INTERAUG_BENCH_BLOB") {
        Some(p) => std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.to_string_lossy())),
        None => synthetic_blob(),
    }
}

fn inputs(rng: &mut Rng, n: usize) -> Vec<i16> {
    (0..n).map(|_| rng.int(4000) as i16).collect()
}

/// One weight row widened (the `i8` unpack, `d_in = 256`).
#[divan::bench]
fn unpack_row_256(bencher: divan::Bencher) {
    let mut rng = Rng(1);
    let packed: Vec<u8> = (0..D_H).map(|_| rng.next() as u8).collect();
    let mut out = vec![0i16; D_H];
    bencher.bench_local(|| unpack_i8_row(divan::black_box(&packed), &mut out));
}

/// One exact `i8`-weight dot product of 256 terms.
#[divan::bench]
fn dot_256(bencher: divan::Bencher) {
    let mut rng = Rng(2);
    let w: Vec<i16> = (0..D_H).map(|_| rng.int(127) as i16).collect();
    let x = inputs(&mut rng, D_H);
    bencher.bench_local(|| dot_w8(divan::black_box(&w), divan::black_box(&x)));
}

/// `G = A·H` of one step (`[25, 25] · [25, 256]`, skeleton sparsity).
#[divan::bench]
fn adjacency_25x256(bencher: divan::Bencher) {
    let mut rng = Rng(3);
    let a: Vec<i16> = adjacency(14)
        .chunks(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect();
    let h = inputs(&mut rng, J * D_H);
    let mut out = vec![0i16; J * D_H];
    bencher.bench_local(|| matmul_adjacency(&a, J, divan::black_box(&h), 14, &mut out));
}

/// The layers of one G-GRU step, each over all 25 joints: `i8` gates and
/// head layers (`256 → 256`, by chunks of 16 outputs as the step runs
/// them), the `i16` input gates (`d_in = 10` and `25`).
#[divan::bench(args = ["i8 256->256", "i16 10->256", "i16 25->256"])]
fn layer(bencher: divan::Bencher, shape: &str) {
    let mut rng = Rng(4);
    let (bits, d_in) = match shape {
        "i8 256->256" => (8, D_H),
        "i16 10->256" => (16, 10),
        _ => (16, D_C + 9),
    };
    let l = OwnedLinear::random(&mut rng, bits, D_H, d_in, GATE_FRAC);
    let x = inputs(&mut rng, J * d_in);
    let mut tile = vec![0i16; J * LINEAR_CHUNK];
    let mut scratch = vec![0i16; LINEAR_CHUNK * D_H];
    bencher
        .counter(divan::counter::ItemsCount::new(J * D_H * d_in))
        .bench_local(|| {
            let rec = l.record();
            for o0 in (0..D_H).step_by(LINEAR_CHUNK) {
                linear_range(
                    &rec,
                    divan::black_box(&x),
                    J,
                    o0,
                    LINEAR_CHUNK,
                    false,
                    &mut tile,
                    LINEAR_CHUNK,
                    &mut scratch,
                );
            }
        });
}

type BenchModel<'a> = Model<'a, N16, N32>;

/// A whole retargeting (G-GRU1 → ST-GCN3 → G-GRU2) of the template,
/// `B_s = 1.2`, zero latents; the frames go to a sink that only counts.
#[divan::bench(sample_count = 10, sample_size = 1)]
fn retarget(bencher: divan::Bencher) {
    let bytes = blob();
    let model = BenchModel::from_blob(&bytes).expect("the bench blob loads");
    let mut ws = Box::new(Workspace::<N16, N32>::new());
    let frac = model.tensors().ggru1.cond_frac;
    let b_s = vec![(1.2 * f64::from(1u32 << frac)) as i16; model.sizes().joints - 1];
    let template = longest(&model);
    bencher.bench_local(|| {
        let mut n = 0u32;
        let mut sink = |_: Character, _: u32, _: &[i16]| n += 1;
        model
            .retarget(&mut ws, template, &b_s, frac, Latents::Zero, &mut sink)
            .expect("valid inputs");
        n
    });
}

/// A whole generation (MLP2 → G-GRU1 → ST-GCN3 → G-GRU2) from seeded
/// latents.
#[divan::bench(sample_count = 10, sample_size = 1)]
fn generate(bencher: divan::Bencher) {
    let bytes = blob();
    let model = BenchModel::from_blob(&bytes).expect("the bench blob loads");
    let mut ws = Box::new(Workspace::<N16, N32>::new());
    let template = longest(&model);
    bencher.bench_local(|| {
        let mut n = 0u32;
        let mut sink = |_: Character, _: u32, _: &[i16]| n += 1;
        model
            .generate(&mut ws, template, Latents::Seeded(7), &mut sink)
            .expect("valid inputs");
        n
    });
}

/// The index of the longest template.
fn longest(model: &BenchModel<'_>) -> usize {
    let n = model.tensors().templates.len();
    (0..n)
        .max_by_key(|&i| model.template(i).map_or(0, |t| t.frames))
        .unwrap_or(0)
}
