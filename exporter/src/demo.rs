//! `interaug demo`: the whole pipeline on one model, with pictures.
//!
//! 1. Export the model folder into a blob (calibration on its
//!    `calibration.safetensors`, the automatic int8/int16 policy).
//! 2. Check the blob on the golden traces, if the folder has them.
//! 3. Run a template through all three tasks — generation from a seed,
//!    retargeting and adaptation for each scale of B — on the float path
//!    and on the fixed-point runtime, and compare them (fixed against
//!    float, both against the template and the requested bone lengths).
//! 4. Write, per case, the motions (CSV, C3D, `.npy` and BVH, fixed and
//!    float), an animated GIF and a contact sheet; for all cases, a plot of
//!    the error over time and `report.json` with the table's numbers.

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::bone_scales::TemplateBones;
use crate::error::{Error, Result};
use crate::export::{self, Int16};
use crate::files::{ModelDir, Template};
use crate::float::{FloatModel, Latents, Task};
use crate::host::{self, HostLatents, RunOutput, Worst};
use crate::metrics;
use crate::motion_io;
use crate::progress::Progress;
use crate::quant::{self, folded::Folded};
use crate::render::{self, Pair, PlotPanel, Series, Skeleton};
use crate::safe_write::{self, OutputSet};
use crate::tensor::Clip;

/// What the demo runs.
#[derive(Clone, Debug)]
pub struct Options {
    /// The model folder.
    pub model_dir: PathBuf,
    /// Where everything is written.
    pub out_dir: PathBuf,
    /// The template.
    pub template: String,
    /// B's uniform scales for retargeting and adaptation.
    pub scales: Vec<f32>,
    /// The sampler seed of the generation case.
    pub seed: u64,
    /// GIF: every `gif_step`-th frame.
    pub gif_step: usize,
    /// Print progress on stderr.
    pub progress: bool,
}

/// The numbers of one case (lengths in mm).
#[derive(Clone, Debug, Serialize)]
pub struct CaseRow {
    /// `handshake-retarget-b1.20`.
    pub name: String,
    /// `generate`, `retarget`, `adapt`.
    pub task: String,
    /// B's uniform scale (retarget, adapt), `None` for generation.
    pub scale: Option<f32>,
    /// Frames of A's motion.
    pub frames: usize,
    /// `E_r` of A, fixed point against float.
    pub e_r_a_mm: f64,
    /// `E_r` of B, fixed point against float.
    pub e_r_b_mm: f64,
    /// Largest joint position difference, fixed point against float, both
    /// characters.
    pub max_err_mm: f64,
    /// `E_b` of B against the template's lengths × `B_s`: `[float, fixed]`.
    pub e_b_b_mm: [f64; 2],
    /// `E_b` of A against its template's lengths: `[float, fixed]`.
    pub e_b_a_mm: [f64; 2],
    /// `JPD` against the template (all contact pairs): `[float, fixed]`.
    pub jpd_mm: [f64; 2],
    /// Mean requested bone scale of B (`B_s` over bones of non-zero length,
    /// [`TemplateBones::asked`]; a uniform scale leaves the zero-length
    /// bones at 1, [`TemplateBones::uniform`]).
    pub b_scale_requested: f64,
    /// Mean reached bone scale of B (length ÷ template length, over frames
    /// and bones of non-zero length): `[float, fixed]`.
    pub b_scale_reached: [f64; 2],
    /// The folder with this case's files.
    pub dir: PathBuf,
    /// Its files, relative to `dir`: the animation, the contact sheet and,
    /// in `fixed/` and `float/`, the motion as CSV, C3D, `.npy` and BVH
    /// (`A.bvh`, `B.bvh`).
    pub files: Vec<String>,
}

