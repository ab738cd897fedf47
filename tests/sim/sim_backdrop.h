/*
 * sim_backdrop — the simulated backdrop monitors: one POSIX shared-memory
 * framebuffer per monitor, laid out as drivers/backdrop-shm.md says, written
 * by the backdrop driver (another process), read here when a camera triggers.
 *
 * The panel side (simbd_create/simbd_acquire) models display latency: at
 * time t the panel shows the newest published frame with
 * publish_ns + latency_ns <= t (black before any), so a trigger right after
 * a pattern change sees the previous pattern. Frames are copied out of the
 * ring once and shared as reference-counted snapshots, so six cameras
 * triggering on the same pattern cost one copy. A writer side
 * (simbd_writer_*) is here too, for tests, benchmarks and tools; the daemon's
 * own writer is drivers/backdrop_shm.c, written against the document.
 */
#ifndef VT_SIM_BACKDROP_H
#define VT_SIM_BACKDROP_H

#include <stdbool.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

#define SIMBD_MAGIC "VTBDSHM1"
#define SIMBD_VERSION 1
#define SIMBD_HEADER_BYTES 4096
#define SIMBD_SLOT_HEADER 64
#define SIMBD_N_SLOTS 4
#define SIMBD_FORMAT_F32 1

/* The header at offset 0 (drivers/backdrop-shm.md); 4096 bytes reserved. */
struct simbd_header {
	char magic[8];
	uint32_t version, header_bytes;
	uint32_t width, height, channels, format;
	uint32_t n_slots, slot_bytes;
	uint64_t frame_counter;         /* atomic */
	uint32_t refresh_mhz, latency_frames;
	uint64_t latency_ns;
	uint64_t shown_frame;           /* atomic, diagnostics */
};

struct simbd_slot {
	uint64_t seq;                   /* atomic; odd while written */
	uint64_t frame;
	int64_t publish_ns;             /* CLOCK_MONOTONIC */
	uint64_t shot;                  /* the driver's capture identity tag (0: none) */
};

struct simbd;

/* A frame as the panel shows it; shared, read-only, release with simbd_release(). */
struct simbd_snapshot {
	uint64_t frame;                 /* 0: nothing published yet (black) */
	uint64_t hash;                  /* of the pixels as shown (0 for black): capture identity */
	uint64_t shot;                  /* the frame's capture identity tag (drivers/backdrop-shm.md) */
	struct vt_image img;            /* width x height x 3, linear, clamped to [0, 1] */
	int refs_;                      /* private */
};

/*
 * Create, size and initialise the segment `shm_name` ("/vitrine-...") for
 * monitor m (O_EXCL: an existing segment is an error, -EEXIST). Caller owns
 * *out, free with simbd_destroy() (which unlinks the segment).
 */
int simbd_create(const char *shm_name, const struct rig_monitor *m, double time_scale,
		 struct simbd **out, struct vt_err *err);
void simbd_destroy(struct simbd *bd);
const char *simbd_name(const struct simbd *bd);
uint64_t simbd_latency_ns(const struct simbd *bd);

/*
 * What the panel shows at CLOCK_MONOTONIC time t_ns. Returns a snapshot the
 * caller must simbd_release(), or NULL on out-of-memory. Thread-safe.
 */
struct simbd_snapshot *simbd_acquire(struct simbd *bd, uint64_t t_ns);
void simbd_release(struct simbd *bd, struct simbd_snapshot *s);
/*
 * What the panel showed over the window [t0_ns, t1_ns] (an exposure): up to
 * max frames in the order shown, each with the share of the window it was on
 * the glass (shares sum to 1), the first as simbd_acquire(t0_ns) gives it.
 * Returns the count (>= 1), or 0 on out-of-memory; release each snapshot. A
 * frame shown in the window but already overwritten in the ring (more than
 * SIMBD_N_SLOTS - 1 changes in one exposure) is left out, its time given to
 * the frame before. t1_ns <= t0_ns: the panel at t0_ns alone.
 */
size_t simbd_window(struct simbd *bd, uint64_t t0_ns, uint64_t t1_ns,
		    struct simbd_snapshot **snap, double *share, size_t max);
/* The frame the panel shows at t_ns (0: black, nothing yet), without copying it. */
uint64_t simbd_frame_at(struct simbd *bd, uint64_t t_ns);

/* Fault: the panel keeps what it shows now until the fault ends. */
void simbd_fault_frozen(struct simbd *bd, bool on);

/* Writer side: open an existing segment, check it is width x height (0, 0: any), publish frames. */
struct simbd_writer;
int simbd_writer_open(const char *shm_name, size_t width, size_t height,
		      struct simbd_writer **out, struct vt_err *err);
/* Publish img (width x height x 3); returns the new frame number via *frame (may be NULL). */
int simbd_writer_publish(struct simbd_writer *w, const struct vt_image *img, uint64_t *frame,
			 struct vt_err *err);
void simbd_writer_size(const struct simbd_writer *w, size_t *width, size_t *height);
void simbd_writer_close(struct simbd_writer *w);

/* CLOCK_MONOTONIC now, ns. */
uint64_t simbd_now_ns(void);

#endif
