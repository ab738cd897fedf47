/* workers/calib_cameras + calib_ba + calib_rig: the geometric camera calibration.
 * Synthetic corners (exact projections through the true rig + 0.05 px noise)
 * give known answers, including the degenerate cases; a reduced rendered
 * session from two seeded nominal rigs must meet issue 15's targets. */
#include "tests/unit/check.h"

#include "lib/rig.h"
#include "lib/rng.h"
#include "tests/sim/calib_scene.h"
#include "tests/sim/calib_shoot.h"
#include "tests/sim/nominal_rig.h"
#include "workers/calib_cameras.h"
#include "workers/calib_rig.h"

#define DEGR (VT_PI / 180)

struct views {
	struct calib_view *v;
	size_t n, cap;
};

static struct calib_view *view_new(struct views *s)
{
	if (s->n == s->cap) {
		s->cap = s->cap ? 2 * s->cap : 64;
		s->v = realloc(s->v, s->cap * sizeof(*s->v));
	}
	memset(&s->v[s->n], 0, sizeof(s->v[0]));
	return &s->v[s->n++];
}

/* Project board points (lab positions pos[id]) into camera c; keep the visible ones. */
static void add_view(struct views *s, const struct rig_camera *cam, int c, int tilt, double tt,
		     struct vec3 (*pos)(void *, int), void *ctx, size_t n_corners, struct vec3 normal,
		     struct rng *r, double noise_px)
{
	struct calib_view *v = view_new(s);
	v->cam = c;
	v->tilt = tilt;
	v->tt_deg = tt;
	for (size_t id = 0; id < n_corners; id++) {
		struct vec3 p = pos(ctx, (int)id);
		double px, py;
		if (v3_dot(normal, v3_sub(cam->center, p)) <= 0) /* the back of the board */
			continue;
		if (!rig_camera_project(cam, p, &px, &py) || px < 8 || py < 8 ||
		    px > (double)cam->width - 8 || py > (double)cam->height - 8)
			continue;
		v->c.id[v->c.n] = (int)id;
		v->c.px[v->c.n] = px + noise_px * rng_normal(r);
		v->c.py[v->c.n] = py + noise_px * rng_normal(r);
		v->c.n++;
	}
}

struct board_ctx {
	const struct rig *truth;
	const struct calib_shoot_opts *o;
	int tilt;
	double tt;
	struct calib_scene *flat; /* non-NULL: this pose instead of the wedge */
};

static struct vec3 board_pos(void *vc, int id)
{
	struct board_ctx *b = vc;
	if (b->flat) {
		struct mat3 rz = m3_rot_z(b->tt * DEGR);
		return m3_apply(&rz, calib_scene_corner(b->flat, id));
	}
	return calib_shoot_true_corner(b->truth, b->o, b->tilt, b->tt, id);
}

struct pin_ctx {
	const struct rig *truth;
	const struct calib_cameras_setup *setup;
	double tt;
};

static struct vec3 pin_pos(void *vc, int id)
{
	struct pin_ctx *p = vc;
	const struct rig_monitor *m = &p->truth->mon[RIG_BOTTOM];
	struct vec3 o, u, v;
	double x, y;
	calib_board_corner(&p->setup->pin, id, &x, &y);
	rig_monitor_frame(m, p->tt, &o, &u, &v);
	return v3_add(o, v3_add(v3_scale(u, m->pitch_mm * (p->setup->pin_u0 + x)),
				v3_scale(v, m->pitch_mm * (p->setup->pin_v0 + y))));
}