/// The demo's result.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The model folder.
    pub model_dir: PathBuf,
    /// The output folder.
    pub out_dir: PathBuf,
    /// The blob written.
    pub blob: PathBuf,
    /// Its bytes (flash).
    pub flash_bytes: usize,
    /// Workspace RAM it needs.
    pub workspace_bytes: usize,
    /// Layers with 16-bit weights.
    pub int16: Vec<String>,
    /// Golden-trace cases checked, and the worst of each accuracy figure.
    pub golden: Option<(usize, Worst)>,
    /// The template.
    pub template: String,
    /// The key contact pair `[joint of A, joint of B]` and its words.
    pub contact: ([usize; 2], String),
    /// The cases.
    pub cases: Vec<CaseRow>,
    /// The plot of error over time.
    pub plot: PathBuf,
    /// Seconds the demo took.
    pub seconds: f64,
}

/// `q'[t][j] = root[t] + scale · (q[t][j] − root[t])`: every bone scaled by
/// `scale`, the root trajectory kept (a stand-in for a keyframed motion of
/// a resized B). A zero-length bone stays zero-length, so the skeleton is
/// the one [`TemplateBones::uniform`] asks for.
pub fn scale_about_root(q: &Clip, scale: f32) -> Result<Clip> {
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

/// The contact pair that comes closest in the template: the one its
/// interaction is about (A's hand on B's hand in a handshake, on B's
/// forearm in the stumble).
pub fn key_contact(tpl: &Template, pairs: &[[usize; 2]]) -> Option<[usize; 2]> {
    let j = tpl.q_a.joints();
    pairs
        .iter()
        .filter(|p| p[0] < j && p[1] < j)
        .map(|&p| {
            let d = (0..tpl.frames())
                .map(|t| {
                    render::contact_distance(
                        Pair {
                            a: &tpl.q_a,
                            b: &tpl.q_b,
                        },
                        p,
                        t,
                    )
                })
                .fold(f32::INFINITY, f32::min);
            (p, d)
        })
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(p, _)| p)
}

/// One frame of a clip as a clip.
fn one_frame(c: &Clip, t: usize) -> Result<Clip> {
    Clip::from_vec(1, c.joints(), c.frame(t).to_vec())
}

/// Per-frame `E_r` between two clips of the same shape (metres).
fn e_r_per_frame(a: &Clip, b: &Clip) -> Result<Vec<f64>> {
    if a.shape() != b.shape() {
        return Err(Error::BadInput {
            what: "per-frame E_r",
            expected: format!("shape {:?}", a.shape()),
            found: format!("shape {:?}", b.shape()),
        });
    }
    (0..a.frames())
        .map(|t| metrics::e_r(&one_frame(a, t)?, &one_frame(b, t)?))
        .collect()
}

/// Largest joint distance between two clips of the same shape (metres).
fn max_err(a: &Clip, b: &Clip) -> f64 {
    let mut m = 0.0f64;
    for t in 0..a.frames().min(b.frames()) {
        for j in 0..a.joints().min(b.joints()) {
            let (p, q) = (a.position(t, j), b.position(t, j));
            let d = (0..3)
                .map(|k| (f64::from(p[k]) - f64::from(q[k])).powi(2))
                .sum::<f64>()
                .sqrt();
            m = m.max(d);
        }
    }
    m
}

/// Mean of `length / template length` over frames and bones whose template
/// length is not zero.
fn reached_scale(q: &Clip, parents: &[i64], tpl_lengths: &[f64]) -> Result<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for t in 0..q.frames() {
        for (len, &base) in metrics::bone_lengths(q, t, parents)?
            .iter()
            .zip(tpl_lengths)
        {
            if base >= metrics::ZERO_BONE {
                sum += len / base;
                n += 1;
            }
        }
    }
    Ok(if n == 0 { 1.0 } else { sum / n as f64 })
}

/// One case's motions.
struct Motions {
    name: String,
    title: String,
    task: Task,
    scale: Option<f32>,
    float: RunOutput,
    fixed: RunOutput,
}

fn float_output(o: crate::float::Output) -> RunOutput {
    RunOutput {
        b_s: o.b_s,
        q_b: o.q_b,
        q_a: o.q_a,
        c_b: o.c_b.into_vec(),
    }
}

