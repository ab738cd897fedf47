#include "render/model.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "lib/log.h"
#include "lib/plan.h"
#include "lib/spool_layout.h"
#include "render/hullio.h"
#include "render/raycast.h"
#include "render/relight.h"
#include "workers/fitio.h"

#define DEG (VT_PI / 180.0)

static void view_free(struct rnd_view *v)
{
	img_free(&v->alpha);
	img_free(&v->em);
	img_free(&v->em_bottom);
	img_free(&v->relit);
	img_free(&v->smooth);
	for (int mo = 0; mo < 2; mo++) {
		free(v->lobes[mo].first);
		free(v->lobes[mo].lobe);
		memset(&v->lobes[mo], 0, sizeof(v->lobes[mo]));
	}
	if (v->has_pca)
		pca_free(&v->pca);
	v->has_pca = false;
}

void rnd_model_free(struct rnd_model *m)
{
	if (!m)
		return;
	for (size_t i = 0; i < m->n_views; i++)
		view_free(&m->view[i]);
	free(m->view);
	free(m->hull_to_view);
	hull_free(&m->hull);
	ray_grid_free(m->grid);
	for (size_t i = 0; m->relit_cells && i < m->n_relit_cells; i++)
		relight_cells_free(&m->relit_cells[i]);
	free(m->relit_cells);
	env_free(&m->mirror_map);
	memset(m, 0, sizeof(*m));
}

const char *rnd_hull_path(const char *spool, char *buf, size_t size)
{
	sl_path(spool, SL_HULL, buf, size);
	return buf;
}

static bool exists(const char *path)
{
	struct stat st;
	return stat(path, &st) == 0;
}

/* Monitor mon as it stood at turntable_deg, into the object frame. */
static void monitor_in_object(const struct rig_monitor *mon, double turntable_deg,
			      struct vec3 *o, struct vec3 *u, struct vec3 *v, double *pitch,
			      double *w_px, double *h_px)
{
	struct mat3 to_obj = m3_rot_z(-turntable_deg * DEG);
	rig_monitor_frame(mon, turntable_deg, o, u, v);
	*o = m3_apply(&to_obj, *o);
	*u = m3_apply(&to_obj, *u);
	*v = m3_apply(&to_obj, *v);
	*pitch = mon->pitch_mm;
	*w_px = (double)mon->width_px;
	*h_px = (double)mon->height_px;
}

/* The monitors as they stood for the viewpoint, in the object frame (the bottom one turns with it). */
void rnd_view_set_monitors(const struct rig *rig, struct rnd_view *v)
{
	monitor_in_object(&rig->mon[RIG_BACK], v->turntable_deg, &v->mon_origin, &v->mon_u,
			  &v->mon_v, &v->mon_pitch_mm, &v->mon_w_px, &v->mon_h_px);
	if (rig->n_monitors <= RIG_BOTTOM) {
		v->bot_origin = v->bot_u = v->bot_v = v3(0, 0, 0);
		v->bot_pitch_mm = v->bot_w_px = v->bot_h_px = 0;
		return;
	}
	monitor_in_object(&rig->mon[RIG_BOTTOM], v->turntable_deg, &v->bot_origin, &v->bot_u,
			  &v->bot_v, &v->bot_pitch_mm, &v->bot_w_px, &v->bot_h_px);
}

/* Read DIR/STEM.exr (an envmatte of the view's size) into em if it exists. */
static int read_em(const char *dir, const char *stem, const struct rnd_view *v,
		   struct vt_image *em, struct vt_err *err)
{
	char path[4200];
	int rc;
	snprintf(path, sizeof(path), "%s/%s.exr", dir, stem);
	if (!exists(path))
		return 0;
	if ((rc = fitio_read_envmatte_as(dir, stem, em, NULL, err)))
		return rc;
	if (em->width != v->alpha.width || em->height != v->alpha.height) {
		rc = vt_errf(err, -VT_ERANGE, "%s: %zux%zu, alpha.exr is %zux%zu", path, em->width,
			     em->height, v->alpha.width, v->alpha.height);
		img_free(em);
	}
	return rc;
}

static int load_view(const char *spool, const struct rig *rig, size_t pos, int cam, double tt,
		     struct rnd_view *v, bool *present, struct vt_err *err)
{
	char dir[4096], path[4200];
	int rc;

	memset(v, 0, sizeof(*v));
	*present = false;
	sl_fit_dir(spool, pos, cam, dir, sizeof(dir));
	snprintf(path, sizeof(path), "%s/alpha.exr", dir);
	if (!exists(path))
		return 0;
	v->pos = (int32_t)pos;
	v->camera = cam;
	v->turntable_deg = tt;
	if ((rc = fitio_read_alpha_or_a(path, (float)ALPHA_T_DEFAULT, &v->alpha, err)))
		goto fail;
	struct rig_camera c = rig->cam[cam];
	if ((rc = rig_camera_resize(&c, v->alpha.width, v->alpha.height, err)))
		goto fail;
	hull_camera_to_object(&c, tt, &v->cam);
	rnd_view_set_monitors(rig, v);
	if ((rc = read_em(dir, "envmatte", v, &v->em, err)))
		goto fail;
	if (rig->n_monitors > RIG_BOTTOM &&
	    (rc = read_em(dir, "envmatte-bottom", v, &v->em_bottom, err)))
		goto fail;
	snprintf(path, sizeof(path), "%s/pca.bin", dir);
	if (exists(path)) {
		if ((rc = pca_read(path, &v->pca, err)))
			goto fail;
		v->has_pca = true;
		if (v->pca.width != v->alpha.width || v->pca.height != v->alpha.height) {
			rc = vt_errf(err, -VT_ERANGE, "%s: %ux%u, alpha.exr is %zux%zu", path,
				     v->pca.width, v->pca.height, v->alpha.width, v->alpha.height);
			goto fail;
		}
	}
	*present = true;
	return 0;
fail:
	view_free(v);
	return vt_err_prefix(err, rc, "viewpoint p%03zu c%d", pos, cam);
}

