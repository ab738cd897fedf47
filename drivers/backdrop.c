#include "drivers/backdrop_backend.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lib/monoclock.h"

static const struct bd_ops *const backends[] = {&bd_shm_ops, &bd_drm_ops};

uint64_t bd_now_ns(void) { return mono_ns(); }

int bd_open(const char *spec, const struct rig *rig, struct backdrop **out, struct vt_err *err)
{
	const struct bd_ops *ops = NULL;
	const char *colon = strchr(spec, ':');
	struct backdrop *bd;
	int rc;

	*out = NULL;
	for (size_t i = 0; colon && i < sizeof(backends) / sizeof(backends[0]); i++)
		if (strlen(backends[i]->name) == (size_t)(colon - spec) &&
		    !strncmp(backends[i]->name, spec, (size_t)(colon - spec)))
			ops = backends[i];
	if (!ops)
		return vt_errf(err, -VT_ECONFIG,
			       "backdrop \"%s\": expected shm:PREFIX or drm:/dev/dri/cardN", spec);
	if (rig->n_monitors == 0 || rig->n_monitors > RIG_MAX_MONITORS)
		return vt_errf(err, -VT_ECONFIG, "backdrop: the rig has %zu monitors",
			       rig->n_monitors);
	bd = calloc(1, sizeof(*bd));
	if (!bd)
		return vt_errf(err, -ENOMEM, "backdrop: out of memory");
	bd->ops = ops;
	bd->n_monitors = rig->n_monitors;
	for (size_t m = 0; m < rig->n_monitors; m++) {
		bd->mon[m] = rig->mon[m];
		rc = img_alloc(&bd->frame[m], rig->mon[m].width_px, rig->mon[m].height_px, 3, err);
		if (rc)
			goto out_free;
	}
	rc = ops->open(bd, colon + 1, err);
	if (rc)
		goto out_free;
	*out = bd;
	return 0;
out_free:
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++)
		img_free(&bd->frame[m]);
	free(bd);
	return rc;
}

void bd_close(struct backdrop *bd)
{
	if (!bd)
		return;
	bd->ops->close(bd);
	for (size_t m = 0; m < RIG_MAX_MONITORS; m++) {
		img_free(&bd->frame[m]);
		img_free(&bd->next[m]);
	}
	free(bd);
}

bool bd_same_pattern(const struct pattern *a, const struct pattern *b)
{
	if (a->kind != b->kind)
		return false;
	switch (a->kind) {
	case PAT_BLACK:
		return true;
	case PAT_WHITE:
		return !memcmp(a->c1, b->c1, sizeof(a->c1));
	case PAT_SWEEP:
		return a->dir[0] == b->dir[0] && a->dir[1] == b->dir[1] &&
		       a->offset_px == b->offset_px && a->sigma_px == b->sigma_px &&
		       !memcmp(a->c1, b->c1, sizeof(a->c1));
	case PAT_SINUSOID:
		return a->dir[0] == b->dir[0] && a->dir[1] == b->dir[1] &&
		       a->wavelength_px == b->wavelength_px && a->phase == b->phase &&
		       !memcmp(a->c0, b->c0, sizeof(a->c0)) && !memcmp(a->c1, b->c1, sizeof(a->c1));
	case PAT_GRAY:
		return a->dir[0] == b->dir[0] && a->bit == b->bit && a->invert == b->invert &&
		       !memcmp(a->c1, b->c1, sizeof(a->c1));
	case PAT_RAMP:
		return a->dir[0] == b->dir[0] && a->dir[1] == b->dir[1] &&
		       a->offset_px == b->offset_px && a->length_px == b->length_px &&
		       !memcmp(a->c0, b->c0, sizeof(a->c0)) && !memcmp(a->c1, b->c1, sizeof(a->c1));
	case PAT_FLAT:
		return !memcmp(a->c1, b->c1, sizeof(a->c1));
	default:
		return false;
	}
}

void bd_set_shot(struct backdrop *bd, uint64_t tag)
{
	if (bd->shot == tag)
		return;
	bd->shot = tag;
	for (size_t m = 0; m < bd->n_monitors; m++)
		bd->have_shown[m] = false; /* the next show publishes the tag */
}

