/* The golden cases through the C API (capi/README.md): for each embedded
 * model, load the blob, read the host's cases file, run every case as a
 * playback (start-up in slices, then one frame per poll) and hash what it
 * emits with FNV-1a 64 in the runtime's digest order; the digest and frame
 * counts must equal the host's, B's frames of poll_next must equal the
 * start-up's, the millimetre output must be the integer output scaled.
 * Also a few of the API's error paths. Exit 0 when everything matches,
 * 1 on a mismatch, 2 when a blob or cases file is rejected. */
#include <stddef.h>
#include <stdint.h>

#include "board.h"
#include "interaug.h"

extern const uint8_t golden_small_blob[], golden_small_blob_end[];
extern const uint8_t golden_small_cases[], golden_small_cases_end[];
extern const uint8_t golden_paper_blob[], golden_paper_blob_end[];
extern const uint8_t golden_paper_cases[], golden_paper_cases_end[];

/* Caller-owned memory: one workspace, one model, one playback. */
static uint8_t workspace[INTERAUG_WORKSPACE_BYTES] __attribute__((aligned(INTERAUG_WORKSPACE_ALIGN)));
static interaug_model_t model;
static interaug_playback_t playback;

#define MAX_VALUES (3 * 64)
#define MAX_MOTION (3 * 25 * 400)
static int16_t motion[MAX_MOTION]; /* an adaptation's B motion, aligned */

/* ------------------------------------------------------------ output */

static void put_u32(uint32_t v)
{
    char b[11];
    int i = 10;
    b[i] = 0;
    do {
        b[--i] = (char)('0' + v % 10);
        v /= 10;
    } while (v && i > 0);
    board_write(&b[i]);
}

static void put_i32(int32_t v)
{
    if (v < 0) {
        board_write("-");
        put_u32((uint32_t)(-(int64_t)v));
    } else {
        put_u32((uint32_t)v);
    }
}

static void put_hex64(uint64_t v)
{
    char b[17];
    for (int i = 15; i >= 0; i--) {
        b[i] = "0123456789abcdef"[v & 15];
        v >>= 4;
    }
    b[16] = 0;
    board_write(b);
}

static void put_name(const uint8_t *s, uint32_t n)
{
    char b[64];
    uint32_t i;
    for (i = 0; i < n && i < sizeof b - 1; i++) {
        b[i] = (char)s[i];
    }
    b[i] = 0;
    board_write(b);
}

static void put_status(const char *what, interaug_status s)
{
    board_write(what);
    board_write(": ");
    put_i32(s);
    board_write(" (");
    board_write(interaug_status_str(s));
    board_write(")\n");
}

/* ------------------------------------------------------------ digest */

/* FNV-1a 64, fed as runtime/src/digest.rs feeds it. */
typedef struct {
    uint64_t h;
    uint32_t frames_a, frames_b;
} digest_t;

static void d_init(digest_t *d)
{
    d->h = 0xcbf29ce484222325ull;
    d->frames_a = d->frames_b = 0;
}
static void d_byte(digest_t *d, uint8_t b)
{
    d->h ^= b;
    d->h *= 0x100000001b3ull;
}
static void d_u32(digest_t *d, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        d_byte(d, (uint8_t)(v >> (8 * i)));
    }
}
static void d_values(digest_t *d, const int16_t *v, size_t n)
{
    d_u32(d, (uint32_t)n);
    for (size_t i = 0; i < n; i++) {
        d_byte(d, (uint8_t)((uint16_t)v[i] & 0xff));
        d_byte(d, (uint8_t)((uint16_t)v[i] >> 8));
    }
}
static void d_frame(digest_t *d, uint8_t who, uint32_t t, const int16_t *v, size_t n)
{
    d_byte(d, who);
    d_u32(d, t);
    d_values(d, v, n);
    if (who == INTERAUG_CHARACTER_A) {
        d->frames_a++;
    } else {
        d->frames_b++;
    }
}

