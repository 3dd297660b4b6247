//! Pictures of two-person motions: an animated GIF of the two skeletons, a
//! contact sheet PNG of a few frames side by side, and PNG line plots.
//!
//! Everything is drawn with `plotters` into an RGB buffer; PNGs are saved by
//! its bitmap encoder, GIFs by the `gif` crate with a fixed palette (the few
//! colours drawn here, blended towards white for the anti-aliased text), so
//! frames stay crisp and files small. Text is DejaVu Sans, embedded (no
//! system font needed), laid out by the `Crisp` backend of `render/crisp.rs`.
//!
//! Views: the **side view** looks across the line between the two roots at
//! frame 0 (that line runs left to right, y up), the **top view** looks down
//! on the floor with the same left-to-right axis. Both keep metres
//! isotropic (one scale for both axes of a view) and fixed over the whole
//! clip, so motion is not hidden by rescaling.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{Error, Result};
use crate::safe_write::{write_error, OutputSet};
use crate::tensor::Clip;

mod crisp;

use crisp::Crisp;

/// Colour of character A (the one who adapts).
pub const COLOR_A: RGBColor = RGBColor(31, 100, 200);
/// Colour of character B (the one whose skeleton changes).
pub const COLOR_B: RGBColor = RGBColor(222, 90, 20);
/// Colour of the key contact pair (its joints and the line between them).
pub const COLOR_CONTACT: RGBColor = RGBColor(20, 150, 60);
/// A's colour for a reference motion drawn underneath (the template).
pub const GHOST_A: RGBColor = RGBColor(160, 190, 235);
/// B's colour for a reference motion drawn underneath.
pub const GHOST_B: RGBColor = RGBColor(245, 190, 160);
const TEXT: RGBColor = RGBColor(30, 30, 30);
const FAINT: RGBColor = RGBColor(200, 200, 200);
/// The family name text styles ask for (the backend draws DejaVu Sans).
const FONT: &str = "sans-serif";

/// Line colours for plots, in order.
pub const SERIES: [RGBColor; 6] = [
    RGBColor(31, 100, 200),
    RGBColor(222, 90, 20),
    RGBColor(20, 150, 60),
    RGBColor(150, 60, 170),
    RGBColor(120, 120, 120),
    RGBColor(190, 40, 60),
];

fn render_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::BadInput {
        what: "rendering",
        expected: format!("a picture written to {}", path.display()),
        found: e.to_string(),
    }
}

/// Checks the embedded font once.
fn fonts() -> Result<()> {
    if crisp::fonts_ok() {
        Ok(())
    } else {
        Err(Error::BadInput {
            what: "embedded font",
            expected: "a TrueType font".into(),
            found: "data ab_glyph rejects".into(),
        })
    }
}

fn font(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&TEXT)
}

/// The skeleton both characters share.
#[derive(Clone, Debug)]
pub struct Skeleton {
    /// `(parent, child)` joint pairs (see [`crate::metrics::bones`]).
    pub bones: Vec<(usize, usize)>,
    /// The key contact pair `[joint of A, joint of B]`, highlighted.
    pub contact: Option<[usize; 2]>,
    /// The contact pair's words for captions (`RightHand–RightHand`).
    pub contact_name: String,
    /// The head joint, drawn as a dot.
    pub head: Option<usize>,
}

/// One interaction to draw: A's and B's motions.
#[derive(Clone, Copy, Debug)]
pub struct Pair<'a> {
    /// A's motion.
    pub a: &'a Clip,
    /// B's motion (may have a different frame count).
    pub b: &'a Clip,
}

impl Pair<'_> {
    /// The longer of the two clips.
    pub fn frames(&self) -> usize {
        self.a.frames().max(self.b.frames())
    }
}

/// Frame `t` of a clip, the last one past its end.
fn frame_at(c: &Clip, t: usize) -> &[f32] {
    c.frame(t.min(c.frames().saturating_sub(1)))
}

fn at(frame: &[f32], j: usize) -> [f32; 3] {
    let p = frame.get(3 * j..3 * j + 3).unwrap_or(&[0.0; 3]);
    [p[0], p[1], p[2]]
}