fn measure(md: &ModelDir, tpl: &Template, m: &Motions, dir: PathBuf) -> Result<CaseRow> {
    let parents = &md.config.parents;
    let (fl, fx) = (&m.float, &m.fixed);
    let len_b = metrics::bone_lengths(&tpl.q_b, 0, parents)?;
    let len_a = metrics::bone_lengths(&tpl.q_a, 0, parents)?;
    let bones = md.config.bones();
    let skeleton = TemplateBones::of_template(tpl, &md.config)?;
    let b_s = match (&fl.b_s, m.scale) {
        (Some(b), _) => b.clone(),
        (None, Some(s)) => skeleton.uniform(s),
        (None, None) => vec![1.0; bones],
    };
    let ones = vec![1.0f32; bones];
    let e_b = |q: &Clip, len: &[f64], s: &[f32]| metrics::e_b(q, parents, len, s).map(|v| 1e3 * v);
    let jpd = |o: &RunOutput| -> Result<f64> {
        if o.q_b.frames() == tpl.frames() && o.q_a.frames() == tpl.frames() {
            metrics::jpd(&o.q_a, &o.q_b, &tpl.q_a, &tpl.q_b, &md.config.contact_pairs)
                .map(|v| 1e3 * v)
        } else {
            Ok(f64::NAN)
        }
    };
    Ok(CaseRow {
        name: m.name.clone(),
        task: m.task.name().to_owned(),
        scale: m.scale,
        frames: fx.q_a.frames(),
        e_r_a_mm: 1e3 * metrics::e_r(&fx.q_a, &fl.q_a)?,
        e_r_b_mm: 1e3 * metrics::e_r(&fx.q_b, &fl.q_b)?,
        max_err_mm: 1e3 * max_err(&fx.q_a, &fl.q_a).max(max_err(&fx.q_b, &fl.q_b)),
        e_b_b_mm: [e_b(&fl.q_b, &len_b, &b_s)?, e_b(&fx.q_b, &len_b, &b_s)?],
        e_b_a_mm: [e_b(&fl.q_a, &len_a, &ones)?, e_b(&fx.q_a, &len_a, &ones)?],
        jpd_mm: [jpd(fl)?, jpd(fx)?],
        b_scale_requested: skeleton.asked(&b_s),
        b_scale_reached: [
            reached_scale(&fl.q_b, parents, &len_b)?,
            reached_scale(&fx.q_b, parents, &len_b)?,
        ],
        files: case_files(&dir, m.task)
            .iter()
            .filter_map(|f| f.strip_prefix(&dir).ok())
            .map(|f| {
                f.components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("/")
            })
            .collect(),
        dir,
    })
}

/// The animation of a case.
const GIF_FILE: &str = "animation.gif";
/// The contact sheet of a case.
const SHEET_FILE: &str = "contact_sheet.png";
/// A case's motion as CSV, in `fixed/` and `float/`.
const CSV_FILE: &str = "motion.csv";
/// A case's motion as C3D, in `fixed/` and `float/`.
const C3D_FILE: &str = "motion.c3d";
/// The table's numbers.
const REPORT_FILE: &str = "report.json";
/// The plot of the error over time.
const PLOT_FILE: &str = "error_over_time.png";

/// The files [`write_case_files`] writes for a case of `task` in `dir`.
fn case_files(dir: &Path, task: Task) -> Vec<PathBuf> {
    let mut v = vec![dir.join(GIF_FILE), dir.join(SHEET_FILE)];
    for what in ["fixed", "float"] {
        let sub = dir.join(what);
        v.push(sub.join(CSV_FILE));
        v.push(sub.join(C3D_FILE));
        v.extend(motion_io::npy_dir_files(&sub, task != Task::Adapt));
        v.extend(crate::bvh::pair_files(&sub));
    }
    v
}

/// What the BVH files of a case need: the skeleton, the parents, and the
/// templates of each path (`(q_A, q_B)`: the blob's for the fixed-point
/// files, as `interaug run --bvh` uses them; the model folder's for the
/// float ones).
struct BvhInputs<'a> {
    skeleton: crate::bvh::Skeleton,
    parents: Vec<i64>,
    fixed: (Clip, Clip),
    float: (&'a Clip, &'a Clip),
}

