//! `interaug-hostbench`: times one retargeting (G-GRU1 → ST-GCN3 → G-GRU2)
//! of the fixed-point runtime from a blob, and of the Rust `f32` path from
//! the model folder, in this process, and prints the times as JSON.
//!
//! ```text
//! interaug-hostbench --blob B --model-dir D [--template pull] [--scale 1.2] [--runs 9] [--float-runs N] [--label L] [--kernels SET]
//! ```
//!
//! The runtime picks its kernel set itself (`interaug_runtime::kernels`:
//! at run time in a default x86-64 build); `--kernels portable` (or
//! `avx2`, `avx512-vnni`) forces one, to time it beside the others in one
//! build. The JSON names the set that ran.
//!
//! Only the task call is timed: the blob and the weights are read and
//! checked before, one untimed call of each path comes first (as the
//! PyTorch side of `bench/host_vs_pytorch.py` has), and the outputs go to a
//! sink that folds them into a CRC-32 (printed, so two builds can be
//! checked for the same bits).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use interaug_exporter::files::ModelDir;
use interaug_exporter::float::{FloatModel, Latents as FloatLatents};
use interaug_exporter::host::{self, HostModel};
use interaug_runtime::format::crc32;
use interaug_runtime::kernels::{self, KernelSet};
use interaug_runtime::{Character, Latents};

struct Args {
    blob: PathBuf,
    model_dir: PathBuf,
    template: String,
    scale: f32,
    runs: usize,
    float_runs: Option<usize>,
    label: String,
    kernels: Option<KernelSet>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        blob: PathBuf::new(),
        model_dir: PathBuf::new(),
        template: "pull".into(),
        scale: 1.2,
        runs: 9,
        float_runs: None,
        label: String::new(),
        kernels: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or_else(|| format!("{k} needs a value"));
        match k.as_str() {
            "--blob" => a.blob = v()?.into(),
            "--model-dir" => a.model_dir = v()?.into(),
            "--template" => a.template = v()?,
            "--scale" => a.scale = v()?.parse().map_err(|e| format!("--scale: {e}"))?,
            "--runs" => a.runs = v()?.parse().map_err(|e| format!("--runs: {e}"))?,
            "--float-runs" => {
                a.float_runs = Some(v()?.parse().map_err(|e| format!("--float-runs: {e}"))?)
            }
            "--label" => a.label = v()?,
            "--kernels" => {
                let name = v()?;
                let set = KernelSet::X86_64
                    .into_iter()
                    .find(|s| s.name() == name)
                    .ok_or_else(|| format!("--kernels: no x86-64 kernel set {name}"))?;
                a.kernels = Some(set);
            }
            _ => return Err(format!("unknown argument {k}")),
        }
    }
    if a.blob.as_os_str().is_empty() || a.model_dir.as_os_str().is_empty() {
        return Err("usage: interaug-hostbench --blob B --model-dir D [--template T] [--scale S] [--runs N] [--float-runs N] [--label L] [--kernels SET]".into());
    }
    if a.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    Ok(a)
}

/// This thread's CPU time in ms (Linux `/proc/thread-self/schedstat`,
/// nanoseconds on the CPU), or `None` elsewhere: unlike wall-clock time it
/// does not count the time other processes of a shared machine held the
/// core.
fn thread_cpu_ms() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns / 1e6)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The SIMD features this binary was compiled for.
fn features() -> Vec<&'static str> {
    let mut f = Vec::new();
    if cfg!(target_feature = "sse2") {
        f.push("sse2");
    }
    if cfg!(target_feature = "sse4.1") {
        f.push("sse4.1");
    }
    if cfg!(target_feature = "avx2") {
        f.push("avx2");
    }
    if cfg!(target_feature = "avx512bw") {
        f.push("avx512bw");
    }
    if cfg!(target_feature = "avx512vnni") {
        f.push("avx512vnni");
    }
    f
}

