/* calib_scene — the ChArUco board on its wedge and the bottom monitor's ChArUco
 * picture, rendered through the true cameras (calib_scene.h). */
#include "tests/sim/calib_scene.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "lib/parallel.h"
#include "lib/rng.h"
#include "lib/vecmath.h"
#include "tests/sim/sensor.h"

void calib_scene_default(struct calib_scene *s)
{
	memset(s, 0, sizeof(*s));
	/* larger than the cameras' field: corners reach the frame's edges, where
	 * the distortion is largest (ChArUco corners are found on partial views) */
	s->board = (struct calib_board){ .squares_x = 15, .squares_y = 11, .square = 24,
					 .marker = 14, .dictionary = 1 /* cv::aruco::DICT_4X4_100 */ };
	s->wedge_deg = 60;
	s->face_azimuth_deg = -90; /* towards the cameras at turntable angle 0 */
	s->center_mm = v3(0, 0, -1); /* < 0: calib_scene_setup rests the board on the wedge */
	s->px_per_mm = 10;
	s->margin_px = 60;
	s->white = 0.85;
	s->black = 0.04;
	s->felt = 0.01;
	s->on_turntable = 1;
}

void calib_scene_free(struct calib_scene *s)
{
	img_free(&s->pic);
}

static int to_radiance(struct vt_image *pic, double black, double white)
{
	for (size_t i = 0; i < img_count(pic); i++)
		pic->data[i] = (float)(black + (white - black) * pic->data[i]);
	return 0;
}

int calib_scene_pose(struct calib_scene *s, struct vt_err *err)
{
	if (!(s->wedge_deg > 0 && s->wedge_deg <= 90))
		return vt_errf(err, -VT_ERANGE, "board scene: wedge %g deg: must be in (0, 90]",
			       s->wedge_deg);
	double el = (90 - s->wedge_deg) * (VT_PI / 180), az = s->face_azimuth_deg * (VT_PI / 180);
	struct vec3 n = v3(cos(el) * cos(az), cos(el) * sin(az), sin(el));
	struct vec3 x = v3_norm(v3_cross(v3(0, 0, 1), n));
	if (v3_len(v3_cross(v3(0, 0, 1), n)) < 1e-9)
		x = v3(1, 0, 0);
	struct vec3 y = v3_cross(x, n), z = v3_neg(n); /* y down the face, z into it */
	double W = s->board.squares_x * s->board.square, H = s->board.squares_y * s->board.square;
	double m = s->margin_px / s->px_per_mm;
	if (s->center_mm.z < 0) /* the print's lower edge 10 mm above the turntable, centred on the axis */
		s->center_mm = v3(0, 0, 10 + (0.5 * H + m) * sin(s->wedge_deg * (VT_PI / 180)));

	s->R = (struct mat3){ { { x.x, y.x, z.x }, { x.y, y.y, z.y }, { x.z, y.z, z.z } } };
	s->t = v3_sub(s->center_mm, v3_add(v3_scale(x, W / 2), v3_scale(y, H / 2)));
	s->o = v3_sub(s->t, v3_scale(v3_add(x, y), m));
	s->e1 = v3_scale(x, 1 / s->px_per_mm);
	s->e2 = v3_scale(y, 1 / s->px_per_mm);
	return 0;
}

int calib_scene_setup(struct calib_scene *s, struct vt_err *err)
{
	int rc;

	if ((rc = calib_scene_pose(s, err)))
		return rc;
	img_free(&s->pic);
	if ((rc = calib_board_draw(&s->board, s->px_per_mm, s->margin_px, &s->pic, err)))
		return vt_err_prefix(err, rc, "board scene");
	return to_radiance(&s->pic, s->black, s->white);
}

