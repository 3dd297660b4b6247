#!/usr/bin/env python3
"""G-GRU1 of cmu25-paper on TensorFlow Lite Micro, next to the interaug blob.

Builds one G-GRU step (cell + head, MODEL.md §2) as a TensorFlow graph with
inputs X `[J, d_in]` and H `[J, d_h]` and outputs H' and Δ, converts it to a
TFLite flatbuffer (float32, full-integer int8 and 16x8), runs the rollout of
MODEL.md §3 on TFLM's interpreter with one `invoke()` per frame (H is kept by
the caller and fed back every frame), and reports flatbuffer bytes, arena
bytes and B's position error against the float traces.

The representative dataset for the integer conversion is made of (X, H)
pairs from float rollouts of the calibration cases
(`calibration.safetensors`); the error is measured on the golden cases of
`traces.safetensors`, which the conversion never sees.

Both files are read as fixtures/README.md describes them. A case's latents
may be absent: they are then derived from its metadata (zeros for
`latents = "zero"`, the sampler of docs/SAMPLER.md for `"seeded"`, via
`reference/interaug_ref/sampler.py`); a stored latent must equal that value
exactly. The calibration file is read for its inputs only (`b_s_in` of
retarget cases, the latents); a generate case's B_s is the numpy MLP2 of its
`z_s`. Its outputs, where a file (of the older format) still has them, only
serve as a check of the float path: traced `q_b` against the numpy rollout,
traced `b_s` of generate cases against the numpy MLP2. The golden file must
have `b_s` and `q_b`, and `ggru1.h` / `ggru1.delta` when `steps_traced > 0`
(with `steps_traced = 0` only `q_b` is compared).

Usage (`run.sh` sets up the environment and the interaug inputs):

    python bench/tflm/compare.py [--model-dir fixtures/cmu25-paper]
        [--traces FILE] [--calibration FILE] [--check-inputs]
        [--out bench/tflm/out] [--schemes f32,int8,16x8] [--no-fold]
        [--ours-inspect INSPECT.json] [--ours-verify VERIFY.json]
        [--interaug target/release/interaug --blob BLOB]

`--check-inputs` stops after reading the cases, the numpy float check and
building the representative dataset: no TensorFlow, no TFLM, nothing written.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

# Few threads: the host is shared. Must be set before TensorFlow is imported.
os.environ.setdefault("TF_NUM_INTEROP_THREADS", "1")
os.environ.setdefault("TF_NUM_INTRAOP_THREADS", "1")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")

import numpy as np  # noqa: E402
from safetensors import safe_open  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

# Float path check: the numpy and TF float rollouts must reproduce the traced
# B positions to this many metres (the traces are f32 from PyTorch).
FLOAT_TOLERANCE_M = 2e-5
# The same check on the traced H^{t+1} and Δ^{t+1} of the first steps.
TRACE_TOLERANCE = 1e-4
# The numpy MLP2 (float64) against a traced B_s of a generate case (PyTorch f32).
MLP2_TOLERANCE = 1e-5

SAMPLER_PY = REPO / "reference" / "interaug_ref" / "sampler.py"


class BenchError(Exception):
    """A clear, specific failure of the benchmark (bad input, failed check)."""


# ----------------------------------------------------------------------------
# Inputs


@dataclass
class GGruWeights:
    """G-GRU weights of MODEL.md §6, f32, PyTorch layout (`W` is [out, in])."""

    adjacency: np.ndarray
    w_g: np.ndarray
    x: dict  # gate -> (weight, bias), gate in "r", "u", "c"
    h: dict
    head: list  # [(weight, bias)] * 3

    @property
    def hidden(self) -> int:
        return self.w_g.shape[0]

    @property
    def inputs(self) -> int:
        return self.x["r"][0].shape[1]

    def folded_h(self, gate: str) -> tuple[np.ndarray, np.ndarray]:
        """`lin_h(G)` with `G = A·H·W_gᵀ` is `(A·H)·(W_h·W_g)ᵀ + b`."""
        w, b = self.h[gate]
        return (w.astype(np.float64) @ self.w_g.astype(np.float64)).astype(np.float32), b


@dataclass
class Case:
    name: str
    task: str
    template: str
    latents: str  # "zero" or "seeded"
    seed: int | None
    steps_traced: int
    b_s: np.ndarray  # [J-1], G-GRU1's input: b_s_in (retarget) or MLP2(z_s) (generate)
    z_b: np.ndarray  # [J, d_h], stored or derived
    z_s: np.ndarray | None  # [d_z], generate only, stored or derived
    b_s_traced: np.ndarray | None  # the file's b_s of a generate case (a check), if any
    q_b: np.ndarray | None  # traced B motion [T, J, 3], if the file has it
    h: np.ndarray | None  # traced H^{t+1}, [S, J, d_h], if traced
    delta: np.ndarray | None  # traced Δ^{t+1}, [S, J, 3], if traced
    stored_latents: list = field(default_factory=list)  # the latent keys the file had


def load_config(model_dir: Path) -> dict:
    path = model_dir / "config.json"
    try:
        config = json.loads(path.read_text())
    except FileNotFoundError as e:
        raise BenchError(f"{path}: not found") from e
    except json.JSONDecodeError as e:
        raise BenchError(f"{path}: not JSON: {e}") from e
    for key in ("joints", "hidden", "parents"):
        if key not in config:
            raise BenchError(f"{path}: missing key {key!r}")
    return config


def _tensor(handle, key: str, shape: tuple, where: Path) -> np.ndarray:
    if key not in handle.keys():
        raise BenchError(f"{where}: missing tensor {key!r}")
    t = handle.get_tensor(key)
    if t.dtype != np.float32:
        raise BenchError(f"{where}: {key} is {t.dtype}, expected float32")
    if tuple(t.shape) != tuple(shape):
        raise BenchError(f"{where}: {key} has shape {tuple(t.shape)}, expected {tuple(shape)}")
    if not np.all(np.isfinite(t)):
        raise BenchError(f"{where}: {key} has non-finite values")
    return t


def load_ggru(model_dir: Path, config: dict, k: int) -> GGruWeights:
    path = model_dir / "weights.safetensors"
    if not path.is_file():
        raise BenchError(f"{path}: not found")
    j, d = config["joints"], config["hidden"]
    d_in = 10 if k == 1 else config["condition"] + 9
    p = f"ggru{k}"
    with safe_open(path, "np") as f:

        def lin(name: str, out: int, inp: int) -> tuple[np.ndarray, np.ndarray]:
            return (
                _tensor(f, f"{p}.{name}.weight", (out, inp), path),
                _tensor(f, f"{p}.{name}.bias", (out,), path),
            )

        return GGruWeights(
            adjacency=_tensor(f, f"{p}.adjacency", (j, j), path),
            w_g=_tensor(f, f"{p}.w_g", (d, d), path),
            x={g: lin(f"x_{g}", d, d_in) for g in "ruc"},
            h={g: lin(f"h_{g}", d, d) for g in "ruc"},
            head=[lin("head.0", d, d), lin("head.1", d, d), lin("head.2", 3, d)],
        )


def load_templates(model_dir: Path, config: dict) -> dict[str, np.ndarray]:
    """B's template clip per template name, `[T, J, 3]`."""
    path = model_dir / "templates.safetensors"
    if not path.is_file():
        raise BenchError(f"{path}: not found")
    out = {}
    with safe_open(path, "np") as f:
        for key in f.keys():
            if not key.endswith(".q_b"):
                continue
            t = f.get_tensor(key)
            if t.ndim != 3 or t.shape[1:] != (config["joints"], 3) or t.shape[0] == 0:
                raise BenchError(f"{path}: {key} has shape {t.shape}, expected [T>0, J, 3]")
            out[key[: -len(".q_b")]] = t.astype(np.float32)
    if not out:
        raise BenchError(f"{path}: no <template>.q_b tensors")
    return out


