/*
 * Unit tests of the bottom monitor's environment mattes, end to end below the
 * renderer: a plan with "monitors" (lib/plan.h) enumerates sweeps on both
 * monitors; a synthetic capture set of those steps, whose pixels see one
 * known Gaussian on the back monitor and another on the bottom monitor (each
 * sweep image is the shown stripe, rendered by lib/pattern as the rig shows
 * it, weighted by the lobe's exact mass per monitor pixel), is fitted per
 * monitor (workers/em_run.h em_run_monitor) and by the envmatte job stage
 * into envmatte.exr and envmatte-bottom.exr (workers/fitio.h).
 */
#include "tests/unit/check.h"

#include <math.h>
#include <sys/stat.h>

#include "lib/capture_set.h"
#include "lib/exrio.h"
#include "lib/pattern.h"
#include "lib/plan.h"
#include "lib/rig.h"
#include "workers/em_run.h"
#include "workers/fitio.h"
#include "workers/job.h"

/* two monitors of different sizes, so that a sweep's offsets and the lobe bounds must use the right one */
static const size_t MON_W[2] = { 480, 320 }, MON_H[2] = { 270, 180 };

struct alobe {
	double a[3], u, v, su, sv; /* axis-aligned */
};

/* the back monitor's lobe and the bottom monitor's */
static const struct alobe LOBE[2] = {
	{ { 0.30, 0.25, 0.20 }, 201.3, 90.6, 2.5, 1.5 },
	{ { 0.50, 0.45, 0.40 }, 101.7, 120.2, 3.0, 2.0 },
};

static double phi(double z)
{
	return 0.5 * erfc(-z * M_SQRT1_2);
}

/* sum over monitor pixels of the lobe's mass times what the pixel shows (channel c) */
static double response(const struct alobe *l, const struct vt_image *shown, int c)
{
	double y = 0;
	for (size_t j = 0; j < shown->height; j++) {
		double mv = phi((double)(j + 1 - l->v) / l->sv) - phi(((double)j - l->v) / l->sv);
		if (mv < 1e-12)
			continue;
		for (size_t i = 0; i < shown->width; i++) {
			double mu = phi((double)(i + 1 - l->u) / l->su) - phi(((double)i - l->u) / l->su);
			if (mu >= 1e-12)
				y += mu * mv * img_px(shown, i, j)[c];
		}
	}
	return l->a[c] * y;
}

static const char *PLAN =
	"{\"format\": \"vitrine-scan-plan\", \"version\": 1, \"name\": \"bottom\","
	" \"turntable\": {\"positions\": 1, \"step_deg\": 90},"
	" \"exposure\": {\"bracket_us\": [8000]},"
	" \"envmatte\": {\"cameras\": [0, 4], \"monitors\": {\"back\": [0, 4], \"bottom\": [4]},"
	"   \"black\": true,"
	"   \"sweeps\": [{\"name\": \"h\", \"direction\": [1, 0], \"count\": 24, \"sigma_px\": 10},"
	"                {\"name\": \"v\", \"direction\": [0, 1], \"count\": 16, \"sigma_px\": 10},"
	"                {\"name\": \"d\", \"direction\": [0.70710678118654752, 0.70710678118654752],"
	"                 \"count\": 30, \"sigma_px\": 10}]}}";