#[allow(clippy::too_many_arguments)]
fn write_case_files(
    files: &mut OutputSet,
    md: &ModelDir,
    tpl: &Template,
    skel: &Skeleton,
    m: &Motions,
    dir: &Path,
    gif_step: usize,
    bvh: &BvhInputs<'_>,
) -> Result<()> {
    let fps = md.config.fps as f32;
    let names = &md.config.joint_names;
    for (what, o, (tpl_a, tpl_b)) in [
        ("fixed", &m.fixed, (&bvh.fixed.0, &bvh.fixed.1)),
        ("float", &m.float, bvh.float),
    ] {
        let sub = dir.join(what);
        motion_io::write_csv(files, &sub.join(CSV_FILE), &o.q_a, &o.q_b, names, fps)?;
        motion_io::write_c3d(files, &sub.join(C3D_FILE), &o.q_a, &o.q_b, names, fps)?;
        motion_io::write_npy_dir(files, &sub, o)?;
        crate::bvh::write_pair(
            files,
            &sub,
            &bvh.skeleton,
            &bvh.parents,
            o,
            (tpl_a, tpl_b),
            fps,
        )?;
    }
    let template = Pair {
        a: &tpl.q_a,
        b: &tpl.q_b,
    };
    let fixed = Pair {
        a: &m.fixed.q_a,
        b: &m.fixed.q_b,
    };
    let float = Pair {
        a: &m.float.q_a,
        b: &m.float.q_b,
    };
    render::write_gif(
        files,
        &dir.join(GIF_FILE),
        &render::Animation {
            skeleton: skel,
            main: fixed,
            ghost: Some(template),
            title: format!("{} · fixed point (pale: template)", m.title),
            fps,
            step: gif_step,
            size: (960, 420),
        },
    )?;
    render::write_sheet(
        files,
        &dir.join(SHEET_FILE),
        &render::Sheet {
            skeleton: skel,
            title: format!("{} · side view", m.title),
            rows: vec![
                ("template".into(), template),
                ("float".into(), float),
                ("fixed point".into(), fixed),
            ],
            frames: render::spread(fixed.frames(), 5),
            fps,
        },
    )
}

fn error_plot(
    files: &mut OutputSet,
    path: &Path,
    md: &ModelDir,
    tpl: &Template,
    contact: [usize; 2],
    cases: &[Motions],
) -> Result<()> {
    let fps = md.config.fps as f32;
    let mut panels = Vec::new();
    for task in [Task::Generate, Task::Retarget, Task::Adapt] {
        let mine: Vec<&Motions> = cases.iter().filter(|m| m.task == task).collect();
        if mine.is_empty() {
            continue;
        }
        let mut err = PlotPanel {
            title: format!("{}: fixed point − float, mean joint error", task.name()),
            x_desc: "time (s)".into(),
            y_desc: "mm".into(),
            series: Vec::new(),
        };
        let mut dist = PlotPanel {
            title: format!("{}: contact distance", task.name()),
            x_desc: "time (s)".into(),
            y_desc: "cm".into(),
            series: vec![Series {
                label: "template".into(),
                points: (0..tpl.frames())
                    .map(|t| {
                        let d = render::contact_distance(
                            Pair {
                                a: &tpl.q_a,
                                b: &tpl.q_b,
                            },
                            contact,
                            t,
                        );
                        (t as f32 / fps, 100.0 * d)
                    })
                    .collect(),
                color: 4,
                dashed: false,
            }],
        };
        for (k, m) in mine.iter().enumerate() {
            let label = match m.scale {
                Some(s) => format!("B ×{s:.2}"),
                None => "seeded".into(),
            };
            for (who, a, b, dashed) in [
                ("A", &m.fixed.q_a, &m.float.q_a, false),
                ("B", &m.fixed.q_b, &m.float.q_b, true),
            ] {
                if task == Task::Adapt && who == "B" {
                    // B is the given motion: only its input rounding differs.
                    continue;
                }
                err.series.push(Series {
                    label: format!("{label}, {who}"),
                    points: e_r_per_frame(a, b)?
                        .iter()
                        .enumerate()
                        .map(|(t, &e)| (t as f32 / fps, (1e3 * e) as f32))
                        .collect(),
                    color: k,
                    dashed,
                });
            }
            for (what, o, dashed) in [("float", &m.float, true), ("fixed", &m.fixed, false)] {
                let pair = Pair {
                    a: &o.q_a,
                    b: &o.q_b,
                };
                dist.series.push(Series {
                    label: format!("{label}, {what}"),
                    points: (0..pair.frames())
                        .map(|t| {
                            (
                                t as f32 / fps,
                                100.0 * render::contact_distance(pair, contact, t),
                            )
                        })
                        .collect(),
                    color: k,
                    dashed,
                });
            }
        }
        panels.push((err, dist));
    }
    let cols = panels.len();
    let (top, bottom): (Vec<PlotPanel>, Vec<PlotPanel>) = panels.into_iter().unzip();
    let all: Vec<PlotPanel> = top.into_iter().chain(bottom).collect();
    render::write_plots(
        files,
        path,
        &format!(
            "{} · {} · top: fixed point against float · bottom: contact distance {}",
            md.config.name,
            tpl.name,
            contact_words(md, contact)
        ),
        &all,
        (2, cols),
    )
}

