#include "render/envmap.h"

#include <errno.h>
#include <math.h>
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

static void bilinear(const struct vt_image *im, struct vec3 d, double rgb[3])
{
	double l = v3_len(d);
	if (!(l > 0) || !isfinite(l)) {
		rgb[0] = rgb[1] = rgb[2] = 0;
		return;
	}
	d = v3_scale(d, 1 / l);
	double u = (atan2(d.y, d.x) + VT_PI) / (2 * VT_PI) * (double)im->width;
	double v = acos(fmax(-1.0, fmin(1.0, d.z))) / VT_PI * (double)im->height;
	double fx = u - 0.5, fy = v - 0.5;
	long x0 = (long)floor(fx), y0 = (long)floor(fy);
	double ax = fx - (double)x0, ay = fy - (double)y0;
	long W = (long)im->width, H = (long)im->height;

	rgb[0] = rgb[1] = rgb[2] = 0;
	for (int j = 0; j < 2; j++)
		for (int i = 0; i < 2; i++) {
			long x = ((x0 + i) % W + W) % W;
			long y = y0 + j < 0 ? 0 : y0 + j >= H ? H - 1 : y0 + j;
			double w = (i ? ax : 1 - ax) * (j ? ay : 1 - ay);
			const float *p = img_px(im, (size_t)x, (size_t)y);
			for (int c = 0; c < 3; c++)
				rgb[c] += w * p[c];
		}
}

void env_lookup(const struct env_map *m, struct vec3 d, double rgb[3])
{
	if (!m || !m->n_levels) {
		rgb[0] = rgb[1] = rgb[2] = 0;
		return;
	}
	bilinear(&m->level[0], d, rgb);
}

void env_lookup_level(const struct env_map *m, struct vec3 d, double level, double rgb[3])
{
	if (!m || !m->n_levels) {
		rgb[0] = rgb[1] = rgb[2] = 0;
		return;
	}
	double top = (double)(m->n_levels - 1);
	level = isfinite(level) ? fmin(top, fmax(0, level)) : 0;
	size_t l0 = (size_t)floor(level);
	double f = level - (double)l0;
	bilinear(&m->level[l0], d, rgb);
	if (f > 1e-6 && l0 + 1 < m->n_levels) {
		double b[3];
		bilinear(&m->level[l0 + 1], d, b);
		for (int c = 0; c < 3; c++)
			rgb[c] = (1 - f) * rgb[c] + f * b[c];
	}
}

void env_gauss(const struct env_map *m, const struct env_lobe *g, double rgb[3])
{
	rgb[0] = rgb[1] = rgb[2] = 0;
	if (!m || !m->n_levels || !g)
		return;
	double texel = VT_PI / (double)m->level[0].height;
	double smin = isfinite(g->sigma_minor) ? fmax(0, g->sigma_minor) : 0;
	double smaj = isfinite(g->sigma_major) ? fmax(smin, g->sigma_major) : smin;
	double level = smin > 0 ? log2(fmax(1e-12, 2 * smin / texel)) : 0;
	double extra = smaj * smaj - smin * smin;
	int n = 1;
	if (extra > (0.25 * texel) * (0.25 * texel))
		n = (int)fmin(ENV_MAX_TAPS, fmax(3, 2 * ceil(0.5 * smaj / fmax(smin, 0.5 * texel)) + 1));
	if (n == 1) {
		env_lookup_level(m, g->centre, level, rgb);
		return;
	}
	/* equal taps on [-a, a] whose spread makes up the major axis' extra variance */
	double a = sqrt(3.0 * (n - 1) / (n + 1) * extra);
	struct vec3 c = v3_norm(g->centre), mj = v3_norm(g->major);
	for (int k = 0; k < n; k++) {
		double o = a * (2.0 * k / (n - 1) - 1), t[3];
		struct vec3 d = v3_add(v3_scale(c, cos(o)), v3_scale(mj, sin(o)));
		env_lookup_level(m, d, level, t);
		for (int ch = 0; ch < 3; ch++)
			rgb[ch] += t[ch] / n;
	}
}
