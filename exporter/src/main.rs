//! `interaug`: the exporter's command line.
//!
//! ```text
//! interaug float <model-dir> --task generate|retarget|adapt --template NAME [--seed N] [--scale X]
//! interaug export <model-dir> -o <blob> [--traces FILE] [--int16 PREFIX,...]
//! interaug inspect <blob> [--json]
//! interaug run <blob> --task T --template NAME [--seed N | --latents F] [--scale X | --scales F] [--motion-b F] --out F
//! interaug verify <blob> --traces <traces.safetensors> [--json]
//! ```
//!
//! `float` runs one task of the float path and prints a short summary;
//! `export` calibrates, folds and quantizes a model folder into a blob;
//! `inspect` describes a blob; `verify` runs the fixed-point runtime on
//! every trace case and reports the accuracy against the float traces.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

use interaug_exporter::files::ModelDir;
use interaug_exporter::float::{FloatModel, Latents, Output};
use interaug_exporter::tensor::Clip;
use interaug_exporter::{metrics, Error};

#[derive(Parser, Debug)]
#[command(name = "interaug", version, about = "interaug model tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run one task of the f32 float path and print a summary.
    Float {
        /// A model folder (config.json, weights.safetensors, templates.safetensors).
        model_dir: PathBuf,
        /// The task to run.
        #[arg(long, value_enum)]
        task: TaskArg,
        /// The template to start from.
        #[arg(long)]
        template: String,
        /// Sampler seed of the latents (docs/SAMPLER.md); zero latents if absent.
        #[arg(long)]
        seed: Option<u64>,
        /// Uniform bone scale of B: the B_s of `retarget`, or for `adapt` the
        /// factor by which B's template is scaled about its root each frame
        /// (a stand-in for a keyframed motion). Default 1.
        #[arg(long)]
        scale: Option<f32>,
    },
    /// Calibrate, fold and quantize a model folder into a blob.
    Export {
        /// A model folder (config.json, weights.safetensors, templates.safetensors).
        model_dir: PathBuf,
        /// The blob to write.
        #[arg(short, long)]
        out: PathBuf,
        /// Calibration inputs, in the traces format (default: the folder's
        /// calibration.safetensors, whose cases are disjoint from the golden traces).
        #[arg(long)]
        traces: Option<PathBuf>,
        /// Layers (name prefixes, comma-separated, e.g. `ggru1.h,ggru2.head`)
        /// that keep 16-bit weights; `none` for all int8. Default `auto`:
        /// stgcn3, ggru*.x, ggru*.head.2, then more groups (heads, gates,
        /// MLP2) until the runtime meets the accuracy bounds on the traces
        /// with 20 % headroom.
        #[arg(long, value_delimiter = ',')]
        int16: Vec<String>,
    },
    /// Run one task of the fixed-point runtime (on the host) from a blob.
    Run {
        /// The blob.
        blob: PathBuf,
        /// The task to run.
        #[arg(long, value_enum)]
        task: TaskArg,
        /// The template to start from.
        #[arg(long)]
        template: String,
        /// Sampler seed of the latents (zero latents if neither this nor --latents).
        #[arg(long, conflicts_with = "latents")]
        seed: Option<u64>,
        /// Safetensors with `z_s` (d_z), `z_B` (J × d_h), `z_A` (J × d_h), f32.
        #[arg(long)]
        latents: Option<PathBuf>,
        /// Uniform bone scale for retarget.
        #[arg(long, conflicts_with = "scales")]
        scale: Option<f32>,
        /// Safetensors with `b_s` (J − 1 values, f32) for retarget.
        #[arg(long)]
        scales: Option<PathBuf>,
        /// Safetensors with `q_B` (T × J × 3, f32 metres) for adapt.
        #[arg(long)]
        motion_b: Option<PathBuf>,
        /// Output safetensors: `q_A`, `q_B` (T × J × 3), `b_s` (J − 1).
        #[arg(long)]
        out: PathBuf,
    },
    /// Describe a blob: format version, sizes, tensors, templates, flash, RAM.
    Inspect {
        /// The blob.
        blob: PathBuf,
        /// JSON output.
        #[arg(long)]
        json: bool,
    },
    /// Run the fixed-point runtime on every trace case and compare.
    Verify {
        /// The blob.
        blob: PathBuf,
        /// The float traces (in a model folder with config.json and templates).
        #[arg(long)]
        traces: PathBuf,
        /// JSON output.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum TaskArg {
    Generate,
    Retarget,
    Adapt,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The message already carries its source's text.
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Float {
            model_dir,
            task,
            template,
            seed,
            scale,
        } => float(&model_dir, task, &template, seed, scale),
        Command::Export {
            model_dir,
            out,
            traces,
            int16,
        } => export(&model_dir, &out, traces.as_deref(), int16),
        Command::Inspect { blob, json } => inspect(&blob, json),
        Command::Run {
            blob,
            task,
            template,
            seed,
            latents,
            scale,
            scales,
            motion_b,
            out,
        } => run_blob(RunArgs {
            blob,
            task,
            template,
            seed,
            latents,
            scale,
            scales,
            motion_b,
            out,
        }),
        Command::Verify { blob, traces, json } => verify(&blob, &traces, json),
    }
}