/* The wedge session's corners, exactly projected, plus noise. skip_cam: -1 or a camera left out. */
static void synth(const struct rig *truth, const struct calib_shoot_opts *o,
		  const struct calib_cameras_setup *setup, int skip_cam, struct calib_scene *flat,
		  struct views *s)
{
	struct rng r;
	rng_seed(&r, 1);
	for (size_t c = 0; c < truth->n_cameras; c++) {
		if ((int)c == skip_cam)
			continue;
		const struct rig_camera *cam = &truth->cam[c];
		for (size_t t = 0; t < o->n_tilts; t++)
			for (size_t k = 0; k < o->steps; k++) {
				double tt = 360.0 * (double)k / (double)o->steps;
				struct board_ctx b = { truth, o, (int)t, tt, flat };
				struct vec3 p0 = board_pos(&b, 0), p1 = board_pos(&b, 1),
					    p2 = board_pos(&b, setup->board.squares_x - 1);
				/* the printed face's normal points against the board's z */
				struct vec3 n = v3_neg(v3_cross(v3_sub(p1, p0), v3_sub(p2, p0)));
				add_view(s, cam, (int)c, (int)t, tt, board_pos, &b,
					 calib_board_n_corners(&setup->board), n, &r, 0.05);
			}
		for (size_t k = 0; k < o->pin_shots; k++) {
			struct pin_ctx p = { truth, setup, 360.0 * (double)k / (double)o->pin_shots };
			add_view(s, cam, (int)c, -1, p.tt, pin_pos, &p,
				 calib_board_n_corners(&setup->pin), v3(0, 0, 1), &r, 0.05);
		}
	}
}

static void test_rig_roundtrip(void)
{
	struct rig a, b;
	struct vt_err err = { "" };
	char path[512];
	double sd[3] = { 0.1, 0.2, 0.3 };
	CHECK_OK(rig_load("etc/rig-sim.json", &a, &err));
	json_t *doc = calib_rig_json(&a);
	CHECK_OK(calib_rig_uncertainty(doc, "cameras", 2, "center_mm", sd, 3, &err));
	CHECK(calib_rig_uncertainty(doc, "cameras", 99, "fx", sd, 1, &err) == -VT_ERANGE);
	CHECK_OK(calib_rig_note(doc, "cameras", "rms_px", json_real(0.05), &err));
	snprintf(path, sizeof(path), "%s/rig.json", check_tmpdir());
	CHECK_OK(calib_rig_write(doc, path, &err));
	json_decref(doc);
	CHECK_OK(rig_load(path, &b, &err));
	for (size_t c = 0; c < a.n_cameras; c++) {
		CHECK(a.cam[c].fx == b.cam[c].fx && a.cam[c].dist[0] == b.cam[c].dist[0]);
		CHECK(v3_len(v3_sub(a.cam[c].center, b.cam[c].center)) == 0);
		for (int i = 0; i < 3; i++)
			for (int j = 0; j < 3; j++)
				CHECK(a.cam[c].R.m[i][j] == b.cam[c].R.m[i][j]);
	}
	CHECK(a.mon[RIG_BOTTOM].pitch_mm == b.mon[RIG_BOTTOM].pitch_mm);
	CHECK(a.light[3].elevation_deg == b.light[3].elevation_deg);
}