fn contact_words(md: &ModelDir, [a, b]: [usize; 2]) -> String {
    let n = |j: usize| {
        md.config
            .joint_names
            .get(j)
            .cloned()
            .unwrap_or_else(|| format!("j{j}"))
    };
    format!("A {} – B {}", n(a), n(b))
}

/// One case to run: its task, B's scale and names.
struct Todo {
    task: Task,
    scale: Option<f32>,
    name: String,
    title: String,
}

/// The cases of a demo: generation, then retargeting and adaptation for
/// each scale.
fn todo(template: &str, scales: &[f32], seed: u64) -> Vec<Todo> {
    let mut v = vec![Todo {
        task: Task::Generate,
        scale: None,
        name: format!("{template}-generate-seed{seed}"),
        title: format!("{template} · generate, seed {seed}"),
    }];
    for task in [Task::Retarget, Task::Adapt] {
        for &s in scales {
            v.push(Todo {
                task,
                scale: Some(s),
                name: format!("{template}-{}-b{s:.2}", task.name()),
                title: match task {
                    Task::Adapt => format!("{template} · adapt to B ×{s:.2}"),
                    _ => format!("{template} · retarget, B ×{s:.2}"),
                },
            });
        }
    }
    v
}

/// Runs the demo. Every argument is checked before the export starts:
/// the scales against the bone-scale range the blob will have, and no
/// output path may be an input or another output (two scales that print
/// alike, `0.901` and `0.899`, would name the same case folder). Nothing
/// appears in the output folder unless the whole demo succeeds
/// ([`OutputSet`]).
pub fn run(o: &Options) -> Result<Report> {
    let started = std::time::Instant::now();
    if o.gif_step == 0 {
        return Err(Error::BadInput {
            what: "--gif-step",
            expected: "at least 1".into(),
            found: "0".into(),
        });
    }
    let bar = |label: &str, n: usize, unit: &'static str| {
        if o.progress {
            Progress::new(label, n, unit)
        } else {
            Progress::quiet(label, n, unit)
        }
    };
    let md = ModelDir::load(&o.model_dir)?;
    let tpl = md.templates.get(&o.template)?;
    let calibration = md.calibration()?;
    // The blob's B_s format follows from the calibration inputs alone.
    let frac = quant::bone_scale_frac(&md, &Folded::new(&md.config, &md.weights), &calibration);
    for &scale in &o.scales {
        host::check_bone_scales(
            &[scale],
            host::FixedRange::bone_scales(frac),
            "--scales",
            "the exported blob's",
        )?;
    }
    let todo = todo(&tpl.name, &o.scales, o.seed);
    let blob_path = o.out_dir.join(format!("{}.postcard", md.config.name));
    let report_path = o.out_dir.join(REPORT_FILE);
    let plot = o.out_dir.join(PLOT_FILE);
    let mut outputs: Vec<(String, PathBuf)> = vec![
        ("the blob".to_owned(), blob_path.clone()),
        (REPORT_FILE.to_owned(), report_path.clone()),
        (PLOT_FILE.to_owned(), plot.clone()),
    ];
    for t in &todo {
        for f in case_files(&o.out_dir.join(&t.name), t.task) {
            outputs.push((format!("case {}", t.name), f));
        }
    }
    safe_write::check_paths(&crate::files::model_files(&md.path), &outputs)?;
    // Fail on an unwritable folder before the export, not after it (the
    // folder goes again if the demo fails).
    let mut files = OutputSet::new();
    files.create_dir(&o.out_dir)?;

    // 1. Export.
    let exported = export::export(
        &md,
        &calibration,
        &Int16::Auto,
        &blob_path,
        bar("calibrating", calibration.cases.len(), "cases"),
        |_| {},
    )?;
    export::write_blob(&mut files, &blob_path, &exported.blob)?;
    let model = host::load(&exported.blob, &blob_path)?;

    // 2. The golden traces.
    let golden = if ModelDir::has_traces(&md.path) {
        let traces = md.traces()?;
        let r = export::verify_traces(
            &model,
            &md,
            &traces,
            bar("verifying", traces.cases.len(), "cases"),
        )?;
        Some((r.cases.len(), r.worst))
    } else {
        None
    };

    // 3. The cases.
    let float = FloatModel::new(&md.config, &md.weights);
    let zero = Latents::zero(&md.config);
    let skeleton = TemplateBones::of_template(tpl, &md.config)?;
    let mut cases = Vec::new();
    let mut p = bar("running", todo.len(), "cases");
    let mut ws = host::workspace();
    for t in todo {
        let (fl, fx) = match (t.task, t.scale) {
            (Task::Generate, _) => {
                let lat = Latents::seeded(o.seed, &md.config);
                let fl = float.generate(tpl, &lat, 0)?;
                let fx = host::run(
                    &model,
                    &mut ws,
                    t.task,
                    &tpl.name,
                    None,
                    None,
                    &HostLatents::Seeded(o.seed),
                )?;
                (fl, fx)
            }
            (Task::Retarget, Some(s)) => {
                let b_s = skeleton.uniform(s);
                let fl = float.retarget(tpl, &b_s, &zero, 0)?;
                let fx = host::run(
                    &model,
                    &mut ws,
                    t.task,
                    &tpl.name,
                    Some(&b_s),
                    None,
                    &HostLatents::Zero,
                )?;
                (fl, fx)
            }
            (_, s) => {
                let q_b = scale_about_root(&tpl.q_b, s.unwrap_or(1.0))?;
                let fl = float.adapt(tpl, &q_b, &zero, 0)?;
                let fx = host::run(
                    &model,
                    &mut ws,
                    Task::Adapt,
                    &tpl.name,
                    None,
                    Some(&q_b),
                    &HostLatents::Zero,
                )?;
                (fl, fx)
            }
        };
        cases.push(Motions {
            name: t.name,
            title: t.title,
            task: t.task,
            scale: t.scale,
            float: float_output(fl),
            fixed: fx,
        });
        p.tick();
    }
    p.finish();

    // 4. Files.
    let contact = key_contact(tpl, &md.config.contact_pairs).unwrap_or([0, 0]);
    let head = md.config.joint_names.iter().position(|n| n == "Head");
    let skel = Skeleton {
        bones: metrics::bones(&md.config.parents)?,
        contact: Some(contact),
        contact_name: contact_words(&md, contact),
        head,
    };
    let parents = host::parents(&model);
    let bvh = BvhInputs {
        skeleton: crate::bvh::Skeleton::new(&parents, &md.config.joint_names)?,
        parents,
        fixed: host::template_clips(&model, &tpl.name)?,
        float: (&tpl.q_a, &tpl.q_b),
    };
    let mut rows = Vec::new();
    let mut p = bar("rendering", cases.len() + 1, "pictures");
    for m in &cases {
        let dir = o.out_dir.join(&m.name);
        write_case_files(&mut files, &md, tpl, &skel, m, &dir, o.gif_step, &bvh)?;
        rows.push(measure(&md, tpl, m, dir)?);
        p.tick();
    }
    error_plot(&mut files, &plot, &md, tpl, contact, &cases)?;
    p.tick();
    p.finish();
    let s = model.sizes();
    let report = Report {
        model_dir: md.path.clone(),
        out_dir: o.out_dir.clone(),
        blob: blob_path,
        flash_bytes: exported.blob.len(),
        workspace_bytes: s.workspace_bytes(),
        int16: exported.int16,
        golden,
        template: tpl.name.clone(),
        contact: (contact, contact_words(&md, contact)),
        cases: rows,
        plot,
        seconds: started.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::BadInput {
        what: "report.json",
        expected: "serializable".into(),
        found: e.to_string(),
    })?;
    files.stage(&report_path, json.as_bytes())?;
    files.commit()?;
    Ok(report)
}