fn export(
    dir: &std::path::Path,
    out: &std::path::Path,
    traces: Option<&std::path::Path>,
    int16: Vec<String>,
) -> Result<(), Error> {
    use interaug_exporter::files::{Traces, CALIBRATION_FILE};
    use interaug_exporter::quant::{self, folded::Folded, Policy};
    let model = ModelDir::load(dir)?;
    let traces_path = traces.map_or_else(|| dir.join(CALIBRATION_FILE), |p| p.to_owned());
    let traces = Traces::load(&traces_path, &model.config, &model.templates)?;
    let folded = Folded::new(&model.config, &model.weights);
    let started = Instant::now();
    let ranges = quant::calibrate(&model, &folded, &traces, |i, n| {
        let w = 30;
        let done = i * w / n.max(1);
        eprint!(
            "\rcalibrating [{}{}] {i}/{n} cases",
            "#".repeat(done),
            " ".repeat(w - done)
        );
    });
    eprintln!(" ({:.1} s)", started.elapsed().as_secs_f64());
    let (q, blob) = if int16.is_empty() || int16.iter().any(|p| p == "auto") {
        let auto = quant::quantize_auto(&model, &folded, &ranges, &traces, |added, bytes, w| {
            eprintln!(
                "policy {added:<12} {bytes:>8} bytes: worst E_r {:.4} mm, max {:.4} mm, ΔE_b {:.4} mm, ΔJPD {:.4} mm, B_s {:.2e}",
                w.e_r_mm, w.max_err_mm, w.delta_e_b_mm, w.delta_jpd_mm, w.b_s_max_abs
            );
        })?;
        eprintln!("int16 layers: {}", auto.policy.int16.join(", "));
        if !quant::BOUNDS.met(&auto.report.worst, 1.0) {
            eprintln!("warning: even with these int16 layers the accuracy bounds are not met");
        }
        (auto.quantized, auto.blob)
    } else {
        let policy = if int16.iter().any(|p| p == "none") {
            Policy::all_int8()
        } else {
            Policy { int16 }
        };
        let q = quant::quantize(&model, &folded, ranges, &policy)?;
        let blob = q.to_blob()?;
        (q, blob)
    };
    print!("{}", q.table());
    // The runtime's own loader must accept what we wrote.
    interaug_exporter::host::load(&blob, out)?;
    std::fs::write(out, &blob).map_err(|source| Error::Io {
        path: out.to_owned(),
        source,
    })?;
    let s = q.sizes();
    println!(
        "wrote {} ({} bytes flash); workspace {} bytes RAM ({} i16 + {} i32 words)",
        out.display(),
        blob.len(),
        s.workspace_bytes(),
        s.workspace_i16(),
        s.workspace_i32()
    );
    Ok(())
}

