#include "render/envmap.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>

#include "lib/exrio.h"

void env_free(struct env_map *m)
{
	if (!m)
		return;
	for (size_t l = 0; l < m->n_levels; l++)
		img_free(&m->level[l]);
	memset(m, 0, sizeof(*m));
}

/* Halve src into dst with the binomial [1 3 3 1] / 8 (u wraps, v clamps). */
static int down(const struct vt_image *src, struct vt_image *dst, struct vt_err *err)
{
	size_t W = src->width, H = src->height;
	size_t W2 = W > 1 ? (W + 1) / 2 : 1, H2 = H > 1 ? (H + 1) / 2 : 1;
	static const double k[4] = { 1 / 8.0, 3 / 8.0, 3 / 8.0, 1 / 8.0 };
	int rc = img_alloc(dst, W2, H2, 3, err);
	if (rc)
		return rc;
	for (size_t j = 0; j < H2; j++)
		for (size_t i = 0; i < W2; i++) {
			double acc[3] = { 0, 0, 0 };
			for (int b = 0; b < (H > 1 ? 4 : 1); b++) {
				long y = H > 1 ? 2 * (long)j - 1 + b : 0;
				y = y < 0 ? 0 : y >= (long)H ? (long)H - 1 : y;
				double wy = H > 1 ? k[b] : 1;
				for (int a = 0; a < (W > 1 ? 4 : 1); a++) {
					long x = W > 1 ? 2 * (long)i - 1 + a : 0;
					x = ((x % (long)W) + (long)W) % (long)W;
					double w = wy * (W > 1 ? k[a] : 1);
					const float *p = img_px(src, (size_t)x, (size_t)y);
					for (int c = 0; c < 3; c++)
						acc[c] += w * p[c];
				}
			}
			float *q = img_px(dst, i, j);
			for (int c = 0; c < 3; c++)
				q[c] = (float)acc[c];
		}
	return 0;
}

int env_init(struct env_map *m, const struct vt_image *img, struct vt_err *err)
{
	int rc;
	memset(m, 0, sizeof(*m));
	if (!img || !img->data || !img->width || !img->height || !img->channels)
		return vt_errf(err, -VT_ERANGE, "environment map: empty image");
	if ((rc = img_alloc(&m->level[0], img->width, img->height, 3, err)))
		return rc;
	static _Atomic unsigned long long next_id = 1;
	m->id = next_id++;
	m->n_levels = 1;
	for (size_t y = 0; y < img->height; y++)
		for (size_t x = 0; x < img->width; x++) {
			const float *p = img_px(img, x, y);
			float *q = img_px(&m->level[0], x, y);
			for (size_t c = 0; c < 3; c++) {
				float v = p[img->channels >= 3 ? c : 0];
				q[c] = isfinite(v) && v > 0 ? v : 0;
			}
		}
	while (m->n_levels < ENV_MAX_LEVELS) {
		const struct vt_image *s = &m->level[m->n_levels - 1];
		if (s->width == 1 && s->height == 1)
			break;
		if ((rc = down(s, &m->level[m->n_levels], err))) {
			env_free(m);
			return rc;
		}
		m->n_levels++;
	}
	return 0;
}

int env_load(const char *path, struct env_map *m, struct vt_err *err)
{
	struct vt_image img = { 0 };
	int rc = exrio_read_rgb(path, &img, err);
	if (rc) {
		memset(m, 0, sizeof(*m));
		return vt_err_prefix(err, rc, "environment map %s", path);
	}
	rc = env_init(m, &img, err);
	img_free(&img);
	if (rc)
		return vt_err_prefix(err, rc, "environment map %s", path);
	return 0;
}

/*
 * atan2(y, x) for finite x, y within 4.1e-8 rad (test_envmap), without
 * libm's atan2 and acos (they were 12 % of a frame; this is 4 % faster per
 * frame and 157 dB from them, bench_frame --compare): t = min / max of |x|,
 * |y| in [0, 1], atan(t) = t p(t^2) with p of degree 7 fitted by least
 * squares on Chebyshev nodes, then the octant. Signs and zeros as libm's
 * (atan2(+-0, -0) = +-pi), so the seam and the poles read the same texels.
 */