/* The capture set of camera 4 of PLAN on disk in dir: 8x8 pixels that all see LOBE[0] and LOBE[1]. */
static int write_set(const char *dir, bool with_back, struct vt_err *err)
{
	struct plan p;
	struct capture_set cs;
	json_error_t je;
	json_t *doc = json_loads(PLAN, 0, &je);
	int rc;

	memset(&cs, 0, sizeof(cs));
	if (!doc)
		return -1;
	rc = plan_parse(doc, "PLAN", &p, err);
	json_decref(doc);
	if (rc)
		return rc;
	snprintf(cs.dir, sizeof(cs.dir), "%s", dir);
	cs.camera = 4;
	cs.width = cs.height = 8;
	cs.n_monitors = 2;
	for (int m = 0; m < 2; m++) {
		snprintf(cs.monitor[m].name, sizeof(cs.monitor[m].name), "%s", m ? "bottom" : "back");
		cs.monitor[m].width_px = MON_W[m];
		cs.monitor[m].height_px = MON_H[m];
	}
	struct exrio_write_opts wo = { .tiled = true, .tile_w = 8, .tile_h = 8, .half = false,
				       .compression = EXRIO_ZIP };
	for (uint64_t id = 0; id < plan_total_steps(&p) && !rc; id++) {
		struct plan_step st;
		struct vt_image shown[2] = { { 0 } }, img = { 0 };
		char path[1200];
		if ((rc = plan_step(&p, id, MON_W[0], MON_H[0], MON_W[1], MON_H[1], &st)))
			break;
		if (!plan_step_has_camera(&p, &st, 4) ||
		    (!with_back && st.image.kind == CS_SWEEP && st.image.monitor != RIG_BOTTOM))
			continue;
		if ((rc = pat_render(&st.back, MON_W[0], MON_H[0], &shown[0], err)) ||
		    (rc = pat_render(&st.bottom, MON_W[1], MON_H[1], &shown[1], err)) ||
		    (rc = img_alloc(&img, 8, 8, 3, err)))
			goto next;
		for (int c = 0; c < 3; c++) {
			double y = response(&LOBE[0], &shown[0], c) + response(&LOBE[1], &shown[1], c);
			for (size_t q = 0; q < 64; q++)
				img.data[3 * q + (size_t)c] = (float)y;
		}
		snprintf(path, sizeof(path), "%s/%s", dir, st.image.file);
		if (!(rc = exrio_write_rgb(path, &img, &wo, err)))
			rc = cs_add(&cs, &st.image);
next:
		img_free(&shown[0]);
		img_free(&shown[1]);
		img_free(&img);
	}
	if (!rc)
		rc = cs_save(&cs, err);
	cs_free(&cs);
	return rc;
}

static void check_lobe(const struct em_fit *f, const struct alobe *l)
{
	CHECK(f->count >= 1);
	if (f->count < 1)
		return;
	CHECK_NEAR(f->lobe[0].u, l->u, 0.1);
	CHECK_NEAR(f->lobe[0].v, l->v, 0.1);
	for (int c = 0; c < 3; c++)
		CHECK_NEAR(f->lobe[0].a[c], l->a[c], 0.02 * l->a[c]);
}

/* The plan's steps: back sweeps on cameras 0 and 4, then bottom sweeps on camera 4 only. */
static void test_plan_steps(void)
{
	struct plan p;
	struct vt_err err = { "" };
	json_error_t je;
	json_t *doc = json_loads(PLAN, 0, &je);
	CHECK(doc != NULL);
	CHECK_OK(plan_parse(doc, "PLAN", &p, &err));
	json_decref(doc);
	CHECK(p.steps_per_position == 1 + 70 + 70);
	CHECK(plan_total_images(&p) == 2 * 1 + 70 * 2 + 70 * 1);
	size_t n_bottom = 0;
	for (uint64_t id = 0; id < plan_total_steps(&p); id++) {
		struct plan_step st;
		CHECK_OK(plan_step(&p, id, MON_W[0], MON_H[0], MON_W[1], MON_H[1], &st));
		if (st.image.kind != CS_SWEEP || st.image.monitor != RIG_BOTTOM)
			continue;
		n_bottom++;
		CHECK(st.back.kind == PAT_BLACK && st.bottom.kind == PAT_SWEEP);
		CHECK(!strncmp(st.image.file, "bottom-sweep-", 13));
		CHECK(plan_step_has_camera(&p, &st, 4) && !plan_step_has_camera(&p, &st, 0));
		CHECK(st.n_cameras == 1 && st.camera[0] == 4);
	}
	CHECK(n_bottom == 70);
	/* the first bottom "h" stripe is spread over the bottom monitor's width */
	struct plan_step st;
	CHECK_OK(plan_step(&p, 1 + 70, MON_W[0], MON_H[0], MON_W[1], MON_H[1], &st));
	CHECK(!strcmp(st.stem, "bottom-sweep-h-000"));
	CHECK_NEAR(st.bottom.offset_px, (double)MON_W[1] / 48, 1e-9);
}