/* The start-up's sink: the whole-clip digest, and B's frames alone. */
typedef struct {
    digest_t all, b;
} startup_t;

static void on_frame(void *user, uint8_t who, uint32_t t, const int16_t *v, size_t n)
{
    startup_t *s = user;
    d_frame(&s->all, who, t, v, n);
    d_frame(&s->b, who, t, v, n);
}
static void on_bone_scales(void *user, const int16_t *v, size_t n, uint8_t frac)
{
    startup_t *s = user;
    d_byte(&s->all, 'S');
    d_byte(&s->all, frac);
    d_values(&s->all, v, n);
}
static void on_condition(void *user, const int16_t *v, size_t n, uint8_t frac)
{
    startup_t *s = user;
    d_byte(&s->all, 'C');
    d_byte(&s->all, frac);
    d_values(&s->all, v, n);
}

/* ------------------------------------------------------------ cases file */

/* Layout: exporter/src/golden.rs. Every read is bounds-checked. */
typedef struct {
    const uint8_t *p, *end;
    int ok;
} reader_t;

static const uint8_t *take(reader_t *r, size_t n)
{
    if (!r->ok || (size_t)(r->end - r->p) < n) {
        r->ok = 0;
        return 0;
    }
    const uint8_t *s = r->p;
    r->p += n;
    return s;
}
static uint32_t rd(reader_t *r, int bytes)
{
    const uint8_t *s = take(r, (size_t)bytes);
    uint32_t v = 0;
    for (int i = 0; s && i < bytes; i++) {
        v |= (uint32_t)s[i] << (8 * i);
    }
    return v;
}

typedef struct {
    const uint8_t *name;
    uint32_t name_len, task, template_index, seeded, n_bs, bs_frac, frames, frames_a, frames_b;
    uint64_t seed, digest;
    const uint8_t *b_s, *q_b;
} case_t;

static int read_case(reader_t *r, uint32_t joints, case_t *c)
{
    c->name_len = rd(r, 1);
    c->name = take(r, c->name_len);
    c->task = rd(r, 1);
    c->template_index = rd(r, 2);
    c->seeded = rd(r, 1);
    c->seed = rd(r, 4);
    c->seed |= (uint64_t)rd(r, 4) << 32;
    c->n_bs = rd(r, 2);
    c->bs_frac = rd(r, 1);
    c->b_s = take(r, 2 * (size_t)c->n_bs);
    c->frames = rd(r, 4);
    c->q_b = take(r, (size_t)c->frames * 6 * joints);
    c->frames_a = rd(r, 4);
    c->frames_b = rd(r, 4);
    c->digest = rd(r, 4);
    c->digest |= (uint64_t)rd(r, 4) << 32;
    return r->ok && c->task <= 2;
}

static int16_t le16(const uint8_t *p, size_t i)
{
    return (int16_t)(uint16_t)(p[2 * i] | (p[2 * i + 1] << 8));
}

/* ------------------------------------------------------------ one case */

static const uint32_t budgets[3] = {1000000u, 0u, INTERAUG_BUDGET_UNBOUNDED};

/* Starts case `c` on the model; the float API on every other retargeting. */
static interaug_status start_case(const case_t *c, uint32_t joints, int use_float)
{
    const uint64_t *seed = c->seeded ? &c->seed : NULL;
    switch (c->task) {
    case 0:
        return interaug_playback_generate(&playback, &model, workspace, sizeof workspace, c->template_index, seed);
    case 1: {
        int16_t q[MAX_VALUES];
        float f[MAX_VALUES];
        if (c->n_bs > MAX_VALUES) {
            return INTERAUG_ERR_BONE_SCALES;
        }
        for (uint32_t i = 0; i < c->n_bs; i++) {
            q[i] = le16(c->b_s, i);
            /* q / 2^frac rounds back to q exactly. */
            f[i] = (float)q[i] / (float)(1u << c->bs_frac);
        }
        if (use_float) {
            return interaug_playback_retarget(&playback, &model, workspace, sizeof workspace, c->template_index, f,
                                              c->n_bs, seed);
        }
        return interaug_playback_retarget_q(&playback, &model, workspace, sizeof workspace, c->template_index, q,
                                            c->n_bs, (uint8_t)c->bs_frac, seed);
    }
    default: {
        size_t n = (size_t)c->frames * 3 * joints;
        if (n > MAX_MOTION) {
            return INTERAUG_ERR_BUFFER_TOO_SMALL;
        }
        for (size_t i = 0; i < n; i++) {
            motion[i] = le16(c->q_b, i);
        }
        return interaug_playback_adapt(&playback, &model, workspace, sizeof workspace, c->template_index, motion,
                                       c->frames, seed);
    }
    }
}

