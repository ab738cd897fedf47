#include "lib/pattern.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/exrio.h"
#include "lib/pngio.h"
#include "lib/vecmath.h"

static int parse_list(const char *s, double *out, int n)
{
	char *end;

	for (int i = 0; i < n; i++) {
		out[i] = strtod(s, &end);
		if (end == s || !isfinite(out[i]))
			return -1;
		s = end;
		if (i + 1 < n) {
			if (*s != ',')
				return -1;
			s++;
		}
	}
	return *s ? -1 : 0;
}

int pat_parse(const char *spec, struct pattern *p, struct vt_err *err)
{
	char buf[512], *tok, *save = NULL;

	memset(p, 0, sizeof(*p));
	p->dir[0] = 1;
	for (int c = 0; c < 3; c++)
		p->c1[c] = 1;
	if (!strncmp(spec, "image:", 6)) {
		p->kind = PAT_IMAGE;
		if (!spec[6] || strlen(spec + 6) >= sizeof(p->file))
			return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": image needs a file name", spec);
		snprintf(p->file, sizeof(p->file), "%s", spec + 6);
		return 0;
	}
	if (strlen(spec) >= sizeof(buf))
		return vt_errf(err, -VT_EUSAGE, "pattern spec too long");
	snprintf(buf, sizeof(buf), "%s", spec);
	tok = strtok_r(buf, ":", &save);
	if (!tok)
		return vt_errf(err, -VT_EUSAGE, "empty pattern spec");
	if (!strcmp(tok, "black")) {
		p->kind = PAT_BLACK;
		memset(p->c1, 0, sizeof(p->c1));
	} else if (!strcmp(tok, "white")) {
		p->kind = PAT_WHITE;
	} else if (!strcmp(tok, "sweep")) {
		p->kind = PAT_SWEEP;
	} else if (!strcmp(tok, "sinusoid")) {
		p->kind = PAT_SINUSOID;
	} else if (!strcmp(tok, "gray")) {
		p->kind = PAT_GRAY;
	} else if (!strcmp(tok, "ramp")) {
		p->kind = PAT_RAMP;
	} else if (!strcmp(tok, "flat")) {
		p->kind = PAT_FLAT;
	} else {
		return vt_errf(err, -VT_EUSAGE,
			       "pattern \"%s\": kind \"%s\" is not black, white, sweep, sinusoid, "
			       "gray, ramp, flat or image",
			       spec, tok);
	}
	while ((tok = strtok_r(NULL, ":", &save))) {
		char *eq = strchr(tok, '=');
		int rc = -1;
		if (!eq)
			return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": \"%s\" is not key=value", spec,
				       tok);
		*eq++ = 0;
		if (!strcmp(tok, "dir"))
			rc = parse_list(eq, p->dir, 2);
		else if (!strcmp(tok, "offset"))
			rc = parse_list(eq, &p->offset_px, 1);
		else if (!strcmp(tok, "sigma"))
			rc = parse_list(eq, &p->sigma_px, 1);
		else if (!strcmp(tok, "wavelength"))
			rc = parse_list(eq, &p->wavelength_px, 1);
		else if (!strcmp(tok, "phase"))
			rc = parse_list(eq, &p->phase, 1);
		else if (!strcmp(tok, "c0"))
			rc = parse_list(eq, p->c0, 3);
		else if (!strcmp(tok, "c1"))
			rc = parse_list(eq, p->c1, 3);
		else if (!strcmp(tok, "length"))
			rc = parse_list(eq, &p->length_px, 1);
		else if (!strcmp(tok, "bit") || !strcmp(tok, "invert")) {
			double v;
			rc = parse_list(eq, &v, 1);
			int lim = !strcmp(tok, "bit") ? 29 : 1;
			if (!rc && (v != floor(v) || v < 0 || v > lim))
				rc = -1;
			if (!rc)
				*(!strcmp(tok, "bit") ? &p->bit : &p->invert) = (int)v;
		} else
			return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": unknown key \"%s\"", spec, tok);
		if (rc)
			return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": bad value for %s", spec, tok);
	}
	double l = hypot(p->dir[0], p->dir[1]);
	if (l < 1e-9)
		return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": dir must not be zero", spec);
	p->dir[0] /= l;
	p->dir[1] /= l;
	if (p->kind == PAT_SWEEP && !(p->sigma_px > 0))
		return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": a sweep needs sigma > 0", spec);
	if (p->kind == PAT_SINUSOID && !(p->wavelength_px > 0))
		return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": a sinusoid needs wavelength > 0",
			       spec);
	if (p->kind == PAT_RAMP && !(p->length_px > 0))
		return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": a ramp needs length > 0", spec);
	if (p->kind == PAT_GRAY && !((p->dir[0] == 1 && p->dir[1] == 0) ||
				     (p->dir[0] == 0 && p->dir[1] == 1)))
		return vt_errf(err, -VT_EUSAGE, "pattern \"%s\": a Gray code runs along dir=1,0 or 0,1",
			       spec);
	return 0;
}

