//! BVH motion files: one character's skeleton as fixed offsets and its
//! motion as joint rotations, the format of the CMU source data that
//! Blender, MotionBuilder and most animation tools read
//! (`docs/MOTION_FORMATS.md`, "BVH").
//!
//! The network predicts joint **positions**, whose bone lengths change a
//! little from frame to frame; a BVH file has one set of bone lengths (its
//! offsets) and a rotation per joint and frame. So writing BVH is a fit:
//!
//! ```text
//! template frame 0 (× B_s for B) ──► offsets: the rest pose, zero-length bones exactly 0
//! template, every frame          ──► the template's own rotations (the twist reference)
//! output, every frame            ──► rotations: swing from the template's bone
//!                                    directions to the output's, twist kept
//! ```
//!
//! # The skeleton in the file
//!
//! - Joints in depth-first order from the root, named by `names` (the
//!   config's joint names, or `j0`, `j1`, … when there are none). The root
//!   has `Xposition Yposition Zposition Zrotation Yrotation Xrotation`,
//!   every other joint `Zrotation Yrotation Xrotation`, in degrees, with the
//!   local rotation `R = Rz · Ry · Rx` applied to column vectors: the
//!   channels and conventions of the CMU source files
//!   (`reference/interaug_ref/data.py`).
//! - Offsets: bone `k` (parent `p` → joint `j`) of the template's frame 0,
//!   `(template[0][j] − template[0][p]) · b_s[k]`. A's file uses `b_s = 1`,
//!   B's file `B_s` (the run's: MLP2's for generate, the one asked for
//!   retarget; for adapt, which has none, B's own bone lengths measured on
//!   the given motion, [`measured_scales`]). A bone shorter than
//!   [`ZERO_BONE`] in the template (the six zero-length bones of the CMU
//!   skeleton) has the offset `0 0 0` exactly. The rest pose is therefore
//!   the template's first frame, not a T-pose.
//! - A joint without children ends in an `End Site` that continues its bone
//!   by [`END_SITE_FRACTION`] of its length (cosmetic: the data have no end
//!   points; tools draw the last bone with it).
//! - Units: the **CMU source files' units**, [`CMU_UNIT_M`] = 0.0564 m per
//!   unit (so the files overlay the source BVH of the templates), y up, as
//!   the other motion files. `Frame Time` is `1 / fps`.
//!
//! # The fit, per frame
//!
//! Joints are visited parents first; each gets a world rotation `G[j]`,
//! and the file holds the local `G[parent]ᵀ · G[j]` as Euler angles
//! (unwrapped to the previous frame's, so the curves have no 360° jumps).
//!
//! - A joint with **one** child bone of length (in the CMU skeleton every
//!   joint that has one): `G[j] = S · G_ref[j]`, where `S` is the minimal
//!   rotation (a *swing*, no turn about the bone) taking `G_ref[j]`'s bone
//!   direction to the output's. Forward kinematics then puts the child
//!   exactly along the output's bone direction.
//! - A joint whose children are all zero-length bones but whose
//!   grandchildren through them are several (the hips: both legs and the
//!   spine; the chest: the neck and both shoulders) gets the full rotation
//!   that best takes the rest vectors to the output's (Wahba's problem,
//!   solved by Horn's quaternion method); its zero-length children then
//!   take the remaining swing each, so every bone is still exact.
//! - A joint with several child bones of length (none in the CMU skeleton)
//!   gets the Wahba rotation of those bones: exact only where the output
//!   keeps the angles between them.
//! - A joint with no child bone of length: the identity, relative to its
//!   parent.
//!
//! **Twist kept from the template**: the template is positions only, so its
//! rotations are fitted the same way from its own frames, with the
//! reference `G_ref[j] = G_tpl[parent]` (no turn of a bone about itself
//! relative to its parent, and full rotations at the hips and chest from
//! the positions). The output's reference is then the template's rotation
//! of the same joint at the same frame (`G_ref[j] = G_tpl[j]`, frame
//! `min(t, T_template − 1)` for a longer adapt motion): the output's bones
//! turn from the template's directions to their own by the shortest path
//! and keep the template's twist. Where a direction is undefined (a bone
//! of length in the file whose output length is under [`ZERO_BONE`]) the
//! reference direction is used.
//!
//! # What the file gives back
//!
//! Forward kinematics of the file ([`Bvh::positions`]) is the output
//! **re-posed**: the root where the output's root is, every bone with the
//! file's length along the output's own bone direction. It is not the raw
//! output, whose bone lengths vary; `exporter/tests/bvh.rs` holds the first
//! within 1 mm on every golden case of both models and reports the second
//! (the numbers are in `docs/MOTION_FORMATS.md`).
//!
//! [`parse`] reads a BVH file back (our layout and others': any channel
//! order, End Sites, CRLF), for the tests and for checks of a written file.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::host::RunOutput;
use crate::metrics::{self, ZERO_BONE};
use crate::safe_write::OutputSet;
use crate::tensor::Clip;

