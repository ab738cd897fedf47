/*
 * backdrop_backend — what a backdrop backend implements and sees: the ops table and
 * the handle's fields (libmodbus's modbus-private.h is the model). Only
 * drivers/backdrop*.c and the drivers' tests include this; everyone else sees
 * drivers/backdrop.h, where struct backdrop is opaque.
 */
#ifndef VT_BACKDROP_BACKEND_H
#define VT_BACKDROP_BACKEND_H

#include "drivers/backdrop.h"

struct bd_ops {
	const char *name;
	/* arg: the part of the spec after "name:" */
	int (*open)(struct backdrop *bd, const char *arg, struct vt_err *err);
	void (*close)(struct backdrop *bd);
	/* Publish img on monitor m; set bd->visible_at_ns[m] (CLOCK_MONOTONIC). */
	int (*publish)(struct backdrop *bd, int m, const struct vt_image *img, struct vt_err *err);
	/*
	 * Optional (NULL: not offered): the pixels (monitor size x 3) of monitor
	 * m's next frame, to render in place ahead of time, not visible until
	 * publish_begun(); NULL if there is none now. A publish() in between
	 * overwrites them. publish_begun() then publishes the frame as
	 * publish() would, without a copy.
	 */
	float *(*begin_frame)(struct backdrop *bd, int m);
	int (*publish_begun)(struct backdrop *bd, int m, struct vt_err *err);
};

struct backdrop {
	const struct bd_ops *ops;
	size_t n_monitors;
	struct rig_monitor mon[RIG_MAX_MONITORS];
	struct vt_image frame[RIG_MAX_MONITORS];   /* render buffers, monitor size x 3 */
	struct pattern shown[RIG_MAX_MONITORS];    /* last pattern published */
	bool have_shown[RIG_MAX_MONITORS];
	struct vt_image next[RIG_MAX_MONITORS];    /* rendered ahead (bd_prepare) */
	struct pattern next_pat[RIG_MAX_MONITORS];
	bool have_next[RIG_MAX_MONITORS];
	bool next_in_place[RIG_MAX_MONITORS];      /* rendered into the backend's next frame */
	uint64_t latency_ns[RIG_MAX_MONITORS];     /* publication to light */
	uint64_t visible_at_ns[RIG_MAX_MONITORS];  /* when the last frame is on the glass */
	uint64_t lit_at_ns[RIG_MAX_MONITORS];      /* the same, without the shm backend's margin */
	unsigned long frames;                      /* frames published */
	uint64_t shot;                             /* capture identity tag (bd_set_shot) */
	void *priv;
};

extern const struct bd_ops bd_shm_ops;

extern const struct bd_ops bd_drm_ops;

#endif
