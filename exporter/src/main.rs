//! `interaug`: the exporter's command line.
//!
//! ```text
//! interaug demo [--model DIR] [--out DIR] [--template NAME] [--scales X,Y] [--seed N]
//! interaug float <model-dir> --task generate|retarget|adapt --template NAME [--seed N] [--scale X]
//! interaug export <model-dir> -o <blob> [--traces FILE] [--int16 PREFIX,... | --profile small-flash]
//! interaug inspect <blob> [--json]
//! interaug run <blob> --task T --template NAME [--seed N | --latents F] [--scale X | --scales F] [--motion-b F] [--out F] [--csv F] [--npy DIR] [--c3d F] [--bvh DIR]
//! interaug verify <blob> --traces <traces.safetensors> [--json]
//! interaug augment <blob> --spec spec.toml --out DIR [--format F,...] [--float DIR] [--jobs N] [--shard K/N]
//! interaug augment merge DIR... --out DIR
//! ```
//!
//! `demo` exports the shipped model, runs all three tasks on the float path
//! and the fixed-point runtime, prints how they compare and writes
//! renderings and motion files; `float` runs one task of the float path and
//! prints a short summary; `export` calibrates, folds and quantizes a model
//! folder into a blob; `inspect` describes a blob; `run` runs one task of
//! the runtime and writes the motion; `verify` runs the runtime on every
//! trace case and reports the accuracy against the float traces; `augment`
//! runs many variations from a spec on every core (docs/AUGMENT.md).
//!
//! Each command's body is one function below; `main` only dispatches.

/// What a command prints goes through `say!`, never `println!`, which
/// panics when standard output fails. A reader that stops early (`interaug
/// inspect blob | head`) closes the pipe: from then on the text is dropped,
/// the command finishes its work (its files are written as usual) and exits
/// as it would have. Any other failure (a full disk behind `> file`) drops
/// the text too, and once the command is done it exits 1 naming the error,
/// so a script never takes a cut-off listing for a whole one.
/// `say!(inline ...)` prints without the newline.
macro_rules! say {
    () => { say(format_args!(""), true) };
    (inline $($arg:tt)*) => { say(format_args!($($arg)*), false) };
    ($($arg:tt)*) => { say(format_args!($($arg)*), true) };
}

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

use interaug_exporter::bone_scales::{TemplateBones, ZeroBoneRule};
use interaug_exporter::files::ModelDir;
use interaug_exporter::float::{FloatModel, Latents, Output};
use interaug_exporter::progress::Progress;
use interaug_exporter::safe_write::{self, OutputSet};
use interaug_exporter::{metrics, Error};

/// The model `interaug demo` uses without `--model`.
const DEMO_MODEL: &str = "fixtures/cmu25-small";
/// The folder `interaug demo` writes to without `--out`.
const DEMO_OUT: &str = "target/demo";