/// Metres per unit of the CMU source BVH files (the cgspeed conversion's
/// ASF units; `reference/interaug_ref/data.py`'s `UNIT_TO_METRES`). The
/// written files use this unit.
pub const CMU_UNIT_M: f64 = 0.0564;

/// An End Site continues its joint's bone by this fraction of the bone's
/// length.
pub const END_SITE_FRACTION: f64 = 0.5;

/// Names of the two files of a pair.
pub const FILES: [&str; 2] = ["A.bvh", "B.bvh"];

type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

const IDENTITY: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn bad(what: &'static str, expected: impl Into<String>, found: impl Into<String>) -> Error {
    Error::BadInput {
        what,
        expected: expected.into(),
        found: found.into(),
    }
}

// --- small linear algebra, f64 -------------------------------------------------

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `None` when `|a|` is under `eps`.
fn unit(a: V3, eps: f64) -> Option<V3> {
    let n = norm(a);
    (n >= eps && n.is_finite()).then(|| scale(a, 1.0 / n))
}

fn mul(a: &M3, b: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    m
}

fn transpose(a: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[j][i];
        }
    }
    m
}

fn apply(m: &M3, v: V3) -> V3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// The minimal rotation taking the unit vector `a` to the unit vector `b`
/// (about `a × b`; no turn about either).
fn swing(a: V3, b: V3) -> M3 {
    let c = dot(a, b);
    if c < -1.0 + 1e-9 {
        // Opposite: half a turn about an axis perpendicular to `a`.
        let helper = if a[0].abs() < 0.6 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let u = unit(cross(a, helper), 1e-12).unwrap_or([0.0, 0.0, 1.0]);
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = 2.0 * u[i] * u[j] - if i == j { 1.0 } else { 0.0 };
            }
        }
        return m;
    }
    // R = I + [k]× + [k]ײ / (1 + c), k = a × b.
    let k = cross(a, b);
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let kx2 = mul(&kx, &kx);
    let f = 1.0 / (1.0 + c);
    let mut m = IDENTITY;
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] += kx[i][j] + kx2[i][j] * f;
        }
    }
    m
}

/// The eigenvector of the largest eigenvalue of a symmetric 4 × 4 matrix
/// (cyclic Jacobi rotations).
fn top_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..64 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-15 * scale.max(1e-300) {
            break;
        }
        for p in 0..4 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                a[p] = std::array::from_fn(|k| c * rp[k] - s * rq[k]);
                a[q] = std::array::from_fn(|k| s * rp[k] + c * rq[k]);
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let mut best = 0;
    for i in 1..4 {
        if a[i][i] > a[best][best] {
            best = i;
        }
    }
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

