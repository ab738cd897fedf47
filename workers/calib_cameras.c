/* calib_cameras — geometric camera calibration: init, alternation, bundle
 * adjustment, rig.json (calib_cameras.h). */
#include "workers/calib_cameras.h"

#include <errno.h>
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "lib/vecmath.h"
#include "workers/calib_rig.h"

#define DEG (VT_PI / 180.0)

static struct mat3 rodrigues(const double r[3])
{
	double th = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
	if (th < 1e-15)
		return m3_identity();
	return m3_rot_axis(v3(r[0] / th, r[1] / th, r[2] / th), th);
}

static void m3_to_rows(const struct mat3 *m, double out[9])
{
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			out[3 * i + j] = m->m[i][j];
}

static struct mat3 rows_to_m3(const double in[9])
{
	struct mat3 m;
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			m.m[i][j] = in[3 * i + j];
	return m;
}

/* Mean of rotations (quaternion mean) and of translations. */
struct pose_acc {
	struct quat q[512];
	double w[512];
	struct vec3 t;
	int n;
};

static void acc_add(struct pose_acc *a, const struct mat3 *R, struct vec3 t)
{
	if (a->n >= 512)
		return;
	a->q[a->n] = q_from_m3(R);
	a->w[a->n] = 1;
	a->t = v3_add(a->t, t);
	a->n++;
}

static void acc_mean(const struct pose_acc *a, struct mat3 *R, struct vec3 *t)
{
	*R = q_to_m3(q_norm(q_weighted_mean(a->q, a->w, a->n)));
	*t = v3_scale(a->t, 1.0 / a->n);
}

/* Board -> camera of a view from OpenCV's rvec/tvec. */
struct view_pose {
	struct mat3 R;
	struct vec3 t;
	int ok;
};

/* Board poses per tilt from camera poses (cam[c].R lab -> camera, centre). */
static void boards_from_cameras(const struct calib_view *views, size_t n,
				const struct view_pose *vp, const struct rig *rig, size_t n_tilts,
				struct mat3 *Rb, struct vec3 *tb)
{
	struct pose_acc *acc = calloc(n_tilts, sizeof(*acc));
	for (size_t v = 0; v < n; v++) {
		if (!vp[v].ok || views[v].tilt < 0)
			continue;
		const struct rig_camera *c = &rig->cam[views[v].cam];
		struct mat3 Rct = m3_transpose(&c->R), rz = m3_rot_z(-views[v].tt_deg * DEG);
		struct mat3 Rl = m3_mul(&Rct, &vp[v].R);
		struct vec3 tl = v3_add(m3_apply(&Rct, vp[v].t), c->center);
		struct mat3 R = m3_mul(&rz, &Rl);
		acc_add(&acc[views[v].tilt], &R, m3_apply(&rz, tl));
	}
	for (size_t t = 0; t < n_tilts; t++)
		if (acc[t].n)
			acc_mean(&acc[t], &Rb[t], &tb[t]);
	free(acc);
}

/* Camera poses from the board poses: R_c = Rv Rb^T Rz(-th), C = -R_c^T (tv - Rv Rb^T tb). */
static void cameras_from_boards(const struct calib_view *views, size_t n,
				const struct view_pose *vp, struct rig *rig, const struct mat3 *Rb,
				const struct vec3 *tb)
{
	struct pose_acc *acc = calloc(rig->n_cameras, sizeof(*acc));
	for (size_t v = 0; v < n; v++) {
		if (!vp[v].ok || views[v].tilt < 0)
			continue;
		int t = views[v].tilt;
		struct mat3 Rbt = m3_transpose(&Rb[t]), rz = m3_rot_z(-views[v].tt_deg * DEG);
		struct mat3 A = m3_mul(&vp[v].R, &Rbt), Rc = m3_mul(&A, &rz);
		struct vec3 d = v3_sub(vp[v].t, m3_apply(&A, tb[t]));
		acc_add(&acc[views[v].cam], &Rc, v3_neg(m3_apply_t(&Rc, d)));
	}
	for (size_t c = 0; c < rig->n_cameras; c++)
		if (acc[c].n)
			acc_mean(&acc[c], &rig->cam[c].R, &rig->cam[c].center);
	free(acc);
}