void pat_format(const struct pattern *p, char *buf, size_t size)
{
	switch (p->kind) {
	case PAT_BLACK: snprintf(buf, size, "black"); break;
	case PAT_WHITE: snprintf(buf, size, "white"); break;
	case PAT_SWEEP:
		snprintf(buf, size, "sweep:dir=%.17g,%.17g:offset=%.17g:sigma=%.17g:c1=%g,%g,%g",
			 p->dir[0], p->dir[1], p->offset_px, p->sigma_px, p->c1[0], p->c1[1],
			 p->c1[2]);
		break;
	case PAT_SINUSOID:
		snprintf(buf, size,
			 "sinusoid:wavelength=%.17g:dir=%.17g,%.17g:phase=%.17g:c0=%g,%g,%g:c1=%g,%g,%g",
			 p->wavelength_px, p->dir[0], p->dir[1], p->phase, p->c0[0], p->c0[1],
			 p->c0[2], p->c1[0], p->c1[1], p->c1[2]);
		break;
	case PAT_IMAGE: snprintf(buf, size, "image:%s", p->file); break;
	case PAT_GRAY:
		snprintf(buf, size, "gray:dir=%g,%g:bit=%d:invert=%d:c1=%g,%g,%g", p->dir[0],
			 p->dir[1], p->bit, p->invert, p->c1[0], p->c1[1], p->c1[2]);
		break;
	case PAT_RAMP:
		snprintf(buf, size, "ramp:dir=%.17g,%.17g:offset=%.17g:length=%.17g:c0=%g,%g,%g:c1=%g,%g,%g",
			 p->dir[0], p->dir[1], p->offset_px, p->length_px, p->c0[0], p->c0[1],
			 p->c0[2], p->c1[0], p->c1[1], p->c1[2]);
		break;
	case PAT_FLAT:
		snprintf(buf, size, "flat:c1=%.9g,%.9g,%.9g", p->c1[0], p->c1[1], p->c1[2]);
		break;
	}
}

/* The pattern's value at pixel (x, y), into px[0..2]. */
static void render_px(const struct pattern *p, size_t x, size_t y, float *px)
{
	double s = (x + 0.5) * p->dir[0] + (y + 0.5) * p->dir[1], t;

	switch (p->kind) {
	case PAT_BLACK:
		px[0] = px[1] = px[2] = 0;
		break;
	case PAT_WHITE:
		px[0] = px[1] = px[2] = 1;
		break;
	case PAT_SWEEP:
		t = (s - p->offset_px) / p->sigma_px;
		/* far from the stripe exp() underflows: below e^-120 any colour
		 * under 1e7 rounds to float 0, and glibc's slow path is skipped */
		t = t * t > 240 ? 0 : exp(-0.5 * t * t);
		for (int c = 0; c < 3; c++)
			px[c] = (float)(p->c1[c] * t);
		break;
	case PAT_SINUSOID:
		t = 0.5 + 0.5 * sin(2 * VT_PI * s / p->wavelength_px + p->phase);
		for (int c = 0; c < 3; c++)
			px[c] = (float)(p->c0[c] + (p->c1[c] - p->c0[c]) * t);
		break;
	case PAT_GRAY: {
		unsigned i = (unsigned)(p->dir[0] == 1 ? x : y), g = i ^ (i >> 1);
		t = (double)(((g >> p->bit) & 1u) ^ (unsigned)p->invert);
		for (int c = 0; c < 3; c++)
			px[c] = (float)(p->c1[c] * t);
		break;
	}
	case PAT_RAMP:
		t = (s - p->offset_px) / p->length_px;
		t = t < 0 ? 0 : t > 1 ? 1 : t;
		for (int c = 0; c < 3; c++)
			px[c] = (float)(p->c0[c] + (p->c1[c] - p->c0[c]) * t);
		break;
	case PAT_FLAT:
		for (int c = 0; c < 3; c++)
			px[c] = (float)p->c1[c];
		break;
	case PAT_IMAGE:
		break;
	}
}

/*
 * Every pixel is render_px() of it, bit for bit, but a pattern that does not
 * vary along a monitor axis is computed once per row or column and copied:
 * with dir = (+-1, 0) the term (y + 0.5) * dir[1] is a signed zero, so
 * s, and the value, is the same in every row; with dir = (0, +-1) the same
 * holds within a row. Black and white are the same everywhere. (A 960x540
 * sweep was 0.5 M exp() calls; now 960, and the copies run at memory speed.)
 */