static inline double uv_atan2(double y, double x)
{
	static const double C[8] = { 0.99999943504323752,  -0.33330099380449196, 0.19948428131053805,
				     -0.13915413741955213, 0.096553042526092175, -0.05605071348487814,
				     0.021938314379367135, -0.0040711015649035325 };
	double ax = fabs(x), ay = fabs(y), hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
	double t = hi > 0 ? lo / hi : 0, t2 = t * t;
	/* Horner written out (the loop's overhead was a third of a lookup's instructions): the same operations */
	double p = ((((((C[7] * t2 + C[6]) * t2 + C[5]) * t2 + C[4]) * t2 + C[3]) * t2 + C[2]) * t2 + C[1]) * t2 + C[0];
	double a = t * p;
	a = ay > ax ? VT_PI / 2 - a : a;
	a = signbit(x) ? VT_PI - a : a;
	return copysign(a, y);
}

bool env_dir_uv(struct vec3 d, double *fu, double *fv)
{
	double l2 = v3_dot(d, d);
	if (!(l2 > 0) || !isfinite(l2))
		return false;
	/* acos(z / |d|) as atan2(rho, z): the same angle */
	*fu = (uv_atan2(d.y, d.x) + VT_PI) * (0.5 / VT_PI);
	*fv = uv_atan2(sqrt(d.x * d.x + d.y * d.y), d.z) * (1 / VT_PI);
	return true;
}

/* Bilinear at fractions (fu, fv) of level im, added times wt into rgb (u wraps, v clamps). */
static void bilinear_uv(const struct vt_image *im, double fu, double fv, double wt, double rgb[3])
{
	long W = (long)im->width, H = (long)im->height;
	double fx = fu * (double)W - 0.5, fy = fv * (double)H - 0.5;
	/* floor without libm's range checks: |fx|, |fy| are far below 2^62 for any fu, fv from dir_uv */
	long x0 = (long)fx, y0 = (long)fy;
	x0 -= fx < (double)x0;
	y0 -= fy < (double)y0;
	double flx = (double)x0, fly = (double)y0;
	double ax = fx - flx, ay = fy - fly;
	long xa = x0 < 0 ? x0 + W : x0 >= W ? x0 - W : x0;
	long xb = xa + 1 >= W ? xa + 1 - W : xa + 1;
	long ya = y0 < 0 ? 0 : y0 >= H ? H - 1 : y0;
	long yb = y0 + 1 < 0 ? 0 : y0 + 1 >= H ? H - 1 : y0 + 1;
	if (xa < 0 || xa >= W) /* far outside (not from dir_uv): wrap exactly */
		xa = ((x0 % W) + W) % W, xb = (xa + 1) % W;
	size_t c3 = im->channels;
	const float *r0 = im->data + (size_t)ya * (size_t)W * c3, *r1 = im->data + (size_t)yb * (size_t)W * c3;
	const float *p00 = r0 + (size_t)xa * c3, *p01 = r0 + (size_t)xb * c3;
	const float *p10 = r1 + (size_t)xa * c3, *p11 = r1 + (size_t)xb * c3;
	double w00 = (1 - ax) * (1 - ay) * wt, w01 = ax * (1 - ay) * wt, w10 = (1 - ax) * ay * wt,
	       w11 = ax * ay * wt;
	for (int c = 0; c < 3; c++)
		rgb[c] += w00 * p00[c] + w01 * p01[c] + w10 * p10[c] + w11 * p11[c];
}

void env_lookup(const struct env_map *m, struct vec3 d, double rgb[3])
{
	double fu, fv;
	rgb[0] = rgb[1] = rgb[2] = 0;
	if (!m || !m->n_levels || !env_dir_uv(d, &fu, &fv))
		return;
	bilinear_uv(&m->level[0], fu, fv, 1, rgb);
}

