/*
 * turntable_backend — what a turntable backend implements and sees: the ops table and
 * the handle's fields (libmodbus's modbus-private.h is the model). Only
 * drivers/turntable*.c and the drivers' tests include this; everyone else sees
 * drivers/turntable.h, where struct turntable is opaque.
 */
#ifndef VT_TURNTABLE_BACKEND_H
#define VT_TURNTABLE_BACKEND_H

#include "drivers/turntable.h"

struct tt_ops {
	const char *name;
	int (*open)(struct turntable *tt, struct vt_err *err);
	void (*close)(struct turntable *tt);
	/* Read the drive's state into tt->st. */
	int (*poll)(struct turntable *tt, struct vt_err *err);
	/* Start a homing run / an absolute move / a stop; return once the drive took it. */
	int (*start_home)(struct turntable *tt, struct vt_err *err);
	int (*start_move)(struct turntable *tt, double target_deg, double speed_dps,
			  double accel_dps2, struct vt_err *err);
	int (*stop)(struct turntable *tt, struct vt_err *err);
	int (*clear_fault)(struct turntable *tt, struct vt_err *err);
};

struct turntable {
	const struct tt_ops *ops;
	char name[32];            /* "object", "lights": named in every message */
	struct rig_turntable rig;
	int timeout_ms;           /* per request */
	struct tt_status st;
	void *priv;               /* backend state */
};

/* The Modbus backend (turntable_modbus.c). */
extern const struct tt_ops tt_modbus_ops;

#endif
