/*
 * test_calplan — a calibration plan's "calibration" section expanded into
 * steps (daemon/seq_calplan.h): the demo plan's counts per step kind against
 * what its sections say (the Gray-code frames from calib_graycode.h's plan for
 * the rig's monitors, the ramp stack, the flat-field pairs, the board steps
 * within max_step_deg),
 * and bad sections named by where they are.
 */
#include <stdio.h>
#include <string.h>

#include "daemon/seq_calplan.h"
#include "lib/rig.h"
#include "tests/unit/check.h"

static struct rig g_rig;
static struct calplan g_cp;

static void count(const struct calplan *cp, size_t n[CALSTEP_FLAT + 1])
{
	memset(n, 0, sizeof(size_t) * (CALSTEP_FLAT + 1));
	for (size_t i = 0; i < cp->n; i++)
		n[cp->step[i].kind]++;
}

static void test_demo_plan(void)
{
	struct vt_err err = { "" };
	struct graycode_seq back, bottom;
	size_t n[CALSTEP_FLAT + 1];

	CHECK_OK(seq_calplan_load("etc/plans/demo-calibration.json", &g_rig, &g_cp, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	CHECK(g_cp.enabled && g_cp.gray && g_cp.ramp);
	count(&g_cp, n);
	CHECK(n[CALSTEP_WEDGE] == g_cp.n_tilts && n[CALSTEP_CLEAR] == 1);
	CHECK(n[CALSTEP_PIN] == g_cp.pin_shots);
	CHECK_OK(graycode_plan(g_rig.mon[RIG_BACK].width_px, g_rig.mon[RIG_BACK].height_px, 32, 8, &back, &err));
	CHECK_OK(graycode_plan(g_rig.mon[RIG_BOTTOM].width_px, g_rig.mon[RIG_BOTTOM].height_px, 32, 8, &bottom,
			       &err));
	/* the back monitor at turntable 0, the bottom one at each of the 4 angles */
	CHECK(n[CALSTEP_GRAY] == back.n_frames + 4 * bottom.n_frames);
	CHECK(n[CALSTEP_RAMP] == 17);
	printf("  demo-calibration: %zu steps: %zu operator, %zu board, %zu pin, %zu Gray-code "
	       "frames (%zu back + 4 x %zu bottom), %zu ramp exposures\n",
	       g_cp.n, n[CALSTEP_WEDGE] + n[CALSTEP_CLEAR], n[CALSTEP_BOARD], n[CALSTEP_PIN],
	       n[CALSTEP_GRAY], back.n_frames, bottom.n_frames, n[CALSTEP_RAMP]);
	/* the order the operator meets them: the empty-rig shots after the clear step */
	size_t clear = 0;
	for (size_t i = 0; i < g_cp.n; i++)
		if (g_cp.step[i].kind == CALSTEP_CLEAR)
			clear = i;
	for (size_t i = 0; i < clear; i++)
		CHECK(g_cp.step[i].kind != CALSTEP_GRAY && g_cp.step[i].kind != CALSTEP_RAMP &&
		      g_cp.step[i].kind != CALSTEP_FLAT);
}

/* A small plan with `section` added to its calibration section, loaded into g_cp. */
static int load_small(const char *name, const char *section, struct vt_err *err)
{
	char dir[512], path[600];
	FILE *f;

	snprintf(dir, sizeof(dir), "%s", check_tmpdir());
	snprintf(path, sizeof(path), "%s/%s.json", dir, name);
	f = fopen(path, "w");
	CHECK(f != NULL);
	if (!f)
		return -1;
	fprintf(f,
		"{\"format\": \"vitrine-scan-plan\", \"version\": 1, \"name\": \"x\",\n"
		" \"calibration\": {\"cameras\": [0],\n"
		"  \"board\": {\"squares_x\": 7, \"squares_y\": 5, \"square_mm\": 50, \"marker_mm\": 36,\n"
		"            \"dictionary\": 1, \"tilts_deg\": [45], \"steps\": 4, \"exposure_us\": 1000},\n"
		"  \"pin\": {\"squares_x\": 7, \"squares_y\": 5, \"square_px\": 40, \"marker_px\": 30,\n"
		"          \"dictionary\": 0, \"shots\": 2, \"exposure_us\": 1000}%s}}\n",
		section);
	fclose(f);
	return seq_calplan_load(path, &g_rig, &g_cp, err);
}

static void expect_error(const char *name, const char *section, const char *want)
{
	struct vt_err err = { "" };

	CHECK(load_small(name, section, &err) != 0);
	CHECK(strstr(err.msg, want) != NULL);
	printf("  %s: %s\n", name, err.msg);
}

/* The flat-field pairs: frame a then b of each exposure, last, after the ramps. */
static void test_flat_pairs(void)
{
	struct vt_err err = { "" };
	size_t n[CALSTEP_FLAT + 1], j = 0, first = 0;

	CHECK_OK(load_small("flat", ", \"response\": {\"exposures\": 5}, \"flat\": {\"pairs\": 7}", &err));
	CHECK(g_cp.flat && g_cp.flat_pairs == 7);
	count(&g_cp, n);
	CHECK(n[CALSTEP_FLAT] == 2 * 7 && n[CALSTEP_RAMP] == 5);
	for (size_t i = 0; i < g_cp.n; i++)
		if (g_cp.step[i].kind == CALSTEP_FLAT) {
			if (!j)
				first = i;
			CHECK(g_cp.step[i].k == (int)(j / 2) && g_cp.step[i].a == (int)(j % 2));
			CHECK(g_cp.step[i].tt_deg == 0);
			j++;
		}
	CHECK(first + 2 * 7 == g_cp.n && g_cp.step[first - 1].kind == CALSTEP_RAMP);
	printf("  flat: %zu steps, the 14 flat frames last (from step %zu)\n", g_cp.n, first);
}

static void test_bad_sections(void)
{
	expect_error("gray_period", ", \"graycode\": {\"period_px\": 2, \"steps\": 8, \"exposure_us\": 1, "
				    "\"bottom_angles\": 1}", "graycode");
	expect_error("gray_key", ", \"graycode\": {\"period_px\": 32, \"steps\": 8, \"exposure_us\": 1, "
				 "\"bottom_angles\": 1, \"period\": 3}", "period");
	expect_error("ramp_count", ", \"response\": {\"exposures\": 1}", "response");
	expect_error("flat_pairs", ", \"flat\": {\"pairs\": 2}", "flat.pairs");
	expect_error("flat_key", ", \"flat\": {\"pairs\": 9, \"exposure_us\": 3}", "exposure_us");
	expect_error("flat_type", ", \"flat\": [9]", "flat: not an object");
	/* the mirror ball is not a plan step yet (README): named, not ignored */
	expect_error("ball_not_yet", ", \"ball\": {}", "ball: not a calibration plan step yet");
}

int main(int argc, char **argv)
{
	struct vt_err err = { "" };

	check_init(argc, argv);
	if (rig_load("etc/rig-sim.json", &g_rig, &err)) {
		printf("FAIL test_calplan/setup: %s\n", err.msg);
		return 1;
	}
	RUN(test_demo_plan);
	RUN(test_flat_pairs);
	RUN(test_bad_sections);
	return check_total_failed_;
}