/// The horizontal axes of the views: `u` from A's root to B's root at frame
/// 0 (left to right on screen), `w` across it (up in the top view).
#[derive(Clone, Copy, Debug)]
struct Basis {
    u: [f32; 2],
    w: [f32; 2],
}

impl Basis {
    fn new(p: Pair<'_>) -> Self {
        let (ra, rb) = (at(frame_at(p.a, 0), 0), at(frame_at(p.b, 0), 0));
        let (dx, dz) = (rb[0] - ra[0], rb[2] - ra[2]);
        let n = (dx * dx + dz * dz).sqrt();
        let u = if n > 1e-3 && n.is_finite() {
            [dx / n, dz / n]
        } else {
            [1.0, 0.0]
        };
        // Screen right = u, screen up = w, viewer on +y: u × w = +y.
        Self {
            u,
            w: [u[1], -u[0]],
        }
    }

    fn side(&self, p: [f32; 3]) -> [f32; 2] {
        [p[0] * self.u[0] + p[2] * self.u[1], p[1]]
    }

    fn top(&self, p: [f32; 3]) -> [f32; 2] {
        [
            p[0] * self.u[0] + p[2] * self.u[1],
            p[0] * self.w[0] + p[2] * self.w[1],
        ]
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Side,
    Top,
}

/// A view's fixed mapping from metres to the pixels of a panel.
#[derive(Clone, Copy, Debug)]
struct View {
    kind: Kind,
    basis: Basis,
    scale: f32,
    centre: [f32; 2],
    panel: (i32, i32),
    /// Lowest point (side view: the floor line).
    floor: f32,
}

impl View {
    /// Fits every frame of `pairs` into a `w × h` panel with a margin.
    fn fit(kind: Kind, basis: Basis, pairs: &[Pair<'_>], (w, h): (u32, u32)) -> Self {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in pairs {
            for c in [p.a, p.b] {
                for t in 0..c.frames() {
                    let f = c.frame(t);
                    for j in 0..c.joints() {
                        let q = match kind {
                            Kind::Side => basis.side(at(f, j)),
                            Kind::Top => basis.top(at(f, j)),
                        };
                        for k in 0..2 {
                            if q[k].is_finite() {
                                lo[k] = lo[k].min(q[k]);
                                hi[k] = hi[k].max(q[k]);
                            }
                        }
                    }
                }
            }
        }
        if !(lo[0].is_finite() && lo[1].is_finite()) {
            lo = [-1.0; 2];
            hi = [1.0; 2];
        }
        let span = |k: usize| (hi[k] - lo[k]).max(0.5);
        let margin = 0.07;
        let scale = ((w as f32) * (1.0 - 2.0 * margin) / span(0))
            .min((h as f32) * (1.0 - 2.0 * margin) / span(1));
        Self {
            kind,
            basis,
            scale,
            centre: [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
            panel: (w as i32, h as i32),
            floor: lo[1],
        }
    }

    fn px(&self, p: [f32; 3]) -> (i32, i32) {
        let q = match self.kind {
            Kind::Side => self.basis.side(p),
            Kind::Top => self.basis.top(p),
        };
        self.px2(q)
    }

    fn px2(&self, q: [f32; 2]) -> (i32, i32) {
        let x = self.panel.0 as f32 / 2.0 + (q[0] - self.centre[0]) * self.scale;
        let y = self.panel.1 as f32 / 2.0 - (q[1] - self.centre[1]) * self.scale;
        (x.round() as i32, y.round() as i32)
    }
}

/// How one interaction is drawn in a panel.
#[derive(Clone, Copy, Debug)]
pub struct Look {
    /// A's and B's colours.
    pub colors: [RGBColor; 2],
    /// Bone line width in pixels.
    pub width: u32,
    /// Whether to mark the contact pair.
    pub contact: bool,
}

impl Look {
    /// The result: full colours, thick, contact marked.
    pub const MAIN: Look = Look {
        colors: [COLOR_A, COLOR_B],
        width: 3,
        contact: true,
    };
    /// A reference underneath: pale, thin, unmarked.
    pub const GHOST: Look = Look {
        colors: [GHOST_A, GHOST_B],
        width: 2,
        contact: false,
    };
}

type Area<'b> = DrawingArea<Crisp<'b>, Shift>;
type DrawResult = std::result::Result<(), String>;

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn draw_floor(area: &Area<'_>, v: &View) -> DrawResult {
    if v.kind == Kind::Side {
        let (_, y) = v.px2([0.0, v.floor]);
        area.draw(&PathElement::new(
            vec![(8, y + 2), (v.panel.0 - 8, y + 2)],
            FAINT.stroke_width(1),
        ))
        .map_err(e2s)?;
    }
    Ok(())
}

fn draw_pair(
    area: &Area<'_>,
    v: &View,
    skel: &Skeleton,
    p: Pair<'_>,
    t: usize,
    look: Look,
) -> DrawResult {
    let frames = [frame_at(p.a, t), frame_at(p.b, t)];
    // B first, so A (the one who adapts) is on top where they overlap.
    for who in [1, 0] {
        let f = frames[who];
        let style = look.colors[who].stroke_width(look.width);
        for &(pa, ch) in &skel.bones {
            let (x0, x1) = (v.px(at(f, pa)), v.px(at(f, ch)));
            area.draw(&PathElement::new(vec![x0, x1], style))
                .map_err(e2s)?;
        }
        if let Some(h) = skel.head {
            let r = if look.width >= 3 { 6 } else { 4 };
            area.draw(&Circle::new(v.px(at(f, h)), r, look.colors[who].filled()))
                .map_err(e2s)?;
        }
    }
    if let (true, Some([ja, jb])) = (look.contact, skel.contact) {
        let (pa, pb) = (v.px(at(frames[0], ja)), v.px(at(frames[1], jb)));
        area.draw(&PathElement::new(
            vec![pa, pb],
            COLOR_CONTACT.stroke_width(2),
        ))
        .map_err(e2s)?;
        for q in [pa, pb] {
            area.draw(&Circle::new(q, 5, COLOR_CONTACT.stroke_width(2)))
                .map_err(e2s)?;
        }
    }
    Ok(())
}

/// Distance between the contact pair's joints at frame `t` (metres).
pub fn contact_distance(p: Pair<'_>, pair: [usize; 2], t: usize) -> f32 {
    let (a, b) = (at(frame_at(p.a, t), pair[0]), at(frame_at(p.b, t), pair[1]));
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// An animation: `main` drawn over `ghost` (e.g. the result over the
/// template), side and top views, one GIF frame per `step` frames.
#[derive(Clone, Debug)]
pub struct Animation<'a> {
    /// The skeleton.
    pub skeleton: &'a Skeleton,
    /// The interaction shown.
    pub main: Pair<'a>,
    /// A reference drawn pale underneath.
    pub ghost: Option<Pair<'a>>,
    /// First caption line (e.g. `handshake · retarget, B ×1.20 · fixed point`).
    pub title: String,
    /// Frames per second of the clips.
    pub fps: f32,
    /// Draw every `step`-th frame (1: all).
    pub step: usize,
    /// Pixel size.
    pub size: (u32, u32),
}

const CAPTION_H: u32 = 52;

fn legend(area: &Area<'_>, x: i32, y: i32, ghost: bool, skel: &Skeleton) -> DrawResult {
    let mut x = x;
    let items: Vec<(RGBColor, String)> = {
        let mut v = vec![
            (COLOR_A, "A (adapts)".to_owned()),
            (COLOR_B, "B (resized)".to_owned()),
        ];
        if ghost {
            v.push((GHOST_A, "template (pale)".to_owned()));
        }
        if skel.contact.is_some() {
            v.push((COLOR_CONTACT, format!("contact {}", skel.contact_name)));
        }
        v
    };
    for (c, label) in items {
        area.draw(&PathElement::new(
            vec![(x, y + 7), (x + 18, y + 7)],
            c.stroke_width(4),
        ))
        .map_err(e2s)?;
        let style = font(14);
        let w = area.estimate_text_size(&label, &style).map_err(e2s)?.0 as i32;
        area.draw(&Text::new(label, (x + 24, y), style))
            .map_err(e2s)?;
        x += 24 + w + 18;
    }
    Ok(())
}

fn draw_animation_frame(
    area: &Area<'_>,
    a: &Animation<'_>,
    views: &[View; 2],
    t: usize,
) -> DrawResult {
    area.fill(&WHITE).map_err(e2s)?;
    let (caption, body) = area.split_vertically(CAPTION_H);
    let frames = a.main.frames();
    let secs = t as f32 / a.fps;
    caption
        .draw(&Text::new(
            format!(
                "{} · frame {t}/{} ({secs:.2} s)",
                a.title,
                frames.saturating_sub(1)
            ),
            (10, 6),
            font(16),
        ))
        .map_err(e2s)?;
    legend(&caption, 10, 30, a.ghost.is_some(), a.skeleton)?;
    if let Some([ja, jb]) = a.skeleton.contact {
        let d = contact_distance(a.main, [ja, jb], t);
        let style = font(14).pos(Pos::new(HPos::Right, VPos::Top));
        caption
            .draw(&Text::new(
                format!("contact distance {:.1} cm", 100.0 * d),
                (a.size.0 as i32 - 10, 30),
                style,
            ))
            .map_err(e2s)?;
    }
    let (left, right) = body.split_horizontally(a.size.0 / 2);
    for (panel, v, name) in [
        (&left, &views[0], "side view"),
        (&right, &views[1], "top view"),
    ] {
        draw_floor(panel, v)?;
        if let Some(g) = a.ghost {
            draw_pair(panel, v, a.skeleton, g, t, Look::GHOST)?;
        }
        draw_pair(panel, v, a.skeleton, a.main, t, Look::MAIN)?;
        panel
            .draw(&Text::new(
                name,
                (10, 4),
                font(13).color(&RGBColor(110, 110, 110)),
            ))
            .map_err(e2s)?;
    }
    right
        .draw(&PathElement::new(
            vec![(0, 0), (0, v_extent(a.size))],
            FAINT.stroke_width(1),
        ))
        .map_err(e2s)?;
    Ok(())
}

fn v_extent(size: (u32, u32)) -> i32 {
    size.1.saturating_sub(CAPTION_H) as i32
}

/// The GIF palette: white, the drawing colours, each blended towards white
/// in steps (anti-aliased text and circles), and a grey ramp.
fn palette() -> Vec<[u8; 3]> {
    let mut p = vec![[255u8; 3]];
    let bases = [
        COLOR_A,
        COLOR_B,
        COLOR_CONTACT,
        GHOST_A,
        GHOST_B,
        TEXT,
        FAINT,
        RGBColor(110, 110, 110),
    ];
    for c in bases {
        for k in 0..6u16 {
            let mix = |v: u8| ((u16::from(v) * (6 - k) + 255 * k) / 6) as u8;
            p.push([mix(c.0), mix(c.1), mix(c.2)]);
        }
    }
    for g in 0..32u16 {
        let v = (g * 255 / 31) as u8;
        p.push([v, v, v]);
    }
    // One entry is left for the transparent index.
    p.truncate(255);
    p
}

/// Maps RGB pixels to palette indices (nearest colour, cached).
struct Indexer {
    palette: Vec<[u8; 3]>,
    cache: HashMap<[u8; 3], u8>,
}

impl Indexer {
    fn new() -> Self {
        Self {
            palette: palette(),
            cache: HashMap::new(),
        }
    }

