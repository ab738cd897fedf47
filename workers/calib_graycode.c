#include "workers/calib_graycode.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "lib/vecmath.h"

static int ceil_log2(size_t n)
{
	int b = 0;

	while (((size_t)1 << b) < n)
		b++;
	return b;
}

int graycode_plan(size_t mon_w, size_t mon_h, int period_px, int steps, struct graycode_seq *s,
		  struct vt_err *err)
{
	memset(s, 0, sizeof(*s));
	if (period_px < 4 || period_px > 1024 || (period_px & (period_px - 1)))
		return vt_errf(err, -VT_ERANGE, "graycode: period %d px is not a power of two in 4..1024",
			       period_px);
	if (steps < 3 || steps > 32)
		return vt_errf(err, -VT_ERANGE, "graycode: %d phase steps is not in 3..32", steps);
	if (mon_w < 2 || mon_h < 2 || mon_w > (1u << 20) || mon_h > (1u << 20))
		return vt_errf(err, -VT_ERANGE, "graycode: monitor %zux%zu px", mon_w, mon_h);
	s->mon_w = mon_w;
	s->mon_h = mon_h;
	s->period_px = period_px;
	s->steps = steps;
	s->lo_bit = ceil_log2((size_t)period_px) - 1;
	s->n_frames = 2;
	for (int a = 0; a < 2; a++) {
		int bits = ceil_log2(a ? mon_h : mon_w);
		s->hi_bit[a] = bits - 1 > s->lo_bit ? bits - 1 : s->lo_bit;
		s->n_frames += 2 * (size_t)(s->hi_bit[a] - s->lo_bit + 1) + (size_t)steps;
	}
	return 0;
}

static size_t axis_frames(const struct graycode_seq *s, int a)
{
	return 2 * (size_t)(s->hi_bit[a] - s->lo_bit + 1) + (size_t)s->steps;
}

int graycode_pattern(const struct graycode_seq *s, size_t i, struct pattern *p,
		     struct vt_err *err)
{
	memset(p, 0, sizeof(*p));
	for (int c = 0; c < 3; c++)
		p->c1[c] = 1;
	p->dir[0] = 1;
	if (i >= s->n_frames)
		return vt_errf(err, -VT_ERANGE, "graycode: frame %zu of %zu", i, s->n_frames);
	if (i < 2) {
		p->kind = i == 0 ? PAT_WHITE : PAT_BLACK;
		if (i == 1)
			memset(p->c1, 0, sizeof(p->c1));
		return 0;
	}
	i -= 2;
	int a = 0;
	if (i >= axis_frames(s, 0)) {
		i -= axis_frames(s, 0);
		a = 1;
	}
	p->dir[0] = a ? 0 : 1;
	p->dir[1] = a ? 1 : 0;
	size_t ng = 2 * (size_t)(s->hi_bit[a] - s->lo_bit + 1);
	if (i < ng) {
		p->kind = PAT_GRAY;
		p->bit = s->lo_bit + (int)(i / 2);
		p->invert = (int)(i % 2);
		return 0;
	}
	i -= ng;
	p->kind = PAT_SINUSOID;
	p->wavelength_px = s->period_px;
	p->phase = 2 * VT_PI * (double)i / s->steps;
	return 0;
}

static int cmp_float(const void *a, const void *b)
{
	float x = *(const float *)a, y = *(const float *)b;
	return x < y ? -1 : x > y;
}

static double mean_px(const struct vt_image *im, size_t p)
{
	const float *v = im->data + p * im->channels;
	double s = 0;

	for (size_t c = 0; c < im->channels; c++)
		s += v[c];
	return s / (double)im->channels;
}

void graycode_map_free(struct graycode_map *map)
{
	free(map->u);
	free(map->v);
	free(map->mod);
	memset(map, 0, sizeof(*map));
}