static void test_nominal_bounds(void)
{
	struct rig t, n, n2;
	CHECK_OK(rig_load("etc/rig-sim.json", &t, NULL));
	for (uint64_t seed = 1; seed <= 20; seed++) {
		nominal_rig_make(&t, seed, &n);
		nominal_rig_make(&t, seed + 1000, &n2);
		CHECK(n.cam[0].center.x != n2.cam[0].center.x);
		for (size_t c = 0; c < t.n_cameras; c++) {
			struct calib_cam_error e;
			calib_cam_compare(&n.cam[c], &t.cam[c], &e);
			CHECK(e.center_mm <= NOMINAL_CENTER_MM + 1e-9);
			CHECK(e.rot_deg <= NOMINAL_ROT_DEG + 1e-9);
			CHECK(e.focal_rel <= NOMINAL_FOCAL_REL + 1e-12);
			CHECK(n.cam[c].dist[0] == 0 && n.cam[c].dist[1] == 0);
			CHECK(!strcmp(n.cam[c].response.kind, "gamma") && n.cam[c].response.gamma == 2.2);
		}
		for (int m = 0; m < 2; m++) {
			CHECK(v3_len(v3_sub(n.mon[m].origin, t.mon[m].origin)) <= NOMINAL_MONITOR_MM + 1e-9);
			CHECK(acos(fmin(1, v3_dot(n.mon[m].u_axis, t.mon[m].u_axis))) <=
			      NOMINAL_MONITOR_DEG * DEGR + 1e-9);
			CHECK(fabs(n.mon[m].pitch_mm / t.mon[m].pitch_mm - 1) <= NOMINAL_PITCH_REL + 1e-12);
		}
		for (size_t l = 0; l < t.n_lights; l++)
			CHECK(v3_len(v3_sub(rig_light_position(&n, l, 0), rig_light_position(&t, l, 0))) <=
			      NOMINAL_LIGHT_MM + 1e-6);
	}
	/* the checked-in nominal rig is seed 1 */
	struct rig f;
	CHECK_OK(rig_load("etc/rig-nominal.json", &f, NULL));
	nominal_rig_make(&t, 1, &n);
	CHECK_NEAR(f.cam[3].center.y, n.cam[3].center.y, 1e-9);
	CHECK_NEAR(f.cam[3].fx, n.cam[3].fx, 1e-9);
}

static int solve_synth(const struct rig *truth, uint64_t nominal_seed, int skip_cam,
		       struct calib_scene *flat, struct calib_cameras_result *res, struct vt_err *err)
{
	struct calib_shoot_opts o;
	struct calib_cameras_setup setup;
	struct views s = { 0 };
	struct rig nom;
	calib_shoot_default(&o);
	if (calib_shoot_setup(truth, &o, &setup, err))
		return -1;
	synth(truth, &o, &setup, skip_cam, flat, &s);
	nominal_rig_make(truth, nominal_seed, &nom);
	int rc = calib_cameras_solve(&nom, &setup, s.v, s.n, res, err);
	free(s.v);
	return rc;
}

/* Exact corners + 0.05 px noise: every target met, the uncertainties honest. */
static void test_synthetic_known_answer(void)
{
	struct rig truth;
	struct vt_err err = { "" };
	struct calib_cameras_result *res = calloc(1, sizeof(*res));
	char failed[4096];
	CHECK_OK(rig_load("etc/rig-sim.json", &truth, NULL));
	CHECK_OK(solve_synth(&truth, 5, -1, NULL, res, &err));
	if (err.msg[0])
		printf("  %s\n", err.msg);
	int nf = calib_shoot_judge(&truth, res, -1, stdout, failed, sizeof(failed));
	CHECK(nf == 0);
	if (nf)
		printf("  out of target: %s\n", failed);
	CHECK_NEAR(res->sigma_px, 0.05, 0.005); /* the noise we put in */
	for (size_t c = 0; c < truth.n_cameras; c++)
		printf("  %s: views %zu (oblique %zu) pin %zu, sd cx %.3f cy %.3f px, sd rot %.4f %.4f %.4f deg; cx err %.3f cy err %.3f\n",
		       truth.cam[c].serial, res->views_used[c], res->views_oblique[c], res->pin_views_used[c],
		       res->cam[c].sd_intr[2], res->cam[c].sd_intr[3], res->cam[c].sd_rot_deg[0],
		       res->cam[c].sd_rot_deg[1], res->cam[c].sd_rot_deg[2],
		       res->rig.cam[c].cx - truth.cam[c].cx, res->rig.cam[c].cy - truth.cam[c].cy);
	/* errors within 4 of their own standard deviations */
	for (size_t c = 0; c < truth.n_cameras; c++) {
		CHECK(fabs(res->rig.cam[c].fx - truth.cam[c].fx) <= 4 * res->cam[c].sd_intr[0] + 1e-9);
		CHECK(fabs(res->rig.cam[c].center.y - truth.cam[c].center.y) <=
		      4 * res->cam[c].sd_center[1] + 1e-9);
		CHECK(res->cam[c].sd_intr[8] == 0); /* k3 held */
	}
	json_t *doc = calib_cameras_rig_json(res);
	json_t *u = json_object_get(json_array_get(json_object_get(doc, "cameras"), 1), "uncertainty");
	CHECK(json_is_real(json_object_get(u, "fx")) && json_array_size(json_object_get(u, "center_mm")) == 3);
	json_decref(doc);
	free(res);
}

