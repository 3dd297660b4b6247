//! Determinism of the fixed-point runtime on the host: the same blob,
//! latents and inputs give the same bits
//!
//! - on repeated runs, on fresh workspaces and in one reused workspace;
//! - in a workspace reused after any other task, template, scale or seed
//!   of the same model (no state leaks between rollouts);
//! - in a workspace left full of another model's values: `cmu25-paper`'s
//!   (other sizes, so every region lands on unrelated data) and a *filler*
//!   model with the small model's sizes whose every layer outputs `0x5A5A`
//!   (so every word the small model uses holds junk before it runs);
//! - on concurrent runs in two threads (the runtime's one global, the
//!   x86-64 kernel set in force, changes the speed and never the bits:
//!   `kernel_sets.rs`);
//! - for an all-int8 export too (`interaug export --int16 none`), whose
//!   kernels take other code paths than the default blob's.
//!
//! `Workspace::new()` zeroes the arena and its words are private, so "a
//! workspace filled with garbage" is made by running a model that writes
//! garbage. Across hosts the runtime is integer-only with explicit
//! little-endian decoding; `quantized.rs` pins one output CRC
//! (`integer_output_snapshot`) so a host that computes other bits fails
//! there, and the firmware digests compare host and target. The test
//! `output_crcs` prints the CRC of every case here for comparing hosts by
//! hand.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::sync::OnceLock;

use interaug_exporter::files::{Calibration, ModelDir, CALIBRATION_FILE};
use interaug_exporter::host::{self, HostModel, HostWorkspace};
use interaug_exporter::quant::{self, folded::Folded, Policy};
use interaug_runtime::format::{self, crc32, read_i16, ConfigRecord, Linear, Sizes, Tensors};
use interaug_runtime::{Character, FrameSink, FrameSource, Latents, Model, Workspace};
use interaug_tests::fixtures_dir;

/// The blobs of this file.
struct Blobs {
    /// cmu25-small as `interaug export` writes it (calibration, automatic
    /// int16 policy).
    small: Vec<u8>,
    /// cmu25-small with every layer int8 (same calibration).
    small_int8: Vec<u8>,
    /// cmu25-paper, calibrated on a few cases (its sizes are what matter).
    paper: Option<Vec<u8>>,
    /// The small model's sizes, every layer's output `0x5A5A`.
    filler: Vec<u8>,
}

fn blobs() -> &'static Blobs {
    static CELL: OnceLock<Blobs> = OnceLock::new();
    CELL.get_or_init(|| {
        let root = fixtures_dir();
        let (small, small_int8) = export_small(&root.join("cmu25-small"));
        let paper_dir = root.join("cmu25-paper");
        let paper = paper_dir
            .join(CALIBRATION_FILE)
            .is_file()
            .then(|| export_cheap(&paper_dir));
        let filler = filler(&small);
        Blobs {
            small,
            small_int8,
            paper,
            filler,
        }
    })
}

fn calibration(dir: &ModelDir, path: &Path, cases: usize) -> Calibration {
    let mut t = Calibration::load(&path.join(CALIBRATION_FILE), &dir.config, &dir.templates)
        .unwrap_or_else(|e| panic!("{e}"));
    t.cases.truncate(cases);
    t
}

fn export_small(path: &Path) -> (Vec<u8>, Vec<u8>) {
    let dir = ModelDir::load(path).unwrap_or_else(|e| panic!("{e}"));
    let cal = calibration(&dir, path, usize::MAX);
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(&dir, &folded, &cal, |_, _| {});
    let auto = quant::quantize_auto(&dir, &folded, &ranges, &cal, |_, _, _| {})
        .unwrap_or_else(|e| panic!("{e}"));
    let int8 = quant::quantize(&dir, &folded, ranges, &Policy::all_int8())
        .and_then(|q| q.to_blob())
        .unwrap_or_else(|e| panic!("{e}"));
    (auto.blob, int8)
}

