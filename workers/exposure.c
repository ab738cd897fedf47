#include "workers/exposure.h"

#include <math.h>
#include <string.h>

#include "workers/hdr.h"

#define SAT_MARGIN_SD 3 /* as the merge's: a mean this many sd below saturation */

void expo_meter_image(const struct vt_image *rad, const struct vt_image *var,
		      const struct vt_image *flags, struct expo_meter *m)
{
	size_t np = rad->width * rad->height;
	double peak = 0;

	memset(m, 0, sizeof(*m));
	m->lo = -8;
	m->step = 10.0 / EXPO_BINS; /* 1e-8 .. 1e2 */
	if (!var)
		for (size_t i = 0; i < np * 3; i++)
			peak = fmax(peak, rad->data[i]);
	for (size_t p = 0; p < np; p++) {
		int f = flags ? (int)flags->data[p] : 0;
		for (int c = 0; c < 3; c++) {
			double L = rad->data[p * 3 + c];
			bool sat = (f & HDR_SATURATED) != 0;
			if (!(L > 0) || !isfinite(L))
				continue;
			/* flags are per pixel: a saturated pixel's brightest channel is the bound */
			if (var ? !(L > 3 * sqrt(var->data[p * 3 + c])) && !sat : L < 1e-6 * peak)
				continue;
			if (sat)
				m->sat = true;
			int b = (int)floor((log10(L) - m->lo) / m->step);
			b = b < 0 ? 0 : b >= EXPO_BINS ? EXPO_BINS - 1 : b;
			m->count[b]++;
			m->n++;
			m->L_rms += L * L;
			if (L > m->L_hi)
				m->L_hi = L;
		}
	}
	if (m->n)
		m->L_rms = sqrt(m->L_rms / (double)m->n);
}

/* Per exposure at radiance L: its merge variance, or 0 where it saturates (or comes near). */
static double exposure_var(const struct rig_camera *cam, double gain, double t_ms, double L,
			   double xhi, const struct rig_curve *rc)
{
	const struct rig_noise *nm = &cam->noise;
	double fs = rig_noise_full_scale_e(cam, gain);
	double read = nm->K_dn_per_e > 0 ? nm->read_noise_e : cam->read_noise_e;
	double dark = nm->K_dn_per_e > 0 ? nm->dark_dn : 0;
	double span = nm->K_dn_per_e > 0 ? nm->saturation_dn - nm->dark_dn
					 : (double)((1u << cam->bits) - 1);
	double mu = L * cam->e_per_radiance_ms * t_ms, x = mu / fs;

	if (x + SAT_MARGIN_SD * sqrt(mu + read * read) / fs >= xhi)
		return 0;
	double dn = dark + rig_curve_response(rc, x) * span;
	return hdr_sample_variance(cam, t_ms, gain, dn, L);
}

static double merged_var(const struct rig_camera *cam, double gain, const double *br, size_t n,
			 uint32_t mask, double L, double xhi, const struct rig_curve *rc)
{
	double inv = 0;

	for (size_t i = 0; i < n; i++) {
		if (!(mask >> i & 1))
			continue;
		double v = exposure_var(cam, gain, br[i], L, xhi, rc);
		if (v > 0)
			inv += 1 / v;
	}
	return inv > 0 ? 1 / inv : INFINITY;
}

double expo_merged_sd(const struct rig_camera *cam, double gain, const double *bracket_ms,
		      size_t n, uint32_t mask, double L, double z_hi)
{
	struct rig_curve rc;

	rig_curve_prepare(&cam->response, &rc);
	return sqrt(merged_var(cam, gain, bracket_ms, n, mask, L,
			       rig_curve_inverse(&rc, z_hi > 0 ? z_hi : 0.98), &rc));
}

uint32_t expo_choose(const struct rig_camera *cam, double gain, const double *bracket_ms,
		     size_t n, const struct expo_meter *m, const struct expo_target *t,
		     double *worst)
{
	uint32_t best = 0, nearest = 0;
	double best_time = INFINITY, best_worst = INFINITY, near_worst = INFINITY;
	size_t shortest = 0;
	struct rig_curve rc;

	if (n > EXPO_MAX)
		n = EXPO_MAX;
	for (size_t i = 1; i < n; i++)
		if (bracket_ms[i] < bracket_ms[shortest])
			shortest = i;
	if (!m->n || !(m->L_hi > 0)) { /* nothing to see: the shortest exposure alone */
		if (worst)
			*worst = 0;
		return 1u << shortest;
	}
	rig_curve_prepare(&cam->response, &rc);
	double xhi = rig_curve_inverse(&rc, t->z_hi > 0 ? t->z_hi : 0.98);
	double floor_L = t->floor_frac * m->L_rms, binL[EXPO_BINS][2], bound[EXPO_BINS][2];
	double hi = m->L_hi * (t->headroom > 1 ? t->headroom : 1);
	double L_min = fmax(t->mask_frac * m->L_hi, t->mask_min);
	uint32_t all = (1u << n) - 1;
	for (int b = 0; b < EXPO_BINS; b++) {
		/* the bin's edges (the lower is the worst under the relative bound, the
		 * upper under the absolute one), the upper capped at the brightest pixel;
		 * 0: empty, or beyond what even the whole bracket measures */
		double up = fmin(pow(10, m->lo + (b + 1) * m->step), m->L_hi);
		double lo = fmin(pow(10, m->lo + b * m->step), up);
		lo = fmax(lo, L_min);
		bool ok = m->count[b] && up >= lo &&
			  isfinite(merged_var(cam, gain, bracket_ms, n, all, up, xhi, &rc));
		binL[b][0] = ok ? lo : 0;
		binL[b][1] = ok ? up : 0;
		for (int e = 0; e < 2; e++) {
			double L = binL[b][e];
			bound[b][e] = !(L > 0) ? 0
				      : t->vs_fixed > 0
					      ? t->vs_fixed * sqrt(merged_var(cam, gain, bracket_ms, n,
									      all, L, xhi, &rc))
					      : t->rel_sd * fmax(L, floor_L);
		}
	}
	for (uint32_t mask = 1; mask < (1u << n); mask++) {
		double time = 0, w = 0;
		bool clear = false;
		for (size_t i = 0; i < n; i++)
			if (mask >> i & 1) {
				time += bracket_ms[i];
				clear |= exposure_var(cam, gain, bracket_ms[i], hi, xhi, &rc) > 0;
			}
		if (m->sat && !(mask >> shortest & 1))
			continue;
		if (!clear && !m->sat)
			continue;
		for (int b = 0; b < EXPO_BINS; b++) {
			for (int e = 0; e < 2; e++) {
				double L = binL[b][e];
				if (!(L > 0))
					continue;
				double sd = sqrt(merged_var(cam, gain, bracket_ms, n, mask, L, xhi, &rc));
				double r = sd / bound[b][e];
				if (!(r < w))
					w = isfinite(r) ? r : 1e30;
			}
		}
		if (w < near_worst) {
			near_worst = w;
			nearest = mask;
		}
		/* ties: fewer exposures (then the lower mask: the shorter times) */
		if (w <= 1 && (time < best_time - 1e-9 ||
			       (fabs(time - best_time) <= 1e-9 &&
				__builtin_popcount(mask) < __builtin_popcount(best)))) {
			best = mask;
			best_time = time;
			best_worst = w;
		}
	}
	if (!best) {
		best = nearest ? nearest : (1u << n) - 1;
		best_worst = near_worst;
	}
	if (worst)
		*worst = best_worst;
	return best;
}
