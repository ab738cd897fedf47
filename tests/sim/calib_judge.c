/* calib_judge — a calibrated rig against the true rig (calib_judge.h). */
#include "tests/sim/calib_judge.h"

#include <math.h>
#include <string.h>

#include "workers/calib_cameras.h"
#include "workers/calib_monitor.h"
#include "workers/calib_response.h"

struct worst {
	double v;
	char who[40];
	int seen;
};

static void take(struct worst *w, double v, const char *who)
{
	if (!w->seen || v > w->v || isnan(v)) {
		w->v = v;
		snprintf(w->who, sizeof(w->who), "%s", who);
		w->seen = 1;
	}
}

static void row(FILE *f, char *failed, size_t size, int *nfail, const char *what, const struct worst *w,
		double target, double scale, const char *unit, double mul)
{
	if (!w->seen) {
		if (f)
			fprintf(f, "| %s | <= %g %s | not measured | | |\n", what, target * mul, unit);
		return;
	}
	double t = target * scale;
	char note[48] = "";
	if (scale != 1)
		snprintf(note, sizeof(note), " (x %g: %g)", scale, t * mul);
	int ok = w->v <= t; /* NaN fails */
	if (f)
		fprintf(f, "| %s | <= %g %s%s | %.4g %s | %s | %s |\n", what, target * mul, unit, note,
			w->v * mul, unit, w->who, ok ? "yes" : "**NO**");
	if (!ok) {
		size_t l = strlen(failed);
		snprintf(failed + l, size - l, "%s%s (%s) %.4g %s > %g %s", l ? "; " : "", what, w->who,
			 w->v * mul, unit, t * mul, unit);
		(*nfail)++;
	}
}