struct RunArgs {
    blob: PathBuf,
    task: TaskArg,
    template: String,
    seed: Option<u64>,
    latents: Option<PathBuf>,
    scale: Option<f32>,
    scales: Option<PathBuf>,
    motion_b: Option<PathBuf>,
    out: PathBuf,
}

fn run_blob(a: RunArgs) -> Result<(), Error> {
    use interaug_exporter::float::Task;
    use interaug_exporter::host::{self, HostLatents};
    let bytes = host::read_blob(&a.blob)?;
    let model = host::load(&bytes, &a.blob)?;
    let s = model.sizes();
    let (j, d_h, d_z) = (s.joints, s.hidden, s.skeleton_latent);
    let task = match a.task {
        TaskArg::Generate => Task::Generate,
        TaskArg::Retarget => Task::Retarget,
        TaskArg::Adapt => Task::Adapt,
    };
    let latents = match (&a.latents, a.seed) {
        (Some(path), _) => {
            let mut t = host::read_f32_tensors(
                path,
                &[("z_s", &[d_z]), ("z_B", &[j, d_h]), ("z_A", &[j, d_h])],
            )?
            .into_iter()
            .map(|(_, v)| v);
            let (z_s, z_b, z_a) = (
                t.next().unwrap_or_default(),
                t.next().unwrap_or_default(),
                t.next().unwrap_or_default(),
            );
            HostLatents::Given(z_s, z_b, z_a)
        }
        (None, Some(seed)) => HostLatents::Seeded(seed),
        (None, None) => HostLatents::Zero,
    };
    let b_s = match (task, a.scale, &a.scales) {
        (Task::Retarget, _, Some(path)) => Some(
            host::read_f32_tensors(path, &[("b_s", &[j - 1])])?
                .pop()
                .map(|(_, v)| v)
                .unwrap_or_default(),
        ),
        (Task::Retarget, scale, None) => Some(vec![scale.unwrap_or(1.0); j - 1]),
        (_, None, None) => None,
        _ => {
            return Err(Error::BadInput {
                what: "--scale/--scales",
                expected: "bone scales only with --task retarget".into(),
                found: "a scale".into(),
            })
        }
    };
    let q_b = match (task, &a.motion_b) {
        (Task::Adapt, Some(path)) => {
            let (shape, v) = host::read_f32_tensors(path, &[("q_B", &[0, j, 3])])?
                .pop()
                .unwrap_or_default();
            Some(Clip::from_vec(shape.first().copied().unwrap_or(0), j, v)?)
        }
        (Task::Adapt, None) => {
            return Err(Error::BadInput {
                what: "--motion-b",
                expected: "a B motion file for --task adapt".into(),
                found: "none".into(),
            })
        }
        (_, Some(_)) => {
            return Err(Error::BadInput {
                what: "--motion-b",
                expected: "a B motion only with --task adapt".into(),
                found: "a file".into(),
            })
        }
        (_, None) => None,
    };
    let mut ws = host::workspace();
    let out = host::run(
        &model,
        &mut ws,
        task,
        &a.template,
        b_s.as_deref(),
        q_b.as_ref(),
        &latents,
    )?;
    host::write_output(&a.out, &out)?;
    println!(
        "wrote {}: q_A [{}, {j}, 3], q_B [{}, {j}, 3]{}",
        a.out.display(),
        out.q_a.frames(),
        out.q_b.frames(),
        if out.b_s.is_some() { ", b_s" } else { "" }
    );
    Ok(())
}

fn json_string<T: serde::Serialize>(v: &T) -> Result<String, Error> {
    serde_json::to_string_pretty(v).map_err(|e| Error::BadInput {
        what: "JSON output",
        expected: "serializable".into(),
        found: e.to_string(),
    })
}

