#include "lib/metrics.h"

#include <math.h>
#include <string.h>

static double lum(const struct vt_image *im, size_t x, size_t y)
{
	const float *p = img_px(im, x, y);
	if (im->channels < 3)
		return p[0];
	return 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
}

static int in_mask(const struct vt_image *mask, size_t x, size_t y)
{
	return !mask || img_px(mask, x, y)[0] > 0.5f;
}

int metrics_compare(const struct vt_image *result, const struct vt_image *truth,
		    const struct vt_image *mask, struct metrics *m)
{
	size_t w = truth->width, h = truth->height, c = truth->channels;
	double se = 0, ssim_sum = 0;
	size_t nwin = 0;

	memset(m, 0, sizeof(*m));
	if (result->width != w || result->height != h || result->channels != c ||
	    (mask && (mask->width != w || mask->height != h)))
		return -VT_ERANGE;
	for (size_t y = 0; y < h; y++)
		for (size_t x = 0; x < w; x++) {
			if (!in_mask(mask, x, y))
				continue;
			m->n++;
			for (size_t k = 0; k < c; k++) {
				double t = img_px(truth, x, y)[k], r = img_px(result, x, y)[k], d = r - t;
				if (!isfinite(d))
					d = isfinite(t) ? 1e30 : 0;
				se += d * d;
				m->peak = fmax(m->peak, t);
				m->max_abs = fmax(m->max_abs, fabs(d));
			}
		}
	if (!m->n)
		return -VT_ERANGE;
	m->rmse = sqrt(se / (double)(m->n * c));
	m->psnr_db = m->rmse > 0 ? 20 * log10(m->peak / m->rmse) : INFINITY;

	double L = m->peak > 0 ? m->peak : 1, c1 = (0.01 * L) * (0.01 * L), c2 = (0.03 * L) * (0.03 * L);
	for (size_t y0 = 0; y0 + 8 <= h; y0 += 4)
		for (size_t x0 = 0; x0 + 8 <= w; x0 += 4) {
			double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
			int any = 0;
			for (size_t y = y0; y < y0 + 8; y++)
				for (size_t x = x0; x < x0 + 8; x++) {
					double a = lum(result, x, y), b = lum(truth, x, y);
					any |= in_mask(mask, x, y);
					sa += a;
					sb += b;
					saa += a * a;
					sbb += b * b;
					sab += a * b;
				}
			if (!any)
				continue;
			double ma = sa / 64, mb = sb / 64, va = saa / 64 - ma * ma, vb = sbb / 64 - mb * mb,
			       cov = sab / 64 - ma * mb;
			ssim_sum += ((2 * ma * mb + c1) * (2 * cov + c2)) /
				    ((ma * ma + mb * mb + c1) * (va + vb + c2));
			nwin++;
		}
	m->ssim = nwin ? ssim_sum / (double)nwin : NAN;
	return 0;
}