int graycode_decode(const struct graycode_seq *s, const struct vt_image *frames,
		    const struct graycode_opts *o, struct graycode_map *map, struct vt_err *err)
{
	struct graycode_opts d = { 0.2, 0.25 };
	size_t w = frames[0].width, h = frames[0].height, np = w * h;
	float *contrast;

	if (o)
		d = *o;
	memset(map, 0, sizeof(*map));
	for (size_t i = 0; i < s->n_frames; i++)
		if (frames[i].width != w || frames[i].height != h || !frames[i].channels ||
		    !frames[i].data)
			return vt_errf(err, -VT_ERANGE, "graycode: frame %zu is %zux%zu, frame 0 %zux%zu",
				       i, frames[i].width, frames[i].height, w, h);
	map->u = malloc(np * sizeof(float));
	map->v = malloc(np * sizeof(float));
	map->mod = calloc(np, sizeof(float));
	contrast = malloc(np * sizeof(float));
	if (!map->u || !map->v || !map->mod || !contrast) {
		free(contrast);
		graycode_map_free(map);
		return vt_errf(err, -ENOMEM, "graycode: out of memory for %zux%zu", w, h);
	}
	map->width = w;
	map->height = h;
	for (size_t p = 0; p < np; p++)
		contrast[p] = (float)(mean_px(&frames[0], p) - mean_px(&frames[1], p));
	/* the reference contrast: what a pixel fully on the monitor sees */
	float *tmp = malloc(np * sizeof(float));
	if (!tmp) {
		free(contrast);
		graycode_map_free(map);
		return vt_errf(err, -ENOMEM, "graycode: out of memory");
	}
	memcpy(tmp, contrast, np * sizeof(float));
	qsort(tmp, np, sizeof(float), cmp_float);
	double ref = tmp[(size_t)(0.9 * (double)(np - 1))];
	free(tmp);
	if (!(ref > 0)) {
		free(contrast);
		graycode_map_free(map);
		return vt_errf(err, -VT_ERANGE,
			       "graycode: the camera sees no monitor light (90th-percentile white - "
			       "black contrast %g)", ref);
	}
	double P = s->period_px, half = P / 2;
	for (size_t p = 0; p < np; p++) {
		double c = contrast[p], pos[2];
		float mod = 1;
		map->u[p] = map->v[p] = NAN;
		if (!(c > d.min_contrast * ref))
			continue;
		size_t f = 2;
		bool ok = true;
		for (int a = 0; a < 2 && ok; a++) {
			unsigned g = 0;
			for (int b = s->lo_bit; b <= s->hi_bit[a]; b++, f += 2)
				if (mean_px(&frames[f], p) > mean_px(&frames[f + 1], p))
					g |= 1u << (b - s->lo_bit);
			unsigned k = g; /* Gray -> binary: the half-period index */
			for (unsigned sh = 1; sh < 32; sh <<= 1)
				k ^= k >> sh;
			double S = 0, C = 0;
			for (int n = 0; n < s->steps; n++, f++) {
				double ph = 2 * VT_PI * n / s->steps, I = mean_px(&frames[f], p);
				S += I * sin(ph);
				C += I * cos(ph);
			}
			double B = 2.0 / s->steps * hypot(S, C), m = B / (c / 2);
			double th = atan2(C, S);
			if (th < 0)
				th += 2 * VT_PI;
			double x = th * P / (2 * VT_PI), centre = (k + 0.5) * half;
			x += P * nearbyint((centre - x) / P);
			if (m < mod)
				mod = (float)m;
			if (!(m >= d.min_modulation) || fabs(x - centre) > 0.45 * P)
				ok = false;
			pos[a] = x;
		}
		map->mod[p] = mod;
		if (!ok || pos[0] < 0 || pos[0] > (double)s->mon_w || pos[1] < 0 ||
		    pos[1] > (double)s->mon_h)
			continue;
		map->u[p] = (float)pos[0];
		map->v[p] = (float)pos[1];
		map->n_decoded++;
	}
	free(contrast);
	return 0;
}
