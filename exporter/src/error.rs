//! The exporter's one error type.
//!
//! Every failure to load a model folder or to run a task is a variant here;
//! the loaders never panic on a bad file. Messages name the file, the key and
//! the numbers involved, so they can be acted on without a debugger.

use std::fmt;
use std::path::PathBuf;

/// Everything that can go wrong while loading model files or running the
/// float path on them.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read (missing, unreadable).
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },

    /// An output file could not be written (folder missing or read-only,
    /// disk full, an encoder failed).
    #[error("cannot write {}: {detail}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        detail: String,
    },

    /// An output path is one of the command's inputs, or two outputs are
    /// the same file (compared canonicalized, [`crate::safe_write`]).
    #[error(
        "{output} would write {}, which is also {other}; refusing, nothing was written",
        path.display()
    )]
    SamePath {
        /// The output option (`--out`, `-o`).
        output: String,
        /// What else the path is: `the blob (an input)`, `--csv (another
        /// output)`.
        other: String,
        /// The path, resolved.
        path: PathBuf,
    },

    /// A JSON file (or JSON inside a file) did not parse into what was
    /// expected: bad syntax, a missing field, a wrong type.
    #[error("{}: {what} is not valid: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// Which JSON document: `config.json`, or the `cases` metadata.
        what: &'static str,
        /// serde_json's description, with line and column.
        source: serde_json::Error,
    },

    /// A config value is out of range or inconsistent with another.
    #[error("{}: `{field}` {reason}", path.display())]
    Config {
        /// The config file.
        path: PathBuf,
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },

    /// A joint's parent is not an earlier joint (or the root's is not `-1`).
    #[error(
        "{}: parents[{joint}] = {parent}, but the root must have parent -1 and \
         every other joint j a parent in 0..j",
        path.display()
    )]
    Parents {
        /// The config file.
        path: PathBuf,
        /// The joint whose parent is wrong.
        joint: usize,
        /// The parent given for it.
        parent: i64,
    },

    /// A file is not a readable safetensors file (garbage, truncated, bad
    /// header or offsets).
    #[error("{}: not a valid safetensors file: {source}", path.display())]
    Safetensors {
        /// The file.
        path: PathBuf,
        /// What the safetensors parser said.
        source: safetensors::SafeTensorError,
    },

    /// A tensor the model needs is not in the file.
    #[error("{}: missing tensor `{key}`", path.display())]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The tensor's key.
        key: String,
    },

    /// A tensor is not `f32`.
    #[error("{}: tensor `{key}` has dtype {found}, expected F32", path.display())]
    WrongDtype {
        /// The file.
        path: PathBuf,
        /// The tensor's key.
        key: String,
        /// The dtype found, as safetensors names it.
        found: String,
    },

    /// A tensor has the wrong shape.
    #[error(
        "{}: tensor `{key}` has shape {}, expected {}",
        path.display(),
        Shape(found),
        Shape(expected)
    )]
    WrongShape {
        /// The file.
        path: PathBuf,
        /// The tensor's key.
        key: String,
        /// The shape the config implies.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },

    /// `config.json` and the weights disagree on a size.
    #[error(
        "config.json says {field} = {config}, but {} has `{key}` of shape {}, \
         which implies {field} = {implied}",
        path.display(),
        Shape(found)
    )]
    ConfigMismatch {
        /// The weights file.
        path: PathBuf,
        /// The config field (`hidden`, `joints`, ...).
        field: &'static str,
        /// Its value in the config.
        config: usize,
        /// The tensor whose shape gives it away.
        key: String,
        /// That tensor's shape.
        found: Vec<usize>,
        /// The value the tensor implies.
        implied: usize,
    },

    /// A tensor holds a value it must not: a NaN or an infinity anywhere, or
    /// a negative BatchNorm running variance.
    #[error(
        "{}: tensor `{key}` has {value} at flat index {index}, but {rule}",
        path.display()
    )]
    BadValue {
        /// The file.
        path: PathBuf,
        /// The tensor's key.
        key: String,
        /// The first bad element, row-major.
        index: usize,
        /// Its value.
        value: f32,
        /// The rule it breaks.
        rule: &'static str,
    },

    /// `traces.safetensors` has no `cases` entry in its `__metadata__`.
    #[error("{}: no `cases` entry in the safetensors `__metadata__`", path.display())]
    MissingCases {
        /// The traces file.
        path: PathBuf,
    },

    /// A trace case is inconsistent (a seed on a zero-latent case, a name
    /// used twice, ...).
    #[error("{}: case `{case}`: {reason}", path.display())]
    BadCase {
        /// The traces file.
        path: PathBuf,
        /// The case's name.
        case: String,
        /// What is wrong.
        reason: String,
    },

    /// A given `B_s` scales a bone of zero length (its joint sits on its
    /// parent) otherwise than the model was trained
    /// ([`crate::bone_scales`]).
    #[error(
        "{input}: bone scales on zero-length bones of template `{template}` that the model \
         was not trained with (the joint sits on its parent; the model was trained with \
         {trained} there): {bones}"
    )]
    ZeroLengthBones {
        /// Where the scales came from (a file, an option).
        input: String,
        /// The template whose B skeleton has the zero-length bones.
        template: String,
        /// The model's rule, as [`crate::bone_scales::ZeroBoneRule::describe`]
        /// writes it.
        trained: &'static str,
        /// The offending bones and their scales, e.g. `bone 10
        /// (Hips→LowerBack) = 1.2`.
        bones: String,
    },

    /// An input tensor has the wrong shape; `expected` writes an axis of
    /// any positive length as `T ≥ 1`.
    #[error(
        "{}: tensor `{key}` has shape {}, expected {expected}",
        path.display(),
        Shape(found)
    )]
    InputShape {
        /// The file.
        path: PathBuf,
        /// The tensor's key.
        key: String,
        /// The shape wanted, e.g. `[T ≥ 1, 25, 3]`.
        expected: String,
        /// The shape in the file.
        found: Vec<usize>,
    },

    /// An input value lies outside what the blob's fixed-point format holds
    /// (a bone scale that would quantize to 0 or saturate, a position out
    /// of the position range).
    #[error("{input}: {what} = {value} is outside {range}")]
    OutOfRange {
        /// Where the value came from (an option, a file).
        input: String,
        /// Which value: `B_s`, `q_B at frame 3, joint 7 (LeftHand), x`.
        what: String,
        /// The value, as text.
        value: String,
        /// The range, with its format: `the blob's bone-scale range
        /// [0.000061, 1.999939] (Q14)`.
        range: String,
    },

    /// `interaug verify`: the runtime missed an accuracy bound on the
    /// traces.
    #[error("accuracy bounds not met: {failed}")]
    BoundsNotMet {
        /// Each bound missed, with the worst value: `E_r 0.512 mm > 0.3 mm`.
        failed: String,
    },

    /// A template name the model does not have.
    #[error("unknown template `{name}`; the model has: {available}")]
    UnknownTemplate {
        /// The name asked for.
        name: String,
        /// The names the model has, comma-separated.
        available: String,
    },

    /// An input handed to the float path or a metric has the wrong size.
    #[error("{what}: expected {expected}, found {found}")]
    BadInput {
        /// Which input.
        what: &'static str,
        /// What was expected.
        expected: String,
        /// What was given.
        found: String,
    },

    /// An `interaug augment` spec is not valid (bad syntax, an unknown
    /// field, an empty axis, a bad range or shard).
    #[error("{input}: {reason}")]
    Spec {
        /// Where the spec came from (the file, an option).
        input: String,
        /// What is wrong.
        reason: String,
    },

    /// An `interaug augment` output folder cannot be used or merged: it
    /// holds another run, is not complete, or a file in it changed.
    #[error("{}: {reason}", dir.display())]
    Augment {
        /// The folder.
        dir: PathBuf,
        /// What is wrong.
        reason: String,
    },

    /// Quantization of a layer failed (a bias or scale out of range).
    #[error("cannot quantize {layer}: {reason}")]
    Quantize {
        /// The layer.
        layer: String,
        /// Why.
        reason: String,
    },

    /// The runtime rejected a blob.
    #[error("{}: {source}", path.display())]
    Blob {
        /// The blob file.
        path: PathBuf,
        /// The runtime's error.
        source: interaug_runtime::Error,
    },
}

/// Formats a shape as `[25, 64]`.
pub(crate) struct Shape<'a>(pub &'a [usize]);

impl fmt::Display for Shape<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[")?;
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{d}")?;
        }
        write!(f, "]")
    }
}

/// The exporter's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
