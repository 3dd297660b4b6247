//! Golden test: the Rust float path against the PyTorch reference's traces.
//!
//! For every model folder under `fixtures/` with a `traces.safetensors`,
//! every case is rerun from its inputs (latents stored or derived from the
//! seed) and every stored output and intermediate is compared. Tolerance:
//! 1e-5 (metres for motions) on the max absolute error of each tensor. The
//! worst error of each case is printed (`cargo test -- --nocapture` to see it
//! when green). Intermediates (`ggru{k}.*`) are stored only for cases with
//! `steps_traced > 0`; every model must have at least one such case for each
//! rollout (G-GRU1 and G-GRU2), so that the step-by-step comparison cannot
//! pass on zero cases.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use interaug_exporter::files::{LatentSource, ModelDir, TraceCase};
use interaug_exporter::float::{FloatModel, Latents, Output, RolloutTrace, Task};
use interaug_tests::{fixtures_dir, max_abs_diff, traced_model_dirs};

/// Max abs error allowed on every compared tensor.
const TOLERANCE: f32 = 1e-5;

/// One compared tensor: its key, our values, the reference's.
struct Compared {
    key: String,
    err: f32,
    index: usize,
}

fn compare(out: &mut Vec<Compared>, key: impl Into<String>, ours: &[f32], theirs: &[f32]) {
    let key = key.into();
    assert_eq!(
        ours.len(),
        theirs.len(),
        "`{key}`: {} values in Rust, {} in the trace",
        ours.len(),
        theirs.len()
    );
    let (err, index) = max_abs_diff(ours, theirs);
    out.push(Compared { key, err, index });
}

fn compare_rollout(
    out: &mut Vec<Compared>,
    prefix: &str,
    ours: &RolloutTrace,
    theirs: &RolloutTrace,
) {
    assert_eq!(ours.steps, theirs.steps, "{prefix}: traced steps");
    compare(out, format!("{prefix}.h"), &ours.h, &theirs.h);
    compare(out, format!("{prefix}.r"), &ours.r, &theirs.r);
    compare(out, format!("{prefix}.u"), &ours.u, &theirs.u);
    compare(out, format!("{prefix}.c"), &ours.c, &theirs.c);
    compare(out, format!("{prefix}.delta"), &ours.delta, &theirs.delta);
}

fn run_case(model: &FloatModel, dir: &ModelDir, case: &TraceCase) -> Output {
    let template = dir.templates.get(&case.info.template).unwrap();
    let latents = case.latents(&dir.config);
    let steps = case.info.steps_traced;
    let result = match case.info.task {
        Task::Generate => model.generate(template, &latents, steps),
        Task::Retarget => {
            let b_s = case.b_s_in.as_ref().expect("retarget case without b_s_in");
            model.retarget(template, b_s, &latents, steps)
        }
        Task::Adapt => {
            let q_b = case.q_b_in.as_ref().expect("adapt case without q_b_in");
            model.adapt(template, q_b, &latents, steps)
        }
    };
    result.unwrap_or_else(|e| panic!("case {}: {e}", case.info.name))
}

fn compare_case(ours: &Output, case: &TraceCase) -> Vec<Compared> {
    let mut out = Vec::new();
    if let (Some(a), Some(b)) = (&ours.b_s, &case.b_s) {
        compare(&mut out, "b_s", a, b);
    }
    assert_eq!(ours.b_s.is_some(), case.b_s.is_some(), "b_s presence");
    compare(&mut out, "q_b", ours.q_b.data(), case.q_b.data());
    compare(&mut out, "c_b", ours.c_b.data(), case.c_b.data());
    compare(&mut out, "q_a", ours.q_a.data(), case.q_a.data());
    // Intermediates where the trace has them (steps_traced > 0).
    match (&ours.ggru1, &case.ggru1) {
        (Some(a), Some(b)) => compare_rollout(&mut out, "ggru1", a, b),
        (_, None) => {}
        (None, Some(_)) => panic!(
            "{}: ggru1 traced, but the task has no G-GRU1",
            case.info.name
        ),
    }
    if let Some(theirs) = &case.ggru2 {
        compare_rollout(&mut out, "ggru2", &ours.ggru2, theirs);
    }
    out
}