fn run(a: &Args) -> Result<serde_json::Value, String> {
    if let Some(set) = a.kernels {
        if !kernels::force(Some(set)) {
            return Err(format!("--kernels: this CPU does not run {set}"));
        }
    }
    let bytes = host::read_blob(&a.blob).map_err(|e| e.to_string())?;
    let model: HostModel<'_> = host::load(&bytes, &a.blob).map_err(|e| e.to_string())?;
    let index = model
        .template_index(&a.template)
        .ok_or_else(|| format!("no template {}", a.template))?;
    let frames = model.template(index).map_or(0, |t| t.frames);
    let sizes = model.sizes();
    let frac = model.tensors().ggru1.cond_frac;
    let b_s = vec![host::to_fixed(a.scale, frac); sizes.joints - 1];
    let mut ws = host::workspace();
    let mut fixed_ms = Vec::new();
    let mut fixed_cpu_ms = Vec::new();
    let mut digest = 0u32;
    // One untimed run first, as the PyTorch side has (bench/host_vs_pytorch.py):
    // the first call of a process pays its page faults and cold caches.
    model
        .retarget(
            &mut ws,
            index,
            &b_s,
            frac,
            Latents::Zero,
            &mut |_: Character, _: u32, _: &[i16]| {},
        )
        .map_err(|e| e.to_string())?;
    for _ in 0..a.runs {
        let mut bytes_out: Vec<u8> = Vec::with_capacity(2 * 6 * sizes.joints * frames as usize);
        let mut sink = |_: Character, _: u32, f: &[i16]| {
            bytes_out.extend(f.iter().flat_map(|v| v.to_le_bytes()));
        };
        let cpu = thread_cpu_ms();
        let t = Instant::now();
        model
            .retarget(&mut ws, index, &b_s, frac, Latents::Zero, &mut sink)
            .map_err(|e| e.to_string())?;
        fixed_ms.push(t.elapsed().as_secs_f64() * 1e3);
        if let (Some(c0), Some(c1)) = (cpu, thread_cpu_ms()) {
            fixed_cpu_ms.push(c1 - c0);
        }
        digest = crc32(&bytes_out);
    }

    let dir = ModelDir::load(&a.model_dir).map_err(|e| e.to_string())?;
    let float = FloatModel::new(&dir.config, &dir.weights);
    let tpl = dir.templates.get(&a.template).map_err(|e| e.to_string())?;
    let b_s_f = vec![a.scale; dir.config.joints - 1];
    let lat = FloatLatents::zero(&dir.config);
    let mut float_ms = Vec::new();
    let float_runs = a.float_runs.unwrap_or(a.runs.div_ceil(3));
    if float_runs > 0 {
        // Untimed, as above.
        let out = float
            .retarget(tpl, &b_s_f, &lat, 0)
            .map_err(|e| e.to_string())?;
        std::hint::black_box(out);
    }
    for _ in 0..float_runs {
        let t = Instant::now();
        let out = float
            .retarget(tpl, &b_s_f, &lat, 0)
            .map_err(|e| e.to_string())?;
        float_ms.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(out);
    }
    Ok(serde_json::json!({
        "label": a.label,
        "features": features(),
        "kernels": kernels::active().name(),
        "template": a.template,
        "frames": frames,
        "scale": a.scale,
        "joints": sizes.joints,
        "hidden": sizes.hidden,
        "workspace_bytes": sizes.workspace_bytes(),
        "flash_bytes": bytes.len(),
        "output_crc32": format!("{digest:#010x}"),
        "fixed_ms": fixed_ms,
        "fixed_median_ms": median(&fixed_ms),
        "fixed_min_ms": fixed_ms.iter().copied().fold(f64::INFINITY, f64::min),
        "fixed_cpu_ms": fixed_cpu_ms,
        "fixed_cpu_min_ms": fixed_cpu_ms.iter().copied().fold(f64::INFINITY, f64::min),
        "float_ms": float_ms,
        "float_median_ms": if float_ms.is_empty() { f64::NAN } else { median(&float_ms) },
    }))
}

fn main() -> ExitCode {
    match parse().and_then(|a| run(&a)) {
        Ok(v) => {
            println!("{v}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
