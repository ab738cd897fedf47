#include "tests/sim/sim_calib.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "lib/rng.h"
#include "tests/sim/sensor.h"

int simcal_empty_transport(const char *cache_dir, const struct rig *rig, int camera,
			   double turntable_deg, int spp, struct transport *tr,
			   struct vt_err *err)
{
	struct tr_opts o = { 0 };
	double arc = 0;

	o.spp = spp > 0 ? spp : 16;
	o.spp_edge = o.spp;
	o.seed = 1;
	o.n_arc = 1;
	o.arc_deg = &arc;
	o.object_present = false;
	/* the world id: the camera model is in the cache key already, the monitors are not */
	uint64_t h = 0x51ca1e3e;
	for (size_t m = 0; m < rig->n_monitors; m++) {
		const struct rig_monitor *mo = &rig->mon[m];
		double v[12] = { mo->pitch_mm, mo->origin.x, mo->origin.y, mo->origin.z,
				 mo->u_axis.x, mo->u_axis.y, mo->u_axis.z, mo->v_axis.x,
				 mo->v_axis.y, mo->v_axis.z, (double)mo->width_px,
				 (double)mo->height_px + 1e6 * mo->on_turntable };
		for (int i = 0; i < 12; i++) {
			uint64_t b;
			memcpy(&b, &v[i], sizeof(b));
			h = rng_hash(h, b);
		}
	}
	return tr_cached(cache_dir, h, rig, NULL, camera, turntable_deg, &o, tr, err);
}

int simcal_scene_transport(const char *cache_dir, const struct rig *rig,
			   const struct scene *scene, uint64_t scene_id, int camera,
			   double turntable_deg, int spp, int n_arc, const double *arc_deg,
			   struct transport *tr, struct vt_err *err)
{
	struct tr_opts o = { 0 };
	uint64_t h = rng_hash(0xba11, scene_id);

	o.spp = spp > 0 ? spp : 16;
	o.spp_edge = o.spp;
	o.seed = 1;
	o.n_arc = n_arc;
	o.arc_deg = arc_deg;
	o.object_present = true;
	for (int i = 0; i < n_arc; i++) {
		uint64_t b;
		memcpy(&b, &arc_deg[i], sizeof(b));
		h = rng_hash(h, b);
	}
	for (size_t l = 0; l < rig->n_lights; l++) {
		struct vec3 p = rig_light_position(rig, l, 0);
		double v[4] = { p.x, p.y, p.z, rig->light[l].radius_mm };
		for (int i = 0; i < 4; i++) {
			uint64_t b;
			memcpy(&b, &v[i], sizeof(b));
			h = rng_hash(h, b);
		}
	}
	return tr_cached(cache_dir, h, rig, scene, camera, turntable_deg, &o, tr, err);
}

int simcal_ball_scene(struct vec3 c, double radius_mm, double refl, struct scene **out,
		      struct vt_err *err)
{
	char path[] = "/tmp/vt-simcal-ball-XXXXXX";
	int fd = mkstemp(path), rc;
	FILE *f;

	if (fd < 0)
		return vt_errf(err, -VT_EMISSING, "simcal: cannot create a temporary scene file");
	f = fdopen(fd, "w");
	if (!f) {
		close(fd);
		unlink(path);
		return vt_errf(err, -VT_EMISSING, "simcal: cannot open the temporary scene file");
	}
	fprintf(f,
		"{\"format\": \"vitrine-scene\", \"version\": 1, \"name\": \"calib-ball\",\n"
		" \"objects\": [{\"name\": \"ball\", \"shape\": {\"type\": \"sphere\", "
		"\"center\": [%.17g, %.17g, %.17g], \"radius\": %.17g},\n"
		"  \"material\": {\"type\": \"mirror\", \"reflectance\": [%g, %g, %g]}}]}\n",
		c.x, c.y, c.z, radius_mm, refl, refl, refl);
	fclose(f);
	rc = scene_load(path, out, err);
	unlink(path);
	return rc;
}

int simcal_radiance(const struct rig *rig, const struct transport *tr,
		    const struct simcal_shot *s, struct vt_image *rad, struct vt_err *err)
{
	struct vt_image mon[RIG_MAX_MONITORS] = { { 0 } };
	const struct vt_image *mp[2] = { NULL, NULL };
	float *level = NULL;
	size_t slots = (size_t)tr->n_arc * tr->n_lights;
	int rc = 0;

	for (int m = 0; m < 2 && !rc; m++) {
		if (!s->pat[m] || (size_t)m >= rig->n_monitors)
			continue;
		rc = pat_render(s->pat[m], tr->mon_w[m], tr->mon_h[m], &mon[m], err);
		mp[m] = &mon[m];
	}
	if (!rc && s->light_slot >= 0) {
		if ((size_t)s->light_slot >= slots) {
			rc = vt_errf(err, -VT_ERANGE, "simcal: light slot %d of %zu", s->light_slot,
				     slots);
		} else if (!(level = calloc(slots * 3, sizeof(float)))) {
			rc = vt_errf(err, -ENOMEM, "simcal: out of memory");
		} else {
			for (int c = 0; c < 3; c++)
				level[(size_t)s->light_slot * 3 + c] = 1;
		}
	}
	if (!rc)
		rc = img_alloc(rad, tr->width, tr->height, 3, err);
	if (!rc && (rc = tr_synthesize(tr, mp, level, rad, 0, err)))
		img_free(rad);
	free(level);
	for (int m = 0; m < 2; m++)
		img_free(&mon[m]);
	return rc;
}

int simcal_frame(const struct rig *rig, const struct transport *tr, const struct simcal_shot *s,
		 struct vt_image *dn, struct vt_err *err)
{
	struct vt_image rad = { 0 };
	struct sensor_shot sh = { 0 };
	int rc;

	if (tr->camera >= rig->n_cameras)
		return vt_errf(err, -VT_ERANGE, "simcal: transport of camera %u", tr->camera);
	if ((rc = simcal_radiance(rig, tr, s, &rad, err)))
		return rc;
	sh.exposure_ms = s->exposure_ms;
	sh.gain = 1;
	sh.noise = s->noise;
	sh.seed = s->seed;
	rc = sensor_expose(&rig->cam[tr->camera], &rad, &sh, dn, err);
	img_free(&rad);
	return rc;
}
