/*
 * pattern — what a backdrop monitor shows: black, white, a 1D Gaussian sweep
 * stripe, a sinusoid, an image file, or a calibration pattern (a Gray-code
 * bit plane, a linear ramp, a flat level).
 *
 * A monitor shows one value per pixel, the pattern at the pixel's centre
 * (u + 0.5, v + 0.5) in monitor pixels (DESIGN §3), so a rendered pattern is
 * exactly what the panel emits and every consumer (simulator, backdrop driver,
 * compositing, fitting) agrees on it:
 *   sweep:     c1 * exp(-(x.d - offset)^2 / (2 sigma^2))  (d unit, x in pixels)
 *   sinusoid:  c0 + (c1 - c0) * (0.5 + 0.5 sin(2 pi (x.d) / wavelength + phase))
 *   image:     the file resampled to the monitor by box filtering / nearest
 *   gray:      c1 * (bit `bit` of gray(i) XOR invert), i = floor(x.d) the pixel
 *              index along axis d = (1,0) or (0,1), gray(i) = i ^ (i >> 1)
 *   ramp:      c0 + (c1 - c0) * clamp((x.d - offset) / length, 0, 1)
 *   flat:      c1 everywhere (a flat field below full white)
 * Values are linear, 1 = the monitor's full white.
 *
 * Spec strings (command lines): "black", "white", "sweep:dir=1,0:offset=120:sigma=8",
 * "sinusoid:wavelength=64:dir=1,0:phase=0:c0=0,0,0:c1=1,1,1", "image:FILE",
 * "gray:dir=0,1:bit=3:invert=1", "ramp:dir=1,0:offset=0:length=960:c0=0,0,0:c1=1,1,1",
 * "flat:c1=0.25,0.25,0.25".
 */
#ifndef VT_PATTERN_H
#define VT_PATTERN_H

#include "lib/error.h"
#include "lib/image.h"

enum pat_kind { PAT_BLACK, PAT_WHITE, PAT_SWEEP, PAT_SINUSOID, PAT_IMAGE, PAT_GRAY, PAT_RAMP,
		PAT_FLAT };

struct pattern {
	enum pat_kind kind;
	double dir[2];          /* unit direction in monitor pixels (sweep, sinusoid) */
	double offset_px;       /* sweep, ramp */
	double length_px;       /* ramp, > 0 */
	int bit;                /* gray: bit plane, 0..29 */
	int invert;             /* gray: 0 or 1 */
	double sigma_px;        /* sweep, > 0 */
	double wavelength_px;   /* sinusoid, > 0 */
	double phase;           /* sinusoid, radians */
	double c0[3], c1[3];    /* colours (sweep uses c1 for the stripe) */
	char file[256];         /* image */
};

/* Parse a spec string; errors say which part is wrong. */
int pat_parse(const char *spec, struct pattern *p, struct vt_err *err);
/* Format p as a spec string into buf. */
void pat_format(const struct pattern *p, char *buf, size_t size);
/* Render p into img as width x height x 3 (allocated here). */
int pat_render(const struct pattern *p, size_t width, size_t height, struct vt_image *img,
	       struct vt_err *err);
/* Same, into an existing width x height x 3 image (no allocation; image patterns excluded). */
int pat_render_into(const struct pattern *p, struct vt_image *img, struct vt_err *err);

#endif