int bd_show(struct backdrop *bd, int m, const struct pattern *pat, struct vt_err *err)
{
	int rc;

	if (m < 0 || (size_t)m >= bd->n_monitors)
		return vt_errf(err, -VT_ERANGE, "backdrop: no monitor %d", m);
	if (bd->have_shown[m] && bd_same_pattern(&bd->shown[m], pat))
		return 0;
	if (bd->have_next[m] && bd->next_in_place[m] && bd_same_pattern(&bd->next_pat[m], pat)) {
		/* rendered ahead in the backend's own buffer: only publish it */
		bd->have_next[m] = bd->next_in_place[m] = false;
		bd->have_shown[m] = false;
		if ((rc = bd->ops->publish_begun(bd, m, err)))
			return rc;
		goto shown;
	}
	if (bd->have_next[m] && bd->next_in_place[m]) /* the publish below overwrites it */
		bd->have_next[m] = bd->next_in_place[m] = false;
	if (bd->have_next[m] && bd_same_pattern(&bd->next_pat[m], pat)) {
		struct vt_image t = bd->frame[m]; /* rendered ahead: swap it in */
		bd->frame[m] = bd->next[m];
		bd->next[m] = t;
		bd->have_next[m] = false;
	} else if (pat->kind == PAT_IMAGE) {
		/* a picture file (a calibration plan's pin): read and resampled, then shown */
		struct vt_image im = {0};
		if ((rc = pat_render(pat, bd->mon[m].width_px, bd->mon[m].height_px, &im, err)))
			return vt_err_prefix(err, rc, "backdrop %s", bd->mon[m].name);
		if (img_count(&im) != img_count(&bd->frame[m])) {
			img_free(&im);
			return vt_errf(err, -VT_ERANGE, "backdrop %s: picture of the wrong size",
				       bd->mon[m].name);
		}
		memcpy(bd->frame[m].data, im.data, img_count(&im) * sizeof(float));
		img_free(&im);
	} else if ((rc = pat_render_into(pat, &bd->frame[m], err))) {
		return vt_err_prefix(err, rc, "backdrop %s", bd->mon[m].name);
	}
	/* a failed publication leaves the panel in an unknown state */
	bd->have_shown[m] = false;
	if ((rc = bd->ops->publish(bd, m, &bd->frame[m], err)))
		return rc;
shown:
	bd->shown[m] = *pat;
	bd->have_shown[m] = true;
	bd->frames++;
	return 0;
}

int bd_prepare(struct backdrop *bd, int m, const struct pattern *pat, struct vt_err *err)
{
	int rc;

	if (m < 0 || (size_t)m >= bd->n_monitors)
		return vt_errf(err, -VT_ERANGE, "backdrop: no monitor %d", m);
	if ((bd->have_shown[m] && bd_same_pattern(&bd->shown[m], pat)) ||
	    (bd->have_next[m] && bd_same_pattern(&bd->next_pat[m], pat)))
		return 0;
	bd->have_next[m] = bd->next_in_place[m] = false;
	float *px = bd->ops->begin_frame && bd->ops->publish_begun ? bd->ops->begin_frame(bd, m)
								 : NULL;
	if (px) { /* a view of the backend's buffer, never freed here */
		struct vt_image view = bd->frame[m];
		view.data = px;
		if ((rc = pat_render_into(pat, &view, err)))
			return vt_err_prefix(err, rc, "backdrop %s", bd->mon[m].name);
		bd->next_in_place[m] = true;
	} else {
		if (!bd->next[m].data &&
		    (rc = img_alloc(&bd->next[m], bd->mon[m].width_px, bd->mon[m].height_px, 3,
				    err)))
			return rc;
		if ((rc = pat_render_into(pat, &bd->next[m], err)))
			return vt_err_prefix(err, rc, "backdrop %s", bd->mon[m].name);
	}
	bd->next_pat[m] = *pat;
	bd->have_next[m] = true;
	return 0;
}

uint64_t bd_lit_at_ns(const struct backdrop *bd, int m)
{
	return m >= 0 && (size_t)m < bd->n_monitors ? bd->lit_at_ns[m] : 0;
}

uint64_t bd_latency_ns(const struct backdrop *bd, int m)
{
	return m >= 0 && (size_t)m < bd->n_monitors ? bd->latency_ns[m] : 0;
}

uint64_t bd_wait_visible(struct backdrop *bd)
{
	uint64_t until = 0, start = bd_now_ns(), now;

	for (size_t m = 0; m < bd->n_monitors; m++)
		if (bd->visible_at_ns[m] > until)
			until = bd->visible_at_ns[m];
	now = start;
	while (now < until) {
		uint64_t d = until - now;
		struct timespec ts = {(time_t)(d / 1000000000u), (long)(d % 1000000000u)};
		nanosleep(&ts, NULL);
		now = bd_now_ns();
	}
	return now - start;
}

static uint8_t srgb8(float v)
{
	double x, y;

	if (!(v > 0))
		return 0; /* NaN and negatives show black */
	if (v >= 1)
		return 255;
	x = v;
	y = x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1 / 2.4) - 0.055;
	return (uint8_t)lrint(y * 255.0);
}

void bd_rgb_to_xrgb8888(const float *rgb, size_t n, uint32_t *out)
{
	for (size_t i = 0; i < n; i++)
		out[i] = (uint32_t)srgb8(rgb[3 * i]) << 16 | (uint32_t)srgb8(rgb[3 * i + 1]) << 8 |
			 srgb8(rgb[3 * i + 2]);
}

int bd_choose_mode(const struct bd_mode *modes, size_t n, unsigned want_w, unsigned want_h)
{
	int best = -1;

	for (size_t i = 0; i < n; i++)
		if (modes[i].width == want_w && modes[i].height == want_h &&
		    (best < 0 || modes[i].refresh_mhz > modes[best].refresh_mhz))
			best = (int)i;
	if (best >= 0)
		return best;
	for (size_t i = 0; i < n; i++)
		if (modes[i].preferred)
			return (int)i;
	return n ? 0 : -1;
}

unsigned long bd_frames(const struct backdrop *bd) { return bd->frames; }