/* Angle between the board's normal and the line of sight to its centre (deg). */
static double view_obliquity_deg(const struct calib_board *b, const struct calib_init_view *v)
{
	struct mat3 R = rodrigues(v->rvec);
	struct vec3 n = v3(R.m[0][2], R.m[1][2], R.m[2][2]);
	struct vec3 c = v3_add(v3(v->tvec[0], v->tvec[1], v->tvec[2]),
			       m3_apply(&R, v3(0.5 * b->squares_x * b->square,
					       0.5 * b->squares_y * b->square, 0)));
	return acos(fmin(1, fabs(v3_dot(n, v3_norm(c))))) / DEG;
}

/* The same for a pin view, from the camera's pose and the nominal monitor. */
static double pin_obliquity_deg(const struct rig_camera *cam, const struct rig_monitor *m,
				double tt_deg)
{
	struct vec3 o, u, v;
	rig_monitor_frame(m, tt_deg, &o, &u, &v);
	struct vec3 mid = v3_add(o, v3_add(v3_scale(u, 0.5 * m->pitch_mm * (double)m->width_px),
					   v3_scale(v, 0.5 * m->pitch_mm * (double)m->height_px)));
	struct vec3 n = v3_norm(v3_cross(v, u));
	return acos(fmin(1, fabs(v3_dot(n, v3_norm(v3_sub(cam->center, mid)))))) / DEG;
}

static bool usable(const struct calib_view *v)
{
	return v->c.n >= CALIB_MIN_CORNERS;
}

int calib_cameras_solve(const struct rig *nominal, const struct calib_cameras_setup *setup,
			const struct calib_view *views, size_t n_views,
			struct calib_cameras_result *res, struct vt_err *err)
{
	size_t nc = nominal->n_cameras, nt = setup->n_tilts;
	struct view_pose *vp = NULL;
	struct calib_init_view *iv = NULL;
	struct calib_ba_obs *obs = NULL;
	int rc;

	memset(res, 0, sizeof(*res));
	res->rig = *nominal;
	res->n_cams = nc;
	if (nt < 1 || nt > CALIB_MAX_TILTS)
		return vt_errf(err, -VT_ECONFIG, "camera calibration: %zu tilts, need 1..%d", nt,
			       CALIB_MAX_TILTS);
	if ((rc = calib_board_check(&setup->board, err)) || (rc = calib_board_check(&setup->pin, err)))
		return vt_err_prefix(err, rc, "camera calibration");
	if (nominal->n_monitors < 2)
		return vt_errf(err, -VT_ECONFIG,
			       "camera calibration: the rig has no bottom monitor to pin the frame");
	for (size_t v = 0; v < n_views; v++)
		if (views[v].cam < 0 || (size_t)views[v].cam >= nc || views[v].tilt >= (int)nt ||
		    views[v].tilt < -1)
			return vt_errf(err, -VT_ECONFIG,
				       "camera calibration: view %zu: camera %d / tilt %d out of range", v,
				       views[v].cam, views[v].tilt);
	vp = calloc(n_views ? n_views : 1, sizeof(*vp));
	iv = calloc(n_views ? n_views : 1, sizeof(*iv));
	if (!vp || !iv) {
		rc = vt_errf(err, -ENOMEM, "camera calibration: %zu views", n_views);
		goto out_free;
	}