/// The rotation `R` that minimizes `Σ |v_i − R r_i|²` over the pairs
/// `(r_i, v_i)` (Wahba's problem; Horn's quaternion method), or `None` when
/// the vectors do not span a plane on either side (the rotation about
/// their line would be free).
fn wahba(pairs: &[(V3, V3)]) -> Option<M3> {
    let spans = |pick: fn(&(V3, V3)) -> V3| {
        pairs.iter().enumerate().any(|(i, a)| {
            pairs.iter().skip(i + 1).any(|b| {
                let (x, y) = (pick(a), pick(b));
                norm(cross(x, y)) > 1e-3 * norm(x) * norm(y)
            })
        })
    };
    if !spans(|p| p.0) || !spans(|p| p.1) {
        return None;
    }
    let mut s = [[0.0; 3]; 3];
    for (r, v) in pairs {
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += r[i] * v[j];
            }
        }
    }
    let (sxx, sxy, sxz) = (s[0][0], s[0][1], s[0][2]);
    let (syx, syy, syz) = (s[1][0], s[1][1], s[1][2]);
    let (szx, szy, szz) = (s[2][0], s[2][1], s[2][2]);
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = top_eigenvector(n);
    let len = (q.iter().map(|x| x * x).sum::<f64>()).sqrt();
    if !(len > 0.5 && len.is_finite()) {
        return None;
    }
    let [w, x, y, z] = q.map(|c| c / len);
    Some([
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

/// The rotation about one axis by `deg` degrees.
fn axis_rotation(axis: Axis, deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    match axis {
        Axis::X => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        Axis::Y => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        Axis::Z => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

/// `[z, y, x]` in degrees with `m = Rz(z) · Ry(y) · Rx(x)`, y in
/// [−90°, 90°].
fn euler_zyx(m: &M3) -> V3 {
    let cy = m[0][0].hypot(m[1][0]);
    let y = (-m[2][0]).atan2(cy);
    if cy < 1e-9 {
        // Gimbal lock: only z ± x is defined; x = 0.
        let z = (-m[0][1]).atan2(m[1][1]);
        return [z.to_degrees(), y.to_degrees(), 0.0];
    }
    let z = m[1][0].atan2(m[0][0]);
    let x = m[2][1].atan2(m[2][2]);
    [z.to_degrees(), y.to_degrees(), x.to_degrees()]
}

/// `v` moved by whole turns to the nearest of `prev`.
fn unwrap(v: f64, prev: f64) -> f64 {
    v + 360.0 * ((prev - v) / 360.0).round()
}

// --- the skeleton -----------------------------------------------------------

/// A skeleton's topology as the file holds it: names, parents, children,
/// the depth-first order.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    children: Vec<Vec<usize>>,
    order: Vec<usize>,
}

impl Skeleton {
    /// The skeleton of `parents` (`parents[0] = −1`, every other an earlier
    /// joint) named by `names` (one per joint; empty gives `j0`, `j1`, …).
    /// Names are written with white space and braces replaced by `_` and
    /// must then be distinct (BVH readers look joints up by name).
    pub fn new(parents: &[i64], names: &[String]) -> Result<Self> {
        let bones = metrics::bones(parents)?;
        if parents.is_empty() {
            return Err(bad("BVH skeleton", "at least one joint", "none"));
        }
        let j = parents.len();
        if !names.is_empty() && names.len() != j {
            return Err(bad(
                "BVH joint names",
                format!("{j} names, one per joint (or none)"),
                format!("{} names", names.len()),
            ));
        }
        let names: Vec<String> = (0..j)
            .map(|k| match names.get(k) {
                Some(n) if !n.trim().is_empty() => n
                    .chars()
                    .map(|c| {
                        if c.is_whitespace() || c == '{' || c == '}' {
                            '_'
                        } else {
                            c
                        }
                    })
                    .collect(),
                _ => format!("j{k}"),
            })
            .collect();
        for (k, n) in names.iter().enumerate() {
            if let Some(first) = names.iter().position(|m| m == n).filter(|&f| f != k) {
                return Err(bad(
                    "BVH joint names",
                    "distinct names",
                    format!("joints {first} and {k} are both named {n:?}"),
                ));
            }
        }
        let mut parent = vec![None; j];
        let mut children = vec![Vec::new(); j];
        for (p, c) in bones {
            parent[c] = Some(p);
            children[p].push(c);
        }
        let mut order = Vec::with_capacity(j);
        let mut stack = vec![0usize];
        while let Some(k) = stack.pop() {
            order.push(k);
            stack.extend(children[k].iter().rev());
        }
        Ok(Self {
            names,
            parents: parent,
            children,
            order,
        })
    }

    /// The number of joints.
    pub fn joints(&self) -> usize {
        self.names.len()
    }

    /// The names as written in the file, in joint order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The joints in the file's (depth-first) order.
    pub fn order(&self) -> &[usize] {
        &self.order
    }
}

/// Per-bone scales `[J − 1]` of a motion against its template: the mean
/// bone length of `motion` over its frames ÷ the template's at frame 0
/// (1 for a zero-length template bone). The offsets of B's file for
/// `adapt`, whose given B motion has no `B_s`.
pub fn measured_scales(motion: &Clip, template: &Clip, parents: &[i64]) -> Result<Vec<f32>> {
    let tpl = metrics::bone_lengths(template, 0, parents)?;
    let mut sum = vec![0.0f64; tpl.len()];
    for t in 0..motion.frames() {
        for (s, l) in sum
            .iter_mut()
            .zip(metrics::bone_lengths(motion, t, parents)?)
        {
            *s += l;
        }
    }
    let n = motion.frames().max(1) as f64;
    Ok(sum
        .iter()
        .zip(&tpl)
        .map(|(s, &l)| {
            if l < ZERO_BONE {
                1.0
            } else {
                (s / n / l) as f32
            }
        })
        .collect())
}

fn position(clip: &Clip, t: usize, j: usize) -> V3 {
    clip.position(t, j).map(f64::from)
}

/// The offsets (metres, `[J]`, the root's 0) of the file for a template and
/// bone scales ([module docs](self)).
pub fn offsets(skeleton: &Skeleton, template: &Clip, b_s: &[f32]) -> Result<Vec<V3>> {
    let j = skeleton.joints();
    if template.joints() != j || template.frames() == 0 {
        return Err(bad(
            "BVH template",
            format!("at least one frame of {j} joints"),
            format!("{:?}", template.shape()),
        ));
    }
    if b_s.len() + 1 != j {
        return Err(bad(
            "BVH bone scales",
            format!("{} values", j - 1),
            format!("{} values", b_s.len()),
        ));
    }
    if let Some((k, v)) = b_s
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        return Err(bad(
            "BVH bone scales",
            "positive finite scales",
            format!("b_s[{k}] = {v}"),
        ));
    }
    let mut out = vec![[0.0; 3]; j];
    for (c, o) in out.iter_mut().enumerate() {
        if let Some(p) = skeleton.parents[c] {
            let v = sub(position(template, 0, c), position(template, 0, p));
            if !v.iter().all(|x| x.is_finite()) {
                return Err(bad(
                    "BVH template",
                    "finite positions",
                    format!("joint {c} at frame 0"),
                ));
            }
            *o = if norm(v) < ZERO_BONE {
                [0.0; 3]
            } else {
                scale(v, f64::from(b_s[c - 1]))
            };
        }
    }
    Ok(out)
}

/// How a fit chooses the reference rotation of each joint.
enum Reference<'r> {
    /// The parent's fitted rotation (the template's own fit).
    Parent,
    /// The template's rotation of the same joint (the output's fit).
    Template(&'r [M3]),
}

/// The world rotations `[J]` of one frame: `pos` are the positions
/// (metres), `offsets` the file's ([module docs](self), "The fit").
fn fit_frame(sk: &Skeleton, offsets: &[V3], pos: &[V3], reference: &Reference<'_>) -> Vec<M3> {
    let j = sk.joints();
    let mut g = vec![IDENTITY; j];
    for &k in &sk.order {
        let parent_g = sk.parents[k].map_or(IDENTITY, |p| g[p]);
        let reference = match reference {
            Reference::Parent => parent_g,
            Reference::Template(t) => t[k],
        };
        // The output's direction of bone `c` (from its parent), or the
        // reference's where the output bone has no length.
        let direction = |c: usize, rest: V3| -> V3 {
            let p = sk.parents[c].unwrap_or(c);
            unit(sub(pos[c], pos[p]), ZERO_BONE)
                .unwrap_or_else(|| apply(&reference, unit(rest, 0.0).unwrap_or([0.0, 1.0, 0.0])))
        };
        let direct: Vec<usize> = sk.children[k]
            .iter()
            .copied()
            .filter(|&c| norm(offsets[c]) > 0.0)
            .collect();
        // Child bones of length reached through zero-length bones.
        let mut through = Vec::new();
        let mut todo: Vec<usize> = sk.children[k].clone();
        while let Some(c) = todo.pop() {
            if norm(offsets[c]) > 0.0 {
                through.push(c);
            } else {
                todo.extend(sk.children[c].iter().copied());
            }
        }
        let targets = if direct.is_empty() { &through } else { &direct };
        let pairs: Vec<(V3, V3)> = targets
            .iter()
            .map(|&c| {
                let r = offsets[c];
                (r, scale(direction(c, r), norm(r)))
            })
            .collect();
        g[k] = match pairs.as_slice() {
            [] => parent_g,
            [(r, v), ..] => {
                let swing_fit = || {
                    let from = apply(&reference, unit(*r, 0.0).unwrap_or([0.0, 1.0, 0.0]));
                    let to = unit(*v, 0.0).unwrap_or(from);
                    mul(&swing(from, to), &reference)
                };
                if pairs.len() == 1 {
                    swing_fit()
                } else {
                    wahba(&pairs).unwrap_or_else(swing_fit)
                }
            }
        };
    }
    g
}

/// The positions of frame `t` of `clip` in `f64`, checked finite.
fn frame_positions(clip: &Clip, t: usize, what: &'static str) -> Result<Vec<V3>> {
    let v: Vec<V3> = (0..clip.joints()).map(|j| position(clip, t, j)).collect();
    if let Some(j) = v.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(bad(
            what,
            "finite positions",
            format!("frame {t}, joint {j}"),
        ));
    }
    Ok(v)
}

/// Formats a number with 6 decimals, without a negative zero.
fn num(s: &mut String, v: f64) {
    let text = format!("{v:.6}");
    if text
        .trim_start_matches('-')
        .bytes()
        .all(|b| b == b'0' || b == b'.')
    {
        s.push_str("0.000000");
    } else {
        s.push_str(&text);
    }
}

/// The text of one character's BVH file: `motion` (`[T, J, 3]` metres, y
/// up) on the skeleton of `template` scaled by `b_s` (`[J − 1]`; all 1 for
/// A), rotations fitted against `template` (`[T_tpl, J, 3]`), at `fps`
/// ([module docs](self)).
pub fn character(
    skeleton: &Skeleton,
    motion: &Clip,
    template: &Clip,
    b_s: &[f32],
    fps: f32,
) -> Result<String> {
    let j = skeleton.joints();
    if !(fps.is_finite() && fps > 0.0) {
        return Err(bad("frame rate", "a positive fps", fps.to_string()));
    }
    if motion.joints() != j || motion.frames() == 0 {
        return Err(bad(
            "BVH motion",
            format!("at least one frame of {j} joints"),
            format!("{:?}", motion.shape()),
        ));
    }
    let offsets = offsets(skeleton, template, b_s)?;
    let unit_len = 1.0 / CMU_UNIT_M;

    let mut s = String::from("HIERARCHY\n");
    // Depth-first, closing braces as the walk climbs back.
    let depth_of = |mut k: usize| {
        let mut d = 0;
        while let Some(p) = skeleton.parents[k] {
            d += 1;
            k = p;
        }
        d
    };
    let mut open: Vec<usize> = Vec::new();
    for &k in &skeleton.order {
        let d = depth_of(k);
        while open.len() > d {
            open.pop();
            s.push_str(&"\t".repeat(open.len()));
            s.push_str("}\n");
        }
        let tab = "\t".repeat(d);
        let _ = writeln!(
            s,
            "{tab}{} {}",
            if d == 0 { "ROOT" } else { "JOINT" },
            skeleton.names[k]
        );
        let _ = writeln!(s, "{tab}{{");
        s.push_str(&tab);
        s.push_str("\tOFFSET ");
        for (i, v) in offsets[k].iter().enumerate() {
            if i > 0 {
                s.push(' ');
            }
            num(&mut s, v * unit_len);
        }
        s.push('\n');
        if d == 0 {
            let _ = writeln!(
                s,
                "{tab}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            );
        } else {
            let _ = writeln!(s, "{tab}\tCHANNELS 3 Zrotation Yrotation Xrotation");
        }
        if skeleton.children[k].is_empty() {
            let _ = writeln!(s, "{tab}\tEnd Site\n{tab}\t{{");
            s.push_str(&tab);
            s.push_str("\t\tOFFSET ");
            for (i, v) in offsets[k].iter().enumerate() {
                if i > 0 {
                    s.push(' ');
                }
                num(&mut s, v * unit_len * END_SITE_FRACTION);
            }
            let _ = writeln!(s, "\n{tab}\t}}");
        }
        open.push(k);
    }
    while let Some(_k) = open.pop() {
        s.push_str(&"\t".repeat(open.len()));
        s.push_str("}\n");
    }
    let _ = writeln!(s, "MOTION\nFrames: {}", motion.frames());
    let _ = writeln!(s, "Frame Time: {}", 1.0 / f64::from(fps));

    // The template's own rotations (the twist reference), then the output's.
    let mut tpl_g: Vec<Vec<M3>> = Vec::with_capacity(template.frames());
    for t in 0..template.frames() {
        let p = frame_positions(template, t, "BVH template")?;
        tpl_g.push(fit_frame(skeleton, &offsets, &p, &Reference::Parent));
    }
    let mut prev: Vec<V3> = vec![[0.0; 3]; j];
    for t in 0..motion.frames() {
        let p = frame_positions(motion, t, "BVH motion")?;
        let tpl = tpl_g
            .get(t.min(tpl_g.len().saturating_sub(1)))
            .map_or(&[][..], Vec::as_slice);
        if tpl.len() != j {
            return Err(bad("BVH template", "at least one frame", "none"));
        }
        let g = fit_frame(skeleton, &offsets, &p, &Reference::Template(tpl));
        let mut first = true;
        let mut field = |s: &mut String, v: f64| {
            if !first {
                s.push(' ');
            }
            first = false;
            num(s, v);
        };
        for &k in &skeleton.order {
            let local = match skeleton.parents[k] {
                Some(par) => mul(&transpose(&g[par]), &g[k]),
                None => {
                    for v in p[k] {
                        field(&mut s, v * unit_len);
                    }
                    g[k]
                }
            };
            let e = euler_zyx(&local);
            let e = if t == 0 {
                e
            } else {
                [0, 1, 2].map(|i| unwrap(e[i], prev[k][i]))
            };
            prev[k] = e;
            for v in e {
                field(&mut s, v);
            }
        }
        s.push('\n');
    }
    Ok(s)
}

/// The paths [`write_pair`] writes in `dir`: `A.bvh`, `B.bvh`.
pub fn pair_files(dir: &Path) -> Vec<PathBuf> {
    FILES.iter().map(|f| dir.join(f)).collect()
}

/// The texts of A's and B's files for a run ([`character`]): A on its
/// template's skeleton, B on its template's × the run's `B_s` (for adapt,
/// [`measured_scales`] of the given motion).
pub fn pair(
    skeleton: &Skeleton,
    parents: &[i64],
    run: &RunOutput,
    template_a: &Clip,
    template_b: &Clip,
    fps: f32,
) -> Result<[String; 2]> {
    let ones = vec![1.0f32; skeleton.joints().saturating_sub(1)];
    let b_s = match &run.b_s {
        Some(b) => b.clone(),
        None => measured_scales(&run.q_b, template_b, parents)?,
    };
    Ok([
        character(skeleton, &run.q_a, template_a, &ones, fps)?,
        character(skeleton, &run.q_b, template_b, &b_s, fps)?,
    ])
}

/// Stages [`pair`] as `dir/A.bvh` and `dir/B.bvh` (the folder created if
/// missing) and returns their paths.
pub fn write_pair(
    out: &mut OutputSet,
    dir: &Path,
    skeleton: &Skeleton,
    parents: &[i64],
    run: &RunOutput,
    templates: (&Clip, &Clip),
    fps: f32,
) -> Result<Vec<PathBuf>> {
    let texts = pair(skeleton, parents, run, templates.0, templates.1, fps)?;
    let files = pair_files(dir);
    for (path, text) in files.iter().zip(&texts) {
        out.stage(path, text.as_bytes())?;
    }
    Ok(files)
}

// --- reading BVH back --------------------------------------------------------

/// A rotation or translation axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

/// One channel of a joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// `Xposition` …: a translation added to the offset.
    Position(Axis),
    /// `Xrotation` …: degrees, multiplied on the right in the order listed.
    Rotation(Axis),
}

/// One joint of a parsed file.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Its name.
    pub name: String,
    /// Its parent's index in [`Bvh::joints`] (`None`: the root).
    pub parent: Option<usize>,
    /// `OFFSET`, file units.
    pub offset: [f64; 3],
    /// `CHANNELS`, in order.
    pub channels: Vec<Channel>,
    /// The End Site's offset, if it has one.
    pub end_site: Option<[f64; 3]>,
}