fn inspect(path: &std::path::Path, json: bool) -> Result<(), Error> {
    use interaug_exporter::host;
    let bytes = host::read_blob(path)?;
    let model = host::load(&bytes, path)?;
    let r = host::inspect(&model);
    if json {
        println!("{}", json_string(&r)?);
        return Ok(());
    }
    println!(
        "{}: interaug blob, format version {}",
        path.display(),
        r.format_version
    );
    println!(
        "J = {}, d_h = {}, d_z = {}, d_c = {}, k_t = {}, strides {:?}, {} fps, positions Q{}",
        r.joints,
        r.hidden,
        r.skeleton_latent,
        r.condition,
        r.temporal_kernel,
        r.strides,
        r.fps,
        r.pos_frac
    );
    println!(
        "{:<32} {:>8} {:>12} {:>9}",
        "tensor", "dtype", "shape", "bytes"
    );
    for t in &r.tensors {
        println!(
            "{:<32} {:>8} {:>12} {:>9}",
            t.name,
            t.dtype,
            format!("{:?}", t.shape),
            t.bytes
        );
    }
    println!("templates:");
    for t in &r.templates {
        println!(
            "  {:<16} {:>5} frames {:>9} bytes",
            t.name, t.frames, t.bytes
        );
    }
    println!(
        "flash: {} bytes ({} weights, {} templates); workspace RAM: {} bytes ({} i16 + {} i32 words)",
        r.flash_bytes,
        r.weight_bytes,
        r.template_bytes,
        r.workspace_bytes,
        r.workspace_i16_words,
        r.workspace_i32_words
    );
    Ok(())
}

fn verify(path: &std::path::Path, traces: &std::path::Path, json: bool) -> Result<(), Error> {
    use interaug_exporter::files::Traces;
    use interaug_exporter::host;
    let bytes = host::read_blob(path)?;
    let model = host::load(&bytes, path)?;
    let dir = traces.parent().unwrap_or(std::path::Path::new("."));
    let md = ModelDir::load(dir)?;
    let tr = Traces::load(traces, &md.config, &md.templates)?;
    let r = host::verify(&model, &md, &tr)?;
    if json {
        println!("{}", json_string(&r)?);
        return Ok(());
    }
    println!(
        "{:<44} {:>8} {:>8} {:>10} {:>12} {:>12} {:>11}",
        "case", "task", "e_r_mm", "max_err_mm", "delta_e_b_mm", "delta_jpd_mm", "b_s_max_abs"
    );
    for c in &r.cases {
        println!(
            "{:<44} {:>8} {:>8.4} {:>10.4} {:>12.4} {:>12.4} {:>11.2e}",
            c.name, c.task, c.e_r_mm, c.max_err_mm, c.delta_e_b_mm, c.delta_jpd_mm, c.b_s_max_abs
        );
    }
    let w = &r.worst;
    println!(
        "{:<44} {:>8} {:>8.4} {:>10.4} {:>12.4} {:>12.4} {:>11.2e}",
        "worst", "", w.e_r_mm, w.max_err_mm, w.delta_e_b_mm, w.delta_jpd_mm, w.b_s_max_abs
    );
    Ok(())
}