	/* 1. intrinsics per camera, then again without its too oblique views */
	double max_obl = setup->max_obliquity_deg > 0 ? setup->max_obliquity_deg : 50;
	for (size_t c = 0; c < nc; c++) {
		struct rig_camera *cam = &res->rig.cam[c];
		size_t n = 0, seen = 0;
		size_t *idx = calloc(n_views ? n_views : 1, sizeof(*idx));
		struct calib_init ci;
		for (size_t v = 0; v < n_views; v++) {
			if (views[v].cam != (int)c || views[v].tilt < 0)
				continue;
			seen += views[v].c.n > 0;
			if (!usable(&views[v]))
				continue;
			iv[n].c = &views[v].c;
			idx[n++] = v;
		}
		for (int pass = 0; pass < 2; pass++) {
			if (n < 3) {
				rc = vt_errf(err, -VT_ENUMERIC,
					     "camera calibration: camera %s never saw the board well "
					     "enough: %zu views with >= %d corners%s (%zu with any), need >= 3",
					     cam->serial, n, CALIB_MIN_CORNERS,
					     pass ? " seen within the obliquity limit" : "", seen);
				free(idx);
				goto out_free;
			}
			ci = (struct calib_init){ .fx = cam->fx, .fy = cam->fy, .cx = cam->cx,
						  .cy = cam->cy };
			if ((rc = calib_board_init_camera(&setup->board, iv, n, cam->width, cam->height,
							  &ci, err))) {
				free(idx);
				vt_err_prefix(err, rc, "camera %s", cam->serial);
				goto out_free;
			}
			if (pass)
				break;
			size_t keep = 0;
			for (size_t i = 0; i < n; i++) {
				if (view_obliquity_deg(&setup->board, &iv[i]) > max_obl) {
					res->views_oblique[c]++;
					continue;
				}
				iv[keep] = iv[i];
				idx[keep++] = idx[i];
			}
			n = keep;
		}
		cam->fx = ci.fx;
		cam->fy = ci.fy;
		cam->cx = ci.cx;
		cam->cy = ci.cy;
		memcpy(cam->dist, ci.dist, sizeof(cam->dist));
		res->init_rms_px[c] = ci.rms_px;
		res->views_used[c] = n;
		for (size_t i = 0; i < n; i++) {
			vp[idx[i]].R = rodrigues(iv[i].rvec);
			vp[idx[i]].t = v3(iv[i].tvec[0], iv[i].tvec[1], iv[i].tvec[2]);
			vp[idx[i]].ok = 1;
		}
		free(idx);
	}

	/* 2. board poses from the nominal cameras, cameras from the boards, boards again */
	struct mat3 Rb[CALIB_MAX_TILTS];
	struct vec3 tb[CALIB_MAX_TILTS];
	for (size_t t = 0; t < nt; t++) {
		int any = 0;
		for (size_t v = 0; v < n_views; v++)
			any |= vp[v].ok && views[v].tilt == (int)t;
		if (!any) {
			rc = vt_errf(err, -VT_ENUMERIC,
				     "camera calibration: no camera saw the board at tilt %zu", t);
			goto out_free;
		}
	}
	boards_from_cameras(views, n_views, vp, &res->rig, nt, Rb, tb);
	cameras_from_boards(views, n_views, vp, &res->rig, Rb, tb);
	boards_from_cameras(views, n_views, vp, &res->rig, nt, Rb, tb);