/// A parsed BVH file.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    /// The joints in file order.
    pub joints: Vec<Joint>,
    /// `Frame Time`, seconds.
    pub frame_time: f64,
    /// Channel values per frame, in joint and channel order.
    pub frames: Vec<Vec<f64>>,
}

fn parse_error(line: usize, reason: impl Into<String>) -> Error {
    bad("BVH file", format!("valid BVH at line {line}"), reason)
}

/// Reads a BVH text: `HIERARCHY` with `ROOT`, `JOINT`, `End Site`,
/// `OFFSET` and `CHANNELS`, then `MOTION`, `Frames:`, `Frame Time:` and one
/// line of channel values per frame. Errors name the line.
pub fn parse(text: &str) -> Result<Bvh> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    let mut next = || lines.by_ref().find(|(_, l)| !l.is_empty());
    match next() {
        Some((_, "HIERARCHY")) => {}
        Some((n, l)) => return Err(parse_error(n, format!("expected HIERARCHY, found {l:?}"))),
        None => return Err(parse_error(1, "empty file")),
    }
    let mut joints: Vec<Joint> = Vec::new();
    // The open blocks: a joint's index, or None for an End Site.
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut pending: Option<Option<usize>> = None;
    let mut seen_root = false;
    let motion_line;
    loop {
        let Some((n, l)) = next() else {
            return Err(parse_error(0, "no MOTION section"));
        };
        let mut words = l.split_whitespace();
        let key = words.next().unwrap_or("");
        match key {
            "ROOT" | "JOINT" => {
                if (key == "ROOT") == seen_root || (key == "ROOT" && !stack.is_empty()) {
                    return Err(parse_error(n, format!("unexpected {key}")));
                }
                seen_root = true;
                let name = words.collect::<Vec<_>>().join(" ");
                if name.is_empty() {
                    return Err(parse_error(n, format!("{key} without a name")));
                }
                let parent = match stack.last() {
                    Some(Some(p)) => Some(*p),
                    Some(None) => return Err(parse_error(n, "a joint inside an End Site")),
                    None if key == "ROOT" => None,
                    None => return Err(parse_error(n, "a JOINT outside the ROOT")),
                };
                joints.push(Joint {
                    name,
                    parent,
                    offset: [0.0; 3],
                    channels: Vec::new(),
                    end_site: None,
                });
                pending = Some(Some(joints.len() - 1));
            }
            "End" => {
                if words.next() != Some("Site") {
                    return Err(parse_error(n, "expected End Site"));
                }
                match stack.last() {
                    Some(Some(_)) => pending = Some(None),
                    _ => return Err(parse_error(n, "an End Site outside a joint")),
                }
            }
            "{" => match pending.take() {
                Some(p) => stack.push(p),
                None => return Err(parse_error(n, "a { without ROOT, JOINT or End Site")),
            },
            "}" => {
                if stack.pop().is_none() {
                    return Err(parse_error(n, "a } without a block"));
                }
            }
            "OFFSET" => {
                let v: Vec<f64> = words
                    .map(str::parse::<f64>)
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|e| parse_error(n, format!("OFFSET: {e}")))?;
                let v: [f64; 3] = v.try_into().map_err(|v: Vec<f64>| {
                    parse_error(n, format!("OFFSET with {} values", v.len()))
                })?;
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(parse_error(n, "OFFSET not finite"));
                }
                match stack.last() {
                    Some(Some(k)) => joints[*k].offset = v,
                    Some(None) => {
                        // The End Site's parent is the innermost joint.
                        if let Some(Some(k)) = stack.iter().rev().find(|b| b.is_some()) {
                            joints[*k].end_site = Some(v);
                        }
                    }
                    None => return Err(parse_error(n, "OFFSET outside a block")),
                }
            }
            "CHANNELS" => {
                let Some(Some(k)) = stack.last() else {
                    return Err(parse_error(n, "CHANNELS outside a joint"));
                };
                let count: usize = words
                    .next()
                    .and_then(|c| c.parse().ok())
                    .ok_or_else(|| parse_error(n, "CHANNELS without a count"))?;
                let mut channels = Vec::with_capacity(count);
                for w in words {
                    let axis = match w.chars().next() {
                        Some('X' | 'x') => Axis::X,
                        Some('Y' | 'y') => Axis::Y,
                        Some('Z' | 'z') => Axis::Z,
                        _ => return Err(parse_error(n, format!("unknown channel {w:?}"))),
                    };
                    let rest = w.get(1..).unwrap_or("").to_ascii_lowercase();
                    channels.push(match rest.as_str() {
                        "position" => Channel::Position(axis),
                        "rotation" => Channel::Rotation(axis),
                        _ => return Err(parse_error(n, format!("unknown channel {w:?}"))),
                    });
                }
                if channels.len() != count {
                    return Err(parse_error(
                        n,
                        format!("CHANNELS {count} lists {}", channels.len()),
                    ));
                }
                joints[*k].channels = channels;
            }
            "MOTION" => {
                if !stack.is_empty() || joints.is_empty() {
                    return Err(parse_error(n, "MOTION before the hierarchy is closed"));
                }
                motion_line = n;
                break;
            }
            other => return Err(parse_error(n, format!("unexpected {other:?}"))),
        }
    }
    let frames_n: usize = match next() {
        Some((n, l)) => l
            .strip_prefix("Frames:")
            .and_then(|v| v.trim().parse().ok())
            .ok_or_else(|| parse_error(n, format!("expected Frames: N, found {l:?}")))?,
        None => return Err(parse_error(motion_line, "no Frames: line")),
    };
    let frame_time: f64 = match next() {
        Some((n, l)) => l
            .strip_prefix("Frame Time:")
            .and_then(|v| v.trim().parse().ok())
            .filter(|v: &f64| v.is_finite() && *v > 0.0)
            .ok_or_else(|| parse_error(n, format!("expected Frame Time: SECONDS, found {l:?}")))?,
        None => return Err(parse_error(motion_line, "no Frame Time: line")),
    };
    let width: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut frames = Vec::with_capacity(frames_n);
    while let Some((n, l)) = next() {
        let v: Vec<f64> = l
            .split_whitespace()
            .map(str::parse::<f64>)
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| parse_error(n, format!("frame {}: {e}", frames.len())))?;
        if v.len() != width || !v.iter().all(|x| x.is_finite()) {
            return Err(parse_error(
                n,
                format!(
                    "frame {}: {} values, {width} finite ones expected",
                    frames.len(),
                    v.len()
                ),
            ));
        }
        frames.push(v);
    }
    if frames.len() != frames_n {
        return Err(parse_error(
            motion_line,
            format!("Frames: {frames_n}, but {} frame lines", frames.len()),
        ));
    }
    Ok(Bvh {
        joints,
        frame_time,
        frames,
    })
}

