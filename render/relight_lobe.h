/*
 * relight_lobe — the light arc's part of a pixel whose responses to the arc's
 * lights are concentrated in a few of them (a highlight, a refraction), as a
 * Gaussian lobe in direction space convolved with the map at its own width,
 * instead of eq. 6's cells (render/relight.h).
 *
 * Why: eq. 6 gives light image j the map's integral over the lamp's cell (a
 * 20-degree patch of the 4 x 11 arc). A pixel whose transport from the
 * cell's directions is a lobe a few degrees wide then shows the cell's mean
 * light, not the light where its lobe points, and the whole cell's energy
 * when its lobe covers only part of it (measured, bench_lightcells
 * --classes, beer p0 c0 of the demo, uniform map: the pixels lit by one lamp
 * came out 3x the truth's light).
 *
 * Model: T(d) = a exp(-theta(d, c)^2 / (2 sigma^2)) per steradian. A lamp of
 * angular radius r is a disc; a Gaussian of variance r^2 / 2 has its
 * integral and peak, so the response to lamp j per unit lamp power is
 * l_j = P exp(-theta_j^2 / (2 s^2)), s^2 = sigma^2 + r^2 / 2, and the lobe's
 * integral is 2 pi P s^2 whatever the split of s between lobe and lamp.
 * Fit (luminance, the lamps responding above 3 noise sigmas, J):
 *  - 4 or more in J: ln l = alpha + beta . x + gamma |x|^2 in the tangent plane
 *    at the strongest, weighted by l^2 (ln's error is noise / l); needs gamma < 0.
 *  - exactly 1 (a highlight): the centre at that lamp, and s the widest that
 *    keeps the lobe under 3 noise sigmas at every other lamp within 2 cell
 *    radii (the silent lamps bound it; the widest is the most light the data
 *    allow), at least the lamp's own.
 *  - 2 or 3: centre and width are not determined (measured: the responses'
 *    mean direction as centre took 2.9 dB from the glass sphere in studio,
 *    p2 c4, bench_render --diag); eq. 6 stays.
 * P per channel by least squares of l_jc on the fitted exp(...) over J.
 * Used (weight 1) only where s is under half the cells' radius (a lobe the
 * cells would average) and the fit explains J (residual RMS of ln l < 0.5);
 * everywhere else the pixel keeps eq. 6 (weight 0). The renderer weights it
 * by 1 - g of the Lambertian model (relight_smoothness).
 */
#ifndef VT_RELIGHT_LOBE_H
#define VT_RELIGHT_LOBE_H

#include <stddef.h>

#include "lib/vecmath.h"
#include "render/envmap.h"

/* channels of a pixel's lobe: weight q, centre xyz (capture frame), lobe sigma (rad), 2 pi P s^2 RGB */
#define RLOBE_CHANNELS 8

/*
 * Fit one pixel: n lights at unit directions dir (capture frame), responses l
 * (n x 3, per unit lamp power, per channel), noise sd (n, luminance, per
 * unit power), lamp angular radius r_lamp (rad), cell radius cap (rad). out:
 * RLOBE_CHANNELS; q = 0 when the pixel is left to eq. 6.
 */
void rlobe_fit(size_t n, const struct vec3 *dir, const float *l, const double *sd, double r_lamp,
	       double cap, float *out);

/*
 * A highlight over a smooth response: one lamp's response stands far above a
 * base its neighbours share (a glass wall whose mirror direction meets that
 * lamp, over light the liquid scatters to it from every lamp alike). Neither
 * model above fits it: the log-quadratic fails on the spike, and eq. 6 gives
 * the spike the whole cell's light (a 20-degree patch for a lobe a few
 * degrees wide; measured: beer, 160x120, night, p0 c0: 10x the truth at the
 * glass above the foam, the spike 300 - 1000x its neighbours). Test (luminance):
 * the strongest lamp j; its base, the median of the responses of the other
 * lamps within 2 cell radii (at least 3 of them, else no test); the spike, j's
 * response less the base, above 3 noise sigmas and above e^2 times every other
 * lamp's excess over the base within 2 cell radii (a lobe narrower than half a
 * cell radius, as for rlobe_fit's lobes); and where the base is not above
 * noise, no lamp beyond 2 cell radii with an excess of e^-2 the spike or more
 * (two highlights far apart, which rlobe_fit leaves to eq. 6; measured, the
 * base above noise required: night p0 c0 above 23.28 -> 22.68 dB). The spike alone (per channel, j's
 * response less its base, every other lamp 0) is then fitted by rlobe_fit's
 * one-lamp rule into out (RLOBE_CHANNELS); *spike_rgb the spike per unit lamp
 * power. Returns j, or -1 (out q = 0) when the pixel has no such highlight.
 * Measured against main (render vs the coverage ceiling at captured views):
 * beer 160x120, 12 positions, views p0 c0 .. p10 c5, night 21.92 -> 24.01 dB,
 * bridge 26.95 -> 28.64, studio 26.55 -> 26.97, sunset 26.11 -> 26.48, park
 * 34.93 -> 34.97, lab 27.08 -> 28.23 (all 36: 27.26 -> 28.22, none worse); the quick judge (80x60, 4 positions, 20 maps)
 * captured / novel: beer 24.27 / 21.78 -> 24.74 / 21.90, glass sphere
 * 23.88 / 22.28 -> 24.19 / 22.55, wine glass 23.42 / 22.55 -> 23.80 / 22.72,
 * mug 26.20 / 23.73 -> 26.21 / 23.73; the one map worse, glass sphere in sky
 * (captured 24.39 -> 22.61), is one sun glint whose truth itself is 8.0 or
 * 20.9 by the seed (160x120: sky +1.06 dB, 4 views).
 */
long rlobe_spike(size_t n, const struct vec3 *dir, const float *l, const double *sd, double r_lamp, double cap,
		 float *out, double spike_rgb[3]);

/* The lobe's light in the map (lab frame: centre turned by to_lab), RGB. */
void rlobe_eval(const float *lobe, const struct env_map *env, const struct mat3 *to_lab, double rgb[3]);

#endif