fn export_cheap(path: &Path) -> Vec<u8> {
    let dir = ModelDir::load(path).unwrap_or_else(|e| panic!("{e}"));
    let cal = calibration(&dir, path, 4);
    let folded = Folded::new(&dir.config, &dir.weights);
    let ranges = quant::calibrate(&dir, &folded, &cal, |_, _| {});
    quant::quantize(&dir, &folded, ranges, &Policy::default_int16())
        .and_then(|q| q.to_blob())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The junk value the filler model writes.
const JUNK: i16 = 0x5A5A;

/// A blob with `blob`'s sizes whose every linear layer has zero weights,
/// an identity requantization and bias `JUNK` (so outputs `JUNK`), whose
/// adjacencies and templates are all `JUNK` and whose BN1 outputs `JUNK`.
fn filler(blob: &[u8]) -> Vec<u8> {
    let (config, tensors) = format::parse(blob).unwrap();
    struct Owned {
        w: Vec<u8>,
        b: Vec<u8>,
        rq: Vec<u8>,
    }
    let owned = |l: &Linear<'_>| Owned {
        w: vec![0; l.weight.len()],
        b: (0..l.outputs)
            .flat_map(|_| i32::from(JUNK).to_le_bytes())
            .collect(),
        rq: (0..l.outputs)
            .flat_map(|_| {
                let mut e = (1i32 << 30).to_le_bytes().to_vec();
                e.push(-1i8 as u8);
                e
            })
            .collect(),
    };
    let junk16 = |n: usize| -> Vec<u8> { (0..n / 2).flat_map(|_| JUNK.to_le_bytes()).collect() };
    fn rec<'o>(o: &'o Owned, l: &Linear<'_>) -> Linear<'o> {
        Linear {
            weight: &o.w,
            bias: &o.b,
            requant: &o.rq,
            ..*l
        }
    }
    let t = &tensors;
    let mlp: Vec<Owned> = t.mlp2.layers.iter().map(owned).collect();
    let g1: Vec<Owned> = t
        .ggru1
        .x
        .iter()
        .chain(&t.ggru1.h)
        .chain(&t.ggru1.head)
        .map(owned)
        .collect();
    let g2: Vec<Owned> = t
        .ggru2
        .x
        .iter()
        .chain(&t.ggru2.h)
        .chain(&t.ggru2.head)
        .map(owned)
        .collect();
    let blocks: Vec<(Owned, Owned)> = t
        .stgcn3
        .blocks
        .iter()
        .map(|b| (owned(&b.graph), owned(&b.tconv)))
        .collect();
    let bn_mult: Vec<u8> = vec![0; t.stgcn3.blocks[0].bn1.mult.len()];
    let bn_offsets: Vec<Vec<u8>> = t
        .stgcn3
        .blocks
        .iter()
        .map(|b| {
            let v = i64::from(JUNK) << b.bn1.shift;
            let v = i32::try_from(v).unwrap_or(i32::MAX);
            (0..b.bn1.offset.len() / 4)
                .flat_map(|_| v.to_le_bytes())
                .collect()
        })
        .collect();
    let adj = junk16(t.ggru1.adjacency.values.len());
    let tpl: Vec<(Vec<u8>, Vec<u8>)> = t
        .templates
        .iter()
        .map(|tp| (junk16(tp.q_a.len()), junk16(tp.q_b.len())))
        .collect();

    let mut f: Tensors<'_> = tensors.clone();
    for (i, l) in f.mlp2.layers.iter_mut().enumerate() {
        *l = rec(&mlp[i], l);
    }
    for (g, o) in [(&mut f.ggru1, &g1), (&mut f.ggru2, &g2)] {
        g.adjacency.values = &adj;
        for (i, l) in
            g.x.iter_mut()
                .chain(g.h.iter_mut())
                .chain(g.head.iter_mut())
                .enumerate()
        {
            *l = rec(&o[i], l);
        }
    }
    f.stgcn3.adjacency.values = &adj;
    for (i, b) in f.stgcn3.blocks.iter_mut().enumerate() {
        b.graph = rec(&blocks[i].0, &b.graph);
        b.tconv = rec(&blocks[i].1, &b.tconv);
        b.bn1.mult = &bn_mult;
        b.bn1.offset = &bn_offsets[i];
    }
    for (i, tp) in f.templates.iter_mut().enumerate() {
        tp.q_a = &tpl[i].0;
        tp.q_b = &tpl[i].1;
    }
    write(&config, &f)
}

fn write(config: &ConfigRecord<'_>, tensors: &Tensors<'_>) -> Vec<u8> {
    let mut out = vec![0u8; 1 << 21];
    let n = format::write(config, tensors, &mut out).unwrap();
    out.truncate(n);
    out
}

/// Everything a task emitted, bit for bit.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
struct Out {
    b_s: Vec<i16>,
    b_s_frac: u8,
    c_b: Vec<i16>,
    c_b_frac: u8,
    a: Vec<i16>,
    b: Vec<i16>,
    frames: [u32; 2],
}