	/* 3. the bundle adjustment */
	res->n_targets = nt + 1;
	for (size_t t = 0; t < nt; t++) {
		struct calib_ba_target *g = &res->target[t];
		g->kind = CALIB_BA_BOARD;
		m3_to_rows(&Rb[t], g->R);
		g->t[0] = tb[t].x;
		g->t[1] = tb[t].y;
		g->t[2] = tb[t].z;
	}
	{
		const struct rig_monitor *m = &nominal->mon[RIG_BOTTOM];
		struct calib_ba_target *g = &res->target[nt];
		struct vec3 y0 = v3_norm(v3(0, m->v_axis.y, m->v_axis.z));
		struct vec3 z0 = v3_cross(v3(1, 0, 0), y0);
		g->kind = CALIB_BA_PIN;
		double R0[9] = { 1, y0.x, z0.x, 0, y0.y, z0.y, 0, y0.z, z0.z };
		memcpy(g->R0, R0, sizeof(R0));
		g->pin[0] = g->pin[1] = 0;
		g->pin[2] = m->origin.x;
		g->pin[3] = m->origin.y;
		g->pin[4] = m->pitch_mm;
	}
	double max_pin = setup->max_pin_obliquity_deg > 0 ? setup->max_pin_obliquity_deg : 50;
	for (size_t v = 0; v < n_views; v++)
		if (views[v].tilt < 0 && usable(&views[v]) &&
		    pin_obliquity_deg(&res->rig.cam[views[v].cam], &nominal->mon[RIG_BOTTOM],
				      views[v].tt_deg) <= max_pin) {
			vp[v].ok = 1;
			res->pin_views_used[views[v].cam]++;
		}
	size_t n_pin = 0;
	for (size_t c = 0; c < nc; c++)
		n_pin += res->pin_views_used[c];
	if (!n_pin) {
		rc = vt_errf(err, -VT_ENUMERIC,
			     "camera calibration: no camera saw the bottom monitor's grid (the frame "
			     "pin) with >= %d corners within %.0f deg of its normal: the turntable "
			     "zero and origin height are not observable",
			     CALIB_MIN_CORNERS, max_pin);
		goto out_free;
	}
	size_t n_obs = 0;
	for (size_t v = 0; v < n_views; v++)
		if (vp[v].ok)
			n_obs += views[v].c.n;
	if (!(obs = calloc(n_obs ? n_obs : 1, sizeof(*obs)))) {
		rc = vt_errf(err, -ENOMEM, "camera calibration: %zu observations", n_obs);
		goto out_free;
	}
	n_obs = 0;
	for (size_t v = 0; v < n_views; v++) {
		const struct calib_view *w = &views[v];
		int pin = w->tilt < 0;
		if (!vp[v].ok)
			continue;
		for (size_t i = 0; i < w->c.n; i++) {
			struct calib_ba_obs *o = &obs[n_obs++];
			double x, y;
			calib_board_corner(pin ? &setup->pin : &setup->board, w->c.id[i], &x, &y);
			o->cam = w->cam;
			o->target = pin ? (int)nt : w->tilt;
			o->tt_deg = w->tt_deg;
			o->X = pin ? setup->pin_u0 + x : x;
			o->Y = pin ? setup->pin_v0 + y : y;
			o->px = w->c.px[i];
			o->py = w->c.py[i];
		}
	}
	for (size_t c = 0; c < nc; c++) {
		struct calib_ba_camera *b = &res->cam[c];
		const struct rig_camera *cam = &res->rig.cam[c];
		double in[9] = { cam->fx, cam->fy, cam->cx, cam->cy, cam->dist[0], cam->dist[1],
				 cam->dist[2], cam->dist[3], cam->dist[4] };
		memcpy(b->intr, in, sizeof(in));
		m3_to_rows(&cam->R, b->R);
		b->center[0] = cam->center.x;
		b->center[1] = cam->center.y;
		b->center[2] = cam->center.z;
		b->free_k3 = setup->free_k3;
	}
	struct calib_ba_problem p = { .n_cams = nc, .n_targets = nt + 1, .n_obs = n_obs,
				      .cam = res->cam, .target = res->target, .obs = obs,
				      .huber_px = setup->huber_px > 0 ? setup->huber_px : 1.0 };
	rc = calib_ba_solve(&p, err);
	res->rms_px = p.rms_px;
	res->sigma_px = p.sigma_px;
	res->iterations = p.iterations;
	for (size_t c = 0; c < nc; c++) {
		struct rig_camera *cam = &res->rig.cam[c];
		const struct calib_ba_camera *b = &res->cam[c];
		cam->fx = b->intr[0];
		cam->fy = b->intr[1];
		cam->cx = b->intr[2];
		cam->cy = b->intr[3];
		memcpy(cam->dist, b->intr + 4, sizeof(cam->dist));
		cam->R = rows_to_m3(b->R);
		cam->center = v3(b->center[0], b->center[1], b->center[2]);
	}
	if (rc)
		vt_err_prefix(err, rc, "camera calibration");
out_free:
	free(vp);
	free(iv);
	free(obs);
	return rc;
}