/* The board lying flat: every pose in one plane, the focal length unobservable. */
static void test_degenerate_coplanar(void)
{
	struct rig truth;
	struct vt_err err = { "" };
	struct calib_scene flat;
	struct calib_cameras_result *res = calloc(1, sizeof(*res));
	CHECK_OK(rig_load("etc/rig-sim.json", &truth, NULL));
	calib_scene_default(&flat);
	flat.wedge_deg = 1e-3; /* face up: all turntable steps keep it in the plane z = 10 */
	flat.center_mm = v3(0, 0, 10);
	CHECK_OK(calib_scene_pose(&flat, &err));
	int rc = solve_synth(&truth, 5, -1, &flat, res, &err);
	CHECK(rc == -VT_ENUMERIC);
	CHECK(strstr(err.msg, "coplanar") != NULL);
	printf("  %s\n", err.msg);
	free(res);
}

/* A camera that never sees the board is named, never left at its nominal values. */
static void test_degenerate_blind_camera(void)
{
	struct rig truth;
	struct vt_err err = { "" };
	struct calib_cameras_result *res = calloc(1, sizeof(*res));
	CHECK_OK(rig_load("etc/rig-sim.json", &truth, NULL));
	int rc = solve_synth(&truth, 5, 3, NULL, res, &err);
	CHECK(rc == -VT_ENUMERIC);
	CHECK(strstr(err.msg, "VT-GV03") && strstr(err.msg, "never saw the board"));
	printf("  %s\n", err.msg);
	free(res);
}

/* A board seen edge-on: nothing is detected in the rendered frame, and exact
 * edge-on corners handed to the solver are left out as too oblique. */
static void test_degenerate_edge_on(void)
{
	struct rig truth;
	struct vt_err err = { "" };
	struct calib_scene s;
	struct calib_lens lens = { 0 };
	struct vt_image dn = { 0 };
	struct calib_corners *c = calloc(1, sizeof(*c));
	CHECK_OK(rig_load("etc/rig-sim.json", &truth, NULL));
	calib_scene_default(&s);
	s.wedge_deg = 90; /* vertical, facing -y at 0: edge-on to every camera at 90 deg */
	CHECK_OK(calib_scene_setup(&s, &err));
	const struct rig_camera *cam = &truth.cam[0];
	CHECK_OK(calib_lens_prepare(cam, &lens, &err));
	CHECK_OK(calib_scene_capture(&s, &lens, 90, 2, 13, 1, 5, 0, &dn, &err));
	CHECK_OK(calib_board_detect(&s.board, &dn, 4095, 0, c, &err));
	CHECK(c->n < CALIB_MIN_CORNERS);
	printf("  edge-on frame: %zu corners, %zu markers\n", c->n, c->n_markers);
	img_free(&dn);
	calib_lens_free(&lens);
	calib_scene_free(&s);
	free(c);

	/* the solver: the synthetic session includes views within a few degrees of
	 * edge-on (steps of 15 deg at 75..105 deg); they must be dropped */
	struct calib_cameras_result *res = calloc(1, sizeof(*res));
	char failed[4096];
	CHECK_OK(solve_synth(&truth, 6, -1, NULL, res, &err));
	size_t dropped = 0;
	for (size_t k = 0; k < truth.n_cameras; k++)
		dropped += res->views_oblique[k];
	CHECK(dropped > 0);
	CHECK(calib_shoot_judge(&truth, res, -1, NULL, failed, sizeof(failed)) == 0);
	free(res);
}