impl Out {
    /// CRC-32 of every emitted value (i16 LE, in emission order by kind).
    fn crc(&self) -> u32 {
        let bytes: Vec<u8> = [&self.b_s, &self.c_b, &self.b, &self.a]
            .into_iter()
            .flat_map(|v| v.iter().flat_map(|x| x.to_le_bytes()))
            .collect();
        crc32(&bytes)
    }

    /// Where two outputs first differ (for a readable failure).
    fn first_difference(&self, other: &Out) -> String {
        for (name, x, y) in [
            ("B_s", &self.b_s, &other.b_s),
            ("c_B", &self.c_b, &other.c_b),
            ("B", &self.b, &other.b),
            ("A", &self.a, &other.a),
        ] {
            if x != y {
                let i = x
                    .iter()
                    .zip(y)
                    .position(|(p, q)| p != q)
                    .unwrap_or(x.len().min(y.len()));
                return format!(
                    "{name} differs first at value {i} ({:?} vs {:?}; lengths {} and {})",
                    x.get(i),
                    y.get(i),
                    x.len(),
                    y.len()
                );
            }
        }
        format!("frames {:?} vs {:?}", self.frames, other.frames)
    }
}

impl FrameSink for Out {
    fn frame(&mut self, who: Character, _t: u32, frame: &[i16]) {
        match who {
            Character::A => {
                self.a.extend_from_slice(frame);
                self.frames[0] += 1;
            }
            Character::B => {
                self.b.extend_from_slice(frame);
                self.frames[1] += 1;
            }
        }
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.b_s = b_s.to_vec();
        self.b_s_frac = frac;
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.c_b = c_b.to_vec();
        self.c_b_frac = frac;
    }
}

/// B's motion for adaptation: another template's B frames.
struct TemplateMotion<'a> {
    q: &'a [u8],
    frames: u32,
}