int pat_render_into(const struct pattern *p, struct vt_image *img, struct vt_err *err)
{
	size_t w = img->width, h = img->height, row = w * 3;

	if (img->channels != 3)
		return vt_errf(err, -VT_ERANGE, "pattern target must have 3 channels");
	if (p->kind == PAT_IMAGE)
		return vt_errf(err, -VT_EUSAGE, "image patterns need pat_render()");
	if (!w || !h)
		return 0;
	bool uniform = p->kind == PAT_BLACK || p->kind == PAT_WHITE || p->kind == PAT_FLAT;
	if (uniform || p->dir[1] == 0) { /* every row the same: row 0, copied */
		float *r0 = img->data;
		if (uniform) {
			render_px(p, 0, 0, r0);
			for (size_t x = 1; x < w; x++)
				memcpy(r0 + 3 * x, r0, 3 * sizeof(float));
		} else {
			for (size_t x = 0; x < w; x++)
				render_px(p, x, 0, r0 + 3 * x);
		}
		for (size_t y = 1; y < h; y++)
			memcpy(img->data + y * row, r0, row * sizeof(float));
		return 0;
	}
	for (size_t y = 0; y < h; y++) {
		float *r = img->data + y * row;
		if (p->dir[0] == 0) { /* constant along the row */
			render_px(p, 0, y, r);
			for (size_t x = 1; x < w; x++)
				memcpy(r + 3 * x, r, 3 * sizeof(float));
		} else {
			for (size_t x = 0; x < w; x++)
				render_px(p, x, y, r + 3 * x);
		}
	}
	return 0;
}

/* Resample src to dst: box average when shrinking, bilinear when enlarging. */
static void resample(const struct vt_image *src, struct vt_image *dst)
{
	double sx = (double)src->width / (double)dst->width;
	double sy = (double)src->height / (double)dst->height;

	for (size_t y = 0; y < dst->height; y++)
		for (size_t x = 0; x < dst->width; x++) {
			double acc[3] = { 0, 0, 0 }, n = 0;
			float *o = img_px(dst, x, y);
			if (sx >= 1 && sy >= 1) {
				size_t x0 = (size_t)(x * sx), x1 = (size_t)ceil((x + 1) * sx);
				size_t y0 = (size_t)(y * sy), y1 = (size_t)ceil((y + 1) * sy);
				if (x1 > src->width) x1 = src->width;
				if (y1 > src->height) y1 = src->height;
				for (size_t j = y0; j < y1; j++)
					for (size_t i = x0; i < x1; i++, n++)
						for (int c = 0; c < 3; c++)
							acc[c] += img_px(src, i, j)[c % src->channels];
			} else {
				double fx = (x + 0.5) * sx - 0.5, fy = (y + 0.5) * sy - 0.5;
				if (fx < 0) fx = 0;
				if (fy < 0) fy = 0;
				size_t i = (size_t)fx, j = (size_t)fy;
				size_t i1 = i + 1 < src->width ? i + 1 : i, j1 = j + 1 < src->height ? j + 1 : j;
				double ax = fx - (double)i, ay = fy - (double)j;
				for (int c = 0; c < 3; c++) {
					size_t cc = (size_t)c % src->channels;
					acc[c] = (1 - ay) * ((1 - ax) * img_px(src, i, j)[cc] + ax * img_px(src, i1, j)[cc]) +
						 ay * ((1 - ax) * img_px(src, i, j1)[cc] + ax * img_px(src, i1, j1)[cc]);
				}
				n = 1;
			}
			for (int c = 0; c < 3; c++)
				o[c] = (float)(acc[c] / (n > 0 ? n : 1));
		}
}

int pat_render(const struct pattern *p, size_t width, size_t height, struct vt_image *img,
	       struct vt_err *err)
{
	struct vt_image src = { 0 };
	size_t n = strlen(p->file);
	int rc = img_alloc(img, width, height, 3, err);

	if (rc || p->kind != PAT_IMAGE)
		return rc ? rc : pat_render_into(p, img, err);
	if (n > 4 && !strcasecmp(p->file + n - 4, ".png"))
		rc = pngio_read(p->file, false, &src, err);
	else
		rc = exrio_read_rgb(p->file, &src, err);
	if (rc) {
		img_free(img);
		return vt_err_prefix(err, rc, "pattern image");
	}
	resample(&src, img);
	img_free(&src);
	for (size_t i = 0; i < img_count(img); i++)
		if (!isfinite(img->data[i]) || img->data[i] < 0)
			img->data[i] = 0; /* a monitor cannot emit negative or infinite light */
	return 0;
}