impl Bvh {
    /// The joint called `name`.
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Forward kinematics of one frame's values: world positions (file
    /// units) and world rotations of every joint, in file order.
    fn pose(&self, frame: &[f64]) -> Result<(Vec<V3>, Vec<M3>)> {
        let j = self.joints.len();
        let mut pos: Vec<V3> = Vec::with_capacity(j);
        let mut rot: Vec<M3> = Vec::with_capacity(j);
        let mut col = frame.iter();
        for joint in &self.joints {
            let mut t = joint.offset;
            let mut r = IDENTITY;
            for ch in &joint.channels {
                let v = *col
                    .next()
                    .ok_or_else(|| bad("BVH frame", "a value per channel", "too few"))?;
                match ch {
                    Channel::Position(a) => t[*a as usize] += v,
                    Channel::Rotation(a) => r = mul(&r, &axis_rotation(*a, v)),
                }
            }
            let (p, g) = match joint.parent.and_then(|p| pos.get(p).zip(rot.get(p))) {
                Some((pp, pg)) => (add(*pp, apply(pg, t)), mul(pg, &r)),
                None => (t, r),
            };
            pos.push(p);
            rot.push(g);
        }
        Ok((pos, rot))
    }

    /// Forward kinematics: the world position of every joint (file order)
    /// in every frame, × `unit_m` (metres per file unit; [`CMU_UNIT_M`] for
    /// our files).
    pub fn positions(&self, unit_m: f64) -> Result<Clip> {
        let j = self.joints.len();
        let mut data = Vec::with_capacity(self.frames.len() * j * 3);
        for frame in &self.frames {
            let (pos, _) = self.pose(frame)?;
            data.extend(pos.iter().flatten().map(|v| (v * unit_m) as f32));
        }
        Clip::from_vec(self.frames.len(), j, data)
    }

