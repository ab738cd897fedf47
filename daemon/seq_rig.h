/*
 * seq_rig — the sequencer's device calls and one step's rig actions.
 *
 * Every driver call goes through seq_device_call: retried with backoff,
 * then a fault that pauses the scan until the device answers its probe
 * again (or the operator aborts). On top: homing, moves, lights, the
 * backdrop, applying a plan step and capturing it with every camera.
 * Called from the scan thread (and the manual-move thread).
 */
#ifndef VT_SEQ_RIG_H
#define VT_SEQ_RIG_H

#include "daemon/seq_private.h"

struct dev_call;
typedef int (*dev_fn)(struct sequencer *s, struct dev_call *c, struct vt_err *err);

struct dev_call {
	const char *device;     /* "turntable object", "camera VT0", "lights", "backdrop", "disk" */
	const char *hint;       /* what the operator can do */
	dev_fn op, probe;
	/* arguments */
	struct turntable *tt;
	double target;
	const int *channels;
	const uint8_t *values;
	size_t n;
	int monitor;
	const struct pattern *pat;
	struct camera *const *cams;
	size_t n_cams;
	const double *exposure_us;  /* op_capture: the bracket, n_exp exposures */
	size_t n_exp;
	struct vt_image *frames;    /* n_cams x n_exp frames, camera-major */
	void (*on_trigger)(void *arg, size_t j); /* op_capture: work overlapping exposure j */
	void *trigger_arg;
};

int seq_device_call(struct sequencer *s, struct dev_call *c);
int seq_op_open_bd(struct sequencer *s, struct dev_call *c, struct vt_err *err);
int seq_open_devices(struct sequencer *s, struct vt_err *err);
void seq_close_devices(struct sequencer *s);
int seq_home_all(struct sequencer *s);
int seq_set_lights(struct sequencer *s, int lit);
int seq_show(struct sequencer *s, int m, const struct pattern *pat);
int seq_apply_step(struct sequencer *s, const struct plan_step *st);
int seq_capture_step(struct sequencer *s, const struct plan_step *st, int set);
/* Calibration steps: the object turntable to deg (no move if it is there). */
int seq_move_object(struct sequencer *s, double deg);
/* The light arc to deg, the lamps off while it turns (no move if it is there). */
int seq_move_arc(struct sequencer *s, double deg);
/* One frame at exposure_us from each of n cameras (rig indices) into frames
 * (DN, W x H x 3; buffers allocated on first use, the caller frees them). */
int seq_capture_frames(struct sequencer *s, const int *cams, size_t n, double exposure_us,
		       struct vt_image *frames);

#endif