    fn index(&mut self, c: [u8; 3]) -> u8 {
        if c == [255, 255, 255] {
            return 0;
        }
        if let Some(&i) = self.cache.get(&c) {
            return i;
        }
        let d = |p: &[u8; 3]| -> i32 {
            (0..3)
                .map(|k| (i32::from(p[k]) - i32::from(c[k])).pow(2))
                .sum()
        };
        let best = self
            .palette
            .iter()
            .enumerate()
            .min_by_key(|(_, p)| d(p))
            .map_or(0, |(i, _)| i as u8);
        self.cache.insert(c, best);
        best
    }

    /// The index marking "unchanged from the previous frame": one past
    /// the drawing colours, never chosen by [`Indexer::index`].
    fn transparent(&self) -> u8 {
        self.palette.len() as u8
    }

    /// The global colour table: the palette and the transparent entry.
    fn flat(&self) -> Vec<u8> {
        let mut v: Vec<u8> = self.palette.iter().flatten().copied().collect();
        v.extend_from_slice(&[255, 0, 255]);
        v
    }
}

/// A rectangle of a frame: `(left, top, width, height)` in pixels.
type Rect = (usize, usize, usize, usize);

/// The part of frame `cur` that differs from `prev` (both `w` wide):
/// `(left, top, width, height)` and its pixels, unchanged ones set to
/// `transparent`. `None` when nothing changed.
fn changed_rect(prev: &[u8], cur: &[u8], w: usize, transparent: u8) -> Option<(Rect, Vec<u8>)> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, (a, b)) in prev.iter().zip(cur).enumerate() {
        if a != b {
            let (x, y) = (i % w, i / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 == usize::MAX {
        return None;
    }
    let (rw, rh) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut out = Vec::with_capacity(rw * rh);
    for y in y0..=y1 {
        let row = y * w;
        for x in x0..=x1 {
            let (a, b) = (prev[row + x], cur[row + x]);
            out.push(if a == b { transparent } else { b });
        }
    }
    Some(((x0, y0, rw, rh), out))
}

/// Hundredths of a second shown for GIF frame `i` of a clip drawn every
/// `step` frames at `fps`: the rounding spread so the average rate is exact.
fn delay_cs(i: usize, step: usize, fps: f32) -> u16 {
    let at = |k: usize| (100.0 * (k * step) as f64 / f64::from(fps)).round() as i64;
    (at(i + 1) - at(i)).clamp(2, 65535) as u16
}

/// Stages the animation as a GIF for `path`; returns the number of frames.
pub fn write_gif(out: &mut OutputSet, path: &Path, a: &Animation<'_>) -> Result<usize> {
    let mut frames = 0;
    out.stage_with(path, |file| {
        frames = encode_gif(path, file, a)?;
        Ok(())
    })?;
    Ok(frames)
}

/// [`write_gif`] into `file`; errors name `path`.
fn encode_gif(path: &Path, file: &Path, a: &Animation<'_>) -> Result<usize> {
    fonts()?;
    if a.step == 0 || !(a.fps.is_finite() && a.fps > 0.0) || a.size.0 < 200 || a.size.1 < 120 {
        return Err(render_error(
            path,
            format!(
                "bad animation settings: step {}, fps {}, size {:?}",
                a.step, a.fps, a.size
            ),
        ));
    }
    let (w, h) = a.size;
    let (w16, h16) = (
        u16::try_from(w).map_err(|e| render_error(path, e))?,
        u16::try_from(h).map_err(|e| render_error(path, e))?,
    );
    let panel = (w / 2, h - CAPTION_H);
    let mut pairs = vec![a.main];
    pairs.extend(a.ghost);
    let basis = Basis::new(a.ghost.unwrap_or(a.main));
    let views = [
        View::fit(Kind::Side, basis, &pairs, panel),
        View::fit(Kind::Top, basis, &pairs, panel),
    ];
    let file = std::fs::File::create(file).map_err(|e| write_error(path, e))?;
    let mut indexer = Indexer::new();
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), w16, h16, &indexer.flat())
        .map_err(|e| write_error(path, e))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| write_error(path, e))?;
    let mut rgb = vec![255u8; 3 * w as usize * h as usize];
    let mut indices = vec![0u8; w as usize * h as usize];
    let mut count = 0;
    let mut prev: Option<Vec<u8>> = None;
    for (i, t) in (0..a.main.frames()).step_by(a.step).enumerate() {
        {
            let area = Crisp::new(BitMapBackend::with_buffer(&mut rgb, (w, h))).into_drawing_area();
            draw_animation_frame(&area, a, &views, t).map_err(|e| render_error(path, e))?;
            area.present().map_err(|e| render_error(path, e))?;
        }
        for (o, px) in indices.iter_mut().zip(rgb.chunks_exact(3)) {
            *o = indexer.index([px[0], px[1], px[2]]);
        }
        let delay = delay_cs(i, a.step, a.fps);
        // After the first frame only the pixels that changed are stored
        // (the rest transparent over the kept previous frame): the same
        // picture, several times smaller.
        let frame = match &prev {
            None => gif::Frame {
                width: w16,
                height: h16,
                delay,
                dispose: gif::DisposalMethod::Keep,
                buffer: Cow::Borrowed(&indices),
                ..gif::Frame::default()
            },
            Some(p) => {
                let t = indexer.transparent();
                let ((x, y, rw, rh), px) =
                    changed_rect(p, &indices, w as usize, t).unwrap_or(((0, 0, 1, 1), vec![t]));
                gif::Frame {
                    left: x as u16,
                    top: y as u16,
                    width: rw as u16,
                    height: rh as u16,
                    delay,
                    dispose: gif::DisposalMethod::Keep,
                    transparent: Some(t),
                    buffer: Cow::Owned(px),
                    ..gif::Frame::default()
                }
            }
        };
        enc.write_frame(&frame).map_err(|e| write_error(path, e))?;
        prev = Some(indices.clone());
        count += 1;
    }
    // The trailer and the buffer's last bytes, with their errors.
    enc.into_inner()
        .map_err(|e| write_error(path, e))?
        .into_inner()
        .map_err(|e| write_error(path, e.error()))?;
    Ok(count)
}