/* Runs case `c` with `budget` work units per call; 1 when it matches. */
static int run_case(const case_t *c, const interaug_model_info_t *info, uint32_t budget, int use_float)
{
    interaug_status s = start_case(c, info->joints, use_float);
    if (s != INTERAUG_OK) {
        put_status("  start", s);
        return 0;
    }
    startup_t st;
    d_init(&st.all);
    d_init(&st.b);
    const interaug_sink_t sink = {&st, on_frame, on_bone_scales, on_condition};
    while ((s = interaug_playback_poll_start(&playback, budget, &sink)) == INTERAUG_PENDING) {
    }
    if (s != INTERAUG_OK) {
        put_status("  poll_start", s);
        return 0;
    }
    interaug_playback_info_t pi;
    if (interaug_playback_info(&playback, &pi) != INTERAUG_OK || !pi.started) {
        return 0;
    }
    digest_t b_again;
    d_init(&b_again);
    int16_t a[MAX_VALUES], b[MAX_VALUES];
    float a_mm[MAX_VALUES], b_mm[MAX_VALUES];
    const float mm = 1000.0f / (float)(1u << info->pos_frac);
    int mm_ok = 1;
    for (uint32_t t = 0; t < pi.frames; t++) {
        interaug_frame_t f = {a, b, a_mm, b_mm, MAX_VALUES, 0, 0, 0};
        while ((s = interaug_playback_poll_next(&playback, budget, &f)) == INTERAUG_PENDING) {
        }
        if (s != INTERAUG_OK || f.t != t) {
            put_status("  poll_next", s);
            return 0;
        }
        if (f.a_count) {
            d_frame(&st.all, INTERAUG_CHARACTER_A, f.t, a, f.a_count);
        }
        if (f.b_count) {
            d_frame(&b_again, INTERAUG_CHARACTER_B, f.t, b, f.b_count);
        }
        for (uint32_t i = 0; i < f.a_count; i++) {
            mm_ok &= a_mm[i] == (float)a[i] * mm;
        }
        for (uint32_t i = 0; i < f.b_count; i++) {
            mm_ok &= b_mm[i] == (float)b[i] * mm;
        }
    }
    interaug_frame_t f = {a, b, NULL, NULL, MAX_VALUES, 0, 0, 0};
    int finished = interaug_playback_poll_next(&playback, budget, &f) == INTERAUG_ERR_FINISHED;
    int ok = st.all.h == c->digest && st.all.frames_a == c->frames_a && st.all.frames_b == c->frames_b &&
             b_again.h == st.b.h && mm_ok && finished;
    board_write(ok ? "  ok " : "  MISMATCH ");
    put_name(c->name, c->name_len);
    board_write(" budget ");
    put_u32(budget);
    board_write(use_float && c->task == 1 ? " (float scales)" : "");
    board_write(" digest ");
    put_hex64(st.all.h);
    board_write(" host ");
    put_hex64(c->digest);
    if (!ok) {
        board_write(" frames ");
        put_u32(st.all.frames_b);
        board_write("+");
        put_u32(st.all.frames_a);
        board_write(b_again.h == st.b.h ? "" : " B's second pass differs");
        board_write(mm_ok ? "" : " mm differs");
        board_write(finished ? "" : " not finished");
    }
    board_write("\n");
    return ok;
}

