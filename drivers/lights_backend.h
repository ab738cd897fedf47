/*
 * lights_backend — what a lights backend implements and sees: the ops table and
 * the handle's fields (libmodbus's modbus-private.h is the model). Only
 * drivers/lights*.c and the drivers' tests include this; everyone else sees
 * drivers/lights.h, where struct lights is opaque.
 */
#ifndef VT_LIGHTS_BACKEND_H
#define VT_LIGHTS_BACKEND_H

#include "drivers/lights.h"

struct lights_ops {
	const char *name;
	int (*open)(struct lights *l, struct vt_err *err);   /* find and open the device */
	void (*close)(struct lights *l);
	/* Set channels first..first+n-1 (1-based DMX) to values. */
	int (*set_range)(struct lights *l, int first, const uint8_t *values, size_t n,
			 struct vt_err *err);
};

struct lights {
	const struct lights_ops *ops;
	unsigned vid, pid;
	int timeout_ms;
	uint8_t level[LIGHTS_CHANNELS + 1]; /* last value set, by DMX channel (1-based) */
	int max_channel;          /* highest channel ever set */
	bool lost;                /* the device went away: restore every channel when back */
	struct lights_status st;
	void *priv;
};

extern const struct lights_ops lights_udmx_ops;

#endif