_SAMPLER = None


def sampler_latents(seed: int, j: int, d_h: int, d_z: int):
    """(z_s, z_B, z_A) of `seed`, float32: `latents()` of
    reference/interaug_ref/sampler.py (numpy only; loaded from its file so
    that the package, which needs PyTorch, is not imported)."""
    global _SAMPLER
    if _SAMPLER is None:
        import importlib.util

        if not SAMPLER_PY.is_file():
            raise BenchError(f"{SAMPLER_PY}: not found (needed to derive seeded latents)")
        spec = importlib.util.spec_from_file_location("interaug_sampler", SAMPLER_PY)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _SAMPLER = mod
    return _SAMPLER.latents(seed, j, d_h, d_z)


def derived_latents(latents: str, seed, j: int, d_h: int, d_z: int) -> dict:
    """The latents a case's metadata stands for (fixtures/README.md)."""
    if latents == "seeded":
        z_s, z_b, z_a = sampler_latents(seed, j, d_h, d_z)
    else:
        z_s, z_b, z_a = (
            np.zeros(d_z, np.float32),
            np.zeros((j, d_h), np.float32),
            np.zeros((j, d_h), np.float32),
        )
    return {"z_s": z_s, "z_b": z_b, "z_a": z_a}


def _latent(handle, keys: set, name: str, what: str, derived: np.ndarray, where: Path, source: str):
    """The stored latent `<name>.<what>` (which must equal `derived` exactly),
    else `derived`; and whether it was stored."""
    key = f"{name}.{what}"
    if key not in keys:
        return derived, False
    t = _tensor(handle, key, derived.shape, where)
    diff = np.flatnonzero(t.reshape(-1) != derived.reshape(-1))
    if diff.size:
        i = int(diff[0])
        raise BenchError(
            f"{where}: case {name}: {key} has {float(t.reshape(-1)[i])!r} at flat index {i}, "
            f"but the metadata implies {float(derived.reshape(-1)[i])!r} ({source})"
        )
    return t, True


def _case_meta(e, path: Path, templates: dict) -> tuple:
    """(name, task, template, latents, seed, steps_traced), checked."""
    if not isinstance(e, dict):
        raise BenchError(f"{path}: a 'cases' entry is not an object: {e!r}")
    name = e.get("name")
    if not isinstance(name, str) or not name:
        raise BenchError(f"{path}: a case without a name: {e!r}")
    bad = lambda why: BenchError(f"{path}: case {name}: {why}")  # noqa: E731
    task, template = e.get("task"), e.get("template")
    if task not in ("generate", "retarget", "adapt"):
        raise bad(f"unknown task {task!r}")
    latents, seed = e.get("latents"), e.get("seed")
    if latents == "seeded":
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 1 << 64:
            raise bad(f"latents are `seeded` but `seed` is {seed!r} (must be a u64)")
    elif latents == "zero":
        if seed is not None:
            raise bad(f"latents are `zero` but `seed` is {seed!r} (must be null)")
    else:
        raise bad(f"`latents` is {latents!r}, expected \"zero\" or \"seeded\"")
    steps = e.get("steps_traced", 0)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise bad(f"`steps_traced` is {steps!r}, expected an integer >= 0")
    if template not in templates:
        raise bad(f"unknown template {template!r}")
    frames = templates[template].shape[0]
    if steps > frames:
        raise bad(f"steps_traced = {steps} exceeds the template's {frames} frames")
    return name, task, template, latents, seed, steps