int rnd_model_load_views(const char *spool, struct rnd_model *m, struct vt_err *err)
{
	char path[4200];
	struct plan plan;
	int rc;

	memset(m, 0, sizeof(*m));
	sl_path(spool, SL_RIG, path, sizeof(path));
	if ((rc = rig_load(path, &m->rig, err)))
		return vt_err_prefix(err, rc, "spool %s", spool);
	if (m->rig.n_monitors < 1)
		return vt_errf(err, -VT_ECONFIG, "spool %s: the rig has no back monitor", spool);
	sl_path(spool, SL_PLAN, path, sizeof(path));
	if ((rc = plan_load(path, &plan, err)))
		return vt_err_prefix(err, rc, "spool %s", spool);
	size_t total = plan.positions * m->rig.n_cameras;
	m->view = calloc(total ? total : 1, sizeof(*m->view));
	if (!m->view)
		return -ENOMEM;
	size_t missing = 0;
	for (size_t p = 0; p < plan.positions; p++)
		for (size_t c = 0; c < m->rig.n_cameras; c++) {
			bool present;
			double tt = plan.start_deg + (double)p * plan.step_deg;
			if ((rc = load_view(spool, &m->rig, p, (int)c, tt, &m->view[m->n_views], &present,
					    err))) {
				rnd_model_free(m);
				return rc;
			}
			if (present)
				m->n_views++;
			else
				missing++;
		}
	if (!m->n_views) {
		rnd_model_free(m);
		return vt_errf(err, -VT_EMISSING,
			       "spool %s: no viewpoint has fit results (fit/p<pos>/c<cam>/alpha.exr)",
			       spool);
	}
	if (missing)
		vt_warn("render", "spool %s: %zu of %zu viewpoints have no fit results; rendering without them",
			spool, missing, total);
	m->relit_tt_deg = NAN;
	return 0;
}

int rnd_model_set_hull(struct rnd_model *m, struct hull *h, struct vt_err *err)
{
	free(m->hull_to_view);
	ray_grid_free(m->grid);
	m->grid = NULL;
	hull_free(&m->hull);
	m->hull = *h;
	memset(h, 0, sizeof(*h));
	m->hull_to_view = malloc((m->hull.n_views ? m->hull.n_views : 1) * sizeof(long));
	if (!m->hull_to_view)
		return -ENOMEM;
	m->n_missing = 0;
	for (size_t i = 0; i < m->hull.n_views; i++) {
		m->hull_to_view[i] = -1;
		for (size_t v = 0; v < m->n_views; v++)
			if (m->view[v].pos == m->hull.view[i].pos &&
			    m->view[v].camera == m->hull.view[i].camera) {
				m->hull_to_view[i] = (long)v;
				break;
			}
		m->n_missing += m->hull_to_view[i] < 0;
	}
	if (m->n_missing == m->hull.n_views)
		return vt_errf(err, -VT_EMISSING,
			       "render: none of the hull's %zu viewpoints has fit results", m->hull.n_views);
	if (m->n_missing)
		vt_warn("render", "%zu of the hull's %zu viewpoints have no fit results", m->n_missing,
			m->hull.n_views);
	return ray_grid_build(&m->hull, &m->grid);
}

int rnd_model_build_hull(struct rnd_model *m, const struct hull_opts *o, struct vt_err *err)
{
	struct hull_view *hv = calloc(m->n_views, sizeof(*hv));
	struct hull h;
	int rc;
	if (!hv)
		return -ENOMEM;
	for (size_t v = 0; v < m->n_views; v++) {
		hv[v].cam = m->view[v].cam;
		hv[v].sil = &m->view[v].alpha;
		hv[v].sil_channel = 1;
		hv[v].pos = m->view[v].pos;
		hv[v].camera = m->view[v].camera;
		hv[v].turntable_deg = m->view[v].turntable_deg;
	}
	rc = hull_build(hv, m->n_views, o, &h, err);
	free(hv);
	if (!rc)
		rc = rnd_model_set_hull(m, &h, err);
	return rc;
}

int rnd_model_load(const char *spool, struct rnd_model *m, struct vt_err *err)
{
	char path[4200];
	struct hull h;
	int rc = rnd_model_load_views(spool, m, err);
	if (rc)
		return rc;
	if ((rc = hullio_read(rnd_hull_path(spool, path, sizeof(path)), &h, err)) ||
	    (rc = rnd_model_set_hull(m, &h, err)))
		rnd_model_free(m);
	return rc;
}