#[derive(Parser, Debug)]
#[command(
    name = "interaug",
    version,
    about = "interaug model tools: export a model into a blob, run and check the fixed-point runtime",
    after_help = "Example (from a fresh clone, no flags):\n  cargo run --release -p interaug-exporter -- demo\n\nEvery command has --help with an example."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Export the shipped model, run all three tasks in float and fixed
    /// point, print the comparison and write renderings and motions.
    #[command(
        after_help = "Examples:\n  interaug demo\n  interaug demo --template stumble --scales 0.75,1.25 --out target/demo-stumble\n\nWrites into --out: the blob, report.json (the table's numbers), error_over_time.png and, per case, animation.gif, contact_sheet.png and {fixed,float}/{motion.csv,motion.c3d,q_A.npy,q_B.npy,b_s.npy,A.bvh,B.bvh} (docs/MOTION_FORMATS.md; the BVH files as `run --bvh` writes them)."
    )]
    Demo {
        /// The model folder [default: fixtures/cmu25-small, from the current
        /// folder or the source tree].
        #[arg(long)]
        model: Option<PathBuf>,
        /// The output folder (created).
        #[arg(long, default_value = DEMO_OUT)]
        out: PathBuf,
        /// The template to run.
        #[arg(long, default_value = "handshake")]
        template: String,
        /// B's uniform scales for retargeting and adaptation, within the
        /// exported blob's bone-scale range.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "0.8,1.2",
            allow_hyphen_values = true
        )]
        scales: Vec<f32>,
        /// The sampler seed of the generation case.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// GIF: draw every N-th frame (1: all, at the model's frame rate).
        #[arg(long, default_value_t = 1)]
        gif_step: usize,
    },
    /// Run one task of the f32 float path and print a summary.
    #[command(
        after_help = "Example:\n  interaug float fixtures/cmu25-small --task retarget --template pull --scale 1.2"
    )]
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
        /// Uniform bone scale of B: for `retarget` the B_s of every bone with
        /// length (zero-length bones, where a joint sits on its parent, get
        /// what the model was trained with: 1, or their parent joint's scale
        /// where its config says `"zero_bone_scale": "parent"`), or for `adapt`
        /// the factor by which B's template
        /// is scaled about its root each frame (a stand-in for a keyframed
        /// motion). Default 1; within the bone-scale range of the blob this
        /// model folder exports to (from its calibration.safetensors).
        #[arg(long, allow_negative_numbers = true)]
        scale: Option<f32>,
    },
    /// Calibrate, fold and quantize a model folder into a blob.
    #[command(
        after_help = "Examples:\n  interaug export fixtures/cmu25-small -o target/cmu25-small.postcard\n  interaug export fixtures/cmu25-paper -o target/paper-int8.postcard --int16 none\n  interaug export fixtures/cmu25-paper -o target/paper-small.postcard --profile small-flash"
    )]
    Export {
        /// A model folder (config.json, weights.safetensors, templates.safetensors).
        model_dir: PathBuf,
        /// The blob to write.
        #[arg(short, long)]
        out: PathBuf,
        /// Calibration inputs, in the traces format; only the cases' inputs are
        /// read (default: the folder's calibration.safetensors, whose cases are
        /// disjoint from the golden traces).
        #[arg(long)]
        traces: Option<PathBuf>,
        /// Layers (name prefixes, comma-separated, e.g. `ggru1.h,ggru2.head`)
        /// that keep 16-bit weights; `none` for all int8. Default `auto`:
        /// stgcn3, ggru*.x, ggru*.head.2, then more groups (heads, gates,
        /// MLP2) until the runtime meets the accuracy bounds on the calibration
        /// cases (against the float path) with 20 % headroom, B_s also over 256
        /// sampled skeletons.
        #[arg(long, value_delimiter = ',')]
        int16: Vec<String>,
        /// `default` (the int16 policy above, int8 elsewhere) or
        /// `small-flash`: a smaller blob (docs/QUANT.md; `cmu25-paper` in
        /// ≤ 660 KB) with packed int4 weights in the recurrent gates, held
        /// to looser bounds (E_r ≤ 1 mm, max ≤ 5 mm); not with --int16.
        #[arg(long, value_enum, default_value_t = ProfileArg::Default)]
        profile: ProfileArg,
    },
    /// Run one task of the fixed-point runtime (on the host) from a blob.
    #[command(
        after_help = "Examples:\n  interaug run target/cmu25-small.postcard --task retarget --template pull --scale 1.2 --out motion.safetensors\n  interaug run target/cmu25-small.postcard --task generate --template handshake --seed 3 --csv motion.csv --config fixtures/cmu25-small/config.json --npy motion/\n\nAt least one of --out, --csv, --npy, --c3d, --bvh. Positions are f32 metres, y up (C3D: millimetres; BVH: the CMU source files' units, 0.0564 m); docs/MOTION_FORMATS.md."
    )]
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
        /// Uniform bone scale for retarget: every bone with length gets it;
        /// zero-length bones (a joint on its parent) get what the model was
        /// trained with (1, or their parent joint's scale: `inspect` says).
        /// Within the blob's bone-scale range (`inspect`; an error names it).
        #[arg(long, conflicts_with = "scales", allow_negative_numbers = true)]
        scale: Option<f32>,
        /// Safetensors with `b_s` (J − 1 values, f32) for retarget; its
        /// zero-length bones must be what the model was trained with, 1 or
        /// their parent joint's scale (an error names any that is not).
        #[arg(long)]
        scales: Option<PathBuf>,
        /// B's motion for adapt (T × J × 3, T ≥ 1, f32 metres, within the
        /// blob's position range): a safetensors file with `q_B`, a `.npy`
        /// file, a CSV in interaug's layout (B's rows), or a folder with
        /// `q_B.npy` (docs/MOTION_FORMATS.md).
        #[arg(long)]
        motion_b: Option<PathBuf>,
        /// Output safetensors: `q_A`, `q_B` (T × J × 3), `b_s` (J − 1).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Output CSV: one row per character and frame (`character,frame,time_s`,
        /// then x,y,z of each joint).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Output folder for NumPy files: `q_A.npy`, `q_B.npy` (T × J × 3)
        /// and `b_s.npy` (J − 1), f32.
        #[arg(long)]
        npy: Option<PathBuf>,
        /// Output C3D: A's and B's joints as labelled points (`A_Hips`, …),
        /// float, millimetres, y up.
        #[arg(long)]
        c3d: Option<PathBuf>,
        /// Output folder for BVH files: `A.bvh` and `B.bvh`, each character's
        /// skeleton (A's template's, B's × B_s) with joint rotations fitted to
        /// the output's bone directions, in the CMU source units (0.0564 m).
        #[arg(long)]
        bvh: Option<PathBuf>,
        /// A model's config.json, to name the CSV columns, C3D points and BVH
        /// joints by joint (`Hips.x`, …); without it they are `j0.x`, ….
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Describe a blob: format version, sizes, tensors, templates, flash, RAM.
    #[command(after_help = "Example:\n  interaug inspect target/cmu25-small.postcard --json")]
    Inspect {
        /// The blob.
        blob: PathBuf,
        /// JSON output.
        #[arg(long)]
        json: bool,
    },
    /// Run many variations of the templates from a spec (templates × scales
    /// × single-bone changes × seeds, or A adapted to given B motions ×
    /// seeds) on every core, write each motion and a manifest.json;
    /// resumable, shardable over machines (docs/AUGMENT.md).
    #[command(
        after_help = "Examples:\n  interaug augment target/small.postcard --templates all --scale-range 0.75:1.25:0.05 --seeds 1..4 --out aug\n  interaug augment target/small.postcard --spec spec.toml --config fixtures/cmu25-small/config.json --format npy,csv --out aug\n  interaug augment target/small.postcard --spec spec.toml --shard 2/8 --out aug/shard-2\n  interaug augment target/small.postcard --task adapt --motion-b pull=b/pull-tall.npy,b/pull-keyed.csv --seeds zero,1..4 --out aug-adapt\n  interaug augment merge aug/shard-0 aug/shard-1 --out aug/all\n\nRerunning the same command resumes: finished motions are skipped. docs/AUGMENT.md has the spec format and the manifest."
    )]
    Augment(AugmentArgs),
    /// Run the fixed-point runtime on every trace case, compare with the
    /// float traces and check the accuracy bounds (exit status 1 if one is
    /// missed).
    #[command(
        after_help = "Examples:\n  interaug verify target/cmu25-small.postcard --traces fixtures/cmu25-small/traces.safetensors\n  interaug verify target/cmu25-small.postcard --traces fixtures/cmu25-small/traces.safetensors --max-e-r 0.2 --json\n\nThe bounds are checked on the worst case; defaults are those of docs/QUANT.md."
    )]
    Verify {
        /// The blob.
        blob: PathBuf,
        /// The float traces (in a model folder with config.json and templates).
        #[arg(long)]
        traces: PathBuf,
        /// JSON output.
        #[arg(long)]
        json: bool,
        /// Bound on the mean joint error E_r, mm.
        #[arg(long, default_value_t = interaug_exporter::quant::BOUNDS.e_r_mm)]
        max_e_r: f64,
        /// Bound on the largest joint error, mm.
        #[arg(long, default_value_t = interaug_exporter::quant::BOUNDS.max_err_mm)]
        max_err: f64,
        /// Bound on |ΔE_b|, mm.
        #[arg(long, default_value_t = interaug_exporter::quant::BOUNDS.delta_e_b_mm)]
        max_delta_e_b: f64,
        /// Bound on |ΔJPD|, mm.
        #[arg(long, default_value_t = interaug_exporter::quant::BOUNDS.delta_jpd_mm)]
        max_delta_jpd: f64,
        /// Bound on the largest B_s difference (absolute).
        #[arg(long, default_value_t = interaug_exporter::quant::BOUNDS.b_s_max_abs)]
        max_b_s: f64,
    },
}

