#include "interaug.h"

/* The handles and the workspace: statics (.bss), no heap. */
static uint8_t workspace[INTERAUG_WORKSPACE_BYTES] __attribute__((aligned(INTERAUG_WORKSPACE_ALIGN)));
static interaug_model_t model;
static interaug_playback_t playback;

/* Retargets the "handshake" template with B's bones 1.2 times as long and
 * hands A's frames, in millimetres, to `use_frame`: the start-up and every
 * frame in slices of about 500 000 Cortex-M4 instructions per call, so a
 * control loop can run between them. `blob` stays in flash. */
interaug_status retarget_handshake(const uint8_t *blob, size_t len,
                                   void (*use_frame)(uint32_t t, const float *a_mm, uint32_t count))
{
    interaug_status s = interaug_model_load(&model, blob, len);
    if (s != INTERAUG_OK) {
        return s; /* corrupt, truncated, too new, too large: interaug_status_str(s) */
    }
    uint32_t handshake;
    s = interaug_model_find_template(&model, "handshake", 9, &handshake);
    if (s != INTERAUG_OK) {
        return s;
    }
    s = interaug_playback_retarget_uniform(&playback, &model, workspace, sizeof workspace, handshake, 1.2f,
                                           NULL /* zero latents */);
    if (s != INTERAUG_OK) {
        return s;
    }
    while ((s = interaug_playback_poll_start(&playback, 500000, NULL)) == INTERAUG_PENDING) {
        /* one control tick's other work */
    }
    if (s != INTERAUG_OK) {
        return s;
    }
    float a_mm[3 * 64];
    interaug_frame_t frame = {.a_mm = a_mm, .capacity = 3 * 64};
    for (;;) {
        s = interaug_playback_poll_next(&playback, 500000, &frame);
        if (s == INTERAUG_PENDING) {
            continue; /* the frame is not complete: next tick */
        }
        if (s == INTERAUG_ERR_FINISHED) {
            return INTERAUG_OK;
        }
        if (s != INTERAUG_OK) {
            return s;
        }
        use_frame(frame.t, a_mm, frame.a_count);
    }
}
