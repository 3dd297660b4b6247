//! Writes the golden-cases file for firmware (layout: `interaug_exporter::golden`):
//! the integer inputs of a model's trace cases and the digest of what the
//! host runtime emits for each.
//!
//!     cargo run --release -p interaug-exporter --example golden_cases -- \
//!         <model-dir> <blob> <out.cases> [per-task limit]
use std::path::Path;
use std::process::ExitCode;

use interaug_exporter::files::ModelDir;
use interaug_exporter::safe_write::{check_paths, OutputSet};
use interaug_exporter::{golden, host};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(dir), Some(blob), Some(out)) = (args.first(), args.get(1), args.get(2)) else {
        eprintln!("usage: golden_cases <model-dir> <blob> <out.cases> [per-task limit]");
        return ExitCode::from(2);
    };
    let per_task = match args.get(3).map(|v| v.parse::<usize>()) {
        None => None,
        Some(Ok(n)) => Some(n),
        Some(Err(e)) => {
            eprintln!("error: per-task limit {:?}: {e}", args[3]);
            return ExitCode::from(2);
        }
    };
    match write(Path::new(dir), Path::new(blob), Path::new(out), per_task) {
        Ok(n) => {
            println!("{out}: {n} golden cases");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn write(
    dir: &Path,
    blob: &Path,
    out: &Path,
    per_task: Option<usize>,
) -> interaug_exporter::Result<usize> {
    let mut inputs = interaug_exporter::files::model_files(dir);
    inputs.push(("the blob".to_owned(), blob.to_owned()));
    check_paths(&inputs, &[("<out.cases>".to_owned(), out.to_owned())])?;
    let dir = ModelDir::load(dir)?;
    let traces = dir.traces()?;
    let bytes = host::read_blob(blob)?;
    let model = host::load(&bytes, blob)?;
    let mut ws = host::workspace();
    let mut cases = Vec::new();
    let frames_of = |name: &str| {
        model
            .template_index(name)
            .and_then(|i| model.template(i))
            .map_or(usize::MAX, |t| t.frames as usize)
    };
    for tc in golden::select(&traces, per_task, frames_of) {
        cases.push(golden::case(&model, &mut ws, tc)?);
    }
    let file = golden::encode(&cases, model.header().crc, model.sizes().joints)?;
    let mut files = OutputSet::new();
    files.stage(out, &file)?;
    files.commit()?;
    Ok(cases.len())
}
