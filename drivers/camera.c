#include "drivers/camera_backend.h"

#include <errno.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "lib/log.h"
#include "lib/monoclock.h"

static void worker_stop(struct camera *c);

static const struct cam_ops *const backends[] = {&cam_aravis_ops};

int cam_open(const char *driver, const struct rig_camera *rig, int index, double gain_db,
	     int frame_timeout_ms, struct camera **out, struct vt_err *err)
{
	const struct cam_ops *ops = NULL;
	struct camera *c;

	*out = NULL;
	for (size_t i = 0; i < sizeof(backends) / sizeof(backends[0]); i++)
		if (!strcmp(backends[i]->name, driver))
			ops = backends[i];
	if (!ops)
		return vt_errf(err, -VT_ECONFIG, "camera: unknown driver \"%s\" (known: aravis)",
			       driver);
	c = calloc(1, sizeof(*c));
	if (!c)
		return vt_errf(err, -ENOMEM, "camera: out of memory");
	c->ops = ops;
	c->rig = *rig;
	c->index = index;
	c->gain_db = gain_db;
	c->exposure_us = -1;
	c->frame_timeout_ms = frame_timeout_ms > 0 ? frame_timeout_ms : 2000;
	*out = c;
	return ops->open(c, err);
}

void cam_close(struct camera *c)
{
	if (!c)
		return;
	worker_stop(c);
	c->ops->close(c);
	free(c);
}

int cam_reconnect(struct camera *c, struct vt_err *err)
{
	double exp = c->exposure_us;
	int rc;

	c->ops->close(c);
	c->st.connected = false;
	rc = c->ops->open(c, err);
	if (rc)
		return rc;
	c->st.reconnects++;
	vt_info("camera", "%s: reconnected", c->rig.serial);
	c->exposure_us = c->applied_us = -1;
	if (exp > 0)
		rc = c->ops->set_exposure(c, exp, err);
	if (!rc)
		c->exposure_us = exp;
	return rc;
}

static int frame_timeout(const struct camera *c, double exposure_us)
{
	return c->frame_timeout_ms + (int)(exposure_us / 1000.0) + 1;
}

/*
 * One camera: exposure, trigger, frame (with re-triggers). Runs on the
 * camera's thread; on_trigger(arg, j) after the first trigger, if not NULL.
 */
static int capture_one(struct camera *c, double exposure_us, struct vt_image *dn,
		       int max_retries, void (*on_trigger)(void *arg, size_t j), void *arg,
		       size_t j, bool last, struct vt_err *err)
{
	double t0;
	int rc;

	if (!c->st.connected)
		return vt_errf(err, -ENODEV, "camera %s (%d): not connected", c->rig.serial,
			       c->index);
	if (c->exposure_us != exposure_us) {
		t0 = mono_s();
		c->applied_us = -1; /* read back only when asked (cam_applied_exposure) */
		rc = c->ops->set_exposure(c, exposure_us, err);
		c->st.t_set_s += mono_s() - t0;
		if (rc)
			return rc;
		c->exposure_us = exposure_us;
	}
	if (!dn->data && (rc = img_alloc(dn, c->rig.width, c->rig.height, 3, err)))
		return rc;
	t0 = mono_s();
	rc = c->ops->trigger(c, err);
	c->st.t_trigger_s += mono_s() - t0;
	if (rc)
		return rc;
	if (last && c->last_trigger)
		c->last_trigger(c->last_trigger_arg, c->last_trigger_i, mono_ns());
	if (on_trigger)
		on_trigger(arg, j);
	for (int attempt = 0;; attempt++) {
		t0 = mono_s();
		rc = c->ops->wait(c, frame_timeout(c, exposure_us), dn, err);
		c->st.t_wait_s += mono_s() - t0;
		if (rc == 0) {
			c->st.frames++;
			return 0;
		}
		if (rc == -VT_ETIMEOUT)
			c->st.timeouts++;
		else if (rc == -VT_EDEVICE)
			c->st.bad_buffers++;
		else
			return rc;
		if (attempt >= max_retries) {
			/* frames that never come: the stream may be lost; reconnect later */
			c->ops->close(c);
			c->st.connected = false;
			return vt_err_prefix(err, rc == -VT_ETIMEOUT ? -ENODEV : rc,
					     "camera %s (%d): gave up after %d retries",
					     c->rig.serial, c->index, attempt);
		}
		c->st.retries++;
		vt_debug("camera", "%s: %s; re-triggering", c->rig.serial, err ? err->msg : "");
		t0 = mono_s();
		rc = c->ops->trigger(c, err);
		c->st.t_trigger_s += mono_s() - t0;
		if (rc)
			return rc;
	}
}

