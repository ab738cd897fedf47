/* calib_shots — the non-board calibration shots' definitions (calib_shots.h). */
#include "workers/calib_shots.h"

#include <math.h>
#include <stdio.h>

#include "workers/calib_set.h"

double calib_shots_flat_ms(size_t k, size_t n)
{
	double u = n > 1 ? (double)k / (double)(n - 1) : 0;
	return 0.02 * pow(1000.0, u);
}

/*
 * Where ramp exposure k of n sits in the span, 0..1 in log exposure. Not a
 * plain geometric series: with every ratio the same (r), the Debevec-Malik
 * data only say g(z') - g(z) = ln r for z' = f(r f^-1(z)), which any g plus a
 * function periodic in log exposure with period ln r also satisfies; the
 * smoothness term barely sees that period when r is large (2x at 9 exposures:
 * 2 % RMS of inverse-response error at the 5 % end). Steps alternating 3:5 in
 * log exposure make the only common period a quarter of a mean step, which
 * the smoothness term does see, at the same count.
 */
static double ramp_position(size_t k, size_t n)
{
	double at = 0, total = 0;
	for (size_t i = 0; i + 1 < n; i++) {
		double d = i % 2 ? 1.25 : 0.75;
		total += d;
		if (i < k)
			at += d;
	}
	return total > 0 ? at / total : 0;
}

double calib_shots_ramp_ms(size_t k, size_t n)
{
	return 0.5 * pow(256.0, ramp_position(k, n));
}

int calib_shots_patterns(const struct rig *rig, int flat, struct pattern pat[2], json_t **specs,
			 struct vt_err *err)
{
	int rc = 0;
	*specs = json_array();
	for (int m = 0; m < 2 && !rc; m++) {
		char spec[256];
		if (flat)
			snprintf(spec, sizeof(spec), "white");
		else
			snprintf(spec, sizeof(spec), "ramp:dir=1,0:offset=0:length=%zu:c0=0.02,0.02,0.02:c1=1,1,1",
				 (size_t)m < rig->n_monitors ? rig->mon[m].width_px : 640);
		if (!(rc = pat_parse(spec, &pat[m], err)))
			json_array_append_new(*specs, json_string(spec));
	}
	return rc;
}

void calib_shots_gray_file(char *buf, size_t size, int cam, int mon, size_t a, size_t i)
{
	snprintf(buf, size, "c%d-gray-m%d-a%zu-%03zu.png", cam, mon, a, i);
}

void calib_shots_stack_file(char *buf, size_t size, int cam, int flat, size_t k, size_t f)
{
	snprintf(buf, size, "c%d-%s-%02zu%s.png", cam, flat ? "flat" : "ramp", k,
		 flat ? (f ? "b" : "a") : "");
}

int calib_shots_flat_entries(json_t *doc, int cam, double white, double dn_step, size_t n,
			     struct vt_err *err)
{
	char a[64], b[64];
	int rc = 0;

	for (size_t k = 0; k < n && !rc; k++) {
		calib_shots_stack_file(a, sizeof(a), cam, 1, k, 0);
		calib_shots_stack_file(b, sizeof(b), cam, 1, k, 1);
		json_t *shot = json_pack("{s:i, s:f, s:f, s:f, s:[s,s]}", "camera", cam,
					 "turntable_deg", 0.0, "white", white, "exposure_ms",
					 calib_shots_flat_ms(k, n), "files", a, b);
		if (shot && dn_step > 1)
			json_object_set_new(shot, "dn_step", json_real(dn_step));
		rc = calib_set_shot(doc, "flat", shot, err);
	}
	return rc;
}