def load_cases(
    path: Path,
    config: dict,
    templates: dict,
    tasks: set[str],
    skeleton_prior,
    golden: bool,
) -> list[Case]:
    """The cases of a traces or calibration file whose task runs G-GRU1 and
    is in `tasks`.

    Inputs: `b_s_in` (retarget), the latents `z_s` (generate) and `z_b`,
    derived from the metadata where absent. A generate case's B_s is
    `skeleton_prior(z_s)` (the numpy MLP2). `golden`: the file is the golden
    traces, which must have `b_s`, `q_b` and, for `steps_traced > 0`,
    `ggru1.h` and `ggru1.delta`. Otherwise (calibration) those are optional
    and read only as checks when present; the intermediates are not read.
    """
    if not path.is_file():
        raise BenchError(f"{path}: not found")
    j, d = config["joints"], config["hidden"]
    d_z = int(config.get("skeleton_latent", d))
    cases = []
    with safe_open(path, "np") as f:
        meta = f.metadata() or {}
        if "cases" not in meta:
            raise BenchError(f"{path}: no 'cases' entry in the header metadata")
        try:
            entries = json.loads(meta["cases"])
        except json.JSONDecodeError as e:
            raise BenchError(f"{path}: 'cases' metadata is not JSON: {e}") from e
        if not isinstance(entries, list):
            raise BenchError(f"{path}: 'cases' metadata is not a JSON array")
        keys = set(f.keys())
        seen = set()
        for e in entries:
            name, task, template, latents, seed, steps = _case_meta(e, path, templates)
            if name in seen:
                raise BenchError(f"{path}: case {name}: the name is used twice")
            seen.add(name)
            # Every case's stored latents are checked, whatever the task.
            derived = derived_latents(latents, seed, j, d, d_z)
            source = (
                f"the sampler's value for seed {seed}, docs/SAMPLER.md"
                if latents == "seeded"
                else "latents are `zero`"
            )
            uses = {"generate": ("z_s", "z_b", "z_a"), "retarget": ("z_b", "z_a")}.get(
                task, ("z_a",)
            )
            got, stored = {}, []
            for what in uses:
                got[what], was = _latent(f, keys, name, what, derived[what], path, source)
                if was:
                    stored.append(what)
            if task not in tasks:
                continue
            frames = templates[template].shape[0]
            key = lambda what: f"{name}.{what}"  # noqa: E731
            has = lambda what: key(what) in keys  # noqa: E731
            b_s_traced = None
            if task == "retarget":
                b_s = _tensor(f, key("b_s_in"), (j - 1,), path)
                if golden or has("b_s"):
                    out = _tensor(f, key("b_s"), (j - 1,), path)
                    if not np.array_equal(out, b_s):
                        raise BenchError(f"{path}: case {name}: b_s differs from b_s_in")
            elif task == "generate":
                b_s = np.asarray(skeleton_prior(got["z_s"]), np.float32)
                if golden or has("b_s"):
                    b_s_traced = _tensor(f, key("b_s"), (j - 1,), path)
            else:
                raise BenchError(f"{path}: case {name}: task {task} does not run G-GRU1")
            q_b = (
                _tensor(f, key("q_b"), (frames, j, 3), path) if golden or has("q_b") else None
            )
            # Intermediates: golden only, and only the `steps_traced` the
            # metadata announces (none with 0).
            traced = golden and steps > 0
            cases.append(
                Case(
                    name=name,
                    task=task,
                    template=template,
                    latents=latents,
                    seed=seed,
                    steps_traced=steps,
                    b_s=b_s,
                    z_b=got["z_b"],
                    z_s=got.get("z_s"),
                    b_s_traced=b_s_traced,
                    q_b=q_b,
                    h=_tensor(f, key("ggru1.h"), (steps, j, d), path) if traced else None,
                    delta=_tensor(f, key("ggru1.delta"), (steps, j, 3), path) if traced else None,
                    stored_latents=stored,
                )
            )
    if not cases:
        raise BenchError(f"{path}: no cases with task in {sorted(tasks)}")
    return cases


def load_mlp2(model_dir: Path, config: dict) -> list:
    """MLP2's four layers (weight [out, in], bias), f32 (MODEL.md §6)."""
    path = model_dir / "weights.safetensors"
    if not path.is_file():
        raise BenchError(f"{path}: not found")
    d_z = int(config.get("skeleton_latent", config["hidden"]))
    widths = [d_z, 128, 64, 32, config["joints"] - 1]
    with safe_open(path, "np") as f:
        return [
            (
                _tensor(f, f"mlp2.{i}.weight", (widths[i + 1], widths[i]), path),
                _tensor(f, f"mlp2.{i}.bias", (widths[i + 1],), path),
            )
            for i in range(4)
        ]