/// The table of a report, as `interaug demo` prints it.
pub fn table(r: &Report) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<30} | {:^20} | {:^15} | {:^15} | {:^20}",
        "", "fixed vs float, mm", "E_b of B, mm", "JPD, mm", "B's bone scale"
    );
    let _ = writeln!(
        s,
        "{:<30} | {:>6} {:>6} {:>6} | {:>7} {:>7} | {:>7} {:>7} | {:>6} {:>6} {:>6}",
        "case",
        "E_r A",
        "E_r B",
        "max",
        "float",
        "fixed",
        "float",
        "fixed",
        "asked",
        "float",
        "fixed"
    );
    for c in &r.cases {
        let _ = writeln!(
            s,
            "{:<30} | {:>6.3} {:>6.3} {:>6.3} | {:>7.2} {:>7.2} | {:>7.2} {:>7.2} | {:>6.3} {:>6.3} {:>6.3}",
            c.name,
            c.e_r_a_mm,
            c.e_r_b_mm,
            c.max_err_mm,
            c.e_b_b_mm[0],
            c.e_b_b_mm[1],
            c.jpd_mm[0],
            c.jpd_mm[1],
            c.b_scale_requested,
            c.b_scale_reached[0],
            c.b_scale_reached[1]
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_about_root_keeps_the_root() {
        let q = Clip::from_vec(1, 2, vec![1.0, 1.0, 1.0, 1.0, 2.0, 1.0]).unwrap();
        let s = scale_about_root(&q, 1.5).unwrap();
        assert_eq!(s.position(0, 0), [1.0, 1.0, 1.0]);
        assert_eq!(s.position(0, 1), [1.0, 2.5, 1.0]);
    }

    #[test]
    fn reached_scale_of_a_scaled_clip() {
        let parents = [-1, 0, 1];
        let q = Clip::from_vec(1, 3, vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]).unwrap();
        let len = metrics::bone_lengths(&q, 0, &parents).unwrap();
        let s = scale_about_root(&q, 0.8).unwrap();
        // The zero-length bone is left out.
        assert!((reached_scale(&s, &parents, &len).unwrap() - 0.8).abs() < 1e-6);
    }

    #[test]
    fn case_names_and_files() {
        let t = todo("pull", &[0.8], 2);
        let names: Vec<&str> = t.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "pull-generate-seed2",
                "pull-retarget-b0.80",
                "pull-adapt-b0.80"
            ]
        );
        // GIF, sheet; per path CSV, C3D, q_A, q_B (b_s), A.bvh, B.bvh.
        assert_eq!(case_files(Path::new("d"), Task::Retarget).len(), 16);
        assert_eq!(case_files(Path::new("d"), Task::Adapt).len(), 14);
    }
}