fn float(
    dir: &std::path::Path,
    task: TaskArg,
    template: &str,
    seed: Option<u64>,
    scale: Option<f32>,
) -> Result<(), Error> {
    if task == TaskArg::Generate && scale.is_some() {
        return Err(Error::BadInput {
            what: "--scale",
            expected: "no --scale with --task generate (MLP2 chooses the skeleton)".into(),
            found: "a scale".into(),
        });
    }
    let scale = scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::BadInput {
            what: "--scale",
            expected: "a positive number".into(),
            found: scale.to_string(),
        });
    }

    let loaded = Instant::now();
    let model = ModelDir::load(dir)?;
    let config = &model.config;
    let tpl = model.templates.get(template)?;
    let float_model = FloatModel::new(config, &model.weights);
    let load_s = loaded.elapsed().as_secs_f64();

    let latents = match seed {
        Some(seed) => Latents::seeded(seed, config),
        None => Latents::zero(config),
    };
    let started = Instant::now();
    let out = match task {
        TaskArg::Generate => float_model.generate(tpl, &latents, 0)?,
        TaskArg::Retarget => {
            let b_s = vec![scale; config.bones()];
            float_model.retarget(tpl, &b_s, &latents, 0)?
        }
        TaskArg::Adapt => {
            let q_b = scale_about_root(&tpl.q_b, scale)?;
            float_model.adapt(tpl, &q_b, &latents, 0)?
        }
    };
    let run_s = started.elapsed().as_secs_f64();

    println!(
        "model {} (J = {}, d_h = {}, d_z = {}, d_c = {}), loaded in {:.3} s",
        config.name, config.joints, config.hidden, config.skeleton_latent, config.condition, load_s
    );
    println!(
        "task {:?}, template {template} ({} frames at {} fps), latents {}",
        task,
        tpl.frames(),
        config.fps,
        seed.map_or("zero".to_string(), |s| format!("seed {s}"))
    );
    println!("ran in {run_s:.3} s");
    summarize(&model, tpl, &out)
}

fn summarize(
    model: &ModelDir,
    tpl: &interaug_exporter::files::Template,
    out: &Output,
) -> Result<(), Error> {
    let parents = &model.config.parents;
    if let Some(b_s) = &out.b_s {
        let (lo, hi) = b_s
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let mean = b_s.iter().map(|&v| f64::from(v)).sum::<f64>() / b_s.len().max(1) as f64;
        println!("B_s: min {lo:.4}, mean {mean:.4}, max {hi:.4}");
        let lengths = metrics::bone_lengths(&tpl.q_b, 0, parents)?;
        let e_b = metrics::e_b(&out.q_b, parents, &lengths, b_s)?;
        println!(
            "E_b(q_b) against template lengths × B_s: {:.2} mm",
            e_b * 1e3
        );
    }
    println!(
        "E_r(q_b, template q_b): {:.2} mm",
        metrics::e_r(&out.q_b, &tpl.q_b)? * 1e3
    );
    println!(
        "E_r(q_a, template q_a): {:.2} mm",
        metrics::e_r(&out.q_a, &tpl.q_a)? * 1e3
    );
    if out.q_b.frames() == tpl.frames() {
        let jpd = metrics::jpd(
            &out.q_a,
            &out.q_b,
            &tpl.q_a,
            &tpl.q_b,
            &model.config.contact_pairs,
        )?;
        println!(
            "JPD against the template ({} contact pairs): {:.2} mm",
            model.config.contact_pairs.len(),
            jpd * 1e3
        );
    }
    let c = out.c_b.data();
    let c_mean = c.iter().map(|&v| f64::from(v)).sum::<f64>() / c.len().max(1) as f64;
    println!(
        "c_B: [{}, {}], mean {c_mean:.4}",
        out.c_b.rows(),
        out.c_b.cols()
    );
    Ok(())
}

/// `q'[t][j] = root[t] + scale · (q[t][j] − root[t])`: every bone scaled by
/// `scale`, the root trajectory kept.
fn scale_about_root(q: &Clip, scale: f32) -> Result<Clip, Error> {
    let mut data = Vec::with_capacity(q.data().len());
    for t in 0..q.frames() {
        let root = q.position(t, 0);
        for j in 0..q.joints() {
            let p = q.position(t, j);
            for k in 0..3 {
                data.push(root[k] + scale * (p[k] - root[k]));
            }
        }
    }
    Clip::from_vec(q.frames(), q.joints(), data)
}