impl FrameSource for TemplateMotion<'_> {
    fn frames(&self) -> u32 {
        self.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let n = out.len();
        for (i, v) in out.iter_mut().enumerate() {
            *v = read_i16(self.q, t as usize * n + i);
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Task {
    Generate,
    /// Uniform bone scale.
    Retarget(f32),
    /// B's motion: this template's B frames.
    Adapt(&'static str),
}

#[derive(Clone, Copy, Debug)]
enum Lat {
    Zero,
    Seeded(u64),
    /// A fixed pattern through `Latents::Given`.
    Given,
}

#[derive(Clone, Copy, Debug)]
struct Case {
    task: Task,
    template: &'static str,
    latents: Lat,
}

const CASES: [Case; 6] = [
    Case {
        task: Task::Generate,
        template: "pull",
        latents: Lat::Seeded(133),
    },
    Case {
        task: Task::Generate,
        template: "highfive",
        latents: Lat::Zero,
    },
    Case {
        task: Task::Retarget(1.2),
        template: "handshake",
        latents: Lat::Seeded(7),
    },
    Case {
        task: Task::Retarget(0.8),
        template: "stumble",
        latents: Lat::Given,
    },
    Case {
        task: Task::Adapt("handshake"),
        template: "pull",
        latents: Lat::Seeded(3),
    },
    Case {
        task: Task::Adapt("pull"),
        template: "highfive",
        latents: Lat::Zero,
    },
];

fn run<const N16: usize, const N32: usize>(
    model: &Model<'_, N16, N32>,
    ws: &mut Workspace<N16, N32>,
    case: Case,
) -> Out {
    let s = model.sizes();
    let tpl = model
        .template_index(case.template)
        .unwrap_or_else(|| panic!("no template {}", case.template));
    let pattern = |n: usize, k: i32| -> Vec<i16> {
        (0..n as i32)
            .map(|i| ((i * k) % 8191 - 4095) as i16)
            .collect()
    };
    let given = (
        pattern(s.skeleton_latent, 37),
        pattern(s.joints * s.hidden, 53),
        pattern(s.joints * s.hidden, 71),
    );
    let latents = match case.latents {
        Lat::Zero => Latents::Zero,
        Lat::Seeded(seed) => Latents::Seeded(seed),
        Lat::Given => Latents::Given {
            z_s: &given.0,
            z_b: &given.1,
            z_a: &given.2,
        },
    };
    let mut out = Out::default();
    match case.task {
        Task::Generate => model.generate(ws, tpl, latents, &mut out).unwrap(),
        Task::Retarget(scale) => {
            let frac = model.tensors().ggru1.cond_frac;
            let b_s = vec![host::to_fixed(scale, frac); s.joints - 1];
            model
                .retarget(ws, tpl, &b_s, frac, latents, &mut out)
                .unwrap()
        }
        Task::Adapt(source) => {
            let src = model
                .template(model.template_index(source).unwrap())
                .unwrap();
            let mut motion = TemplateMotion {
                q: src.q_b,
                frames: src.frames,
            };
            model
                .adapt(ws, tpl, &mut motion, latents, &mut out)
                .unwrap()
        }
    }
    assert!(out.frames[0] > 0 && out.frames[1] > 0, "{case:?}");
    out
}

fn fresh(model: &HostModel<'_>, case: Case) -> Out {
    run(model, &mut host::workspace(), case)
}

fn assert_same(got: &Out, want: &Out, what: &str) {
    assert!(got == want, "{what}: {}", got.first_difference(want));
}

fn small() -> HostModel<'static> {
    HostModel::from_blob(&blobs().small).unwrap()
}

#[test]
fn repeated_runs_give_the_same_bits() {
    let m = small();
    let mut reused = host::workspace();
    for case in CASES {
        let first = fresh(&m, case);
        assert_same(
            &fresh(&m, case),
            &first,
            &format!("{case:?}, second fresh run"),
        );
        for i in 0..2 {
            let again = run(&m, &mut reused, case);
            assert_same(
                &again,
                &first,
                &format!("{case:?}, run {i} in one workspace"),
            );
        }
    }
}

/// Every ordered pair of different cases: the second in the workspace the
/// first left behind gives the bits of the second on a fresh workspace.
#[test]
fn a_workspace_reused_after_another_task_gives_the_same_bits() {
    let m = small();
    let reference: Vec<Out> = CASES.iter().map(|&c| fresh(&m, c)).collect();
    for (i, &before) in CASES.iter().enumerate() {
        for (k, &case) in CASES.iter().enumerate() {
            if i == k {
                continue;
            }
            let mut ws = host::workspace();
            run(&m, &mut ws, before);
            assert_same(
                &run(&m, &mut ws, case),
                &reference[k],
                &format!("{case:?} after {before:?}"),
            );
        }
    }
}

/// A workspace holding another model's values: the paper model (other
/// sizes: every region of the small model lands on unrelated data) and the
/// filler (same sizes: every word holds `0x5A5A`-derived junk).
#[test]
fn another_models_leftovers_do_not_change_the_bits() {
    let b = blobs();
    let m = small();
    let filler = HostModel::from_blob(&b.filler).unwrap();
    // The filler really writes junk: every value of A's frames is the
    // template's JUNK plus Δ = JUNK in the position format.
    let junk = fresh(&filler, CASES[0]);
    assert!(
        junk.a[0] >= JUNK && junk.a.iter().all(|&v| v == junk.a[0]),
        "filler output {:?}",
        &junk.a[..6]
    );
    let paper = b.paper.as_ref().map(|p| HostModel::from_blob(p).unwrap());
    for case in CASES {
        let want = fresh(&m, case);
        let mut ws = host::workspace();
        for other in CASES {
            run(&filler, &mut ws, other);
            assert_same(
                &run(&m, &mut ws, case),
                &want,
                &format!("{case:?} after the filler's {other:?}"),
            );
        }
        if let Some(p) = &paper {
            let mut ws = host::workspace();
            run(p, &mut ws, CASES[1]);
            assert_same(
                &run(&m, &mut ws, case),
                &want,
                &format!("{case:?} after cmu25-paper"),
            );
        }
    }
    // And the other way round: the paper model after the small one.
    if let Some(p) = &paper {
        let case = CASES[5];
        let want = fresh(p, case);
        let mut ws = host::workspace();
        run(&m, &mut ws, CASES[0]);
        run(&filler, &mut ws, CASES[2]);
        assert_same(
            &run(p, &mut ws, case),
            &want,
            "cmu25-paper after cmu25-small and the filler",
        );
    }
}

/// The all-int8 blob takes the int8 kernels for every layer (the default
/// blob keeps `ggru*.x`, `head.2` and the encoder at 16 bits).
#[test]
fn an_all_int8_blob_is_deterministic_too() {
    let b = blobs();
    let m = HostModel::from_blob(&b.small_int8).unwrap();
    assert!(m.tensors().ggru1.x.iter().all(|l| l.bits == 8));
    let filler = HostModel::from_blob(&b.filler).unwrap();
    for (i, &case) in CASES.iter().enumerate() {
        let want = fresh(&m, case);
        let mut ws = host::workspace();
        run(&m, &mut ws, CASES[(i + 1) % CASES.len()]);
        assert_same(
            &run(&m, &mut ws, case),
            &want,
            &format!("int8: {case:?} after another case"),
        );
        run(&filler, &mut ws, case);
        assert_same(
            &run(&m, &mut ws, case),
            &want,
            &format!("int8: {case:?} after the filler"),
        );
    }
}

/// Two threads, each with its own workspace, at the same time.
/// The host workspace has room for the G-GRU input layers' kept partial
/// sums (`Sizes::x_sums_i32`, which the whole-clip rollouts use on x86-64),
/// a workspace of exactly the model's own words has none: every task gives
/// the same bits in both.
#[test]
fn kept_input_sums_change_no_bits() {
    const S: Sizes = Sizes::CMU25_SMALL;
    const N16: usize = S.workspace_i16();
    const N32: usize = S.workspace_i32();
    assert!(host::HOST_I32 >= N32 + S.x_sums_i32());
    let exact = Model::<N16, N32>::from_blob(&blobs().small).unwrap();
    let host = small();
    let mut ws = Box::new(Workspace::<N16, N32>::new());
    for case in CASES {
        let what = format!("{case:?}: exact workspace against the host's");
        assert_same(&run(&exact, &mut ws, case), &fresh(&host, case), &what);
    }
}

#[test]
fn concurrent_runs_agree() {
    let m = small();
    let want: Vec<Out> = CASES.iter().map(|&c| fresh(&m, c)).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|k| {
                let m = &m;
                s.spawn(move || {
                    let mut ws = host::workspace();
                    (0..CASES.len())
                        .map(|i| run(m, &mut ws, CASES[(i + k) % CASES.len()]))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for (k, h) in handles.into_iter().enumerate() {
            for (i, got) in h.join().unwrap().iter().enumerate() {
                let c = (i + k) % CASES.len();
                assert_same(got, &want[c], &format!("thread {k}, {:?}", CASES[c]));
            }
        }
    });
}

/// Prints the CRC-32 of each case's outputs, for comparing hosts.
#[test]
fn output_crcs() {
    let b = blobs();
    let m = small();
    println!(
        "cmu25-small blob: {} bytes, payload CRC {:#010x}",
        b.small.len(),
        m.header().crc
    );
    for case in CASES {
        let out = fresh(&m, case);
        println!(
            "  {:#010x}  {} A + {} B frames  {case:?}",
            out.crc(),
            out.frames[0],
            out.frames[1]
        );
    }
}

/// B's motion with every third word left unwritten by the source.
struct PartialMotion<'a>(TemplateMotion<'a>);

impl FrameSource for PartialMotion<'_> {
    fn frames(&self) -> u32 {
        self.0.frames
    }
    fn read(&mut self, t: u32, out: &mut [i16]) {
        let n = out.len();
        for (i, v) in out.iter_mut().enumerate().filter(|(i, _)| i % 3 != 2) {
            *v = read_i16(self.0.q, t as usize * n + i);
        }
    }
}

/// `adapt` zeroes the frame buffer before each `FrameSource::read`: a
/// source that skips words gives the same bits on a fresh workspace and on
/// one a generation just dirtied, and the skipped words read as zero.
#[test]
fn adapt_partial_source_reads_zeros() {
    let model = small();
    let tpl = model.template_index("highfive").unwrap();
    let src = model
        .template(model.template_index("pull").unwrap())
        .unwrap();
    let adapt = |ws: &mut HostWorkspace| {
        let mut motion = PartialMotion(TemplateMotion {
            q: src.q_b,
            frames: src.frames,
        });
        let mut out = Out::default();
        model
            .adapt(ws, tpl, &mut motion, Latents::Seeded(5), &mut out)
            .unwrap();
        out
    };
    let clean = adapt(&mut host::workspace());
    let mut ws = host::workspace();
    run(&model, &mut ws, CASES[0]);
    assert_same(&adapt(&mut ws), &clean, "partial source after a generation");
    // The emitted B frames are the source's, with zeros where it skipped.
    let j3 = 3 * model.sizes().joints;
    let b = &clean.b;
    assert_eq!(b.len(), src.frames as usize * j3);
    for (i, &v) in b.iter().enumerate() {
        let want = if i % 3 == 2 { 0 } else { read_i16(src.q_b, i) };
        assert_eq!(v, want, "B word {i}");
    }
}