/// `interaug augment`'s options (docs/AUGMENT.md).
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct AugmentArgs {
    #[command(subcommand)]
    merge: Option<AugmentCommand>,
    /// The blob (`interaug export`).
    #[arg(required = true)]
    blob: Option<PathBuf>,
    /// The spec, TOML or JSON (docs/AUGMENT.md); the flags below replace
    /// its fields, or make a spec without it.
    #[arg(long)]
    spec: Option<PathBuf>,
    /// The output folder: new, empty, or this command's earlier output
    /// (resumed).
    #[arg(long, required_unless_present = "list")]
    out: Option<PathBuf>,
    /// Motion file formats, comma-separated: safetensors, npy, csv, c3d, bvh.
    #[arg(long, value_delimiter = ',', default_value = "safetensors")]
    format: Vec<String>,
    /// Run the f32 float path of this model folder instead of the
    /// fixed-point runtime (the blob still sets the ranges and the templates'
    /// names).
    #[arg(long)]
    float: Option<PathBuf>,
    /// A model's config.json: joint names for bones by name and the CSV/C3D
    /// labels (with --float, that folder's).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Worker threads [default: every core].
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only shard K of N (0-based K): the motions whose index % N == K.
    #[arg(long, conflicts_with = "shard_from_env")]
    shard: Option<String>,
    /// Run shard K of N, K from JOB_COMPLETION_INDEX (Kubernetes Indexed
    /// Job) or SLURM_ARRAY_TASK_ID (Slurm job array).
    #[arg(long, value_name = "N")]
    shard_from_env: Option<usize>,
    /// Print the shard's motions (index, name, spec line) and exit.
    #[arg(long)]
    list: bool,
    /// Remove --out's lock even if its holder may still run: only when that
    /// run is known to be gone (a lock of a run that is gone from this host,
    /// or whose heartbeat stopped 10 min ago, is taken over without it;
    /// docs/AUGMENT.md, "One run per folder").
    #[arg(long)]
    break_lock: bool,
    /// The task: retarget (default), generate, or adapt (with --motion-b or
    /// the spec's `[motion_b]`).
    #[arg(long)]
    task: Option<String>,
    /// Adapt: B motions of a template, TEMPLATE=FILE[,FILE…] (.safetensors
    /// with q_B, .npy, interaug's .csv, or a folder with q_B.npy; from the
    /// current folder); repeatable, replaces the spec's `[motion_b]`.
    #[arg(long)]
    motion_b: Vec<String>,
    /// Templates, comma-separated, or `all`.
    #[arg(long, value_delimiter = ',')]
    templates: Vec<String>,
    /// B's uniform scales, comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    scales: Vec<String>,
    /// A range of uniform scales, lo:hi:step (hi included when on the grid);
    /// repeatable, added to --scales.
    #[arg(long, allow_hyphen_values = true)]
    scale_range: Vec<String>,
    /// A single-bone change, NAME=F1,F2 (or lo:hi:step): the bone ending at
    /// joint NAME (or bone index) × each factor on top of the uniform scale;
    /// repeatable.
    #[arg(long, allow_hyphen_values = true)]
    bone: Vec<String>,
    /// With --bone: leave out the motions with no bone changed.
    #[arg(long)]
    no_unchanged: bool,
    /// Sampler seeds, comma-separated: N, A..B (both included), zero [default: zero latents].
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<String>,
}

#[derive(Subcommand, Debug)]
enum AugmentCommand {
    /// Join the output folders of all shards of one run into one folder
    /// (refuses duplicates, gaps, or shards of different runs).
    #[command(
        after_help = "Example:\n  interaug augment merge aug/shard-0 aug/shard-1 aug/shard-2 --out aug/all"
    )]
    Merge {
        /// The shards' output folders, in any order.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The merged folder (new or empty).
        #[arg(long)]
        out: PathBuf,
        /// Remove --out's lock even if its holder may still run (only when
        /// that run is known to be gone; docs/AUGMENT.md, "One run per
        /// folder").
        #[arg(long)]
        break_lock: bool,
    },
}

/// `export --profile`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ProfileArg {
    /// The int16 policy of `--int16` (automatic by default), int8 elsewhere.
    Default,
    /// `quant::Policy::small_flash`: int4 recurrent gates, int8 heads.
    SmallFlash,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum TaskArg {
    Generate,
    Retarget,
    Adapt,
}

impl TaskArg {
    fn task(self) -> interaug_exporter::float::Task {
        use interaug_exporter::float::Task;
        match self {
            TaskArg::Generate => Task::Generate,
            TaskArg::Retarget => Task::Retarget,
            TaskArg::Adapt => Task::Adapt,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => match stdout_error() {
            None => ExitCode::SUCCESS,
            Some(e) => {
                eprintln!("error: writing to standard output: {e}");
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            // The message already carries its source's text.
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The first error writing to standard output other than a closed pipe.
static STDOUT_ERROR: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);
/// Set once writing to standard output failed: nothing more is written.
static STDOUT_CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// The body of [`say!`].
fn say(args: std::fmt::Arguments<'_>, newline: bool) {
    use std::io::Write;
    use std::sync::atomic::Ordering;
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    let r = out
        .write_fmt(args)
        .and_then(|()| {
            if newline {
                out.write_all(b"\n")
            } else {
                Ok(())
            }
        })
        .and_then(|()| out.flush());
    if let Err(e) = r {
        STDOUT_CLOSED.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            let mut first = STDOUT_ERROR.lock().unwrap_or_else(|p| p.into_inner());
            first.get_or_insert_with(|| e.to_string());
        }
    }
}

fn stdout_error() -> Option<String> {
    STDOUT_ERROR
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone()
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Demo {
            model,
            out,
            template,
            scales,
            seed,
            gif_step,
        } => demo(model, out, template, scales, seed, gif_step),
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
            profile,
        } => export(&model_dir, &out, traces.as_deref(), &int16, profile),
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
            csv,
            npy,
            c3d,
            bvh,
            config,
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
            csv,
            npy,
            c3d,
            bvh,
            config,
        }),
        Command::Augment(a) => augment(a),
        Command::Verify {
            blob,
            traces,
            json,
            max_e_r,
            max_err,
            max_delta_e_b,
            max_delta_jpd,
            max_b_s,
        } => verify(
            &blob,
            &traces,
            json,
            interaug_exporter::quant::Bounds {
                e_r_mm: max_e_r,
                max_err_mm: max_err,
                delta_e_b_mm: max_delta_e_b,
                delta_jpd_mm: max_delta_jpd,
                b_s_max_abs: max_b_s,
            },
        ),
    }
}