/* Each monitor's fit finds its own lobe; the other monitor's light does not leak in. */
static void test_fit_per_monitor(void)
{
	struct vt_err err = { "" };
	const char *dir = check_tmpdir();
	struct capture_set cs;
	CHECK_OK(write_set(dir, true, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	CHECK_OK(cs_load(dir, &cs, &err));
	CHECK(em_count_sweeps(&cs, RIG_BACK) == 70 && em_count_sweeps(&cs, RIG_BOTTOM) == 70);
	for (int m = 0; m < 2; m++) {
		struct vt_image res = { 0 }, blocks = { 0 };
		struct em_stats st;
		struct em_fit f;
		CHECK_OK(em_run_monitor(&cs, m, NULL, NULL, &res, &blocks, &st, &err));
		if (!res.data)
			continue;
		CHECK(st.n_sweeps == 70 && st.n_object == 64);
		em_unpack(img_px(&res, 2, 5), &f);
		check_lobe(&f, &LOBE[m]);
		img_free(&res);
		img_free(&blocks);
	}
	cs_free(&cs);
}

/* The job stage writes both mattes; a set with bottom sweeps only writes only envmatte-bottom. */
static void test_job_files(void)
{
	struct vt_err err = { "" };
	char in[1100], out[1100], path[1200];
	const char *dir = check_tmpdir();
	struct vt_image em = { 0 };
	struct fitio_em_meta meta;
	struct em_fit f;

	snprintf(in, sizeof(in), "%s/set", dir);
	snprintf(out, sizeof(out), "%s/fit", dir);
	CHECK_OK(mkdir(in, 0755));
	CHECK_OK(write_set(in, false, &err));
	CHECK_OK(job_run("envmatte", in, out, 1, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	snprintf(path, sizeof(path), "%s/envmatte.exr", out);
	CHECK(access(path, F_OK) != 0);
	CHECK_OK(fitio_read_envmatte_as(out, "envmatte-bottom", &em, &meta, &err));
	CHECK(meta.mon_w == MON_W[1] && meta.mon_h == MON_H[1]);
	if (em.data) {
		em_unpack(img_px(&em, 7, 7), &f);
		check_lobe(&f, &LOBE[1]);
	}
	img_free(&em);
	/* the back monitor's fit of a set without back sweeps says so */
	struct capture_set cs;
	struct vt_image res = { 0 }, blocks = { 0 };
	CHECK_OK(cs_load(in, &cs, &err));
	err.msg[0] = 0;
	CHECK(em_run(&cs, NULL, NULL, &res, &blocks, NULL, &err) == -VT_EMISSING);
	CHECK(strstr(err.msg, "no sweep on the back monitor") != NULL);
	/* bottom sweeps with no bottom monitor in the set: a clear error, not a fit in the wrong frame */
	cs.n_monitors = 1;
	cs.monitor[1].width_px = cs.monitor[1].height_px = 0;
	CHECK(em_run_monitor(&cs, RIG_BOTTOM, NULL, NULL, &res, &blocks, NULL, &err) == -VT_EFORMAT);
	CHECK(em_run_monitor(&cs, 7, NULL, NULL, &res, &blocks, NULL, &err) == -VT_ERANGE);
	cs_free(&cs);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_plan_steps);
	RUN(test_fit_per_monitor);
	RUN(test_job_files);
	return check_done();
}