/* ------------------------------------------------------------ a model */

static int run_model(const char *name, const uint8_t *blob, const uint8_t *blob_end, const uint8_t *cases,
                     const uint8_t *cases_end, uint32_t *passed, uint32_t *failed)
{
    interaug_status s = interaug_model_load(&model, blob, (size_t)(blob_end - blob));
    if (s != INTERAUG_OK) {
        board_write(name);
        put_status(": load", s);
        return 2;
    }
    interaug_model_info_t info;
    if (interaug_model_info(&model, &info) != INTERAUG_OK) {
        return 2;
    }
    board_write(name);
    board_write(": loaded, ");
    put_u32(info.joints);
    board_write(" joints, ");
    put_u32(info.templates);
    board_write(" templates, workspace ");
    put_u32((uint32_t)info.workspace_bytes);
    board_write(" of ");
    put_u32((uint32_t)interaug_workspace_bytes());
    board_write(" bytes\n");

    reader_t r = {cases, cases_end, 1};
    const uint8_t *magic = take(&r, 4);
    uint32_t version = rd(&r, 2), count = rd(&r, 2), crc = rd(&r, 4), joints = rd(&r, 2);
    if (!r.ok || magic[0] != 'I' || magic[1] != 'A' || magic[2] != 'G' || magic[3] != 'C' || version != 1 ||
        crc != info.crc || joints != info.joints || joints * 3 > MAX_VALUES) {
        board_write(name);
        board_write(": cases file rejected (magic, version, blob CRC or joints)\n");
        return 2;
    }
    for (uint32_t i = 0; i < count; i++) {
        case_t c;
        if (!read_case(&r, joints, &c)) {
            board_write(name);
            board_write(": cases file truncated\n");
            return 2;
        }
        if (run_case(&c, &info, budgets[i % 3], (i / 3) % 2)) {
            (*passed)++;
        } else {
            (*failed)++;
        }
    }
    return 0;
}

/* ------------------------------------------------------------ error paths */

static int expect(const char *what, interaug_status got, interaug_status want)
{
    if (got == want) {
        return 1;
    }
    board_write("  error path ");
    board_write(what);
    board_write(": got ");
    put_i32(got);
    board_write(", expected ");
    put_i32(want);
    board_write("\n");
    return 0;
}

/* With cmu25-small loaded in `model`. */
static int error_paths(void)
{
    int ok = 1;
    interaug_model_t other = {{0}};
    interaug_playback_t second = {{0}};
    static const uint8_t junk[16] = {'N', 'O', 'P', 'E'};
    ok &= expect("workspace size", (interaug_status)(interaug_workspace_bytes() == INTERAUG_WORKSPACE_BYTES), 1);
    ok &= expect("load NULL blob", interaug_model_load(&other, NULL, 10), INTERAUG_ERR_NULL);
    ok &= expect("load bad magic", interaug_model_load(&other, junk, sizeof junk), INTERAUG_ERR_BLOB_MAGIC);
    ok &= expect("info of a failed load", interaug_model_info(&other, &(interaug_model_info_t){0}),
                 INTERAUG_ERR_NOT_LOADED);
    ok &= expect("generate, short workspace",
                 interaug_playback_generate(&playback, &model, workspace, sizeof workspace - 1, 0, NULL),
                 INTERAUG_ERR_BUFFER_TOO_SMALL);
    ok &= expect("generate, misaligned workspace",
                 interaug_playback_generate(&playback, &model, workspace + 1, sizeof workspace - 1, 0, NULL),
                 INTERAUG_ERR_MISALIGNED);
    ok &= expect("generate, template 99", interaug_playback_generate(&playback, &model, workspace, sizeof workspace, 99, NULL),
                 INTERAUG_ERR_TEMPLATE);
    ok &= expect("poll a zeroed playback", interaug_playback_poll_start(&second, 0, NULL), INTERAUG_ERR_STALE);
    ok &= expect("generate", interaug_playback_generate(&playback, &model, workspace, sizeof workspace, 0, NULL),
                 INTERAUG_OK);
    interaug_frame_t f = {NULL, NULL, NULL, NULL, 0, 0, 0, 0};
    ok &= expect("next before start", interaug_playback_poll_next(&playback, 0, &f), INTERAUG_ERR_NOT_STARTED);
    ok &= expect("retarget, infinite scale",
                 interaug_playback_retarget_uniform(&second, &model, workspace, sizeof workspace, 0, __builtin_inff(), NULL),
                 INTERAUG_ERR_ARGUMENT);
    ok &= expect("a failed start keeps the playback", interaug_playback_poll_start(&playback, 0, NULL),
                 INTERAUG_PENDING);
    ok &= expect("second playback on the workspace",
                 interaug_playback_retarget_uniform(&second, &model, workspace, sizeof workspace, 0, 1.2f, NULL),
                 INTERAUG_OK);
    ok &= expect("the first is stale", interaug_playback_poll_start(&playback, 0, NULL), INTERAUG_ERR_STALE);
    ok &= expect("the second runs", interaug_playback_poll_start(&second, 0, NULL), INTERAUG_PENDING);
    return ok;
}

