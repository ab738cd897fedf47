#include "drivers/camera.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/log.h"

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
	c->exposure_us = -1;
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

int cam_capture_all(struct camera *const *cams, size_t n, double exposure_us,
		    struct vt_image *dn, int max_retries, struct vt_err *err)
{
	int rc;

	for (size_t i = 0; i < n; i++) {
		struct camera *c = cams[i];
		if (!c->st.connected)
			return vt_errf(err, -ENODEV, "camera %s (%d): not connected", c->rig.serial,
				       c->index);
		if (c->exposure_us != exposure_us) {
			if ((rc = c->ops->set_exposure(c, exposure_us, err)))
				return rc;
			c->exposure_us = exposure_us;
		}
		if (!dn[i].data &&
		    (rc = img_alloc(&dn[i], c->rig.width, c->rig.height, 3, err)))
			return rc;
	}
	/* all cameras of a step are triggered together, then collected */
	for (size_t i = 0; i < n; i++)
		if ((rc = cams[i]->ops->trigger(cams[i], err)))
			return rc;
	for (size_t i = 0; i < n; i++) {
		struct camera *c = cams[i];
		for (int attempt = 0;; attempt++) {
			rc = c->ops->wait(c, frame_timeout(c, exposure_us), &dn[i], err);
			if (rc == 0) {
				c->st.frames++;
				break;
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
			if ((rc = c->ops->trigger(c, err)))
				return rc;
		}
	}
	return 0;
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
