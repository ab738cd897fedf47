#include "daemon/seq_expo.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "lib/exrio.h"
#include "lib/half.h"
#include "workers/exposure.h"

struct seq_meter {
	size_t pos1;            /* 1 + the position metered, 0 = empty */
	struct expo_meter m;
};

/* The summary of one merged capture, radiance rounded as the half EXR channel holds it. */
static int meter_of(const struct vt_image *rad, const struct vt_image *var,
		    const struct vt_image *flags, bool round_half, struct expo_meter *m)
{
	struct vt_image r = { 0 };

	if (round_half) {
		if (img_alloc(&r, rad->width, rad->height, 3, NULL))
			return -ENOMEM;
		for (size_t i = 0; i < img_count(rad); i++)
			r.data[i] = half_round(rad->data[i]);
		rad = &r;
	}
	expo_meter_image(rad, var, flags, m);
	img_free(&r);
	return 0;
}

static struct seq_meter *slot(struct sequencer *s, size_t k, int cam)
{
	size_t n = (size_t)RIG_MAX_CAMERAS * s->plan.steps_per_position;

	if (!s->meter) {
		s->meter = calloc(n, sizeof(struct seq_meter));
		if (!s->meter)
			return NULL;
	}
	return &((struct seq_meter *)s->meter)[k * RIG_MAX_CAMERAS + (size_t)cam];
}

void seq_expo_store(struct sequencer *s, const struct plan_step *st, int cam,
		    const struct vt_image *rad, const struct vt_image *var,
		    const struct vt_image *flags)
{
	struct expo_meter m;

	if (!s->plan.adaptive || !st->hdr || s->calib || !var || !var->data)
		return;
	if (meter_of(rad, var, flags, true, &m))
		return; /* out of memory: the next position reads the file */
	pthread_mutex_lock(&s->meter_mu);
	struct seq_meter *sm = slot(s, st->k, cam);
	if (sm) {
		sm->m = m;
		sm->pos1 = st->pos + 1;
	}
	pthread_mutex_unlock(&s->meter_mu);
}

/* The metering of step k at position pos - 1 from its file; false if there is none. */
static bool meter_from_file(struct sequencer *s, const struct plan_step *st, int cam,
			    struct expo_meter *m)
{
	static const char *const names[7] = { "R", "G", "B", "variance.R", "variance.G",
					      "variance.B", "flags" };
	struct plan_step prev;
	struct vt_image all = { 0 }, rad = { 0 }, var = { 0 }, fl = { 0 };
	struct vt_err err = { "" };
	char dir[PATH_MAX], path[PATH_MAX + 64];
	bool ok = false;

	if (plan_step(&s->plan, st->id - s->plan.steps_per_position,
		      s->rig.mon[RIG_BACK].width_px, s->rig.mon[RIG_BACK].height_px,
		      s->rig.mon[RIG_BOTTOM].width_px, s->rig.mon[RIG_BOTTOM].height_px, &prev))
		return false;
	spool_viewpoint_dir(s->scan_dir, prev.pos, cam, dir, sizeof(dir));
	snprintf(path, sizeof(path), "%s/%s", dir, prev.image.file);
	if (access(path, F_OK) || exrio_read(path, names, 7, &all, &err))
		return false; /* none, or no variance channel: the whole bracket */
	if (!img_alloc(&rad, all.width, all.height, 3, NULL) &&
	    !img_alloc(&var, all.width, all.height, 3, NULL) &&
	    !img_alloc(&fl, all.width, all.height, 1, NULL)) {
		for (size_t p = 0; p < all.width * all.height; p++) {
			for (int c = 0; c < 3; c++) {
				rad.data[p * 3 + c] = all.data[p * 7 + c];
				var.data[p * 3 + c] = all.data[p * 7 + 3 + c];
			}
			fl.data[p] = all.data[p * 7 + 6];
		}
		ok = !meter_of(&rad, &var, &fl, false, m);
	}
	img_free(&all);
	img_free(&rad);
	img_free(&var);
	img_free(&fl);
	return ok;
}

uint32_t seq_expo_choose(struct sequencer *s, const struct plan_step *st)
{
	const struct plan *p = &s->plan;
	struct expo_target t = { .rel_sd = p->target_rel_sd, .floor_frac = p->floor_frac,
				 .headroom = p->headroom, .vs_fixed = p->vs_fixed,
				 .mask_frac = p->mask_frac, .mask_min = p->mask_min };
	double br[PLAN_MAX_BRACKET], gain = pow(10.0, p->gain_db / 20.0);
	uint32_t all = (1u << p->n_bracket) - 1, mask = 0;

	if (!p->adaptive || !st->hdr || s->calib || st->pos == 0 || p->n_bracket > EXPO_MAX)
		return 0;
	for (size_t i = 0; i < p->n_bracket; i++)
		br[i] = p->bracket_us[i] / 1000;
	for (size_t i = 0; i < st->n_cameras; i++) {
		int cam = st->camera[i];
		struct expo_meter m;
		bool have = false;
		pthread_mutex_lock(&s->meter_mu);
		struct seq_meter *sm = slot(s, st->k, cam);
		if (sm && sm->pos1 == st->pos) { /* position pos - 1's */
			m = sm->m;
			have = true;
		}
		pthread_mutex_unlock(&s->meter_mu);
		if (!have && !meter_from_file(s, st, cam, &m))
			return 0;
		mask |= expo_choose(&s->rig.cam[cam], gain, br, p->n_bracket, &m, &t, NULL);
	}
	return mask == all ? 0 : mask;
}

void seq_expo_free(struct sequencer *s)
{
	pthread_mutex_lock(&s->meter_mu);
	free(s->meter);
	s->meter = NULL;
	pthread_mutex_unlock(&s->meter_mu);
}