/* Without the pin the frame is not fixed: a clear error, not a guess. */
static void test_degenerate_no_pin(void)
{
	struct rig truth, nom;
	struct vt_err err = { "" };
	struct calib_shoot_opts o;
	struct calib_cameras_setup setup;
	struct views s = { 0 };
	struct calib_cameras_result *res = calloc(1, sizeof(*res));
	CHECK_OK(rig_load("etc/rig-sim.json", &truth, NULL));
	calib_shoot_default(&o);
	o.pin_shots = 0;
	CHECK_OK(calib_shoot_setup(&truth, &o, &setup, &err));
	synth(&truth, &o, &setup, -1, NULL, &s);
	nominal_rig_make(&truth, 7, &nom);
	CHECK(calib_cameras_solve(&nom, &setup, s.v, s.n, res, &err) == -VT_ENUMERIC);
	CHECK(strstr(err.msg, "pin") && strstr(err.msg, "not observable"));
	free(s.v);
	free(res);
}

struct sink_ctx {
	const struct calib_cameras_setup *setup;
	struct views s;
};

static int detect_sink(void *vc, int cam, int tilt, double tt, const struct vt_image *dn,
		       double white, struct vt_err *err)
{
	struct sink_ctx *k = vc;
	struct calib_view *v = view_new(&k->s);
	v->cam = cam;
	v->tilt = tilt;
	v->tt_deg = tt;
	return calib_board_detect(tilt < 0 ? &k->setup->pin : &k->setup->board, dn, white, 0, &v->c,
				  err);
}

/* Rendered through the true cameras with noise (the steps facing the cameras
 * only: within 60 deg of 0, 4x4 rays a pixel: at 3x3, camera 0's rotation
 * missed its 0.03 deg target at 0.034 deg), solved from two seeded nominal rigs. */
static void test_end_to_end_reduced(void)
{
	struct rig truth;
	struct vt_err err = { "" };
	struct calib_shoot_opts o;
	struct calib_cameras_setup setup;
	CHECK_OK(rig_load("etc/rig-sim.json", &truth, NULL));
	calib_shoot_default(&o);
	o.max_step_deg = 60;
	o.ss = 4;
	CHECK_OK(calib_shoot_setup(&truth, &o, &setup, &err));
	struct sink_ctx k = { &setup, { 0 } };
	CHECK_OK(calib_shoot(&truth, &o, detect_sink, &k, &err));
	for (uint64_t seed = 2; seed <= 3; seed++) {
		struct rig nom;
		struct calib_cameras_result *res = calloc(1, sizeof(*res));
		char failed[4096];
		nominal_rig_make(&truth, seed, &nom);
		int rc = calib_cameras_solve(&nom, &setup, k.s.v, k.s.n, res, &err);
		CHECK_OK(rc);
		if (rc)
			printf("  nominal seed %llu: %s\n", (unsigned long long)seed, err.msg);
		printf("  nominal seed %llu: %zu images, RMS %.4f px\n", (unsigned long long)seed, k.s.n,
		       res->rms_px);
		int nf = calib_shoot_judge(&truth, res, -1, seed == 2 ? stdout : NULL, failed,
					   sizeof(failed));
		CHECK(nf == 0);
		if (nf)
			printf("  nominal seed %llu out of target: %s\n", (unsigned long long)seed, failed);
		free(res);
	}
	free(k.s.v);
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_rig_roundtrip);
	RUN(test_nominal_bounds);
	RUN(test_synthetic_known_answer);
	RUN(test_degenerate_coplanar);
	RUN(test_degenerate_blind_camera);
	RUN(test_degenerate_edge_on);
	RUN(test_degenerate_no_pin);
	RUN(test_end_to_end_reduced);
	return check_done();
}