    /// The world rotation of every joint (file order) in every frame, as
    /// row-major 3 × 3 matrices acting on column vectors.
    pub fn rotations(&self) -> Result<Vec<Vec<[[f64; 3]; 3]>>> {
        self.frames
            .iter()
            .map(|f| self.pose(f).map(|(_, r)| r))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &M3, b: &M3, tol: f64) -> bool {
        (0..3).all(|i| (0..3).all(|j| (a[i][j] - b[i][j]).abs() < tol))
    }

    fn rot_zyx(e: V3) -> M3 {
        mul(
            &mul(&axis_rotation(Axis::Z, e[0]), &axis_rotation(Axis::Y, e[1])),
            &axis_rotation(Axis::X, e[2]),
        )
    }

    #[test]
    fn euler_round_trips_and_swing_is_minimal() {
        for e in [
            [10.0, 20.0, 30.0],
            [-170.0, 89.0, 45.0],
            [0.0, -90.0, 0.0],
            [120.0, -45.0, -160.0],
        ] {
            let m = rot_zyx(e);
            let back = rot_zyx(euler_zyx(&m));
            assert!(close(&m, &back, 1e-9), "{e:?}");
        }
        let (a, b) = ([1.0, 0.0, 0.0], [0.0, 0.6, 0.8]);
        let s = swing(a, b);
        let got = apply(&s, a);
        assert!(norm(sub(got, b)) < 1e-12);
        // No turn about the axis a × b: it stays fixed.
        let axis = unit(cross(a, b), 0.0).unwrap();
        assert!(norm(sub(apply(&s, axis), axis)) < 1e-12);
        // Opposite vectors: half a turn.
        let s = swing(a, [-1.0, 0.0, 0.0]);
        assert!(norm(add(apply(&s, a), a)) < 1e-12);
    }