# ----------------------------------------------------------------------------
# The float path (numpy, float64): MODEL.md §2–3, unfolded


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class FloatCell:
    """Numpy G-GRU step exactly as MODEL.md §2 writes it (no folding)."""

    def __init__(self, w: GGruWeights):
        f = lambda a: a.astype(np.float64)  # noqa: E731
        self.a, self.w_g = f(w.adjacency), f(w.w_g)
        self.x = {g: (f(wb[0]), f(wb[1])) for g, wb in w.x.items()}
        self.h = {g: (f(wb[0]), f(wb[1])) for g, wb in w.h.items()}
        self.head = [(f(wt), f(b)) for wt, b in w.head]

    def step(self, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lin = lambda v, wb: v @ wb[0].T + wb[1]  # noqa: E731
        g = self.a @ (h @ self.w_g.T)
        r = sigmoid(lin(x, self.x["r"]) + lin(g, self.h["r"]))
        u = sigmoid(lin(x, self.x["u"]) + lin(g, self.h["u"]))
        c = np.tanh(lin(x, self.x["c"]) + r * lin(g, self.h["c"]))
        h_next = u * h + (1.0 - u) * c
        y = np.maximum(lin(h_next, self.head[0]), 0.0)
        y = np.maximum(lin(y, self.head[1]), 0.0)
        return h_next, lin(y, self.head[2])


def skeleton_prior(layers: list, z_s: np.ndarray) -> np.ndarray:
    """MLP2 in float64: `B_s = L4(relu(L3(relu(L2(relu(L1(z_s)))))))`, `[J-1]`."""
    x = z_s.astype(np.float64)
    for i, (wt, b) in enumerate(layers):
        x = x @ wt.astype(np.float64).T + b.astype(np.float64)
        if i < 3:
            x = np.maximum(x, 0.0)
    return x


def input_static(case: Case, q_hat: np.ndarray) -> np.ndarray:
    """`[s | q̂⁰ | q̂^{T-1}]`, `[J, 7]` (the columns of X that do not change)."""
    s = np.concatenate([[1.0], case.b_s]).astype(np.float64)[:, None]
    return np.concatenate([s, q_hat[0], q_hat[-1]], axis=1)


def rollout(step, case: Case, q_hat: np.ndarray, record: bool = False, keep: int = 3):
    """MODEL.md §3 with `step(X, H) -> (H', Δ)` in float; returns q'_B
    `[T, J, 3]`, the first `keep` (H', Δ) and, if `record`, every (X, H) fed."""
    static = input_static(case, q_hat)
    h = case.z_b.astype(np.float64)
    delta = np.zeros((q_hat.shape[1], 3))
    out = np.empty(q_hat.shape, dtype=np.float64)
    first, fed = [], []
    for t in range(q_hat.shape[0]):
        x = np.concatenate([static, delta], axis=1)
        if record:
            fed.append((x.astype(np.float32), h.astype(np.float32)))
        h, delta = step(x, h)
        h, delta = np.asarray(h, np.float64), np.asarray(delta, np.float64)
        out[t] = q_hat[t] + delta
        if t < keep:
            first.append((h, delta))
    return out, first, fed


# ----------------------------------------------------------------------------
# The TF graph and the conversions


def build_tf_step(tf, w: GGruWeights, fold: bool):
    """A `tf.Module` whose `step(x, h)` returns {"h_next", "delta"}.

    `fold`: apply `A` to `H` first and fold `W_g` into the three `lin_h`
    (MODEL.md §2 allows it; the interaug blob does the same). Otherwise
    `G = A·(H·W_gᵀ)` with `W_g` as its own layer.
    """
    j, d, d_in = w.adjacency.shape[0], w.hidden, w.inputs
    c = lambda a: tf.constant(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731

    def dense(v, wb):
        return tf.linalg.matmul(v, c(wb[0]), transpose_b=True) + c(wb[1])

    class Step(tf.Module):
        @tf.function(
            input_signature=[
                tf.TensorSpec([j, d_in], tf.float32, name="x"),
                tf.TensorSpec([j, d], tf.float32, name="h"),
            ]
        )
        def step(self, x, h):
            a = c(w.adjacency)
            if fold:
                g = tf.linalg.matmul(a, h)
                hw = {k: w.folded_h(k) for k in "ruc"}
            else:
                g = tf.linalg.matmul(a, tf.linalg.matmul(h, c(w.w_g), transpose_b=True))
                hw = w.h
            r = tf.sigmoid(dense(x, w.x["r"]) + dense(g, hw["r"]))
            u = tf.sigmoid(dense(x, w.x["u"]) + dense(g, hw["u"]))
            cand = tf.tanh(dense(x, w.x["c"]) + r * dense(g, hw["c"]))
            h_next = u * h + (1.0 - u) * cand
            y = tf.nn.relu(dense(h_next, w.head[0]))
            y = tf.nn.relu(dense(y, w.head[1]))
            return {"h_next": h_next, "delta": dense(y, w.head[2])}

    return Step()


def convert(tf, module, scheme: str, representative: list) -> bytes:
    fn = module.step.get_concrete_function()
    conv = tf.lite.TFLiteConverter.from_concrete_functions([fn], module)
    if scheme != "f32":
        conv.optimizations = [tf.lite.Optimize.DEFAULT]

        def rep():
            for x, h in representative:
                yield [x, h]

        conv.representative_dataset = rep
        if scheme == "int8":
            conv.target_spec.supported_ops = [tf.lite.OpsSet.TFLITE_BUILTINS_INT8]
            conv.inference_input_type = conv.inference_output_type = tf.int8
        elif scheme == "16x8":
            conv.target_spec.supported_ops = [
                tf.lite.OpsSet.EXPERIMENTAL_TFLITE_BUILTINS_ACTIVATIONS_INT16_WEIGHTS_INT8
            ]
            conv.inference_input_type = conv.inference_output_type = tf.int16
        else:
            raise BenchError(f"unknown scheme {scheme!r}")
    return conv.convert()


def op_names(model: bytes) -> list[str]:
    """The builtin operator of each node, in order (from the flatbuffer)."""
    from tflite_micro.python.tflite_micro import runtime

    m = runtime.convert_bytearray_to_object(bytearray(model))
    names = {
        v: k for k, v in vars(runtime.schema_fb.BuiltinOperator).items() if not k.startswith("_")
    }
    out = []
    for sg in m.subgraphs:
        for op in sg.operators or []:
            code = runtime.get_builtin_code_from_operator_code(m.operatorCodes[op.opcodeIndex])
            out.append(names.get(code, str(code)))
    return out


# ----------------------------------------------------------------------------
# TFLM


@contextlib.contextmanager
def captured_fd2():
    """Capture what C++ writes to stderr (fd 2) inside the block."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        box = {}
        try:
            yield box
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            box["text"] = tmp.read().decode(errors="replace")


class Io:
    """Quantize/dequantize one TFLM input or output tensor."""

    def __init__(self, details: dict):
        self.shape = tuple(int(s) for s in details["shape"])
        self.dtype = np.dtype(details["dtype"])
        q = details["quantization_parameters"]
        scales, zps = np.asarray(q["scales"]), np.asarray(q["zero_points"])
        if self.dtype == np.float32:
            self.scale, self.zero = None, 0
        else:
            if scales.size != 1:
                raise BenchError(f"per-axis quantized I/O tensor {details}: not supported here")
            self.scale, self.zero = float(scales[0]), int(zps[0])

    def quantize(self, v: np.ndarray) -> np.ndarray:
        if self.scale is None:
            return v.astype(np.float32)
        info = np.iinfo(self.dtype)
        q = np.round(v / self.scale) + self.zero
        return np.clip(q, info.min, info.max).astype(self.dtype)

    def dequantize(self, q: np.ndarray) -> np.ndarray:
        if self.scale is None:
            return q.astype(np.float64)
        return (q.astype(np.float64) - self.zero) * self.scale


class TflmStep:
    """One TFLM interpreter for the step model; `step(X, H) -> (H', Δ)`."""

    def __init__(self, model: bytes, arena_size: int, j: int, d_in: int, d_h: int):
        from tflite_micro.python.tflite_micro import runtime

        self.it = runtime.Interpreter.from_bytes(model, arena_size=arena_size)
        ins = [Io(self.it.get_input_details(i)) for i in range(2)]
        outs = [Io(self.it.get_output_details(i)) for i in range(2)]
        self.ix = self._index(ins, (j, d_in), "input X")
        self.ih = self._index(ins, (j, d_h), "input H")
        self.oh = self._index(outs, (j, d_h), "output H'")
        self.od = self._index(outs, (j, 3), "output Δ")
        self.x_io, self.h_io = ins[self.ix], ins[self.ih]
        self.hn_io, self.d_io = outs[self.oh], outs[self.od]
        self.invokes = 0
        self.invoke_s = 0.0

    @staticmethod
    def _index(ios: list, shape: tuple, what: str) -> int:
        found = [i for i, io in enumerate(ios) if io.shape == shape]
        if len(found) != 1:
            raise BenchError(
                f"{what}: expected one tensor of shape {shape}, found {[io.shape for io in ios]}"
            )
        return found[0]

    def step(self, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.it.set_input(self.x_io.quantize(x), self.ix)
        self.it.set_input(self.h_io.quantize(h), self.ih)
        t0 = time.perf_counter()
        self.it.invoke()
        self.invoke_s += time.perf_counter() - t0
        self.invokes += 1
        return (
            self.hn_io.dequantize(self.it.get_output(self.oh)),
            self.d_io.dequantize(self.it.get_output(self.od)),
        )

    def arena_report(self) -> tuple[int, str]:
        """TFLM's RecordingMicroAllocator figure (call after an invoke)."""
        with captured_fd2() as box:
            self.it.print_allocations()
        text = box["text"]
        for line in text.splitlines():
            if "Arena allocation total" in line:
                return int(line.split("total")[1].split()[0]), text
        raise BenchError(f"no 'Arena allocation total' in TFLM's report:\n{text}")


def smallest_arena(model: bytes, j: int, d_in: int, d_h: int, hi: int) -> int:
    """Smallest arena size (bytes, 16-byte steps) that builds and invokes."""

    def works(n: int) -> bool:
        try:
            with captured_fd2():
                s = TflmStep(model, n, j, d_in, d_h)
                s.step(np.zeros((j, d_in)), np.zeros((j, d_h)))
            return True
        except (RuntimeError, ValueError):
            return False

    if not works(hi):
        raise BenchError(f"the model does not run in an arena of {hi} bytes")
    lo = 0  # does not work
    while hi - lo > 16:
        mid = (lo + hi) // 2 // 16 * 16
        if mid <= lo:
            break
        if works(mid):
            hi = mid
        else:
            lo = mid
    return hi


# ----------------------------------------------------------------------------
# Metrics


def errors_mm(q: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(E_r, max joint error) in mm between two motions `[T, J, 3]` (metres)."""
    d = np.linalg.norm(q.astype(np.float64) - ref.astype(np.float64), axis=-1)
    return float(d.mean() * 1e3), float(d.max() * 1e3)


@dataclass
class SchemeResult:
    scheme: str
    flatbuffer_bytes: int
    arena_recorded: int
    arena_bisected: int
    ops: list
    io: dict
    per_case: dict = field(default_factory=dict)  # name -> (E_r mm, max mm)
    invoke_ms: float = 0.0
    arena_head: int | None = None  # planned (non-persistent) tensor buffers
    arena_tail: int | None = None  # persistent allocations

    def summary(self) -> dict:
        er = np.array([v[0] for v in self.per_case.values()])
        mx = np.array([v[1] for v in self.per_case.values()])
        return {
            "scheme": self.scheme,
            "flatbuffer_bytes": self.flatbuffer_bytes,
            "arena_bytes_recorded": self.arena_recorded,
            "arena_bytes_bisected": self.arena_bisected,
            "arena_head_bytes": self.arena_head,
            "arena_tail_bytes": self.arena_tail,
            "ops": self.ops,
            "io_quantization": self.io,
            "invoke_ms_mean": self.invoke_ms,
            "E_r_mm_worst": float(er.max()),
            "E_r_mm_mean": float(er.mean()),
            "max_err_mm_worst": float(mx.max()),
            "max_err_mm_mean": float(mx.mean()),
            "cases": {k: {"E_r_mm": v[0], "max_err_mm": v[1]} for k, v in self.per_case.items()},
        }


# ----------------------------------------------------------------------------
# Ours: the interaug blob


def read_json(path: Path, what: str) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise BenchError(f"{path}: cannot read {what}: {e}") from e


def ours_b_errors(interaug: Path, blob: Path, golden: list, d_z: int, work: Path) -> dict:
    """B's error of the fixed-point runtime (`interaug run`, one run per
    golden case with its traced B_s and latents) against the traced q_b."""
    import subprocess

    from safetensors.numpy import save_file

    if not interaug.is_file():
        raise BenchError(
            f"{interaug}: no interaug binary (build it with cargo build --release -p interaug-exporter)"
        )
    if not blob.is_file():
        raise BenchError(f"{blob}: no blob (run interaug export first)")
    work.mkdir(parents=True, exist_ok=True)
    out = {}
    for c in golden:
        if c.task != "retarget":
            raise BenchError(f"{c.name}: ours is measured on retarget cases only")
        lat, sc, mo = (
            work / f"{c.name}.latents.safetensors",
            work / f"{c.name}.scales.safetensors",
            work / f"{c.name}.out.safetensors",
        )
        # Retarget does not use z_s or z_A for B's motion; zeros are passed.
        save_file(
            {"z_s": np.zeros(d_z, np.float32), "z_B": c.z_b, "z_A": np.zeros_like(c.z_b)},
            str(lat),
        )
        save_file({"b_s": c.b_s}, str(sc))
        cmd = [
            str(interaug),
            "run",
            str(blob),
            "--task",
            "retarget",
            "--template",
            c.template,
            "--latents",
            str(lat),
            "--scales",
            str(sc),
            "--out",
            str(mo),
        ]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise BenchError(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr.strip()}")
        with safe_open(mo, "np") as f:
            q = _tensor(f, "q_B", c.q_b.shape, mo)
        out[c.name] = errors_mm(q, c.q_b)
    return out


def markdown(report: dict) -> str:
    """The summary and per-case tables of RESULTS.md."""
    sch = {s["scheme"]: s for s in report["schemes"]}
    ours = report.get("ours") or {}
    kb = lambda n: f"{n:,}"  # noqa: E731
    lines = [
        "| | flatbuffer / blob bytes | RAM bytes | B's E_r worst / mean (mm) | B's max joint error worst / mean (mm) |",
        "|---|---|---|---|---|",
    ]
    fold = "W_g folded" if report["fold_w_g"] else "W_g unfolded"
    for name in ("f32", "int8", "16x8"):
        if name not in sch:
            continue
        s = sch[name]
        lines.append(
            f"| TFLM {name}, G-GRU1 step ({fold}) | {kb(s['flatbuffer_bytes'])} | "
            f"{kb(s['arena_bytes_recorded'])} arena (+ {kb(report['h_state_bytes'][name])} caller's H) | "
            f"{s['E_r_mm_worst']:.3g} / {s['E_r_mm_mean']:.3g} | {s['max_err_mm_worst']:.3g} / {s['max_err_mm_mean']:.3g} |"
        )
    if "inspect" in ours:
        ins = ours["inspect"]
        g1 = ours["ggru1_tensor_bytes"]
        err = ours.get("b_errors")
        e = (
            f"{ours['b_E_r_mm_worst']:.3g} / {ours['b_E_r_mm_mean']:.3g} | "
            f"{ours['b_max_err_mm_worst']:.3g} / {ours['b_max_err_mm_mean']:.3g}"
            if err
            else "– | –"
        )
        lines.append(
            f"| interaug blob, whole pipeline (MLP2, both G-GRUs, ST-GCN3, templates) | "
            f"{kb(ins['flash_bytes'])} | {kb(ins['workspace_bytes'])} workspace (H included) | {e} |"
        )
        lines.append(f"| interaug blob, G-GRU1 tensors only | {kb(g1)} | – | | |")
    out = "\n".join(lines) + "\n"
    # Per case.
    names = report["golden_cases"]
    head = ["case"] + [f"TFLM {n} E_r / max" for n in ("int8", "16x8") if n in sch]
    if ours.get("b_errors"):
        head.append("interaug E_r / max (B)")
    if ours.get("verify_cases"):
        head.append("interaug verify E_r / max (A and B)")
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n in names:
        cells = [n]
        for s in ("int8", "16x8"):
            if s in sch:
                v = sch[s]["cases"][n]
                cells.append(f"{v['E_r_mm']:.3f} / {v['max_err_mm']:.3f}")
        if ours.get("b_errors"):
            v = ours["b_errors"][n]
            cells.append(f"{v[0]:.3f} / {v[1]:.3f}")
        if ours.get("verify_cases"):
            v = ours["verify_cases"].get(n)
            cells.append(f"{v['e_r_mm']:.3f} / {v['max_err_mm']:.3f}" if v else "–")
        rows.append("| " + " | ".join(cells) + " |")
    return out + "\n" + "\n".join(rows) + "\n"


# ----------------------------------------------------------------------------


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model-dir", type=Path, default=REPO / "fixtures" / "cmu25-paper")
    ap.add_argument(
        "--traces", type=Path, help="golden traces (default: MODEL_DIR/traces.safetensors)"
    )
    ap.add_argument(
        "--calibration",
        type=Path,
        help="calibration cases (default: MODEL_DIR/calibration.safetensors)",
    )
    ap.add_argument(
        "--check-inputs",
        action="store_true",
        help="only read the cases (deriving absent latents), run the numpy float check and "
        "build the representative dataset; no TensorFlow/TFLM, nothing written",
    )
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "tflm" / "out")
    ap.add_argument("--schemes", default="f32,int8,16x8", help="comma list of f32, int8, 16x8")
    ap.add_argument("--no-fold", action="store_true", help="keep W_g as its own layer")
    ap.add_argument("--rep-stride", type=int, default=1, help="use every Nth calibration frame")
    ap.add_argument("--ours-inspect", type=Path, help="`interaug inspect BLOB --json` output")
    ap.add_argument("--ours-verify", type=Path, help="`interaug verify BLOB --json` output")
    ap.add_argument(
        "--interaug", type=Path, help="the interaug binary, to measure B's error of BLOB"
    )
    ap.add_argument(
        "--blob", type=Path, help="the interaug blob of the same model (with --interaug)"
    )
    args = ap.parse_args(argv)
    if (args.interaug is None) != (args.blob is None):
        raise BenchError("--interaug and --blob go together")

    tasks = {"retarget"}
    schemes = [s.strip() for s in args.schemes.split(",") if s.strip()]
    if not schemes or not set(schemes) <= {"f32", "int8", "16x8"}:
        raise BenchError(f"--schemes: {args.schemes!r}: use f32, int8, 16x8")
    if args.rep_stride < 1:
        raise BenchError("--rep-stride must be at least 1")

    config = load_config(args.model_dir)
    j, d_h = config["joints"], config["hidden"]
    w = load_ggru(args.model_dir, config, 1)
    mlp2 = load_mlp2(args.model_dir, config)
    prior = lambda z_s: skeleton_prior(mlp2, z_s)  # noqa: E731
    templates = load_templates(args.model_dir, config)
    traces_path = args.traces or args.model_dir / "traces.safetensors"
    calib_path = args.calibration or args.model_dir / "calibration.safetensors"
    golden = load_cases(traces_path, config, templates, tasks, prior, golden=True)
    calib = load_cases(
        calib_path, config, templates, {"retarget", "generate"}, prior, golden=False
    )
    if {c.name for c in golden} & {c.name for c in calib}:
        raise BenchError("calibration and golden cases overlap")
    print(f"model {args.model_dir.name}: J={j} d_h={d_h} d_in={w.inputs}; G-GRU1 (B, cond = s)")
    frames = sum(templates[c.template].shape[0] for c in golden)
    print(f"golden retarget cases: {len(golden)}, {frames} frames ({traces_path})")
    for what, cs in (("golden", golden), ("calibration", calib)):
        derived = sum(1 for c in cs if len(c.stored_latents) < (3 if c.task == "generate" else 2))
        print(
            f"{what} cases: {len(cs)} ({sum(c.task == 'generate' for c in cs)} generate), "
            f"{sum(c.latents == 'seeded' for c in cs)} seeded; latents derived from the metadata "
            f"in {derived}; q_b traced in {sum(c.q_b is not None for c in cs)}; "
            f"G-GRU1 steps traced in {sum(c.h is not None for c in cs)}"
        )

    # 1. The float path: numpy (unfolded, float64) against whatever the files
    # traced, and the representative dataset from the calibration inputs.
    cell = FloatCell(w)
    worst = 0.0
    worst_bs = 0.0
    compared = {"golden": 0, "calibration": 0}
    representative = []
    for c in golden + calib:
        if c.b_s_traced is not None:
            off = float(np.abs(c.b_s.astype(np.float64) - c.b_s_traced).max())
            worst_bs = max(worst_bs, off)
            if off > MLP2_TOLERANCE:
                raise BenchError(f"{c.name}: numpy MLP2 is {off:.3g} off the traced b_s")
    for c in calib:
        q, _, fed = rollout(cell.step, c, templates[c.template], record=True)
        if c.q_b is not None:
            worst = max(worst, float(np.abs(q - c.q_b).max()))
            compared["calibration"] += 1
        representative += fed[:: args.rep_stride]
    for c in golden:
        steps = 0 if c.h is None else c.h.shape[0]
        q, first, _ = rollout(cell.step, c, templates[c.template], keep=steps)
        worst = max(worst, float(np.abs(q - c.q_b).max()))
        compared["golden"] += 1
        for t, (h, dl) in enumerate(first):
            worst_h = float(np.abs(h - c.h[t]).max())
            if worst_h > TRACE_TOLERANCE:
                raise BenchError(f"{c.name}: numpy H^{t + 1} off the trace by {worst_h:.3g}")
            worst_d = float(np.abs(dl - c.delta[t]).max())
            if worst_d > TRACE_TOLERANCE:
                raise BenchError(f"{c.name}: numpy Δ^{t + 1} off the trace by {worst_d:.3g}")
    print(
        f"numpy float rollout vs traced q_b ({compared['golden']} golden + "
        f"{compared['calibration']} of {len(calib)} calibration cases that have q_b): "
        f"max |Δ| = {worst:.3g} m"
    )
    if any(c.b_s_traced is not None for c in golden + calib):
        print(f"numpy MLP2 vs traced b_s (generate cases): max |Δ| = {worst_bs:.3g}")
    if worst > FLOAT_TOLERANCE_M:
        raise BenchError(
            f"numpy float path is {worst:.3g} m off the traces (> {FLOAT_TOLERANCE_M})"
        )
    print(
        f"representative dataset: {len(representative)} (X, H) pairs from {len(calib)} calibration cases"
    )
    if args.check_inputs:
        xs = np.stack([x for x, _ in representative])
        hs = np.stack([h for _, h in representative])
        print(
            f"check-inputs: X {xs.shape} in [{xs.min():.4g}, {xs.max():.4g}], "
            f"H {hs.shape} in [{hs.min():.4g}, {hs.max():.4g}]; stopping before TensorFlow"
        )
        return 0
    args.out.mkdir(parents=True, exist_ok=True)

    import tensorflow as tf

    tf.config.threading.set_inter_op_parallelism_threads(1)
    tf.config.threading.set_intra_op_parallelism_threads(1)
    module = build_tf_step(tf, w, fold=not args.no_fold)

    # 2. The TF graph in float against the traces.
    def tf_step(x, h):
        o = module.step(tf.constant(x, tf.float32), tf.constant(h, tf.float32))
        return o["h_next"].numpy(), o["delta"].numpy()

    worst_tf = 0.0
    for c in golden:
        q, _, _ = rollout(tf_step, c, templates[c.template])
        worst_tf = max(worst_tf, float(np.abs(q - c.q_b).max()))
    print(f"TF float graph rollout vs traced q_b (golden): max |Δ| = {worst_tf:.3g} m")
    if worst_tf > FLOAT_TOLERANCE_M:
        raise BenchError(
            f"TF float graph is {worst_tf:.3g} m off the traces (> {FLOAT_TOLERANCE_M})"
        )

    # 3. Convert, run on TFLM once per frame, measure.
    results = []
    for scheme in schemes:
        t0 = time.perf_counter()
        model = convert(tf, module, scheme, representative)
        conv_s = time.perf_counter() - t0
        tag = "ggru1" + ("_nofold" if args.no_fold else "")
        (args.out / f"{tag}_{scheme}.tflite").write_bytes(model)
        ops = op_names(model)
        big = max(4 * len(model), 1 << 20)
        runner = TflmStep(model, big, j, w.inputs, d_h)
        runner.step(np.zeros((j, w.inputs)), np.zeros((j, d_h)))
        recorded, report = runner.arena_report()
        parts = {
            k: int(line.split(k)[1].split()[0])
            for line in report.splitlines()
            for k in ("allocation head", "allocation tail")
            if k in line
        }
        (args.out / f"{tag}_{scheme}.arena.txt").write_text(report)
        bisected = smallest_arena(model, j, w.inputs, d_h, big)
        io = {
            name: {"dtype": io.dtype.name, "scale": io.scale, "zero_point": io.zero}
            for name, io in (
                ("X", runner.x_io),
                ("H", runner.h_io),
                ("H'", runner.hn_io),
                ("delta", runner.d_io),
            )
        }
        res = SchemeResult(scheme, len(model), recorded, bisected, ops, io)
        res.arena_head = parts.get("allocation head")
        res.arena_tail = parts.get("allocation tail")
        runner.invokes, runner.invoke_s = 0, 0.0
        for c in golden:
            q, _, _ = rollout(runner.step, c, templates[c.template])
            res.per_case[c.name] = errors_mm(q, c.q_b)
        res.invoke_ms = 1e3 * runner.invoke_s / max(runner.invokes, 1)
        s = res.summary()
        print(
            f"{scheme:>5}: flatbuffer {len(model)} B, arena {recorded} B recorded / {bisected} B smallest, "
            f"E_r worst {s['E_r_mm_worst']:.3g} mm mean {s['E_r_mm_mean']:.3g} mm, "
            f"max err worst {s['max_err_mm_worst']:.3g} mm, {runner.invokes} invokes "
            f"({res.invoke_ms:.2f} ms each), conversion {conv_s:.1f} s"
        )
        results.append(s)

    report = {
        "model": args.model_dir.name,
        "ggru": 1,
        "fold_w_g": not args.no_fold,
        "joints": j,
        "hidden": d_h,
        "inputs": w.inputs,
        "golden_cases": [c.name for c in golden],
        "calibration_cases": [c.name for c in calib],
        "traces_file": str(traces_path),
        "calibration_file": str(calib_path),
        "float_check_calibration_cases_with_q_b": compared["calibration"],
        "representative_pairs": len(representative),
        "float_check_numpy_max_m": worst,
        "float_check_tf_max_m": worst_tf,
        "schemes": results,
        "h_state_bytes": {
            s["scheme"]: j * d_h * np.dtype(s["io_quantization"]["H"]["dtype"]).itemsize
            for s in results
        },
        "ours": None,
    }

    # 4. Ours, on the same cases.
    names = [c.name for c in golden]
    ours: dict = {}
    if args.ours_inspect is not None:
        ins = read_json(args.ours_inspect, "interaug inspect --json output")
        keys = (
            "flash_bytes",
            "weight_bytes",
            "template_bytes",
            "workspace_bytes",
            "workspace_i16_words",
            "workspace_i32_words",
        )
        missing = [k for k in keys + ("tensors",) if k not in ins]
        if missing:
            raise BenchError(f"{args.ours_inspect}: missing {missing}")
        ours["inspect"] = {k: ins[k] for k in keys}
        ours["ggru1_tensor_bytes"] = sum(
            t["bytes"] for t in ins["tensors"] if t["name"].startswith("ggru1.")
        )
    if args.ours_verify is not None:
        ver = read_json(args.ours_verify, "interaug verify --json output")
        by_name = {c["name"]: c for c in ver.get("cases", [])}
        lost = [n for n in names if n not in by_name]
        if lost:
            raise BenchError(f"{args.ours_verify}: no report for {lost}")
        ours["verify_cases"] = {
            n: {k: by_name[n][k] for k in ("e_r_mm", "max_err_mm")} for n in names
        }
        ours["verify_E_r_mm_worst"] = max(v["e_r_mm"] for v in ours["verify_cases"].values())
        ours["verify_max_err_mm_worst"] = max(
            v["max_err_mm"] for v in ours["verify_cases"].values()
        )
    if args.interaug is not None:
        b = ours_b_errors(
            args.interaug,
            args.blob,
            golden,
            int(config.get("skeleton_latent", d_h)),
            args.out / "ours-runs",
        )
        ours["b_errors"] = b
        er, mx = np.array([v[0] for v in b.values()]), np.array([v[1] for v in b.values()])
        ours.update(
            b_E_r_mm_worst=float(er.max()),
            b_E_r_mm_mean=float(er.mean()),
            b_max_err_mm_worst=float(mx.max()),
            b_max_err_mm_mean=float(mx.mean()),
        )
        print(
            f"ours (interaug run, B only): E_r worst {er.max():.3f} mm mean {er.mean():.3f} mm, "
            f"max err worst {mx.max():.3f} mm"
        )
    report["ours"] = ours or None
    stem = "results" + ("_nofold" if args.no_fold else "")
    (args.out / f"{stem}.json").write_text(json.dumps(report, indent=1))
    (args.out / f"{stem}.md").write_text(markdown(report))
    print(f"wrote {args.out / stem}.json and .md")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except BenchError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