/* capi/README.md's snippet (snippet.c), run once on cmu25-small. */
interaug_status retarget_handshake(const uint8_t *blob, size_t len,
                                   void (*use_frame)(uint32_t t, const float *a_mm, uint32_t count));
static uint32_t snippet_frames, snippet_next_t;
static int snippet_ok = 1;
static void snippet_frame(uint32_t t, const float *a_mm, uint32_t count)
{
    (void)a_mm;
    snippet_ok &= t == snippet_next_t++ && count == 75;
    snippet_frames++;
}

static int snippet(void)
{
    interaug_status s = retarget_handshake(golden_small_blob, (size_t)(golden_small_blob_end - golden_small_blob),
                                           snippet_frame);
    interaug_model_t m = {{0}};
    interaug_model_info_t info;
    interaug_template_t t;
    uint32_t idx = 0;
    int ok = s == INTERAUG_OK && snippet_ok &&
             interaug_model_load(&m, golden_small_blob, (size_t)(golden_small_blob_end - golden_small_blob)) ==
                 INTERAUG_OK &&
             interaug_model_info(&m, &info) == INTERAUG_OK &&
             interaug_model_find_template(&m, "handshake", 9, &idx) == INTERAUG_OK &&
             interaug_model_template(&m, idx, &t) == INTERAUG_OK && t.frames == snippet_frames;
    board_write(ok ? "README snippet: ok, " : "README snippet: FAILED, ");
    put_u32(snippet_frames);
    board_write(" frames of A\n");
    if (s != INTERAUG_OK) {
        put_status("README snippet", s);
    }
    return ok;
}

int main(void)
{
    board_write("interaug C API ");
    board_write(interaug_version());
    board_write(" on mps2-an386\n");
    uint32_t passed = 0, failed = 0;
    int rc = run_model("cmu25-small", golden_small_blob, golden_small_blob_end, golden_small_cases,
                       golden_small_cases_end, &passed, &failed);
    if (rc) {
        return rc;
    }
    int errors_ok = error_paths() & snippet();
    board_write(errors_ok ? "cmu25-small: error paths ok\n" : "cmu25-small: error paths FAILED\n");
    rc = run_model("cmu25-paper", golden_paper_blob, golden_paper_blob_end, golden_paper_cases,
                   golden_paper_cases_end, &passed, &failed);
    if (rc) {
        return rc;
    }
    board_write("interaug C API golden: ");
    put_u32(passed);
    board_write(" passed, ");
    put_u32(failed);
    board_write(" failed\n");
    return failed == 0 && passed > 0 && errors_ok ? 0 : 1;
}