/* One camera's share of a bracket: exposure_us[j] into dn[j], j < n_exp. */
static int capture_bracket_one(struct camera *c, const double *exposure_us, size_t n_exp,
			       struct vt_image *dn, int max_retries,
			       void (*on_trigger)(void *arg, size_t j), void *arg,
			       struct vt_err *err)
{
	for (size_t j = 0; j < n_exp; j++) {
		int rc = capture_one(c, exposure_us[j], &dn[j], max_retries, on_trigger, arg, j,
				     j + 1 == n_exp, err);
		if (rc)
			return rc;
	}
	return 0;
}

/* A camera's capture thread and its one job slot (a bracket). */
struct cam_worker {
	pthread_t thread;
	pthread_mutex_t mu;
	pthread_cond_t cv;
	bool busy, quit;
	struct camera *c;
	const double *exposure_us;
	size_t n_exp;
	struct vt_image *dn;
	void (*on_trigger)(void *arg, size_t j);
	void *arg;
	int max_retries, rc;
	struct vt_err err;
};

static void *worker_main(void *arg)
{
	struct cam_worker *w = arg;

	pthread_mutex_lock(&w->mu);
	for (;;) {
		while (!w->busy && !w->quit)
			pthread_cond_wait(&w->cv, &w->mu);
		if (!w->busy)
			break;
		pthread_mutex_unlock(&w->mu);
		w->err.msg[0] = 0;
		int rc = capture_bracket_one(w->c, w->exposure_us, w->n_exp, w->dn, w->max_retries,
					     w->on_trigger, w->arg, &w->err);
		pthread_mutex_lock(&w->mu);
		w->rc = rc;
		w->busy = false;
		pthread_cond_broadcast(&w->cv);
	}
	pthread_mutex_unlock(&w->mu);
	return NULL;
}

static struct cam_worker *worker_get(struct camera *c)
{
	struct cam_worker *w = c->worker;

	if (w)
		return w;
	w = calloc(1, sizeof(*w));
	if (!w)
		return NULL;
	w->c = c;
	pthread_mutex_init(&w->mu, NULL);
	pthread_cond_init(&w->cv, NULL);
	if (pthread_create(&w->thread, NULL, worker_main, w)) {
		pthread_mutex_destroy(&w->mu);
		pthread_cond_destroy(&w->cv);
		free(w);
		return NULL;
	}
	c->worker = w;
	return w;
}

static void worker_stop(struct camera *c)
{
	struct cam_worker *w = c->worker;

	if (!w)
		return;
	pthread_mutex_lock(&w->mu);
	while (w->busy)
		pthread_cond_wait(&w->cv, &w->mu);
	w->quit = true;
	pthread_cond_broadcast(&w->cv);
	pthread_mutex_unlock(&w->mu);
	pthread_join(w->thread, NULL);
	pthread_mutex_destroy(&w->mu);
	pthread_cond_destroy(&w->cv);
	free(w);
	c->worker = NULL;
}

int cam_capture_all(struct camera *const *cams, size_t n, double exposure_us,
		    struct vt_image *dn, int max_retries, struct vt_err *err)
{
	return cam_capture_bracket(cams, n, &exposure_us, 1, dn, max_retries, NULL, NULL, err);
}