/// A contact sheet: rows of interactions (e.g. template, float, fixed
/// point), columns of frames, side view.
#[derive(Clone, Debug)]
pub struct Sheet<'a> {
    /// The skeleton.
    pub skeleton: &'a Skeleton,
    /// Title line.
    pub title: String,
    /// `(row label, interaction)`.
    pub rows: Vec<(String, Pair<'a>)>,
    /// The frames shown (columns).
    pub frames: Vec<usize>,
    /// Frames per second.
    pub fps: f32,
}

/// `n` frames spread evenly over `0..frames` (first and last included).
pub fn spread(frames: usize, n: usize) -> Vec<usize> {
    match (frames, n) {
        (0, _) | (_, 0) => vec![],
        (_, 1) => vec![0],
        _ => {
            let mut v: Vec<usize> = (0..n).map(|i| i * (frames - 1) / (n - 1)).collect();
            v.dedup();
            v
        }
    }
}

/// Stages the contact sheet as a PNG for `path`.
pub fn write_sheet(out: &mut OutputSet, path: &Path, s: &Sheet<'_>) -> Result<()> {
    out.stage_with(path, |file| draw_sheet(path, file, s))
}

/// [`write_sheet`] into `file` (a `.png` name); errors name `path`.
fn draw_sheet(path: &Path, file: &Path, s: &Sheet<'_>) -> Result<()> {
    fonts()?;
    let (cell_w, cell_h, label_w, title_h) = (230u32, 214u32, 110u32, 64u32);
    let (cols, rows) = (s.frames.len().max(1) as u32, s.rows.len().max(1) as u32);
    let size = (label_w + cols * cell_w, title_h + rows * cell_h);
    let pairs: Vec<Pair<'_>> = s.rows.iter().map(|r| r.1).collect();
    let Some(first) = pairs.first() else {
        return Err(render_error(path, "a contact sheet needs at least one row"));
    };
    let basis = Basis::new(*first);
    let view = View::fit(Kind::Side, basis, &pairs, (cell_w, cell_h - 24));
    let draw = || -> DrawResult {
        let root = Crisp::new(BitMapBackend::new(file, size)).into_drawing_area();
        root.fill(&WHITE).map_err(e2s)?;
        let (title, body) = root.split_vertically(title_h);
        title
            .draw(&Text::new(s.title.clone(), (10, 6), font(18)))
            .map_err(e2s)?;
        legend(&title, 10, 36, false, s.skeleton)?;
        let (labels, grid) = body.split_horizontally(label_w);
        for (r, (label, _)) in s.rows.iter().enumerate() {
            let y = (r as u32 * cell_h + cell_h / 2) as i32;
            labels
                .draw(&Text::new(
                    label.clone(),
                    (10, y),
                    font(16).pos(Pos::new(HPos::Left, VPos::Center)),
                ))
                .map_err(e2s)?;
        }
        let cells = grid.split_evenly((rows as usize, cols as usize));
        for (k, cell) in cells.iter().enumerate() {
            let (r, c) = (k / cols as usize, k % cols as usize);
            let (Some((_, pair)), Some(&t)) = (s.rows.get(r), s.frames.get(c)) else {
                continue;
            };
            let (cap, pic) = cell.split_vertically(24);
            let mut text = format!("frame {t} · {:.2} s", t as f32 / s.fps);
            if let Some(cp) = s.skeleton.contact {
                let _ = std::fmt::Write::write_fmt(
                    &mut text,
                    format_args!(" · {:.1} cm", 100.0 * contact_distance(*pair, cp, t)),
                );
            }
            cap.draw(&Text::new(
                text,
                ((cell_w / 2) as i32, 4),
                font(13).pos(Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(e2s)?;
            draw_floor(&pic, &view)?;
            draw_pair(&pic, &view, s.skeleton, *pair, t, Look::MAIN)?;
            cell.draw(&Rectangle::new(
                [(0, 0), (cell_w as i32 - 1, cell_h as i32 - 1)],
                FAINT.stroke_width(1),
            ))
            .map_err(e2s)?;
        }
        root.present().map_err(e2s)
    };
    draw().map_err(|e| render_error(path, e))
}

/// One line of a plot.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `(x, y)` points.
    pub points: Vec<(f32, f32)>,
    /// Colour index into [`SERIES`].
    pub color: usize,
    /// Drawn dashed.
    pub dashed: bool,
}

/// One panel of a plot.
#[derive(Clone, Debug)]
pub struct PlotPanel {
    /// Title.
    pub title: String,
    /// X axis text.
    pub x_desc: String,
    /// Y axis text.
    pub y_desc: String,
    /// Lines.
    pub series: Vec<Series>,
}

/// Stages panels in a `rows × cols` grid as a PNG for `path`.
pub fn write_plots(
    out: &mut OutputSet,
    path: &Path,
    title: &str,
    panels: &[PlotPanel],
    grid: (usize, usize),
) -> Result<()> {
    out.stage_with(path, |file| draw_plots(path, file, title, panels, grid))
}

/// [`write_plots`] into `file` (a `.png` name); errors name `path`.
fn draw_plots(
    path: &Path,
    file: &Path,
    title: &str,
    panels: &[PlotPanel],
    (rows, cols): (usize, usize),
) -> Result<()> {
    fonts()?;
    if rows * cols < panels.len() || panels.is_empty() {
        return Err(render_error(
            path,
            format!("{} panels do not fit a {rows} × {cols} grid", panels.len()),
        ));
    }
    let size = (cols as u32 * 460, 40 + rows as u32 * 330);
    let draw = || -> DrawResult {
        let root = Crisp::new(BitMapBackend::new(file, size)).into_drawing_area();
        root.fill(&WHITE).map_err(e2s)?;
        let (head, body) = root.split_vertically(40);
        head.draw(&Text::new(title.to_owned(), (10, 10), font(18)))
            .map_err(e2s)?;
        for (panel, area) in panels.iter().zip(body.split_evenly((rows, cols))) {
            let (mut x_hi, mut y_lo, mut y_hi) = (0f32, f32::INFINITY, f32::NEG_INFINITY);
            for s in &panel.series {
                for &(x, y) in &s.points {
                    if x.is_finite() && y.is_finite() {
                        x_hi = x_hi.max(x);
                        y_lo = y_lo.min(y);
                        y_hi = y_hi.max(y);
                    }
                }
            }
            if !y_lo.is_finite() {
                (y_lo, y_hi) = (0.0, 1.0);
            }
            let y_lo = y_lo.min(0.0);
            let y_hi = if y_hi > y_lo { y_hi * 1.08 } else { y_lo + 1.0 };
            let mut chart = ChartBuilder::on(&area.margin(6, 6, 6, 14))
                .caption(panel.title.clone(), font(15))
                .x_label_area_size(34)
                .y_label_area_size(52)
                .build_cartesian_2d(0f32..x_hi.max(1e-3), y_lo..y_hi)
                .map_err(e2s)?;
            chart
                .configure_mesh()
                .x_desc(panel.x_desc.clone())
                .y_desc(panel.y_desc.clone())
                .label_style(font(12))
                .axis_desc_style(font(13))
                .x_labels(6)
                .y_labels(6)
                .y_label_formatter(&|v| {
                    format!("{v:.2}")
                        .trim_end_matches('0')
                        .trim_end_matches('.')
                        .to_owned()
                })
                .bold_line_style(RGBColor(225, 225, 225))
                .light_line_style(WHITE)
                .draw()
                .map_err(e2s)?;
            for s in &panel.series {
                let style = SERIES[s.color % SERIES.len()].stroke_width(2);
                let points = s.points.iter().copied();
                let drawn = if s.dashed {
                    chart.draw_series(DashedLineSeries::new(points, 6, 4, style))
                } else {
                    chart.draw_series(LineSeries::new(points, style))
                };
                let dashed = s.dashed;
                drawn
                    .map_err(e2s)?
                    .label(s.label.clone())
                    .legend(move |(x, y)| {
                        let ends = if dashed {
                            vec![(x, y), (x + 6, y)]
                        } else {
                            vec![(x, y), (x + 18, y)]
                        };
                        PathElement::new(ends, style)
                    });
            }
            chart
                .configure_series_labels()
                .label_font(font(12))
                .background_style(WHITE.mix(0.85))
                .border_style(FAINT)
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(e2s)?;
        }
        root.present().map_err(e2s)
    };
    draw().map_err(|e| render_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_average_to_the_frame_rate() {
        let total: u32 = (0..30).map(|i| u32::from(delay_cs(i, 1, 30.0))).sum();
        assert_eq!(total, 100);
        let total: u32 = (0..15).map(|i| u32::from(delay_cs(i, 2, 30.0))).sum();
        assert_eq!(total, 100);
    }

    #[test]
    fn spread_includes_both_ends() {
        assert_eq!(spread(76, 5), vec![0, 18, 37, 56, 75]);
        assert_eq!(spread(3, 5), vec![0, 1, 2]);
        assert_eq!(spread(0, 5), Vec::<usize>::new());
        assert_eq!(spread(10, 1), vec![0]);
    }

    #[test]
    fn basis_runs_from_a_to_b() {
        let a = Clip::from_vec(1, 1, vec![0.0, 1.0, 0.0]).unwrap();
        let b = Clip::from_vec(1, 1, vec![0.0, 1.0, 2.0]).unwrap();
        let basis = Basis::new(Pair { a: &a, b: &b });
        assert_eq!(basis.u, [0.0, 1.0]);
        // B's root is to the right of A's in both views.
        assert!(basis.side([0.0, 1.0, 2.0])[0] > basis.side([0.0, 1.0, 0.0])[0]);
        assert_eq!(basis.top([1.0, 0.0, 0.0]), [0.0, 1.0]);
    }

    #[test]
    fn palette_maps_drawing_colours_exactly() {
        let mut ix = Indexer::new();
        for c in [COLOR_A, COLOR_B, COLOR_CONTACT, GHOST_A, GHOST_B] {
            let i = usize::from(ix.index([c.0, c.1, c.2]));
            assert_eq!(ix.palette[i], [c.0, c.1, c.2]);
        }
        assert_eq!(ix.index([255, 255, 255]), 0);
        assert!(ix.palette.len() < 256);
        assert_eq!(ix.flat().len(), 3 * (ix.palette.len() + 1));
        // The transparent entry is never a drawing colour.
        assert_ne!(ix.index([255, 0, 255]), ix.transparent());
    }

    #[test]
    fn only_changed_pixels_are_kept() {
        let prev = [0u8, 0, 0, 0, 0, 0, 0, 0, 0];
        let cur = [0u8, 0, 0, 0, 5, 6, 0, 0, 7];
        let ((x, y, w, h), px) = changed_rect(&prev, &cur, 3, 9).unwrap();
        assert_eq!((x, y, w, h), (1, 1, 2, 2));
        assert_eq!(px, vec![5, 6, 9, 7]);
        assert!(changed_rect(&prev, &prev, 3, 9).is_none());
    }
}
