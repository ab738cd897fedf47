/*
 * test_calplan — a calibration plan's "calibration" section expanded into
 * steps (daemon/seq_calplan.h): the demo plan's counts per step kind (with its
 * flat-field pairs and mirror ball) against
 * what its sections say (the Gray-code frames from calib_graycode.h's plan for
 * the rig's monitors, the ramp stack, the flat-field pairs, the board steps
 * within max_step_deg), the mirror ball's places and captures,
 * and bad sections named by where they are (too few ball places, or too close).
 */
#include <stdio.h>
#include <string.h>

#include "daemon/seq_calplan.h"
#include "lib/rig.h"
#include "tests/unit/check.h"

static struct rig g_rig;
static struct calplan g_cp;

static void count(const struct calplan *cp, size_t n[CALSTEP_BALL + 1])
{
	memset(n, 0, sizeof(size_t) * (CALSTEP_BALL + 1));
	for (size_t i = 0; i < cp->n; i++)
		n[cp->step[i].kind]++;
}

static void test_demo_plan(void)
{
	struct vt_err err = { "" };
	struct graycode_seq back, bottom;
	size_t n[CALSTEP_BALL + 1];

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
	/* 18 flat-field pairs; the ball at 4 places x 11 arc angles x each light alone */
	CHECK(g_cp.flat && n[CALSTEP_FLAT] == 2 * 18);
	CHECK(g_cp.ball && n[CALSTEP_BALLPOS] == 4 && n[CALSTEP_BALL] == 4 * 11 * g_rig.n_lights);
	printf("  demo-calibration: %zu steps: %zu operator, %zu board, %zu mirror ball, %zu pin, "
	       "%zu Gray-code frames (%zu back + 4 x %zu bottom), %zu ramp exposures, %zu flat "
	       "frames\n",
	       g_cp.n, n[CALSTEP_WEDGE] + n[CALSTEP_CLEAR] + n[CALSTEP_BALLPOS], n[CALSTEP_BOARD],
	       n[CALSTEP_BALL], n[CALSTEP_PIN], n[CALSTEP_GRAY], back.n_frames, bottom.n_frames,
	       n[CALSTEP_RAMP], n[CALSTEP_FLAT]);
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
	size_t n[CALSTEP_BALL + 1], j = 0, first = 0;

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
	/* the mirror ball: too few places, or places too close together, are plan errors
	 * naming the numbers (the light fit needs >= 4 places, >= 0.3 m apart in total) */
	expect_error("ball_few", ", \"ball\": {\"radius_mm\": 40, \"places_mm\": [[150, 0], [0, 150], "
				 "[-150, 0]], \"arcs_deg\": [0], \"exposure_us\": 10}",
		     "ball.places_mm: 3 mirror-ball places; the light fit needs 4 to 32");
	expect_error("ball_close", ", \"ball\": {\"radius_mm\": 40, \"places_mm\": [[50, 0], [0, 50], "
				   "[-50, 0], [0, -50]], \"arcs_deg\": [0], \"exposure_us\": 10}",
		     "are 212 mm apart in total (each to the next); the light fit needs at least 300 mm");
	expect_error("ball_place", ", \"ball\": {\"radius_mm\": 40, \"places_mm\": [[150, 0], [0, 150], "
				   "[-150], [0, -150]], \"arcs_deg\": [0], \"exposure_us\": 10}",
		     "ball.places_mm[2]: not [x, y] mm");
	expect_error("ball_arcs", ", \"ball\": {\"radius_mm\": 40, \"places_mm\": [[150, 0], [0, 150], "
				  "[-150, 0], [0, -150]], \"arcs_deg\": [], \"exposure_us\": 10}",
		     "ball.arcs_deg: 1 to 64");
	expect_error("ball_key", ", \"ball\": {\"radius_mm\": 40, \"places_mm\": [[150, 0], [0, 150], "
				 "[-150, 0], [0, -150]], \"arcs_deg\": [0], \"exposure_us\": 10, \"arcs\": 3}",
		     "ball.arcs: unknown field");
	expect_error("ball_radius", ", \"ball\": {\"places_mm\": [], \"arcs_deg\": [0], \"exposure_us\": 10}",
		     "ball.radius_mm: missing");
}

/* The mirror ball: per place its operator step then arc x light captures (the arc
 * backwards at odd places), before "clear". */
static void test_ball(void)
{
	struct vt_err err = { "" };
	size_t n[CALSTEP_BALL + 1], nl = g_rig.n_lights, clear = 0, pin = 0, last_ball = 0;

	CHECK_OK(load_small("ball", ", \"ball\": {\"radius_mm\": 40, \"places_mm\": [[150, 0], [0, 150], "
				    "[-150, 0], [0, -150]], \"arcs_deg\": [0, 120, 240], \"exposure_us\": 10}",
			    &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	CHECK(g_cp.ball && g_cp.n_places == 4 && g_cp.n_arcs == 3 && g_cp.ball_r == 40);
	count(&g_cp, n);
	CHECK(n[CALSTEP_BALLPOS] == 4 && n[CALSTEP_BALL] == 4 * 3 * nl);
	for (size_t i = 0, j = 0; i < g_cp.n; i++) {
		const struct calstep *st = &g_cp.step[i];
		if (st->kind == CALSTEP_CLEAR)
			clear = i;
		if (st->kind == CALSTEP_PIN && !pin)
			pin = i;
		if (st->kind == CALSTEP_BALLPOS) /* each place's step, then its captures */
			CHECK(st->k == (int)(j / (3 * nl)) && g_cp.step[i + 1].kind == CALSTEP_BALL);
		if (st->kind == CALSTEP_BALL) {
			int arc = (int)(j / nl % 3), place = (int)(j / (3 * nl));
			CHECK(st->k == place && st->a == (place % 2 ? 2 - arc : arc) &&
			      st->mon == (int)(j % nl) && st->tt_deg == 0);
			last_ball = i;
			j++;
		}
	}
	CHECK(g_cp.step[0].kind == CALSTEP_WEDGE && last_ball + 1 == clear && clear < pin);
	CHECK(g_cp.place[2][0] == -150 && g_cp.place[2][1] == 0 && g_cp.arc_deg[1] == 120);
	printf("  ball: %zu steps: 4 places x (1 operator + 3 arcs x %zu lights), then clear (step %zu)\n",
	       g_cp.n, nl, clear);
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
	RUN(test_ball);
	return check_total_failed_;
}