int cam_capture_bracket(struct camera *const *cams, size_t n, const double *exposure_us,
			size_t n_exp, struct vt_image *dn, int max_retries,
			void (*on_trigger)(void *arg, size_t j), void *arg, struct vt_err *err)
{
	struct cam_worker *w[RIG_MAX_CAMERAS] = {NULL};
	int rc = 0;

	if (n > RIG_MAX_CAMERAS || n_exp < 1)
		return vt_errf(err, -VT_ERANGE, "cameras: %zu at once (at most %d), %zu exposures",
			       n, RIG_MAX_CAMERAS, n_exp);
	for (size_t i = 0; i < n; i++)
		if (!cams[i]->st.connected)
			return vt_errf(err, -ENODEV, "camera %s (%d): not connected",
				       cams[i]->rig.serial, cams[i]->index);
	if (n == 1)
		return capture_bracket_one(cams[0], exposure_us, n_exp, dn, max_retries, on_trigger,
					   arg, err);
	/* all cameras of a step start together, each on its own thread */
	for (size_t i = 0; i < n; i++) {
		if (!(w[i] = worker_get(cams[i])))
			return vt_errf(err, -EAGAIN, "camera %s (%d): cannot start its capture thread",
				       cams[i]->rig.serial, cams[i]->index);
	}
	for (size_t i = 0; i < n; i++) {
		pthread_mutex_lock(&w[i]->mu);
		w[i]->exposure_us = exposure_us;
		w[i]->n_exp = n_exp;
		w[i]->dn = &dn[i * n_exp];
		w[i]->on_trigger = i == 0 ? on_trigger : NULL;
		w[i]->arg = arg;
		w[i]->max_retries = max_retries;
		w[i]->busy = true;
		pthread_cond_broadcast(&w[i]->cv);
		pthread_mutex_unlock(&w[i]->mu);
	}
	for (size_t i = 0; i < n; i++) {
		pthread_mutex_lock(&w[i]->mu);
		while (w[i]->busy)
			pthread_cond_wait(&w[i]->cv, &w[i]->mu);
		if (w[i]->rc && !rc) {
			rc = w[i]->rc;
			if (err)
				*err = w[i]->err;
		}
		pthread_mutex_unlock(&w[i]->mu);
	}
	return rc;
}

static inline float at(const float *raw, size_t w, size_t h, long x, long y)
{
	if (x < 0)
		x = 1;
	if (y < 0)
		y = 1;
	if ((size_t)x >= w)
		x = (long)w - 2;
	if ((size_t)y >= h)
		y = (long)h - 2;
	if (x < 0)
		x = 0;
	if (y < 0)
		y = 0;
	return raw[(size_t)y * w + (size_t)x];
}

void cam_demosaic_rggb(const float *raw, size_t w, size_t h, float *rgb)
{
	for (size_t y = 0; y < h; y++)
		for (size_t x = 0; x < w; x++) {
			long X = (long)x, Y = (long)y;
			float *o = rgb + (y * w + x) * 3;
			float c = raw[y * w + x];
			float cross = (at(raw, w, h, X - 1, Y) + at(raw, w, h, X + 1, Y) +
				       at(raw, w, h, X, Y - 1) + at(raw, w, h, X, Y + 1)) / 4;
			float diag = (at(raw, w, h, X - 1, Y - 1) + at(raw, w, h, X + 1, Y - 1) +
				      at(raw, w, h, X - 1, Y + 1) + at(raw, w, h, X + 1, Y + 1)) / 4;
			float horiz = (at(raw, w, h, X - 1, Y) + at(raw, w, h, X + 1, Y)) / 2;
			float vert = (at(raw, w, h, X, Y - 1) + at(raw, w, h, X, Y + 1)) / 2;
			bool even_x = !(x & 1), even_y = !(y & 1);
			if (even_y && even_x) { /* R */
				o[0] = c, o[1] = cross, o[2] = diag;
			} else if (even_y) { /* G on a red row */
				o[0] = horiz, o[1] = c, o[2] = vert;
			} else if (even_x) { /* G on a blue row */
				o[0] = vert, o[1] = c, o[2] = horiz;
			} else { /* B */
				o[0] = diag, o[1] = cross, o[2] = c;
			}
		}
}

const struct cam_status *cam_get_status(const struct camera *c) { return &c->st; }

void cam_set_last_trigger_hook(struct camera *c, void (*fn)(void *arg, size_t i, uint64_t t_ns),
			       void *arg, size_t i)
{
	c->last_trigger = fn;
	c->last_trigger_arg = arg;
	c->last_trigger_i = i;
}

double cam_exposure_us(const struct camera *c) { return c->exposure_us; }

int cam_applied_exposure(struct camera *c, double exposure_us, double *applied_us,
			 struct vt_err *err)
{
	int rc;

	*applied_us = exposure_us;
	if (!c->st.connected)
		return vt_errf(err, -ENODEV, "camera %s (%d): not connected", c->rig.serial,
			       c->index);
	if (c->exposure_us != exposure_us) {
		c->applied_us = -1;
		if ((rc = c->ops->set_exposure(c, exposure_us, err)))
			return rc;
		c->exposure_us = exposure_us;
	}
	if (c->applied_us <= 0) {
		double got = exposure_us;
		if (c->ops->read_exposure && (rc = c->ops->read_exposure(c, &got, err)))
			return rc;
		c->applied_us = got;
	}
	*applied_us = c->applied_us;
	return 0;
}
double cam_dn_step(const struct camera *c) { return c->dn_step > 0 ? c->dn_step : 1; }
