/*
 * backdrop — the two plasma monitors behind and under the object, showing
 * patterns (lib/pattern.h), behind a table of operations chosen by the
 * backend named in the config: "shm:PREFIX" (the simulator's shared-memory
 * framebuffers, drivers/backdrop-shm.md) or "drm:/dev/dri/cardN" (DRM/KMS
 * on the lab PC: dumb buffers, page flip, the vblank event as the latency
 * reference; drivers/backdrop_drm.c).
 *
 * bd_show() renders the pattern at the monitor's size (into a buffer kept
 * per monitor: no allocation per frame), publishes it and records when it
 * will be on the glass (publication / vblank time + the panel's latency).
 * bd_wait_visible() sleeps until everything shown is visible, so the
 * sequencer triggers the cameras on the right pattern without guessing.
 * Showing the pattern already on a monitor costs nothing and no wait.
 *
 * Not thread-safe: one owner (the sequencer).
 */
#ifndef VT_BACKDROP_H
#define VT_BACKDROP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/pattern.h"
#include "lib/rig.h"

/* An open backdrop: opaque (its fields are the backends', drivers/backdrop_backend.h). */
struct backdrop;

/* Frames published since it was opened. */
unsigned long bd_frames(const struct backdrop *bd);



/*
 * Open backend spec ("shm:/vitrine-sim4711", "drm:/dev/dri/card0") for the
 * rig's monitors. Caller owns *out; bd_close() frees. Errors name the
 * segment or device and the field that does not match the rig.
 */
int bd_open(const char *spec, const struct rig *rig, struct backdrop **out, struct vt_err *err);
void bd_close(struct backdrop *bd);

/* Show pat on monitor m (RIG_BACK, RIG_BOTTOM). Image patterns are not supported. */
int bd_show(struct backdrop *bd, int m, const struct pattern *pat, struct vt_err *err);
/*
 * Render pat for monitor m ahead of time (e.g. while the cameras expose the
 * current step), so that a later bd_show() of the same pattern only
 * publishes it. One pattern ahead per monitor; a pattern already shown or
 * prepared costs nothing. Where the backend offers it (shm), the pattern is
 * rendered straight into the next frame's buffer, and showing it costs no
 * copy either.
 */
int bd_prepare(struct backdrop *bd, int m, const struct pattern *pat, struct vt_err *err);
/*
 * The capture identity tag the frames published from now on carry (0: none):
 * a change makes the next bd_show() of any pattern publish it again. The
 * simulator's panel hands the tag to its cameras, whose noise it names (two
 * frames of a flat-field pair show the same pixels but are two captures);
 * a real panel (drm) ignores it.
 */
void bd_set_shot(struct backdrop *bd, uint64_t tag);
/* Sleep until every published frame is visible; returns the ns waited. */
uint64_t bd_wait_visible(struct backdrop *bd);
/*
 * When the frame last published on monitor m lights up (CLOCK_MONOTONIC ns,
 * the panel's publication or vblank time + its latency; 0 before any): no
 * exposure that closes before it sees that frame. And the panel's latency.
 */
uint64_t bd_lit_at_ns(const struct backdrop *bd, int m);
uint64_t bd_latency_ns(const struct backdrop *bd, int m);
/* Whether two patterns show the same thing. */
bool bd_same_pattern(const struct pattern *a, const struct pattern *b);


/*
 * DRM helpers, hardware-independent (tested without a display):
 * linear [0, 1] RGB floats to XRGB8888 with the sRGB transfer curve (what a
 * panel in its standard mode expects), clamped, NaN as 0; and the choice of a
 * mode: the one of exactly want_w x want_h with the highest refresh, else
 * the preferred one, else the first. Returns the index or -1 if n == 0.
 */
void bd_rgb_to_xrgb8888(const float *rgb, size_t n_pixels, uint32_t *out);
struct bd_mode {
	unsigned width, height;
	unsigned refresh_mhz;
	bool preferred;
};
int bd_choose_mode(const struct bd_mode *modes, size_t n, unsigned want_w, unsigned want_h);

/* CLOCK_MONOTONIC now, ns. */
uint64_t bd_now_ns(void);

#endif