int calib_scene_monitor(struct calib_scene *s, const struct rig *rig, const struct calib_board *b,
			double *u0, double *v0, struct vt_err *err)
{
	const struct rig_monitor *mon = &rig->mon[RIG_BOTTOM];
	struct vt_image board = { 0 };
	int rc, margin = (int)lround(b->square);

	if (rig->n_monitors < 2)
		return vt_errf(err, -VT_ECONFIG, "monitor scene: the rig has no bottom monitor");
	if ((rc = calib_board_draw(b, 1, margin, &board, err)))
		return vt_err_prefix(err, rc, "monitor scene");
	if (board.width > mon->width_px || board.height > mon->height_px) {
		rc = vt_errf(err, -VT_ERANGE,
			     "monitor scene: a %zux%zu board picture does not fit the %zux%zu monitor",
			     board.width, board.height, mon->width_px, mon->height_px);
		goto out_free;
	}
	img_free(&s->pic);
	if ((rc = img_alloc(&s->pic, mon->width_px, mon->height_px, 1, err)))
		goto out_free;
	size_t ou = (mon->width_px - board.width) / 2, ov = (mon->height_px - board.height) / 2;
	double black = 0.01 * mon->max_radiance;
	for (size_t i = 0; i < img_count(&s->pic); i++)
		s->pic.data[i] = (float)black;
	for (size_t y = 0; y < board.height; y++)
		for (size_t x = 0; x < board.width; x++)
			*img_px(&s->pic, ou + x, ov + y) =
				(float)(black + (mon->max_radiance - black) * *img_px(&board, x, y));
	s->board = *b;
	s->o = mon->origin;
	s->e1 = v3_scale(mon->u_axis, mon->pitch_mm);
	s->e2 = v3_scale(mon->v_axis, mon->pitch_mm);
	s->felt = 0.01;
	s->on_turntable = mon->on_turntable;
	*u0 = (double)ou + margin;
	*v0 = (double)ov + margin;
out_free:
	img_free(&board);
	return rc;
}

struct vec3 calib_scene_corner(const struct calib_scene *s, int id)
{
	double x, y;
	calib_board_corner(&s->board, id, &x, &y);
	return v3_add(s->t, m3_apply(&s->R, v3(x, y, 0)));
}

int calib_lens_prepare(const struct rig_camera *cam, struct calib_lens *lens, struct vt_err *err)
{
	int rc;

	lens->cam = cam;
	if ((rc = img_alloc(&lens->xy, cam->width + 1, cam->height + 1, 2, err)))
		return rc;
	struct rig_camera c0 = *cam;
	c0.R = m3_identity();
	c0.center = v3(0, 0, 0);
	for (size_t y = 0; y <= cam->height; y++)
		for (size_t x = 0; x <= cam->width; x++) {
			struct vec3 o, d;
			rig_camera_ray(&c0, (double)x, (double)y, &o, &d);
			float *p = img_px(&lens->xy, x, y);
			p[0] = (float)(d.x / d.z);
			p[1] = (float)(d.y / d.z);
		}
	return 0;
}

void calib_lens_free(struct calib_lens *lens)
{
	img_free(&lens->xy);
}

struct render_ctx {
	const struct calib_scene *s;
	const struct calib_lens *lens;
	struct vec3 o, e1, e2, n; /* the plane at this turntable angle; n = e1 x e2 */
	double e1l2, e2l2;
	int ss;
	uint64_t seed;          /* of the rays' jitter (the frame's turntable angle) */
	struct vt_image *out;
};

static double shade(const struct render_ctx *c, struct vec3 d)
{
	const struct calib_scene *s = c->s;
	const struct rig_camera *cam = c->lens->cam;
	double dn = v3_dot(c->n, d);

	if (dn <= 1e-12) /* parallel, or the back of the picture */
		return s->felt;
	double t = v3_dot(c->n, v3_sub(c->o, cam->center)) / dn;
	if (t <= 0)
		return s->felt;
	struct vec3 q = v3_sub(v3_madd(cam->center, d, t), c->o);
	double i = v3_dot(q, c->e1) / c->e1l2, j = v3_dot(q, c->e2) / c->e2l2;
	if (!(i >= 0 && j >= 0 && i < (double)s->pic.width && j < (double)s->pic.height))
		return s->felt;
	return s->pic.data[(size_t)j * s->pic.width + (size_t)i];
}