json_t *calib_cameras_rig_json(const struct calib_cameras_result *res)
{
	json_t *doc = calib_rig_json(&res->rig), *boards;

	if (!doc)
		return NULL;
	for (size_t c = 0; c < res->n_cams; c++) {
		const struct calib_ba_camera *b = &res->cam[c];
		static const char *const names[4] = { "fx", "fy", "cx", "cy" };
		for (int k = 0; k < 4; k++)
			calib_rig_uncertainty(doc, "cameras", c, names[k], &b->sd_intr[k], 1, NULL);
		calib_rig_uncertainty(doc, "cameras", c, "distortion", b->sd_intr + 4, 5, NULL);
		calib_rig_uncertainty(doc, "cameras", c, "rotation_deg", b->sd_rot_deg, 3, NULL);
		calib_rig_uncertainty(doc, "cameras", c, "center_mm", b->sd_center, 3, NULL);
		calib_rig_uncertainty(doc, "cameras", c, "reprojection_rms_px", &b->rms_px, 1, NULL);
	}
	calib_rig_note(doc, "cameras", "reprojection_rms_px", json_real(res->rms_px), NULL);
	calib_rig_note(doc, "cameras", "sigma_px", json_real(res->sigma_px), NULL);
	calib_rig_note(doc, "cameras", "frame",
		       json_string("z = the object turntable's axis; origin where it meets the "
				   "bottom monitor's face; x = the bottom monitor's rows at turntable "
				   "angle 0 (the pin; workers/calib_cameras.h)"),
		       NULL);
	boards = json_array();
	for (size_t t = 0; t < res->n_targets; t++) {
		const struct calib_ba_target *g = &res->target[t];
		json_t *o = json_object();
		json_object_set_new(o, "kind", json_string(g->kind == CALIB_BA_PIN ? "bottom-monitor pin" : "board"));
		json_object_set_new(o, "rms_px", json_real(g->rms_px));
		json_object_set_new(o, "observations", json_integer((json_int_t)g->n_obs));
		json_t *sd = json_array();
		for (int k = 0; k < 6; k++)
			json_array_append_new(sd, json_real(g->sd[k]));
		json_object_set_new(o, g->kind == CALIB_BA_PIN ? "sd_tilt_deg2_offset_mm2_pitch_mm"
							      : "sd_rotation_deg3_position_mm3",
				    sd);
		if (g->kind == CALIB_BA_PIN)
			json_object_set_new(o, "pitch_mm", json_real(g->pin[4]));
		json_array_append_new(boards, o);
	}
	calib_rig_note(doc, "cameras", "targets", boards, NULL);
	return doc;
}

/* Normalised undistorted coordinates of pixel (px, py). */
static void undistort(const struct rig_camera *cam, double px, double py, double *x, double *y)
{
	struct rig_camera c0 = *cam;
	struct vec3 o, d;
	c0.R = m3_identity();
	c0.center = v3(0, 0, 0);
	rig_camera_ray(&c0, px, py, &o, &d);
	*x = d.x / d.z;
	*y = d.y / d.z;
}

