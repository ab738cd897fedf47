/*
 * camera — a machine-vision camera behind a table of operations chosen by
 * name ("aravis": drivers/camera_aravis.c, GigE Vision / USB3 Vision).
 *
 * A camera is found by serial number, configured once (pixel format from the
 * rig's bits and Bayer flag, full-sensor ROI of the rig's size, gain), then
 * shot by software trigger. A frame comes back as digital numbers (float, the
 * sensor's own scale 0 .. 2^bits - 1), W x H x 3: mono frames replicated,
 * Bayer frames demosaiced (cam_demosaic_rggb). A frame that times out or
 * arrives damaged (missing packets) is re-triggered and counted; a camera
 * that vanished is -ENODEV until cam_reconnect() finds it again (GigE
 * cameras keep the old control session until its heartbeat expires, so a
 * reconnect can fail for a few seconds and is simply retried).
 *
 * Aravis starts threads: cameras are opened only after scannerd forked its
 * workers (scannerd_main.c). Not thread-safe per camera: one caller thread
 * at a time drives a set of cameras (cam_capture_all, cam_capture_bracket,
 * which hand each camera to its own capture thread and wait for them).
 */
#ifndef VT_CAMERA_H
#define VT_CAMERA_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

struct cam_status {
	bool connected;
	unsigned long frames;       /* good frames delivered */
	unsigned long retries;      /* frames re-triggered */
	unsigned long timeouts;     /* frames that never came */
	unsigned long bad_buffers;  /* frames with missing packets or wrong size */
	unsigned long reconnects;   /* found again after vanishing */
	/* where capture time goes (seconds, summed): exposure writes, triggers, frame waits */
	double t_set_s, t_trigger_s, t_wait_s;
	/*
	 * The exposure start of the last frame delivered, on the host's
	 * CLOCK_MONOTONIC (ns), from the frame's own timestamp; 0 when the
	 * camera's clock is not the host's (a real GigE camera without a clock
	 * mapping: only Aravis's fake cameras, the simulator's, stamp frames with
	 * the host's wall clock). What tells the sequencer, after the fact, when
	 * an exposure was open (daemon/seq_rig.c: the next pattern published early).
	 */
	uint64_t last_start_ns;
};

/* An open camera: opaque (its fields are the backends', drivers/camera_backend.h). */
struct camera;

/* The counters as of the last call (borrowed while c is open). */
const struct cam_status *cam_get_status(const struct camera *c);
/* The exposure last set, µs (< 0 unknown). */
double cam_exposure_us(const struct camera *c);
/*
 * The exposure the camera applies when asked for exposure_us (µs), read back
 * from it: cameras round to their own step (the simulated ones to whole µs:
 * 30.026 µs is 30), and a fit that takes the asked time for the frame's is off
 * by that much (the photon transfer's read noise +2.5 % at 0.02 .. 0.1 ms).
 * Sets the camera's exposure; not while a capture runs.
 */
int cam_applied_exposure(struct camera *c, double exposure_us, double *applied_us,
			 struct vt_err *err);
/* The DN between two codes of the frames as delivered: 2^(bits - format bits) when the
 * pixel format is narrower than the sensor (12 bits through RGB8: 16), else 1. */
double cam_dn_step(const struct camera *c);



/*
 * Open camera rig->serial with backend `driver`. A camera that is not there
 * yet comes back disconnected (*out set, rc -ENODEV). Caller owns *out, free
 * with cam_close().
 */
int cam_open(const char *driver, const struct rig_camera *rig, int index, double gain_db,
	     int frame_timeout_ms, struct camera **out, struct vt_err *err);
void cam_close(struct camera *c);
/* Find the camera again and reconfigure it (exposure restored). */
int cam_reconnect(struct camera *c, struct vt_err *err);

/*
 * Shoot all n cameras together at exposure_us: set the exposure where it
 * differs, trigger every camera, then collect every frame into dn[i]
 * (allocated here if empty, else reused; W x H x 3 DN). A timed-out or
 * damaged frame is re-triggered on its camera alone, up to max_retries
 * times. On failure err names the camera (the first failing one in order).
 * With n > 1 every camera runs set-exposure, trigger and frame wait on its
 * own capture thread (started on first use, joined by cam_close), so the
 * network round trips of the cameras overlap instead of adding up; the
 * caller's thread only waits for all of them.
 */
int cam_capture_all(struct camera *const *cams, size_t n, double exposure_us,
		    struct vt_image *dn, int max_retries, struct vt_err *err);
/*
 * Shoot an exposure bracket on all n cameras: each camera, on its own
 * capture thread, takes exposure_us[0 .. n_exp) back to back (exposure,
 * trigger, frame, as cam_capture_all) into dn[i * n_exp + j]. The cameras
 * start together; within the bracket each goes at its own pace (the rig
 * holds still for the whole bracket), so no camera waits at every exposure
 * for the slowest one, and the caller's thread hands the cameras one job
 * per bracket, not one per exposure. on_trigger(arg, j), if not NULL, is
 * called on camera 0's thread right after it triggered exposure j (once per
 * exposure, not again on a re-trigger): work meant to overlap a given
 * exposure starts there. A camera stops at its first failure; the others
 * finish their brackets; err names the first failing camera in order.
 */
int cam_capture_bracket(struct camera *const *cams, size_t n, const double *exposure_us,
			size_t n_exp, struct vt_image *dn, int max_retries,
			void (*on_trigger)(void *arg, size_t j), void *arg, struct vt_err *err);
/*
 * Called by each camera's capture thread right after it has triggered its
 * last exposure of a bracket (once, not on a re-trigger), with the camera's
 * place in cams[] and the host's CLOCK_MONOTONIC ns then. NULL: none.
 * Applies to the next cam_capture_bracket calls on this camera.
 */
void cam_set_last_trigger_hook(struct camera *c, void (*fn)(void *arg, size_t i, uint64_t t_ns),
			       void *arg, size_t i);

/* Bilinear demosaic of an RGGB mosaic (w x h values) into rgb (w x h x 3). */
void cam_demosaic_rggb(const float *raw, size_t w, size_t h, float *rgb);


#endif