static void render_rows(void *ctx, size_t begin, size_t end, int thread)
{
	const struct render_ctx *c = ctx;
	const struct rig_camera *cam = c->lens->cam;
	const struct vt_image *L = &c->lens->xy;
	int ss = c->ss;

	for (size_t y = begin; y < end; y++)
		for (size_t x = 0; x < cam->width; x++) {
			const float *p00 = img_px(L, x, y), *p10 = img_px(L, x + 1, y),
				    *p01 = img_px(L, x, y + 1), *p11 = img_px(L, x + 1, y + 1);
			double sum = 0;
			uint64_t h = rng_hash(c->seed, (uint64_t)y * cam->width + x);
			for (int b = 0; b < ss; b++)
				for (int a = 0; a < ss; a++) {
					/* jittered strata: a regular grid would quantise an edge's
					 * position to 1/ss px the same way in every pixel along it
					 * (a corner bias of up to 1/(2 ss) px that no window averages
					 * out); jitter turns it into noise, as a sensor's exact
					 * integration over the pixel has none. One ray a pixel stays at
					 * the centre: a lone jittered sample is all noise (the board's
					 * edges then break up at low resolution) */
					double fx = 0.5, fy = 0.5;
					if (ss > 1) {
						uint64_t u = rng_splitmix(&h); /* two 32-bit uniforms */
						fx = (a + (double)(u >> 32) * 0x1p-32) / ss;
						fy = (b + (double)(u & 0xffffffffu) * 0x1p-32) / ss;
					}
					double w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy),
					       w01 = (1 - fx) * fy, w11 = fx * fy;
					double ux = w00 * p00[0] + w10 * p10[0] + w01 * p01[0] + w11 * p11[0];
					double uy = w00 * p00[1] + w10 * p10[1] + w01 * p01[1] + w11 * p11[1];
					struct vec3 d = m3_apply_t(&cam->R, v3(ux, uy, 1));
					sum += shade(c, d);
				}
			float *o = img_px(c->out, x, y);
			o[0] = o[1] = o[2] = (float)(sum / (ss * ss));
		}
}

int calib_scene_render(const struct calib_scene *s, const struct calib_lens *lens, double tt_deg,
		       int ss, int threads, struct vt_image *out, struct vt_err *err)
{
	const struct rig_camera *cam = lens->cam;
	int rc;

	if (ss < 1 || ss > 16)
		return vt_errf(err, -VT_ERANGE, "board scene: %d rays a side: must be 1..16", ss);
	if (!s->pic.data)
		return vt_errf(err, -VT_EMISSING, "board scene: not set up");
	if ((rc = img_alloc(out, cam->width, cam->height, 3, err)))
		return rc;
	struct mat3 rz = m3_rot_z(s->on_turntable ? tt_deg * (VT_PI / 180) : 0);
	struct render_ctx c = { .s = s, .lens = lens, .ss = ss, .out = out,
				.seed = rng_hash(0xca1b5ce0ull, (uint64_t)llround(tt_deg * 1e3)) };
	c.o = m3_apply(&rz, s->o);
	c.e1 = m3_apply(&rz, s->e1);
	c.e2 = m3_apply(&rz, s->e2);
	c.n = v3_cross(c.e1, c.e2);
	c.e1l2 = v3_dot(c.e1, c.e1);
	c.e2l2 = v3_dot(c.e2, c.e2);
	par_for(cam->height, 8, threads, render_rows, &c);
	return 0;
}

int calib_scene_capture(const struct calib_scene *s, const struct calib_lens *lens, double tt_deg,
			int ss, double exposure_ms, int noise, uint64_t seed, int threads,
			struct vt_image *dn, struct vt_err *err)
{
	struct vt_image rad = { 0 }, raw = { 0 };
	struct sensor_shot shot = { .exposure_ms = exposure_ms, .gain = 1, .noise = noise != 0,
				    .seed = seed };
	int rc;

	if ((rc = calib_scene_render(s, lens, tt_deg, ss, threads, &rad, err)))
		return rc;
	if ((rc = sensor_expose(lens->cam, &rad, &shot, &raw, err)))
		goto out_free;
	if ((rc = img_alloc(dn, raw.width, raw.height, 1, err)))
		goto out_free;
	for (size_t i = 0; i < raw.width * raw.height; i++) {
		double sum = 0;
		for (size_t ch = 0; ch < raw.channels; ch++)
			sum += raw.data[i * raw.channels + ch];
		dn->data[i] = (float)(sum / (double)raw.channels);
	}
out_free:
	img_free(&rad);
	img_free(&raw);
	return rc;
}
