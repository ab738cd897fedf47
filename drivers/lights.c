#include "drivers/lights_backend.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lib/log.h"

static const struct lights_ops *const backends[] = {&lights_udmx_ops};

int lights_open(const char *driver, unsigned vid, unsigned pid, int timeout_ms,
		struct lights **out, struct vt_err *err)
{
	const struct lights_ops *ops = NULL;
	struct lights *l;

	*out = NULL;
	for (size_t i = 0; i < sizeof(backends) / sizeof(backends[0]); i++)
		if (!strcmp(backends[i]->name, driver))
			ops = backends[i];
	if (!ops)
		return vt_errf(err, -VT_ECONFIG, "lights: unknown driver \"%s\" (known: udmx)",
			       driver);
	l = calloc(1, sizeof(*l));
	if (!l)
		return vt_errf(err, -ENOMEM, "lights: out of memory");
	l->ops = ops;
	l->vid = vid;
	l->pid = pid;
	l->timeout_ms = timeout_ms > 0 ? timeout_ms : 1000;
	*out = l;
	return ops->open(l, err);
}

void lights_close(struct lights *l)
{
	if (!l)
		return;
	l->ops->close(l);
	free(l);
}

int lights_probe(struct lights *l, struct vt_err *err)
{
	if (l->st.connected)
		return 0;
	return l->ops->open(l, err);
}

int lights_set_many(struct lights *l, const int *channels, const uint8_t *values, size_t n,
		    struct vt_err *err)
{
	uint8_t want[LIGHTS_CHANNELS + 1];
	int lo = LIGHTS_CHANNELS + 1, hi = 0, rc;

	memcpy(want, l->level, sizeof(want));
	for (size_t i = 0; i < n; i++) {
		if (channels[i] < 1 || channels[i] > LIGHTS_CHANNELS)
			return vt_errf(err, -VT_ERANGE, "lights: DMX channel %d outside 1..%d",
				       channels[i], LIGHTS_CHANNELS);
		want[channels[i]] = values[i];
		if (channels[i] < lo)
			lo = channels[i];
		if (channels[i] > hi)
			hi = channels[i];
	}
	if (!n)
		return 0;
	if (!l->st.connected && (rc = l->ops->open(l, err)))
		return rc;
	/* a replugged interface powers up dark: restore what we had set first */
	if (l->lost && l->max_channel > 0) {
		if ((rc = l->ops->set_range(l, 1, l->level + 1, (size_t)l->max_channel, err))) {
			if (!l->st.connected)
				l->lost = true;
			return rc;
		}
		l->st.reopens++;
		vt_info("lights", "device %04x:%04x back; %d channels restored", l->vid, l->pid,
			l->max_channel);
	}
	l->lost = false;
	/* one range transfer from the lowest to the highest changed channel */
	rc = l->ops->set_range(l, lo, want + lo, (size_t)(hi - lo + 1), err);
	if (rc) {
		if (!l->st.connected)
			l->lost = true;
		return rc;
	}
	memcpy(l->level, want, sizeof(want));
	if (hi > l->max_channel)
		l->max_channel = hi;
	return 0;
}

int lights_set(struct lights *l, int channel, uint8_t value, struct vt_err *err)
{
	return lights_set_many(l, &channel, &value, 1, err);
}

int lights_all_off(struct lights *l, struct vt_err *err)
{
	int ch[LIGHTS_CHANNELS];
	uint8_t v[LIGHTS_CHANNELS];
	size_t n = 0;

	for (int c = 1; c <= l->max_channel; c++) {
		ch[n] = c;
		v[n++] = 0;
	}
	return lights_set_many(l, ch, v, n, err);
}

const struct lights_status *lights_get_status(const struct lights *l) { return &l->st; }