int calib_judge_rig(const struct rig *truth, const struct rig *est, const json_t *doc, double scale,
		    double cam_scale, FILE *f, char *failed, size_t size)
{
	struct worst rms = { 0 }, foc = { 0 }, pp = { 0 }, dist = { 0 }, cen = { 0 }, rot = { 0 },
		     axd = { 0 }, axp = { 0 }, mo = { 0 }, mn = { 0 }, mp = { 0 }, mr = { 0 }, rr = { 0 },
		     rm = { 0 }, kg = { 0 }, rn = { 0 }, ld = { 0 }, lp = { 0 }, se = { 0 };
	int nfail = 0;
	const json_t *cams = json_object_get(doc, "cameras");

	failed[0] = 0;
	if (scale < 1)
		scale = 1;
	double cs = scale * (cam_scale > 1 ? cam_scale : 1);
	for (size_t c = 0; c < est->n_cameras && c < truth->n_cameras; c++) {
		const struct rig_camera *e = &est->cam[c], *t = &truth->cam[c];
		struct calib_cam_error ce;
		calib_cam_compare(e, t, &ce);
		const json_t *u = json_object_get(json_array_get(cams, c), "uncertainty");
		const json_t *r = json_object_get(u, "reprojection_rms_px");
		if (json_is_number(r))
			take(&rms, json_number_value(r), t->serial);
		take(&foc, ce.focal_rel, t->serial);
		take(&pp, ce.pp_px, t->serial);
		take(&dist, ce.dist_px, t->serial);
		take(&cen, ce.center_mm, t->serial);
		take(&rot, ce.rot_deg, t->serial);
		double a, b;
		calresp_compare(&e->response, &t->response, t->bits, 0.05, 0.95, &a, &b);
		take(&rr, a, t->serial);
		take(&rm, b, t->serial);
		double K = t->noise.K_dn_per_e > 0 ? t->noise.K_dn_per_e
						   : (double)((1u << t->bits) - 1) / t->full_well_e;
		take(&kg, e->noise.K_dn_per_e > 0 ? fabs(e->noise.K_dn_per_e / K - 1) : NAN, t->serial);
		take(&rn, e->noise.K_dn_per_e > 0 ? fabs(e->noise.read_noise_e / t->read_noise_e - 1) : NAN,
		     t->serial);
		take(&se, fabs(e->e_per_radiance_ms / t->e_per_radiance_ms - 1), t->serial);
	}
	double ad, ap;
	calib_axis_compare(est, truth, &ad, &ap);
	take(&axd, ad, "rig");
	take(&axp, ap, "rig");
	const json_t *mons = json_object_get(doc, "monitors");
	for (size_t m = 0; m < est->n_monitors && m < truth->n_monitors; m++) {
		double eo, en, ep;
		calmon_compare(&est->mon[m], &truth->mon[m], &eo, &en, &ep);
		take(&mo, eo, truth->mon[m].name);
		take(&mn, en, truth->mon[m].name);
		take(&mp, fabs(ep), truth->mon[m].name);
		const json_t *r = json_object_get(json_object_get(json_array_get(mons, m), "uncertainty"),
						  "reprojection_rms_px");
		if (json_is_number(r))
			take(&mr, json_number_value(r), truth->mon[m].name);
	}
	struct vec3 O = v3(0, 0, 70);
	for (size_t l = 0; l < est->n_lights && l < truth->n_lights; l++)
		for (int a = 0; a <= 10; a++) {
			char who[16];
			struct vec3 t = rig_light_position(truth, l, 24.0 * a);
			struct vec3 e = rig_light_position(est, l, 24.0 * a);
			struct vec3 dt = v3_norm(v3_sub(t, O)), de = v3_norm(v3_sub(e, O));
			snprintf(who, sizeof(who), "light %zu", l);
			take(&ld, atan2(v3_len(v3_cross(dt, de)), v3_dot(dt, de)) * 180 / VT_PI, who);
			take(&lp, v3_len(v3_sub(e, t)), who);
		}
	if (f) {
		fprintf(f, "| quantity | target | measured (worst) | where | within |\n|---|---|---:|---|---|\n");
		fprintf(f, "| corner error vs truth | <= 0.08 px | bench_calib (needs the board's truth) | | |\n");
	}
	row(f, failed, size, &nfail, "reprojection RMS per camera", &rms, 0.15, cs, "px", 1);
	row(f, failed, size, &nfail, "focal length", &foc, 0.001, cs, "%", 100);
	row(f, failed, size, &nfail, "principal point", &pp, 1, cs, "px", 1);
	row(f, failed, size, &nfail, "distortion (max displacement)", &dist, 0.2, cs, "px", 1);
	row(f, failed, size, &nfail, "camera centre (turntable frame)", &cen, 0.5, cs, "mm", 1);
	row(f, failed, size, &nfail, "camera rotation", &rot, 0.03, cs, "deg", 1);
	row(f, failed, size, &nfail, "axis direction", &axd, 0.02, cs, "deg", 1);
	row(f, failed, size, &nfail, "axis position", &axp, 0.2, cs, "mm", 1);
	row(f, failed, size, &nfail, "monitor origin", &mo, 1, scale, "mm", 1);
	row(f, failed, size, &nfail, "monitor normal", &mn, 0.05, scale, "deg", 1);
	row(f, failed, size, &nfail, "monitor pitch", &mp, 0.001, scale, "%", 100);
	if (f && mr.seen)
		fprintf(f, "| monitor reprojection RMS | (reported) | %.4g px | %s | |\n", mr.v, mr.who);
	row(f, failed, size, &nfail, "inverse response RMS, DN 5-95 %", &rr, 0.01, scale, "%", 100);
	row(f, failed, size, &nfail, "inverse response max, DN 5-95 %", &rm, 0.03, scale, "%", 100);
	row(f, failed, size, &nfail, "system gain", &kg, 0.03, scale, "%", 100);
	row(f, failed, size, &nfail, "read noise", &rn, 0.05, scale, "%", 100);
	/* the radiance scale of the merge: no target in issue 15's table */
	if (f && se.seen)
		fprintf(f, "| sensitivity (e_per_radiance_ms) | (reported) | %.4g %% | %s | |\n", 100 * se.v,
			se.who);
	row(f, failed, size, &nfail, "light direction from the object centre", &ld, 0.25, scale, "deg", 1);
	row(f, failed, size, &nfail, "light position", &lp, 25, scale, "mm", 1);
	return nfail;
}
