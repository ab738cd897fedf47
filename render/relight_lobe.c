#include "render/relight_lobe.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define RL_MAXJ 64 /* lamps in one lobe's fit (a lobe near one lamp sees a handful) */

static double lum(const float *p)
{
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

static double angle(struct vec3 a, struct vec3 b)
{
	return acos(fmax(-1, fmin(1, v3_dot(a, b))));
}

/* A basis (e1, e2) perpendicular to unit u. */
static void tangent_basis(struct vec3 u, struct vec3 *e1, struct vec3 *e2)
{
	struct vec3 a = fabs(u.z) < 0.9 ? v3(0, 0, 1) : v3(1, 0, 0);
	*e1 = v3_norm(v3_cross(a, u));
	*e2 = v3_cross(u, *e1);
}

/* d in the tangent plane at u (azimuthal equidistant: length = angle). */
static void log_map(struct vec3 u, struct vec3 e1, struct vec3 e2, struct vec3 d, double x[2])
{
	double th = angle(u, d), a = v3_dot(d, e1), b = v3_dot(d, e2), r = hypot(a, b);
	x[0] = r > 1e-12 ? th * a / r : 0;
	x[1] = r > 1e-12 ? th * b / r : 0;
}

static struct vec3 exp_map(struct vec3 u, struct vec3 e1, struct vec3 e2, const double x[2])
{
	double th = hypot(x[0], x[1]);
	if (th < 1e-12)
		return u;
	struct vec3 t = v3_add(v3_scale(e1, x[0] / th), v3_scale(e2, x[1] / th));
	return v3_norm(v3_add(v3_scale(u, cos(th)), v3_scale(t, sin(th))));
}

/* Solve the 4 x 4 system a x = b by elimination with partial pivoting; false if singular. */
static bool solve4(double a[4][5], double x[4])
{
	double scale = 0;
	for (int i = 0; i < 4; i++)
		for (int j = 0; j < 4; j++)
			scale = fmax(scale, fabs(a[i][j]));
	if (!(scale > 0))
		return false;
	for (int c = 0; c < 4; c++) {
		int p = c;
		for (int r = c + 1; r < 4; r++)
			if (fabs(a[r][c]) > fabs(a[p][c]))
				p = r;
		if (!(fabs(a[p][c]) > 1e-10 * scale))
			return false;
		for (int k = 0; k < 5; k++) {
			double t = a[c][k];
			a[c][k] = a[p][k];
			a[p][k] = t;
		}
		for (int r = c + 1; r < 4; r++) {
			double f = a[r][c] / a[c][c];
			for (int k = c; k < 5; k++)
				a[r][k] -= f * a[c][k];
		}
	}
	for (int c = 3; c >= 0; c--) {
		double s = a[c][4];
		for (int k = c + 1; k < 4; k++)
			s -= a[c][k] * x[k];
		x[c] = s / a[c][c];
	}
	return true;
}

/* P per channel (least squares of l_jc on G_j over J) and the fit's RMS of ln l - ln(P G). */
static double amplitudes(const size_t *J, size_t nj, const struct vec3 *dir, const float *l, struct vec3 c,
			 double s2, double P[3])
{
	double gg = 0, lg[3] = { 0, 0, 0 };
	for (size_t i = 0; i < nj; i++) {
		double th = angle(c, dir[J[i]]), g = exp(-th * th / (2 * s2));
		gg += g * g;
		for (int k = 0; k < 3; k++)
			lg[k] += l[3 * J[i] + (size_t)k] * g;
	}
	for (int k = 0; k < 3; k++)
		P[k] = gg > 0 ? fmax(0, lg[k] / gg) : 0;
	double pl = 0.2126 * P[0] + 0.7152 * P[1] + 0.0722 * P[2], r2 = 0;
	for (size_t i = 0; i < nj; i++) {
		double th = angle(c, dir[J[i]]), m = pl * exp(-th * th / (2 * s2)), y = lum(l + 3 * J[i]);
		double d = m > 0 && y > 0 ? log(y / m) : 10;
		r2 += d * d;
	}
	return nj ? sqrt(r2 / (double)nj) : INFINITY;
}

void rlobe_fit(size_t n, const struct vec3 *dir, const float *l, const double *sd, double r_lamp,
	       double cap, float *out)
{
	memset(out, 0, RLOBE_CHANNELS * sizeof(float));
	size_t J[RL_MAXJ], nj = 0, top = 0;
	double lmax = 0;
	for (size_t j = 0; j < n; j++) {
		double y = lum(l + 3 * j);
		if (y > lmax)
			lmax = y, top = j;
	}
	if (!(lmax > 3 * sd[top]))
		return; /* no lamp clearly responds: nothing to place a lobe by */
	for (size_t j = 0; j < n; j++) {
		if (!(lum(l + 3 * j) > 3 * sd[j]))
			continue;
		/* a second highlight far from the first is not one lobe */
		if (angle(dir[j], dir[top]) > 2 * cap || nj == RL_MAXJ)
			return;
		J[nj++] = j;
	}
	double s2_lamp = r_lamp * r_lamp / 2, s2 = 0, P[3];
	struct vec3 c = dir[top];
	bool ok = false;
	if (nj == 2 || nj == 3)
		return; /* a centre and a width from two or three responses: not determined */
	if (nj >= 4) {
		/* ln l = alpha + beta . x + gamma |x|^2, weights l^2 */
		struct vec3 e1, e2;
		tangent_basis(dir[top], &e1, &e2);
		double a[4][5] = { { 0 } }, x[4];
		for (size_t i = 0; i < nj; i++) {
			double t[2], y = lum(l + 3 * J[i]), w = y * y;
			log_map(dir[top], e1, e2, dir[J[i]], t);
			double f[4] = { 1, t[0], t[1], t[0] * t[0] + t[1] * t[1] };
			for (int u = 0; u < 4; u++) {
				a[u][4] += w * f[u] * log(y);
				for (int v = 0; v < 4; v++)
					a[u][v] += w * f[u] * f[v];
			}
		}
		if (solve4(a, x) && x[3] < 0) {
			double xc[2] = { -x[1] / (2 * x[3]), -x[2] / (2 * x[3]) };
			if (hypot(xc[0], xc[1]) < cap) {
				c = exp_map(dir[top], e1, e2, xc);
				s2 = -1 / (2 * x[3]);
				ok = true;
			}
		}
	} else {
		/* one lamp: the lobe at it; s the widest the silent lamps allow */
		c = dir[top];
		double peak = lmax;
		for (int round = 0; round < 3; round++) {
			double bound = INFINITY;
			for (size_t k = 0; k < n; k++) {
				double y = lum(l + 3 * k);
				if (y > 3 * sd[k])
					continue;
				double th = angle(c, dir[k]), lim = 3 * sd[k];
				if (th > 2 * cap || !(peak > lim))
					continue;
				bound = fmin(bound, th * th / (2 * log(peak / lim)));
			}
			if (!isfinite(bound))
				break;
			s2 = fmax(bound, s2_lamp);
			ok = true;
			double Pp[3];
			amplitudes(J, nj, dir, l, c, s2, Pp);
			peak = fmax(lmax, 0.2126 * Pp[0] + 0.7152 * Pp[1] + 0.0722 * Pp[2]);
		}
	}
	if (!ok || !(s2 > 0) || sqrt(s2) > cap / 2)
		return; /* a wide lobe: the cells sample it, eq. 6 stays */
	s2 = fmax(s2, s2_lamp);
	if (amplitudes(J, nj, dir, l, c, s2, P) > 0.5)
		return;
	/*
	 * The lamps saw the lobe only where they sit: a peak farther than 2 s
	 * from every responding lamp is the quadratic's extrapolation (its
	 * height grows as exp(theta^2 / 2 s^2) with the distance), not a
	 * measurement, and near a sun it gave a pixel a million times the
	 * truth (beer, bridge, 160x120, 12 positions, p2 c1). Such a lobe is
	 * left to eq. 6: its peak may be at most e^2 the strongest response.
	 */
	if (!(0.2126 * P[0] + 0.7152 * P[1] + 0.0722 * P[2] <= exp(2.0) * lmax))
		return;
	out[0] = 1;
	out[1] = (float)c.x;
	out[2] = (float)c.y;
	out[3] = (float)c.z;
	out[4] = (float)sqrt(fmax(0, s2 - s2_lamp));
	for (int k = 0; k < 3; k++)
		out[5 + k] = (float)(2 * VT_PI * P[k] * s2);
}

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* The median of v[0 .. n) (n >= 1; v is reordered). */
static double median(double *v, size_t n)
{
	qsort(v, n, sizeof(double), cmp_dbl);
	return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

long rlobe_spike(size_t n, const struct vec3 *dir, const float *l, const double *sd, double r_lamp, double cap,
		 float *out, double spike_rgb[3])
{
	memset(out, 0, RLOBE_CHANNELS * sizeof(float));
	spike_rgb[0] = spike_rgb[1] = spike_rgb[2] = 0;
	size_t top = 0, nb = 0;
	double lmax = -1, nl[RL_MAXJ], nc[3][RL_MAXJ];
	for (size_t j = 0; j < n; j++) {
		double y = lum(l + 3 * j);
		if (y > lmax)
			lmax = y, top = j;
	}
	/* the base at the strongest lamp: its neighbours' median, per channel */
	for (size_t j = 0; j < n; j++) {
		if (j == top || angle(dir[j], dir[top]) > 2 * cap)
			continue;
		if (nb == RL_MAXJ)
			return -1;
		nl[nb] = lum(l + 3 * j);
		for (int k = 0; k < 3; k++)
			nc[k][nb] = l[3 * j + (size_t)k];
		nb++;
	}
	if (nb < 3)
		return -1;
	double excess_max = 0, tmp[RL_MAXJ];
	memcpy(tmp, nl, nb * sizeof(double));
	double base = median(tmp, nb), spike = lmax - base;
	for (size_t i = 0; i < nb; i++)
		excess_max = fmax(excess_max, nl[i] - base);
	if (!(spike > 3 * sd[top]) || !(spike > exp(2.0) * excess_max))
		return -1;
	/* without a base above noise, a second highlight far away of e^-2 the spike or more: two
	 * highlights, not one over a base (rlobe_fit leaves them to eq. 6) */
	for (size_t j = 0; !(base > 3 * sd[top]) && j < n; j++)
		if (j != top && angle(dir[j], dir[top]) > 2 * cap && lum(l + 3 * j) - base > exp(-2.0) * spike)
			return -1;
	float ls[3 * RL_MAXJ];
	if (n > RL_MAXJ)
		return -1;
	memset(ls, 0, 3 * n * sizeof(float));
	for (int k = 0; k < 3; k++) {
		spike_rgb[k] = fmax(0, l[3 * top + (size_t)k] - median(nc[k], nb));
		ls[3 * top + (size_t)k] = (float)spike_rgb[k];
	}
	rlobe_fit(n, dir, ls, sd, r_lamp, cap, out);
	if (!(out[0] > 0)) {
		spike_rgb[0] = spike_rgb[1] = spike_rgb[2] = 0;
		return -1;
	}
	return (long)top;
}

/*
 * The lobe's normalised convolution with the map, summed over the texels
 * within 3 sigma at the coarsest level whose texel is at most sigma / 2 (the
 * pyramid's O(1) env_gauss came out 27 % low for a patch 6 degrees off an
 * 8-degree lobe's centre: test_render/test_relight_lobe). Level l is the
 * map blurred by about half its texel, so the lobe comes out at most
 * sqrt(1 + 1/16) = 1.03 times as wide. Level 0, which this read before
 * for every lobe over 2 texels, took 2,400 texel reads a lobe on the
 * 512 x 256 probes and the beer demo scan, 7 % of the instructions of a
 * frame whose map is new (callgrind, bench_frame); against it (bench_frame
 * --compare, park, city, sunset, bands) the frames are within 96.3 - 100.4
 * dB over the object's box. A lobe under half a texel of the map is its
 * direction. A lobe of 0.5 - 2 texels of level 0 is read at level 0; until
 * session 19 it was read at the coarsest level, the map's mean (the loop
 * found no level fine enough and stopped at the top): on the 512 x 256
 * probes (0.7 deg texels) that was every one-lamp lobe of about the lamp's
 * own width (1.2 deg).
 */
static void lobe_convolve(const struct env_map *env, struct vec3 c, double sigma, double rgb[3])
{
	rgb[0] = rgb[1] = rgb[2] = 0;
	size_t l = 0; /* a lobe under 2 texels of level 0: level 0, the finest there is */
	while (l + 1 < env->n_levels && 2 * VT_PI / (double)env->level[l + 1].height <= sigma)
		l++; /* texel pi / h <= sigma / 2 */
	const struct vt_image *im = &env->level[l];
	size_t W = im->width, H = im->height;
	double dv = VT_PI / (double)H, du = 2 * VT_PI / (double)W;
	if (!(sigma > 0.5 * VT_PI / (double)env->level[0].height)) {
		env_lookup(env, c, rgb);
		return;
	}
	double pol_c = acos(fmax(-1, fmin(1, c.z))), az_c = atan2(c.y, c.x), reach = 3 * sigma;
	long y0 = (long)floor((pol_c - reach) / dv), y1 = (long)floor((pol_c + reach) / dv);
	y0 = y0 < 0 ? 0 : y0;
	y1 = y1 >= (long)H ? (long)H - 1 : y1;
	double wsum = 0, two_s2 = 2 * sigma * sigma, cos_reach = cos(reach), cdu = cos(du), sdu = sin(du);
	for (long y = y0; y <= y1; y++) {
		double pol = ((double)y + 0.5) * dv, sp = sin(pol), cp = cos(pol);
		/* the azimuths within reach at this row (all of them near a pole) */
		double span = VT_PI;
		if (sp * sin(pol_c) > 1e-9) {
			double cs = (cos_reach - cp * cos(pol_c)) / (sp * sin(pol_c));
			span = cs <= -1 ? VT_PI : cs >= 1 ? 0 : acos(cs);
		}
		long nx = (long)ceil(span / du) + 1;
		if (2 * nx + 1 > (long)W)
			nx = ((long)W - 1) / 2;
		long xc = (long)floor((az_c + VT_PI) / du);
		/*
		 * The azimuth steps by du from texel to texel (a wrap adds 2 pi, which
		 * cos and sin do not see), so its cosine and sine follow by rotation:
		 * one sincos a row, not one a texel (they were a tenth of a frame).
		 */
		double az0 = ((double)(xc - nx) + 0.5) * du - VT_PI, ca = cos(az0), sa = sin(az0);
		for (long k = -nx; k <= nx; k++) {
			long x = ((xc + k) % (long)W + (long)W) % (long)W;
			struct vec3 d = v3(sp * ca, sp * sa, cp);
			double ca1 = ca * cdu - sa * sdu;
			sa = sa * cdu + ca * sdu;
			ca = ca1;
			double cd = v3_dot(d, c);
			if (cd < cos_reach)
				continue;
			/* theta^2 as 2 (1 - cos): within 2 % of the exponent inside 3 sigma <= 30 deg */
			double w = exp(-2 * (1 - cd) / two_s2) * sp;
			const float *p = img_px(im, (size_t)x, (size_t)y);
			for (int ch = 0; ch < 3; ch++)
				rgb[ch] += w * p[ch];
			wsum += w;
		}
	}
	for (int ch = 0; ch < 3; ch++)
		rgb[ch] = wsum > 0 ? rgb[ch] / wsum : 0;
}

void rlobe_eval(const float *lobe, const struct env_map *env, const struct mat3 *to_lab, double rgb[3])
{
	struct vec3 c = v3_norm(m3_apply(to_lab, v3(lobe[1], lobe[2], lobe[3])));
	lobe_convolve(env, c, lobe[4], rgb);
	for (int k = 0; k < 3; k++)
		rgb[k] *= lobe[5 + k];
}
