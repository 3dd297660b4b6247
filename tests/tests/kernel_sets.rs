//! The runtime's kernel sets on real models: every set this CPU runs
//! (`interaug_runtime::kernels::KernelSet`: the portable kernels always,
//! AVX2 and AVX-512 VNNI where the CPU has them) is forced in turn and
//! runs the three tasks on `cmu25-small` (the default export and an
//! all-int8 one, whose layers take other kernels) and `cmu25-paper`
//! (`d_h = 256`); every set must give the same bits. The default build
//! picks the best set at run time, so without this test the portable
//! kernels would go untested on an AVX2 machine; `quantized.rs`' integer
//! snapshot pins the default set's bits, so this pins every set's.
//!
//! Forcing a set is global to the process (`kernels::force`), so this file
//! is a test binary of its own with a single test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use interaug_exporter::files::{Calibration, ModelDir, CALIBRATION_FILE};
use interaug_exporter::host::{self, HostModel};
use interaug_exporter::quant::{self, folded::Folded, Policy};
use interaug_runtime::format::{crc32, read_i16};
use interaug_runtime::kernels::{self, KernelSet};
use interaug_runtime::{Character, FrameSink, FrameSource, Latents};
use interaug_tests::fixtures_dir;

/// Everything a task emitted, in order.
#[derive(Default, PartialEq, Eq)]
struct Out(Vec<i16>);

impl FrameSink for Out {
    fn frame(&mut self, who: Character, t: u32, frame: &[i16]) {
        self.0.push(if who == Character::A { -1 } else { -2 });
        self.0.push(t as i16);
        self.0.extend_from_slice(frame);
    }
    fn bone_scales(&mut self, b_s: &[i16], frac: u8) {
        self.0.push(i16::from(frac));
        self.0.extend_from_slice(b_s);
    }
    fn condition(&mut self, c_b: &[i16], frac: u8) {
        self.0.push(i16::from(frac));
        self.0.extend_from_slice(c_b);
    }
}

impl Out {
    fn crc(&self) -> u32 {
        let bytes: Vec<u8> = self.0.iter().flat_map(|v| v.to_le_bytes()).collect();
        crc32(&bytes)
    }
}

/// A template's B frames as the motion to adapt to.
struct Motion<'a> {
    q: &'a [u8],
    frames: u32,
}

impl FrameSource for Motion<'_> {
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

/// `cmu25-small` with the automatic int16 policy of `interaug export` and
/// all-int8, and `cmu25-paper` with the default int16 layers (if its
/// calibration file is there).
fn blobs() -> Vec<(&'static str, Vec<u8>)> {
    let root = fixtures_dir();
    let export = |name: &str, cases: usize, policy: Option<Policy>| -> Vec<u8> {
        let path = root.join(name);
        let dir = ModelDir::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut cal = Calibration::load(&path.join(CALIBRATION_FILE), &dir.config, &dir.templates)
            .unwrap_or_else(|e| panic!("{e}"));
        cal.cases.truncate(cases);
        let folded = Folded::new(&dir.config, &dir.weights);
        let ranges = quant::calibrate(&dir, &folded, &cal, |_, _| {});
        match policy {
            None => {
                quant::quantize_auto(&dir, &folded, &ranges, &cal, |_, _, _| {})
                    .unwrap_or_else(|e| panic!("{e}"))
                    .blob
            }
            Some(p) => quant::quantize(&dir, &folded, ranges, &p)
                .and_then(|q| q.to_blob())
                .unwrap_or_else(|e| panic!("{e}")),
        }
    };
    // A few calibration cases are enough: the blobs need not be the
    // shipped exports, only run every kind of layer.
    let mut v = vec![
        ("cmu25-small", export("cmu25-small", 8, None)),
        (
            "cmu25-small int8",
            export("cmu25-small", 8, Some(Policy::all_int8())),
        ),
    ];
    if root.join("cmu25-paper").join(CALIBRATION_FILE).is_file() {
        v.push((
            "cmu25-paper",
            export("cmu25-paper", 4, Some(Policy::default_int16())),
        ));
    }
    v
}

/// Generation, retargeting and adaptation on one model.
fn run_tasks(model: &HostModel<'_>) -> Vec<Out> {
    let mut ws = host::workspace();
    let s = model.sizes();
    let tpl = |n: &str| model.template_index(n).unwrap();
    let mut outs = Vec::new();
    let mut out = Out::default();
    model
        .generate(&mut ws, tpl("pull"), Latents::Seeded(133), &mut out)
        .unwrap();
    outs.push(out);
    let frac = model.tensors().ggru1.cond_frac;
    let b_s = vec![host::to_fixed(1.2, frac); s.joints - 1];
    let mut out = Out::default();
    model
        .retarget(
            &mut ws,
            tpl("handshake"),
            &b_s,
            frac,
            Latents::Seeded(7),
            &mut out,
        )
        .unwrap();
    outs.push(out);
    let src = model.template(tpl("pull")).unwrap();
    let mut motion = Motion {
        q: src.q_b,
        frames: src.frames,
    };
    let mut out = Out::default();
    model
        .adapt(
            &mut ws,
            tpl("highfive"),
            &mut motion,
            Latents::Zero,
            &mut out,
        )
        .unwrap();
    outs.push(out);
    outs
}

#[test]
fn every_kernel_set_gives_the_same_bits() {
    let default = kernels::active();
    let sets: Vec<KernelSet> = KernelSet::X86_64
        .into_iter()
        .chain([default])
        .filter(|&s| kernels::supported(s))
        .fold(Vec::new(), |mut v, s| {
            if !v.contains(&s) {
                v.push(s);
            }
            v
        });
    println!("default kernel set {default}; testing {sets:?}");
    if cfg!(target_arch = "x86_64") {
        assert!(sets.contains(&KernelSet::Portable), "{sets:?}");
    }
    for (name, blob) in blobs() {
        let model = HostModel::from_blob(&blob).unwrap();
        let mut first: Option<(KernelSet, Vec<Out>)> = None;
        for &set in &sets {
            assert!(kernels::force(Some(set)), "{set}");
            let outs = run_tasks(&model);
            assert_eq!(kernels::active(), set);
            let crcs: Vec<String> = outs.iter().map(|o| format!("{:#010x}", o.crc())).collect();
            println!("{name}, {set}: output CRCs {crcs:?}");
            match &first {
                None => first = Some((set, outs)),
                Some((set0, outs0)) => {
                    for (k, (a, b)) in outs.iter().zip(outs0).enumerate() {
                        assert!(
                            a == b,
                            "{name}: task {k} differs between kernel sets {set} and {set0}"
                        );
                    }
                }
            }
        }
    }
    assert!(kernels::force(None));
    assert_eq!(kernels::active(), default);
}