#[test]
fn float_path_matches_every_trace_case() {
    let dirs = traced_model_dirs();
    assert!(
        !dirs.is_empty(),
        "no model folder with traces.safetensors under {}: the golden test has nothing to check",
        fixtures_dir().display()
    );
    let mut failures = Vec::new();
    for path in dirs {
        let dir = ModelDir::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let traces = dir.traces().unwrap_or_else(|e| panic!("{e}"));
        assert!(
            !traces.cases.is_empty(),
            "{}: traces.safetensors has no cases",
            path.display()
        );
        let model = FloatModel::new(&dir.config, &dir.weights);
        println!("{} ({} cases):", dir.config.name, traces.cases.len());
        let traced = |g: fn(&TraceCase) -> bool| traces.cases.iter().filter(|c| g(c)).count();
        let (with_ggru1, with_ggru2) =
            (traced(|c| c.ggru1.is_some()), traced(|c| c.ggru2.is_some()));
        println!("  intermediates: {with_ggru1} cases with ggru1, {with_ggru2} with ggru2");
        assert!(
            with_ggru1 > 0 && with_ggru2 > 0,
            "{}: traces.safetensors needs at least one case with G-GRU1 and one with G-GRU2 \
             intermediates (steps_traced > 0); found {with_ggru1} and {with_ggru2}",
            path.display()
        );
        let mut worst_overall: Option<(f32, String)> = None;
        for case in &traces.cases {
            let ours = run_case(&model, &dir, case);
            let compared = compare_case(&ours, case);
            let worst = compared
                .iter()
                .max_by(|a, b| a.err.total_cmp(&b.err))
                .expect("every case compares q_b");
            println!(
                "  {:<44} worst {:.3e} at `{}`[{}]; q_b {:.2e}, c_b {:.2e}, q_a {:.2e}",
                case.info.name,
                worst.err,
                worst.key,
                worst.index,
                err_of(&compared, "q_b"),
                err_of(&compared, "c_b"),
                err_of(&compared, "q_a"),
            );
            if worst_overall.as_ref().is_none_or(|(e, _)| worst.err > *e) {
                worst_overall = Some((worst.err, format!("{} `{}`", case.info.name, worst.key)));
            }
            for c in compared
                .iter()
                .filter(|c| c.err > TOLERANCE || c.err.is_nan())
            {
                failures.push(format!(
                    "{}: case {}: `{}` max abs error {:.3e} at flat index {} (tolerance {TOLERANCE:e})",
                    dir.config.name, case.info.name, c.key, c.err, c.index
                ));
            }
        }
        if let Some((e, at)) = worst_overall {
            println!("  worst of the model: {e:.3e} ({at})");
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn err_of(compared: &[Compared], key: &str) -> f32 {
    compared
        .iter()
        .find(|c| c.key == key)
        .map_or(f32::NAN, |c| c.err)
}

#[test]
fn seeded_cases_store_exactly_the_sampler_latents() {
    let dirs = traced_model_dirs();
    assert!(
        !dirs.is_empty(),
        "no traced model under {}",
        fixtures_dir().display()
    );
    let mut seeded = 0;
    for path in dirs {
        let dir = ModelDir::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let traces = dir.traces().unwrap_or_else(|e| panic!("{e}"));
        for case in &traces.cases {
            let name = &case.info.name;
            let expected = match (case.info.latents, case.info.seed) {
                (LatentSource::Seeded, Some(seed)) => {
                    seeded += 1;
                    Latents::seeded(seed, &dir.config)
                }
                _ => Latents::zero(&dir.config),
            };
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            if let Some(z_s) = &case.z_s {
                assert_eq!(bits(z_s), bits(&expected.z_s), "{name}: z_s");
            }
            if let Some(z_b) = &case.z_b {
                assert_eq!(bits(z_b.data()), bits(expected.z_b.data()), "{name}: z_b");
            }
            assert_eq!(
                bits(case.z_a.data()),
                bits(expected.z_a.data()),
                "{name}: z_a"
            );
        }
    }
    assert!(seeded > 0, "no seeded case in any traces file");
}

/// The reference's uniform scalings keep zero-length bones at 1, and
/// `TemplateBones::uniform` (what `interaug run/float --scale` and the demo
/// use) builds exactly the same `B_s`.
#[test]
fn uniform_scale_cases_are_what_the_cli_builds() {
    use interaug_exporter::bone_scales::TemplateBones;
    let dirs = traced_model_dirs();
    assert!(
        !dirs.is_empty(),
        "no traced model under {}",
        fixtures_dir().display()
    );
    let mut checked = 0;
    for path in dirs {
        let dir = ModelDir::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let traces = dir.traces().unwrap_or_else(|e| panic!("{e}"));
        for case in &traces.cases {
            let (Task::Retarget, Some(scale)) = (case.info.task, &case.info.scale) else {
                continue;
            };
            let Some(x) = scale.strip_prefix("uniform ") else {
                continue;
            };
            let x: f32 = x.parse().unwrap_or_else(|e| panic!("{scale:?}: {e}"));
            let tpl = dir.templates.get(&case.info.template).unwrap();
            let bones = TemplateBones::of_template(tpl, &dir.config).unwrap();
            assert!(
                !bones.zero_length().is_empty(),
                "{}: the template has no zero-length bone",
                case.info.name
            );
            let b_s_in = case.b_s_in.as_ref().unwrap();
            assert_eq!(
                bones.uniform(x),
                *b_s_in,
                "{}: B_s of a uniform {x}",
                case.info.name
            );
            assert!((bones.asked(b_s_in) - f64::from(x)).abs() < 1e-6);
            checked += 1;
        }
    }
    assert!(checked > 0, "no uniform retarget case in any traces file");
}
