/*
 * capture_set — the folder every fitting stage reads (DESIGN §3).
 *
 * A capture set is a folder holding captures.json and the images it lists,
 * so that scanfit runs on data from the spool, from scansim, or from anyone's
 * renderer or rig. captures.json:
 *
 *   { "format": "vitrine-capture-set", "version": 1,
 *     "camera": {"index": 0, "serial": "VT0", "width": 640, "height": 480},
 *     "turntable_deg": 0,
 *     "monitors": [{"name": "back", "width_px": 960, "height_px": 540}, ...],
 *     "noiseless": false,
 *     "images": [
 *       {"file": "sweep-h-000.exr", "kind": "sweep", "monitor": "back",
 *        "direction": [1, 0], "offset_px": 4.8, "sigma_px": 6},
 *       {"file": "black.exr", "kind": "black"},
 *       {"file": "white.exr", "kind": "white", "monitor": "back"},
 *       {"file": "backdrop-0.exr", "kind": "backdrop", "monitor": "all",
 *        "wavelength_px": 37, "direction": [0.6, 0.8], "phase": 0,
 *        "colors": [[0, 0, 0], [1, 1, 1]], "reference": "backdrop-0-ref.exr"},
 *       {"file": "light-00-0.exr", "kind": "light", "light": 0, "rotation_deg": 0}
 *     ] }
 *
 * Images are linear radiance EXR (or 16-bit PNG with "linear": true), all of
 * the camera's size. "monitor" is "back", "bottom" or "all" (default "back").
 * An EXR may carry, beside R, G, B, a channel "flags" (half; scannerd writes
 * it into every merged capture, daemon/spool.h): per pixel the OR of the HDR
 * merge's HDR_SATURATED = 1 (saturated in every exposure: the radiance is a
 * lower bound) and HDR_DARK = 2 (dark in every exposure), 0 for a good
 * pixel (workers/hdr.h). Merged captures (scannerd's, and scansim
 * capture-set's with noise on: the same merge and writer) also carry, as 32-bit float
 * channels "variance.R", "variance.G", "variance.B", each channel's
 * radiance variance under the rig's noise model (the inverse-variance merge,
 * workers/hdr.h hdr_merge_var; lib/rig.h struct rig_noise): per pixel
 * sum_i w_i^2 v_i / (sum_i w_i)^2 over the exposures used, in radiance^2;
 * for a pixel flagged HDR_SATURATED it is the square of its lower bound.
 * It is optional: files without it (older spools, other renderers, PNG)
 * are read as before, and a stage that wants it reads it by name and falls
 * back to its noise-free behaviour when it is missing. The set's "version"
 * stays 1: no field changed meaning. Readers that ask for R, G, B by name
 * never see these channels.
 * Every sample must be finite: EXR reads (lib/exrio.h, the one read path of
 * every stage, whole images and regions alike) refuse a NaN or an infinity
 * naming the file, the pixel and the channel; PNG samples are finite anyway.
 * cs_load() validates everything a stage relies on and names the image and
 * field at fault: missing files, a sweep without sigma, duplicate sweep
 * offsets, unknown kinds, a reference that is not there.
 */
#ifndef VT_CAPTURE_SET_H
#define VT_CAPTURE_SET_H

#include <limits.h>
#include <stdbool.h>
#include <stddef.h>

#include "lib/error.h"
#include "lib/pattern.h"

#define CS_MONITOR_ALL (-1)

enum cs_kind { CS_SWEEP, CS_BLACK, CS_WHITE, CS_BACKDROP, CS_LIGHT };

struct cs_image {
	char file[128];         /* relative to the set's folder */
	enum cs_kind kind;
	int monitor;            /* RIG_BACK, RIG_BOTTOM or CS_MONITOR_ALL */
	struct pattern pat;     /* what the monitor(s) showed (sweep, backdrop, black, white) */
	char reference[128];    /* backdrop: the object-free image of the same backdrop */
	int light;              /* light: index on the arc */
	double rotation_deg;    /* light: arc rotation */
	bool linear_png;        /* file is a 16-bit linear PNG */
};

struct cs_monitor {
	char name[16];
	size_t width_px, height_px;
};

struct capture_set {
	char dir[PATH_MAX];
	int camera;
	char serial[32];
	size_t width, height;   /* camera image size */
	double turntable_deg;
	size_t n_monitors;
	struct cs_monitor monitor[2]; /* index RIG_BACK, RIG_BOTTOM */
	bool noiseless;
	size_t n_images;
	struct cs_image *image; /* owned */
	size_t cap_images;      /* allocated entries of image */
};

/* Load and validate dir/captures.json (files checked for existence). Free with cs_free. */
int cs_load(const char *dir, struct capture_set *cs, struct vt_err *err);
/* Write dir/captures.json atomically (the images must already be there). */
int cs_save(const struct capture_set *cs, struct vt_err *err);
/* Append an image entry (copied); -ENOMEM on failure. */
int cs_add(struct capture_set *cs, const struct cs_image *img);
void cs_free(struct capture_set *cs);

/* Full path of image i into buf. */
const char *cs_path(const struct capture_set *cs, const char *file, char *buf, size_t size);
/* Read image file (EXR or linear PNG) as width x height x 3 radiance. */
int cs_read_image(const struct capture_set *cs, const struct cs_image *im,
		  struct vt_image *img, struct vt_err *err);
/* Indices of images of one kind, in file order; returns the count (caller frees *idx). */
size_t cs_select(const struct capture_set *cs, enum cs_kind kind, size_t **idx);

#endif