/* The map at level 0 at fractions (fu, fv) (bilinear, u wraps, v clamps). */
static void lookup_uv(const struct env_map *m, double fu, double fv, float *out)
{
	double rgb[3] = { 0, 0, 0 };
	bilinear_uv(&m->level[0], fu, fv, 1, rgb);
	for (int c = 0; c < 3; c++)
		out[c] = (float)rgb[c];
}

/*
 * env_lookup_run's span i0 .. i1 (both ends' uv known, ok false where the
 * direction has none): the midpoint's uv computed; if the line between the
 * ends meets it within tol texels, the pixels between take the line's uv,
 * else both halves are split again (a span of 1 has nothing between).
 */
static void run_span(const struct env_map *m, const struct vec3 *dir, float *out, size_t stride, double tol,
		     size_t i0, size_t i1, const double uv0[2], const double uv1[2], bool ok0, bool ok1)
{
	if (i1 - i0 < 2)
		return;
	size_t im = i0 + (i1 - i0) / 2;
	double uvm[2] = { 0, 0 };
	bool okm = env_dir_uv(dir[im], &uvm[0], &uvm[1]);
	if (okm)
		lookup_uv(m, uvm[0], uvm[1], out + im * stride);
	else
		out[im * stride] = out[im * stride + 1] = out[im * stride + 2] = 0;
	double W = (double)m->level[0].width, H = (double)m->level[0].height;
	double f = (double)(im - i0) / (double)(i1 - i0);
	bool line = ok0 && ok1 && okm && fabs(uv0[0] + f * (uv1[0] - uv0[0]) - uvm[0]) * W <= tol &&
		    fabs(uv0[1] + f * (uv1[1] - uv0[1]) - uvm[1]) * H <= tol;
	if (!line) {
		run_span(m, dir, out, stride, tol, i0, im, uv0, uvm, ok0, okm);
		run_span(m, dir, out, stride, tol, im, i1, uvm, uv1, okm, ok1);
		return;
	}
	for (size_t i = i0 + 1; i < i1; i++) {
		if (i == im)
			continue;
		double g = (double)(i - i0) / (double)(i1 - i0);
		lookup_uv(m, uv0[0] + g * (uv1[0] - uv0[0]), uv0[1] + g * (uv1[1] - uv0[1]), out + i * stride);
	}
}

void env_lookup_run(const struct env_map *m, const struct vec3 *dir, size_t n, double tol, float *out,
		    size_t stride)
{
	if (!m || !m->n_levels) {
		for (size_t i = 0; i < n; i++)
			out[i * stride] = out[i * stride + 1] = out[i * stride + 2] = 0;
		return;
	}
	double uv0[2] = { 0, 0 }, uv1[2] = { 0, 0 };
	bool ok0 = false, ok1;
	for (size_t i0 = 0; i0 < n;) {
		if (i0 == 0 || !(tol > 0)) {
			ok0 = env_dir_uv(dir[i0], &uv0[0], &uv0[1]);
			if (ok0)
				lookup_uv(m, uv0[0], uv0[1], out + i0 * stride);
			else
				out[i0 * stride] = out[i0 * stride + 1] = out[i0 * stride + 2] = 0;
		}
		if (!(tol > 0)) {
			i0++;
			continue;
		}
		size_t i1 = i0 + ENV_RUN_SPAN < n ? i0 + ENV_RUN_SPAN : n - 1;
		if (i1 == i0)
			break;
		ok1 = env_dir_uv(dir[i1], &uv1[0], &uv1[1]);
		if (ok1)
			lookup_uv(m, uv1[0], uv1[1], out + i1 * stride);
		else
			out[i1 * stride] = out[i1 * stride + 1] = out[i1 * stride + 2] = 0;
		run_span(m, dir, out, stride, tol, i0, i1, uv0, uv1, ok0, ok1);
		i0 = i1;
		uv0[0] = uv1[0], uv0[1] = uv1[1], ok0 = ok1;
	}
}

