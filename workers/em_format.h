/*
 * em_format — what an environment matte is on disk and in memory, for the
 * stage that writes it (workers/envmatte.h, workers/em_run.h) and for
 * everything that reads it (compositing, the renderer): per pixel 0, 1 or 2
 * oriented elliptical Gaussians on one monitor (DESIGN §3 "Results"), the
 * bounds every stored lobe meets, and the layout of the EM_CHANNELS floats of
 * one pixel of envmatte.exr (the fit folder's files: workers/fitio.h).
 * Nothing here depends on how the lobes were fitted.
 *
 * Channels, per pixel: per lobe i (0, 1) "g<i>.aR/aG/aB/u/v/smaj/smin/theta",
 * then "residual", "count", "Du", "Dv": where the pixel looks on the monitor
 * straight through (-1 where unknown, -2 where the pixel sees no sweep), used
 * by compositing for the (1 - alpha) B term, and "FR", "FG", "FB": the pixel
 * with the monitor black (the black image; 0 if the set has none), the
 * foreground F of compositing.
 *
 * Workload: em_pack/em_unpack run once per pixel and lookup; no allocation.
 */
#ifndef VT_EM_FORMAT_H
#define VT_EM_FORMAT_H

#include <stdbool.h>

#define EM_MAX_LOBES 2          /* Gaussians per pixel at most */
#define EM_SIZEQ 14             /* em_fit.size_q: em_sizetest.h */
#define EM_RESIDUAL_SATURATED (-1.0)

/* One Gaussian (DESIGN §3). */
struct em_lobe {
	double a[3];            /* RGB amplitude: fraction of the backdrop's light, >= 0 */
	double u, v;            /* centre on the monitor, px (u right, v down) */
	double sigma_major;     /* px, >= sigma_minor */
	double sigma_minor;     /* px, > 0 */
	double theta;           /* major axis angle from +u towards +v, radians, (-pi/2, pi/2] */
};

struct em_fit {
	int count;              /* lobes kept: 0, 1, 2 (lobe[0] the stronger) */
	struct em_lobe lobe[EM_MAX_LOBES];
	double residual;        /* RMS RGB residual over the sweeps, radiance; -1 saturated */
	bool size_free;         /* a weighted one-lobe fit the sweeps cannot size
				 * (workers/envmatte.h; em_run sizes it from its
				 * footprint); not stored */
	bool size_test;         /* a weighted one-lobe fit below the sweeps' resolution
				 * that the sweeps did size: size_q holds its RSS's
				 * quadratic in the covariance (em_sizetest.h), for
				 * em_run to test the footprint's size against; not stored */
	float size_q[EM_SIZEQ];
};

/*
 * The bounds every output lobe meets (em_fit_pixel drops a two-lobe fit to one
 * lobe, and a one-lobe fit to none, rather than store a lobe outside them):
 * finite; amplitudes in [0, EM_AMP_MAX] per channel, not all 0 (radiance is
 * conserved through passive optics, so at most the monitor's light reaches a
 * pixel: a <= 1, with room for noise and the HDR merge); centre within
 * EM_CENTRE_MARGIN of the monitor's size outside it (a lobe beyond that sends
 * too little of its light onto the monitor to be measured); sigma_minor >=
 * EM_SIGMA_MIN px, sigma_major <= EM_SIGMA_MAX_FRAC x the monitor's larger
 * side; theta in (-pi/2, pi/2] (1e-6 allowed for float storage).
 */
#define EM_AMP_MAX 2.0
#define EM_CENTRE_MARGIN 0.25
#define EM_SIGMA_MIN 0.05
#define EM_SIGMA_MAX_FRAC 1.0
bool em_lobe_valid(const struct em_lobe *l, double mon_w, double mon_h);

/*
 * The share of lobe l's Gaussian that lies on the monitor [0, mon_w] x [0,
 * mon_h], as the product of its marginals along u and v (exact for a lobe
 * whose axes are u and v; a count's measure, not a renderer's: those cut a
 * lobe exactly, render/lobe_table.h rnd_lobe_on_monitor). A lobe near an
 * edge is fitted with the sweeps' cut there (workers/envmatte.h), so its
 * part off the monitor is the Gaussian's extrapolation of what the monitor
 * showed, not a measurement: what reads a matte trusts only the part on the
 * monitor (render.h), and envmatte.json counts the lobes cut
 * (EM_CUT_SHARE) and mostly off (below one half) per viewpoint (fitio.h).
 */
#define EM_CUT_SHARE 0.99
double em_lobe_share_on(const struct em_lobe *l, double mon_w, double mon_h);

/* The channels of one pixel, in file order (see the top of this header):
 * lobe l's 8 at EM_CH_LOBE * l (aR aG aB u v smaj smin theta), then these. */
#define EM_CHANNELS 23
#define EM_CH_LOBE 8            /* floats per lobe */
#define EM_CH_RESIDUAL 16
#define EM_CH_COUNT 17
#define EM_CH_DU 18             /* Du, then Dv at EM_CH_DV */
#define EM_CH_DV 19
#define EM_CH_F 20              /* FR, FG, FB */
#define EM_CH_TAIL (EM_CHANNELS - EM_CH_DU) /* Du, Dv, F: what em_pack does not keep */
extern const char *const em_channel_names[EM_CHANNELS];

/*
 * Pack/unpack one pixel of an EM_CHANNELS image. em_pack writes the lobes,
 * residual and count, Du = Dv = -1 and F = 0 (the caller sets those); a
 * lobe that is not finite is never written (the pixel gets count 0).
 */
void em_pack(const struct em_fit *f, float *px);
void em_unpack(const float *px, struct em_fit *f);

#endif