    #[test]
    fn wahba_recovers_a_rotation() {
        let r = rot_zyx([33.0, -12.0, 71.0]);
        let rest = [[1.0, 0.2, 0.0], [-0.3, 1.0, 0.5], [0.0, -0.4, 2.0]];
        let pairs: Vec<(V3, V3)> = rest.iter().map(|&v| (v, apply(&r, v))).collect();
        assert!(close(&wahba(&pairs).unwrap(), &r, 1e-10));
        // Collinear vectors leave the rotation about them free.
        assert!(wahba(&[
            ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
            ([2.0, 0.0, 0.0], [0.0, 2.0, 0.0])
        ])
        .is_none());
    }

    #[test]
    fn parse_reads_what_character_writes_and_errors_name_the_line() {
        // Root, a zero-length joint, a bone of length and a leaf.
        let parents = [-1, 0, 1, 2];
        let sk = Skeleton::new(&parents, &[]).unwrap();
        let tpl = Clip::from_vec(
            1,
            4,
            vec![0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.5, 0.0, 0.2, 1.5, 0.0],
        )
        .unwrap();
        let motion = Clip::from_vec(
            2,
            4,
            vec![
                0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.5, 0.0, 0.2, 1.5, 0.0, //
                0.1, 1.0, 0.0, 0.1, 1.0, 0.0, 0.1, 1.0, 0.6, 0.1, 1.2, 0.6,
            ],
        )
        .unwrap();
        let text = character(&sk, &motion, &tpl, &[1.0, 1.0, 2.0], 30.0).unwrap();
        let b = parse(&text).unwrap();
        assert_eq!(b.joints.len(), 4);
        assert_eq!(b.joints[1].offset, [0.0; 3]);
        assert_eq!(b.frames.len(), 2);
        assert!(b.joints[3].end_site.is_some());
        // The leaf bone scaled by 2: 0.4 m.
        assert!((b.joints[3].offset[0] * CMU_UNIT_M - 0.4).abs() < 1e-6);
        let p = b.positions(CMU_UNIT_M).unwrap();
        // Frame 1: the spine bone (0.5 m) along +z, the leaf (0.4 m) up.
        let want = [
            [0.1, 1.0, 0.0],
            [0.1, 1.0, 0.0],
            [0.1, 1.0, 0.5],
            [0.1, 1.4, 0.5],
        ];
        for (k, w) in want.iter().enumerate() {
            let got = p.position(1, k).map(f64::from);
            assert!(norm(sub(got, *w)) < 1e-5, "joint {k}: {got:?}");
        }
        let cut = text.replace("Frames: 2", "Frames: 3");
        assert!(parse(&cut).unwrap_err().to_string().contains("frame lines"));
        let e = parse(&text.replace("OFFSET", "OFSET"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 4"), "{e}");
        assert!(parse("").is_err());
        assert!(character(&sk, &motion, &tpl, &[1.0, 1.0], 30.0).is_err());
        assert!(character(&sk, &motion, &tpl, &[1.0, 1.0, 1.0], 0.0).is_err());
        let names = vec!["a".to_owned(), "b".into(), "a".into(), "c".into()];
        assert!(Skeleton::new(&parents, &names).is_err());
    }
}