/* Fractional level clamped to the pyramid: level l0 and the weight f of l0 + 1 (0: l0 alone). */
static void level_split(const struct env_map *m, double level, size_t *l0, double *f)
{
	double top = (double)(m->n_levels - 1);
	level = isfinite(level) ? vt_min_hi(vt_max_lo(level, 0), top) : 0;
	*l0 = (size_t)floor(level);
	*f = level - (double)*l0;
	if (!(*f > 1e-6 && *l0 + 1 < m->n_levels))
		*f = 0;
}

/* Trilinear at (fu, fv) between levels l0 and l0 + 1 (weight f of l0 + 1), added times wt. */
static void trilinear_uv(const struct env_map *m, size_t l0, double f, double fu, double fv, double wt,
			 double rgb[3])
{
	if (f > 0) {
		double t[3] = { 0, 0, 0 };
		bilinear_uv(&m->level[l0], fu, fv, 1 - f, t);
		bilinear_uv(&m->level[l0 + 1], fu, fv, f, t);
		for (int c = 0; c < 3; c++)
			rgb[c] += wt * t[c];
	} else {
		bilinear_uv(&m->level[l0], fu, fv, wt, rgb);
	}
}

void env_lookup_level(const struct env_map *m, struct vec3 d, double level, double rgb[3])
{
	double fu, fv, f;
	size_t l0;
	rgb[0] = rgb[1] = rgb[2] = 0;
	if (!m || !m->n_levels || !env_dir_uv(d, &fu, &fv))
		return;
	level_split(m, level, &l0, &f);
	trilinear_uv(m, l0, f, fu, fv, 1, rgb);
}

void env_gauss(const struct env_map *m, const struct env_lobe *g, double rgb[3])
{
	rgb[0] = rgb[1] = rgb[2] = 0;
	if (!m || !m->n_levels || !g)
		return;
	double texel = VT_PI / (double)m->level[0].height;
	double smin = isfinite(g->sigma_minor) ? vt_max_lo(g->sigma_minor, 0) : 0;
	double smaj = isfinite(g->sigma_major) ? vt_max_lo(g->sigma_major, smin) : smin;
	double level = smin > 0 ? log2(vt_max_lo(2 * smin / texel, 1e-12)) : 0;
	double extra = smaj * smaj - smin * smin;
	int n = 1;
	if (extra > (0.25 * texel) * (0.25 * texel))
		n = (int)vt_min_hi(vt_max_lo(2 * ceil(0.5 * smaj / vt_max_lo(smin, 0.5 * texel)) + 1, 3), ENV_MAX_TAPS);
	if (n == 1) {
		env_lookup_level(m, g->centre, level, rgb);
		return;
	}
	/*
	 * Equal taps on [-a, a] whose spread makes up the major axis' extra
	 * variance; n is odd, so the taps pair as +-o about the centre (one sine
	 * and cosine per pair) and share the level's split.
	 */
	double a = sqrt(3.0 * (n - 1) / (n + 1) * extra), f, fu, fv;
	size_t l0;
	struct vec3 c = v3_norm(g->centre), mj = v3_norm(g->major);
	level_split(m, level, &l0, &f);
	for (int k = 0; 2 * k < n - 1; k++) {
		double o = a * (1 - 2.0 * k / (n - 1)), so, co;
		sincos(o, &so, &co);
		struct vec3 cc = v3_scale(c, co), ms = v3_scale(mj, so);
		if (env_dir_uv(v3_sub(cc, ms), &fu, &fv))
			trilinear_uv(m, l0, f, fu, fv, 1.0 / n, rgb);
		if (env_dir_uv(v3_add(cc, ms), &fu, &fv))
			trilinear_uv(m, l0, f, fu, fv, 1.0 / n, rgb);
	}
	if (env_dir_uv(c, &fu, &fv))
		trilinear_uv(m, l0, f, fu, fv, 1.0 / n, rgb);
}