fn augment(a: AugmentArgs) -> Result<(), Error> {
    use interaug_exporter::augment::{self, spec, Format, Shard, SpecInput};
    if let Some(AugmentCommand::Merge {
        dirs,
        out,
        break_lock,
    }) = a.merge
    {
        let s = augment::merge(&dirs, &out, break_lock)?;
        say!(
            "merged {} shards: {} motions, {} files into {}",
            s.shards,
            s.motions,
            s.files,
            out.display()
        );
        say!("wrote {}", s.manifest.display());
        return Ok(());
    }
    let Some(blob) = a.blob else {
        return Err(Error::Spec {
            input: "augment".into(),
            reason: "a blob is needed".into(),
        });
    };
    // `--list` writes nothing.
    let out = a.out.unwrap_or_default();
    let mut spec = match &a.spec {
        Some(path) => SpecInput::load(path)?,
        None => SpecInput::default(),
    };
    let flags = !a.templates.is_empty()
        || !a.scales.is_empty()
        || !a.scale_range.is_empty()
        || !a.bone.is_empty()
        || !a.seeds.is_empty()
        || a.task.is_some()
        || !a.motion_b.is_empty()
        || a.no_unchanged;
    if let Some(t) = &a.task {
        spec.task = Some(spec::task(t, "--task")?);
    }
    if !a.templates.is_empty() {
        spec.templates = Some(a.templates.clone());
    }
    if !a.scales.is_empty() || !a.scale_range.is_empty() {
        let text = |v: &[String]| {
            v.iter()
                .map(|s| spec::Item::Text(s.clone()))
                .collect::<Vec<_>>()
        };
        let mut items = text(&a.scales);
        items.extend(text(&a.scale_range));
        spec.scales = Some(items);
    }
    if !a.bone.is_empty() {
        spec.bones = Some(
            a.bone
                .iter()
                .map(|b| spec::bone_shorthand(b))
                .collect::<Result<_, _>>()?,
        );
    }
    if a.no_unchanged {
        spec.unchanged = Some(false);
    }
    if !a.motion_b.is_empty() {
        let mut all = Vec::new();
        for m in &a.motion_b {
            all.extend(spec::motion_b_shorthand(m)?);
        }
        spec.motion_b = Some(all);
    }
    if !a.seeds.is_empty() {
        spec.seeds = Some(
            a.seeds
                .iter()
                .map(|s| spec::Item::Text(s.clone()))
                .collect(),
        );
    }
    let spec_input = match (&a.spec, flags) {
        (Some(p), false) => p.display().to_string(),
        (Some(p), true) => format!("{} with the command line's flags", p.display()),
        (None, _) => "the command line".to_owned(),
    };
    let shard = match (&a.shard, a.shard_from_env) {
        (Some(s), _) => Shard::parse(s)?,
        (None, Some(n)) => Shard::from_env(n, |v| std::env::var(v).ok())?,
        (None, None) => Shard::ALL,
    };
    let jobs = match a.jobs {
        Some(0) => {
            return Err(Error::BadInput {
                what: "--jobs",
                expected: "at least 1".into(),
                found: "0".into(),
            })
        }
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    let formats = a
        .format
        .iter()
        .map(|f| Format::parse(f))
        .collect::<Result<Vec<_>, _>>()?;
    let o = augment::Options {
        blob,
        spec,
        spec_input,
        spec_file: a.spec.clone(),
        out,
        formats,
        float: a.float,
        config: a.config,
        jobs,
        shard,
        progress: true,
        break_lock: a.break_lock,
    };
    if a.list {
        let plan = augment::plan(&o)?;
        for m in &plan.motions {
            say!("{}\t{}\t{}", m.index, m.name, m.line);
        }
        say!(
            "{} motions in shard {shard} of the spec's {}",
            plan.motions.len(),
            plan.spec.count()
        );
        return Ok(());
    }
    let s = augment::run(&o)?;
    say!(
        "augment: {} motions in the spec, {} in shard {shard}; {} already done, {} run on {} {}",
        s.total,
        s.in_shard,
        s.skipped,
        s.ran,
        s.jobs,
        if s.jobs == 1 { "thread" } else { "threads" }
    );
    if s.ran > 0 {
        say!(
            "{} motions in {:.2} s: {:.2} motions/s",
            s.ran,
            s.seconds,
            s.ran as f64 / s.seconds.max(1e-9)
        );
    }
    say!("wrote {}", s.manifest.display());
    Ok(())
}

/// `--model`, or the shipped default from the current folder or, failing
/// that, from the source tree this binary was built from.
fn demo_model(model: Option<PathBuf>) -> Result<PathBuf, Error> {
    if let Some(m) = model {
        return Ok(m);
    }
    let here = PathBuf::from(DEMO_MODEL);
    let source = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(DEMO_MODEL);
    [here, source]
        .into_iter()
        .find(|p| p.join(interaug_exporter::files::CONFIG_FILE).is_file())
        .map(|p| {
            if p.is_relative() {
                p
            } else {
                std::fs::canonicalize(&p).unwrap_or(p)
            }
        })
        .ok_or_else(|| Error::BadInput {
            what: "--model",
            expected: format!(
                "a model folder ({DEMO_MODEL} in the current folder or in the source tree at {})",
                env!("CARGO_MANIFEST_DIR")
            ),
            found: "none there".into(),
        })
}

fn demo(
    model: Option<PathBuf>,
    out: PathBuf,
    template: String,
    scales: Vec<f32>,
    seed: u64,
    gif_step: usize,
) -> Result<(), Error> {
    use interaug_exporter::demo;
    let model_dir = demo_model(model)?;
    let shown = |v: &[f32]| {
        v.iter()
            .map(|s| format!("{s:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    say!(
        "interaug demo: model {}, template {template}, B scales {}, generation seed {seed}",
        model_dir.display(),
        shown(&scales)
    );
    say!(
        "output folder: {}",
        std::path::absolute(&out)
            .unwrap_or_else(|_| out.clone())
            .display()
    );
    say!(
        "fixed-point kernels: {}",
        interaug_runtime::kernels::active()
    );
    let r = demo::run(&demo::Options {
        model_dir,
        out_dir: out,
        template,
        scales,
        seed,
        gif_step,
        progress: true,
    })?;
    say!(
        "exported {}: {} bytes flash, {} bytes workspace RAM; 16-bit layers: {}",
        r.blob.display(),
        r.flash_bytes,
        r.workspace_bytes,
        r.int16.join(", ")
    );
    if let Some((n, w)) = &r.golden {
        say!(
            "golden traces ({n} cases, fixed point against float): worst E_r {:.3} mm, max joint error {:.3} mm, ΔE_b {:.3} mm, ΔJPD {:.3} mm, B_s {:.1e}",
            w.e_r_mm, w.max_err_mm, w.delta_e_b_mm, w.delta_jpd_mm, w.b_s_max_abs
        );
    }
    say!();
    say!(inline "{}", demo::table(&r));
    say!();
    say!("E_r A, E_r B, max: fixed point against float, mean and largest joint position difference (mm).");
    say!("E_b B: B's bone lengths against the template's × B_s (mm). JPD: contact-pair distances against the template's (mm).");
    say!("B scale: asked (mean B_s) and reached (mean bone length ÷ template length, over all frames), both over the bones with length; zero-length bones get the scale the model was trained with there (1, or their parent joint's: `inspect` says which).");
    say!("Key contact pair: {}.", r.contact.1);
    say!();
    say!("files in {}:", r.out_dir.display());
    say!("  {:<44} the blob (runtime/FORMAT.md)", file_name(&r.blob));
    say!(
        "  {:<44} error over time per task, and the contact distance",
        file_name(&r.plot)
    );
    say!("  {:<44} the numbers above", "report.json");
    for c in &r.cases {
        say!(
            "  {:<44} animation.gif, contact_sheet.png, {{fixed,float}}/{{motion.csv,motion.c3d,q_A.npy,q_B.npy{},A.bvh,B.bvh}}",
            format!("{}/", file_name(&c.dir)),
            if c.task == "adapt" { "" } else { ",b_s.npy" }
        );
    }
    say!("done in {:.1} s", r.seconds);
    Ok(())
}

fn file_name(p: &Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

fn export(
    dir: &Path,
    out: &Path,
    traces: Option<&Path>,
    int16: &[String],
    profile: ProfileArg,
) -> Result<(), Error> {
    use interaug_exporter::export::{self, Int16};
    use interaug_exporter::files::{Calibration, CALIBRATION_FILE};
    use interaug_exporter::quant;
    if profile == ProfileArg::SmallFlash && !int16.is_empty() {
        return Err(Error::BadInput {
            what: "--int16",
            expected:
                "no --int16 with --profile small-flash (the profile sets every layer's width)"
                    .into(),
            found: int16.join(","),
        });
    }
    let traces_path = traces.map_or_else(|| dir.join(CALIBRATION_FILE), |p| p.to_owned());
    let mut inputs = interaug_exporter::files::model_files(dir);
    inputs.push(("--traces".to_owned(), traces_path.clone()));
    safe_write::check_paths(&inputs, &[("-o".to_owned(), out.to_owned())])?;
    let model = ModelDir::load(dir)?;
    let traces = Calibration::load(&traces_path, &model.config, &model.templates)?;
    let policy = match profile {
        ProfileArg::Default => Int16::from_args(int16),
        ProfileArg::SmallFlash => Int16::Fixed(quant::Policy::small_flash()),
    };
    let e = export::export(
        &model,
        &traces,
        &policy,
        out,
        Progress::new("calibrating", traces.cases.len(), "cases"),
        |t| {
            let w = &t.worst;
            eprintln!(
                "policy {:<12} {:>8} bytes: worst E_r {:.4} mm, max {:.4} mm, ΔE_b {:.4} mm, ΔJPD {:.4} mm, B_s {:.2e}",
                t.added, t.bytes, w.e_r_mm, w.max_err_mm, w.delta_e_b_mm, w.delta_jpd_mm, w.b_s_max_abs
            );
        },
    )?;
    if policy.is_auto() {
        eprintln!("int16 layers: {}", e.int16.join(", "));
    }
    if e.bounds_met == Some(false) {
        eprintln!(
            "warning: even with these int16 layers the accuracy bounds ({:?}) are not met",
            quant::BOUNDS
        );
    }
    say!(inline "{}", e.quantized.table());
    let mut files = OutputSet::new();
    export::write_blob(&mut files, out, &e.blob)?;
    files.commit()?;
    let s = e.quantized.sizes();
    say!(
        "wrote {} ({} bytes flash); workspace {} bytes RAM ({} i16 + {} i32 words)",
        out.display(),
        e.blob.len(),
        s.workspace_bytes(),
        s.workspace_i16(),
        s.workspace_i32()
    );
    if profile == ProfileArg::SmallFlash {
        // The profile's bounds on the calibration cases (runtime against the
        // float path on the same inputs), as the automatic policy checks its own.
        let reference = traces.float_traces(&model)?;
        let m = interaug_exporter::host::load(&e.blob, out)?;
        let w = interaug_exporter::host::verify(&m, &model, &reference)?.worst;
        eprintln!(
            "small-flash on the calibration cases: worst E_r {:.4} mm, max {:.4} mm, ΔE_b {:.4} mm, ΔJPD {:.4} mm, B_s {:.2e}",
            w.e_r_mm, w.max_err_mm, w.delta_e_b_mm, w.delta_jpd_mm, w.b_s_max_abs
        );
        let missed = quant::SMALL_FLASH_BOUNDS.missed(&w);
        if !missed.is_empty() {
            eprintln!(
                "warning: the small-flash bounds are not met on the calibration cases: {}",
                missed.join(", ")
            );
        }
        say!(
            "profile small-flash: int4 layers {}; check it with `interaug verify {} --traces ... --max-e-r {} --max-err {}`",
            quant::SMALL_FLASH_INT4.join(", "),
            out.display(),
            quant::SMALL_FLASH_BOUNDS.e_r_mm,
            quant::SMALL_FLASH_BOUNDS.max_err_mm
        );
        if e.blob.len() > quant::SMALL_FLASH_BYTES {
            eprintln!(
                "warning: the blob is {} bytes, above the profile's {} (660 KB) for cmu25-paper",
                e.blob.len(),
                quant::SMALL_FLASH_BYTES
            );
        }
    }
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
    out: Option<PathBuf>,
    csv: Option<PathBuf>,
    npy: Option<PathBuf>,
    c3d: Option<PathBuf>,
    bvh: Option<PathBuf>,
    config: Option<PathBuf>,
}

fn run_blob(a: RunArgs) -> Result<(), Error> {
    use interaug_exporter::float::Task;
    use interaug_exporter::host::{self, HostLatents};
    use interaug_exporter::motion_io;
    if a.out.is_none() && a.csv.is_none() && a.npy.is_none() && a.c3d.is_none() && a.bvh.is_none() {
        return Err(Error::BadInput {
            what: "output",
            expected: "at least one of --out, --csv, --npy, --c3d, --bvh".into(),
            found: "none".into(),
        });
    }
    let task = a.task.task();
    // Nothing is read or written before no output is an input or another
    // output.
    let inputs: Vec<(String, PathBuf)> = [
        ("the blob", Some(&a.blob)),
        ("--latents", a.latents.as_ref()),
        ("--scales", a.scales.as_ref()),
        ("--motion-b", a.motion_b.as_ref()),
        ("--config", a.config.as_ref()),
    ]
    .into_iter()
    .filter_map(|(w, p)| p.map(|p| (w.to_owned(), p.clone())))
    .collect();
    let mut outputs: Vec<(String, PathBuf)> =
        [("--out", &a.out), ("--csv", &a.csv), ("--c3d", &a.c3d)]
            .into_iter()
            .filter_map(|(w, p)| p.as_ref().map(|p| (w.to_owned(), p.clone())))
            .collect();
    if let Some(dir) = &a.npy {
        for f in motion_io::npy_dir_files(dir, task != Task::Adapt) {
            outputs.push((format!("--npy ({})", file_name(&f)), f));
        }
    }
    if let Some(dir) = &a.bvh {
        for f in interaug_exporter::bvh::pair_files(dir) {
            outputs.push((format!("--bvh ({})", file_name(&f)), f));
        }
    }
    safe_write::check_paths(&inputs, &outputs)?;

    let names = match &a.config {
        Some(path) => interaug_exporter::files::Config::load(path)?.joint_names,
        None => Vec::new(),
    };
    let bytes = host::read_blob(&a.blob)?;
    let model = host::load(&bytes, &a.blob)?;
    let s = model.sizes();
    let (j, d_h, d_z) = (s.joints, s.hidden, s.skeleton_latent);
    if !names.is_empty() && names.len() != j {
        return Err(Error::BadInput {
            what: "--config",
            expected: format!("a config with {j} joints, like the blob"),
            found: format!("{} joint names", names.len()),
        });
    }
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
    // B's bones in the template: a uniform scale leaves the zero-length ones
    // at 1, and a --scales file must too.
    let bones = host::template_bones(&model, &a.template, &names)?;
    let range = host::bone_scale_range(&model);
    let b_s = match (task, a.scale, &a.scales) {
        (Task::Retarget, _, Some(path)) => {
            let b_s = host::read_f32_tensors(path, &[("b_s", &[j - 1])])?
                .pop()
                .map(|(_, v)| v)
                .unwrap_or_default();
            let input = path.display().to_string();
            host::check_bone_scales(&b_s, range, &input, "the blob's")?;
            bones.check(&b_s, &input)?;
            Some(b_s)
        }
        (Task::Retarget, scale, None) => {
            let scale = scale.unwrap_or(1.0);
            host::check_bone_scales(&[scale], range, "--scale", "the blob's")?;
            Some(bones.uniform(scale))
        }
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
            let clip = motion_io::read_motion_b(path, j)?;
            host::check_positions(
                &clip,
                host::position_range(&model),
                &path.display().to_string(),
                "q_B",
                &names,
            )?;
            Some(clip)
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
    if let Some(b_s) = &b_s {
        say!("{}", asked_line(&bones, b_s));
    }
    say!("kernels: {}", interaug_runtime::kernels::active());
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
    // Every file to a temporary first; renamed into place only when all
    // were written.
    let (t_a, t_b) = (out.q_a.frames(), out.q_b.frames());
    let fps = model.config().fps;
    let mut files = OutputSet::new();
    let mut wrote = Vec::new();
    if let Some(path) = &a.out {
        host::write_output(&mut files, path, &out)?;
        let b_s = out
            .b_s
            .as_ref()
            .map_or(String::new(), |v| format!(", b_s [{}]", v.len()));
        wrote.push(format!(
            "wrote {}: q_A [{t_a}, {j}, 3], q_B [{t_b}, {j}, 3]{b_s}",
            path.display()
        ));
    }
    if let Some(path) = &a.csv {
        motion_io::write_csv(&mut files, path, &out.q_a, &out.q_b, &names, fps)?;
        wrote.push(format!(
            "wrote {}: {} rows (A {t_a} frames, B {t_b} frames) of {j} joints × 3",
            path.display(),
            t_a + t_b
        ));
    }
    if let Some(path) = &a.c3d {
        motion_io::write_c3d(&mut files, path, &out.q_a, &out.q_b, &names, fps)?;
        wrote.push(format!(
            "wrote {}: {} points, {} frames",
            path.display(),
            2 * j,
            t_a.max(t_b)
        ));
    }
    if let Some(dir) = &a.npy {
        let npy = motion_io::write_npy_dir(&mut files, dir, &out)?;
        let list: Vec<String> = npy.iter().map(|f| f.display().to_string()).collect();
        wrote.push(format!("wrote {}", list.join(", ")));
    }
    if let Some(dir) = &a.bvh {
        use interaug_exporter::bvh;
        let parents = host::parents(&model);
        let skeleton = bvh::Skeleton::new(&parents, &names)?;
        let (tpl_a, tpl_b) = host::template_clips(&model, &a.template)?;
        let paths = bvh::write_pair(
            &mut files,
            dir,
            &skeleton,
            &parents,
            &out,
            (&tpl_a, &tpl_b),
            fps,
        )?;
        let list: Vec<String> = paths.iter().map(|f| f.display().to_string()).collect();
        wrote.push(format!(
            "wrote {}: {j} joints, A {t_a} frames, B {t_b} frames (units of {} m)",
            list.join(", "),
            bvh::CMU_UNIT_M
        ));
    }
    files.commit()?;
    for line in wrote {
        say!("{line}");
    }
    Ok(())
}

/// `B_s asked: mean 1.2000 over the 18 bones with length; the 6 zero-length
/// bones (bone 0 (Hips→LHipJoint), …) at 1`.
fn asked_line(bones: &TemplateBones, b_s: &[f32]) -> String {
    let zero = bones.zero_length();
    let mut line = format!(
        "B_s asked: mean {:.4} over the {} bones with length",
        bones.asked(b_s),
        bones.len() - zero.len()
    );
    if !zero.is_empty() {
        let names: Vec<String> = zero.iter().map(|&k| bones.name(k)).collect();
        let at = match bones.rule() {
            ZeroBoneRule::One => "at 1",
            ZeroBoneRule::Parent => "at their parent joint's scale",
        };
        line.push_str(&format!(
            "; the {} zero-length bones ({}) {at}",
            zero.len(),
            names.join(", ")
        ));
    }
    line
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
        say!("{}", json_string(&r)?);
        return Ok(());
    }
    say!(
        "{}: interaug blob, format version {}",
        path.display(),
        r.format_version
    );
    say!(
        "J = {}, d_h = {}, d_z = {}, d_c = {}, k_t = {}, strides {:?}, {} fps, positions Q{}, \
         zero-length bones' scale: {}",
        r.joints,
        r.hidden,
        r.skeleton_latent,
        r.condition,
        r.temporal_kernel,
        r.strides,
        r.fps,
        r.pos_frac,
        r.zero_bone_scale
    );
    say!(
        "{:<32} {:>8} {:>12} {:>9}",
        "tensor",
        "dtype",
        "shape",
        "bytes"
    );
    for t in &r.tensors {
        say!(
            "{:<32} {:>8} {:>12} {:>9}",
            t.name,
            t.dtype,
            format!("{:?}", t.shape),
            t.bytes
        );
    }
    say!("templates:");
    for t in &r.templates {
        say!(
            "  {:<16} {:>5} frames {:>9} bytes",
            t.name,
            t.frames,
            t.bytes
        );
    }
    say!(
        "flash: {} bytes ({} weights, {} templates); workspace RAM: {} bytes ({} i16 + {} i32 words)",
        r.flash_bytes,
        r.weight_bytes,
        r.template_bytes,
        r.workspace_bytes,
        r.workspace_i16_words,
        r.workspace_i32_words
    );
    let how = if interaug_runtime::kernels::CHOSEN_AT_RUN_TIME {
        "chosen at run time from this CPU"
    } else {
        "this build's target features"
    };
    say!("kernels on this machine: {} ({how})", r.kernels);
    Ok(())
}

/// `verify --json`: the report, the bounds checked and whether they hold.
#[derive(serde::Serialize)]
struct VerifyJson<'a> {
    #[serde(flatten)]
    report: &'a interaug_exporter::host::VerifyReport,
    bounds: interaug_exporter::quant::Bounds,
    pass: bool,
    failed: Vec<String>,
}

fn verify(
    path: &Path,
    traces: &Path,
    json: bool,
    bounds: interaug_exporter::quant::Bounds,
) -> Result<(), Error> {
    use interaug_exporter::files::{Traces, CONFIG_FILE};
    use interaug_exporter::host;
    let given = [
        ("--max-e-r", bounds.e_r_mm),
        ("--max-err", bounds.max_err_mm),
        ("--max-delta-e-b", bounds.delta_e_b_mm),
        ("--max-delta-jpd", bounds.delta_jpd_mm),
        ("--max-b-s", bounds.b_s_max_abs),
    ];
    if let Some((what, v)) = given.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        return Err(Error::BadInput {
            what,
            expected: "a bound ≥ 0".into(),
            found: v.to_string(),
        });
    }
    // The traces are read with the model folder they sit in.
    let dir = traces
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let config = dir.join(CONFIG_FILE);
    if !config.is_file() {
        return Err(Error::BadInput {
            what: "--traces",
            expected: format!(
                "a traces file in a model folder, with {CONFIG_FILE} (and the weights and templates) beside it"
            ),
            found: format!(
                "no {}",
                std::path::absolute(&config).unwrap_or(config).display()
            ),
        });
    }
    let bytes = host::read_blob(path)?;
    let model = host::load(&bytes, path)?;
    let md = ModelDir::load(dir)?;
    let tr = Traces::load(traces, &md.config, &md.templates)?;
    let r = interaug_exporter::export::verify_traces(
        &model,
        &md,
        &tr,
        Progress::new("verifying", tr.cases.len(), "cases"),
    )?;
    let failed = bounds.missed(&r.worst);
    if json {
        say!(
            "{}",
            json_string(&VerifyJson {
                report: &r,
                bounds,
                pass: failed.is_empty(),
                failed: failed.clone(),
            })?
        );
    } else {
        say!(
            "{:<44} {:>8} {:>8} {:>10} {:>12} {:>12} {:>11}",
            "case",
            "task",
            "e_r_mm",
            "max_err_mm",
            "delta_e_b_mm",
            "delta_jpd_mm",
            "b_s_max_abs"
        );
        for c in &r.cases {
            say!(
                "{:<44} {:>8} {:>8.4} {:>10.4} {:>12.4} {:>12.4} {:>11.2e}",
                c.name,
                c.task,
                c.e_r_mm,
                c.max_err_mm,
                c.delta_e_b_mm,
                c.delta_jpd_mm,
                c.b_s_max_abs
            );
        }
        let w = &r.worst;
        say!(
            "{:<44} {:>8} {:>8.4} {:>10.4} {:>12.4} {:>12.4} {:>11.2e}",
            "worst",
            "",
            w.e_r_mm,
            w.max_err_mm,
            w.delta_e_b_mm,
            w.delta_jpd_mm,
            w.b_s_max_abs
        );
        say!(
            "{:<44} {:>8} {:>8} {:>10} {:>12} {:>12} {:>11}",
            "bound",
            "",
            bounds.e_r_mm,
            bounds.max_err_mm,
            bounds.delta_e_b_mm,
            bounds.delta_jpd_mm,
            bounds.b_s_max_abs
        );
        if failed.is_empty() {
            say!("PASS: every bound met on all {} cases", r.cases.len());
        } else {
            say!("FAIL: {}", failed.join("; "));
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Error::BoundsNotMet {
            failed: failed.join("; "),
        })
    }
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
    let loaded = Instant::now();
    let model = ModelDir::load(dir)?;
    let config = &model.config;
    let tpl = model.templates.get(template)?;
    let float_model = FloatModel::new(config, &model.weights);
    let load_s = loaded.elapsed().as_secs_f64();
    check_float_scale(&model, scale)?;

    let latents = match seed {
        Some(seed) => Latents::seeded(seed, config),
        None => Latents::zero(config),
    };
    let started = Instant::now();
    let out = match task {
        TaskArg::Generate => float_model.generate(tpl, &latents, 0)?,
        TaskArg::Retarget => {
            let b_s = TemplateBones::of_template(tpl, config)?.uniform(scale);
            float_model.retarget(tpl, &b_s, &latents, 0)?
        }
        TaskArg::Adapt => {
            let q_b = interaug_exporter::demo::scale_about_root(&tpl.q_b, scale)?;
            float_model.adapt(tpl, &q_b, &latents, 0)?
        }
    };
    let run_s = started.elapsed().as_secs_f64();

    say!(
        "model {} (J = {}, d_h = {}, d_z = {}, d_c = {}), loaded in {:.3} s",
        config.name,
        config.joints,
        config.hidden,
        config.skeleton_latent,
        config.condition,
        load_s
    );
    say!(
        "task {:?}, template {template} ({} frames at {} fps), latents {}",
        task,
        tpl.frames(),
        config.fps,
        seed.map_or("zero".to_string(), |s| format!("seed {s}"))
    );
    say!("ran in {run_s:.3} s");
    summarize(&model, tpl, &out)
}

/// The float path accepts the bone scales the runtime does: those in the
/// bone-scale range of the blob `export` makes from this folder (from its
/// calibration inputs, [`interaug_exporter::quant::bone_scale_frac`]);
/// without a calibration file, any positive one.
fn check_float_scale(model: &ModelDir, scale: f32) -> Result<(), Error> {
    use interaug_exporter::files::CALIBRATION_FILE;
    use interaug_exporter::host::{check_bone_scales, FixedRange};
    if model.path.join(CALIBRATION_FILE).is_file() {
        let folded = interaug_exporter::quant::folded::Folded::new(&model.config, &model.weights);
        let frac = interaug_exporter::quant::bone_scale_frac(model, &folded, &model.calibration()?);
        check_bone_scales(
            &[scale],
            FixedRange::bone_scales(frac),
            "--scale",
            "the exported blob's",
        )
    } else if scale.is_finite() && scale > 0.0 {
        Ok(())
    } else {
        Err(Error::BadInput {
            what: "--scale",
            expected: "a positive number".into(),
            found: scale.to_string(),
        })
    }
}

fn summarize(
    model: &ModelDir,
    tpl: &interaug_exporter::files::Template,
    out: &Output,
) -> Result<(), Error> {
    let parents = &model.config.parents;
    if let Some(b_s) = &out.b_s {
        let bones = TemplateBones::of_template(tpl, &model.config)?;
        let (lo, hi) = b_s
            .iter()
            .enumerate()
            .filter(|&(k, _)| !bones.is_zero(k))
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), (_, &v)| {
                (lo.min(v), hi.max(v))
            });
        say!(
            "B_s over the {} bones with length: min {lo:.4}, mean {:.4}, max {hi:.4}",
            bones.len() - bones.zero_length().len(),
            bones.asked(b_s)
        );
        let lengths = metrics::bone_lengths(&tpl.q_b, 0, parents)?;
        let e_b = metrics::e_b(&out.q_b, parents, &lengths, b_s)?;
        say!(
            "E_b(q_b) against template lengths × B_s: {:.2} mm",
            e_b * 1e3
        );
    }
    say!(
        "E_r(q_b, template q_b): {:.2} mm",
        metrics::e_r(&out.q_b, &tpl.q_b)? * 1e3
    );
    say!(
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
        say!(
            "JPD against the template ({} contact pairs): {:.2} mm",
            model.config.contact_pairs.len(),
            jpd * 1e3
        );
    }
    let c = out.c_b.data();
    let c_mean = c.iter().map(|&v| f64::from(v)).sum::<f64>() / c.len().max(1) as f64;
    say!(
        "c_B: [{}, {}], mean {c_mean:.4}",
        out.c_b.rows(),
        out.c_b.cols()
    );
    Ok(())
}