void calib_cam_compare(const struct rig_camera *est, const struct rig_camera *truth,
		       struct calib_cam_error *e)
{
	e->focal_rel = fmax(fabs(est->fx - truth->fx) / truth->fx, fabs(est->fy - truth->fy) / truth->fy);
	e->pp_px = hypot(est->cx - truth->cx, est->cy - truth->cy);
	e->dist_px = 0;
	for (int j = 0; j <= 16; j++)
		for (int i = 0; i <= 16; i++) {
			double px = truth->width * i / 16.0, py = truth->height * j / 16.0, xt, yt, xe, ye;
			undistort(truth, px, py, &xt, &yt);
			undistort(est, px, py, &xe, &ye);
			double dxt = px - (truth->fx * xt + truth->cx), dyt = py - (truth->fy * yt + truth->cy);
			double dxe = px - (est->fx * xe + est->cx), dye = py - (est->fy * ye + est->cy);
			e->dist_px = fmax(e->dist_px, hypot(dxe - dxt, dye - dyt));
		}
	e->center_mm = v3_len(v3_sub(est->center, truth->center));
	struct mat3 Rt = m3_transpose(&truth->R), D = m3_mul(&est->R, &Rt);
	double tr = D.m[0][0] + D.m[1][1] + D.m[2][2];
	e->rot_deg = acos(fmax(-1, fmin(1, (tr - 1) / 2))) / DEG;
}

void calib_axis_compare(const struct rig *est, const struct rig *truth, double *dir_deg,
			double *pos_mm)
{
	struct vec3 a[2 * RIG_MAX_CAMERAS], b[2 * RIG_MAX_CAMERAS], ma = v3(0, 0, 0), mb = v3(0, 0, 0);
	size_t n = 0;

	for (size_t c = 0; c < est->n_cameras && c < truth->n_cameras; c++) {
		a[n] = est->cam[c].center;
		b[n++] = truth->cam[c].center;
		a[n] = v3_add(est->cam[c].center, m3_apply_t(&est->cam[c].R, v3(0, 0, 500)));
		b[n++] = v3_add(truth->cam[c].center, m3_apply_t(&truth->cam[c].R, v3(0, 0, 500)));
	}
	for (size_t i = 0; i < n; i++) {
		ma = v3_add(ma, a[i]);
		mb = v3_add(mb, b[i]);
	}
	ma = v3_scale(ma, 1.0 / (double)n);
	mb = v3_scale(mb, 1.0 / (double)n);
	/* Kabsch: H = sum (a - ma)(b - mb)^T, R = V diag(1, 1, det) U^T maps a onto b */
	double H[9] = { 0 }, S[3], U[9], VT[9], sup[2];
	for (size_t i = 0; i < n; i++) {
		struct vec3 p = v3_sub(a[i], ma), q = v3_sub(b[i], mb);
		double pa[3] = { p.x, p.y, p.z }, qa[3] = { q.x, q.y, q.z };
		for (int r = 0; r < 3; r++)
			for (int c = 0; c < 3; c++)
				H[3 * r + c] += pa[r] * qa[c];
	}
	LAPACKE_dgesvd(LAPACK_ROW_MAJOR, 'A', 'A', 3, 3, H, 3, S, U, 3, VT, 3, sup);
	struct mat3 Um = rows_to_m3(U), Vt = rows_to_m3(VT);
	struct mat3 V = m3_transpose(&Vt), Ut = m3_transpose(&Um), R = m3_mul(&V, &Ut);
	double det = R.m[0][0] * (R.m[1][1] * R.m[2][2] - R.m[1][2] * R.m[2][1]) -
		     R.m[0][1] * (R.m[1][0] * R.m[2][2] - R.m[1][2] * R.m[2][0]) +
		     R.m[0][2] * (R.m[1][0] * R.m[2][1] - R.m[1][1] * R.m[2][0]);
	if (det < 0) {
		for (int r = 0; r < 3; r++)
			V.m[r][2] = -V.m[r][2];
		R = m3_mul(&V, &Ut);
	}
	/* the estimated axis (z through the origin) carried into the true frame */
	struct vec3 dir = m3_apply(&R, v3(0, 0, 1));
	*dir_deg = acos(fmin(1, fabs(dir.z))) / DEG;
	*pos_mm = 0;
	for (int k = 0; k <= 3; k++) {
		double z = 50.0 * k;
		struct vec3 p = v3_add(mb, m3_apply(&R, v3_sub(v3(0, 0, z), ma)));
		/* distance of p from the true axis (z) */
		*pos_mm = fmax(*pos_mm, hypot(p.x, p.y));
	}
}
