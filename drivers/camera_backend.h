/*
 * camera_backend — what a camera backend implements and sees: the ops table and
 * the handle's fields (libmodbus's modbus-private.h is the model). Only
 * drivers/camera*.c and the drivers' tests include this; everyone else sees
 * drivers/camera.h, where struct camera is opaque.
 */
#ifndef VT_CAMERA_BACKEND_H
#define VT_CAMERA_BACKEND_H

#include "drivers/camera.h"

struct cam_ops {
	const char *name;
	int (*open)(struct camera *c, struct vt_err *err);  /* find by serial, configure */
	void (*close)(struct camera *c);
	int (*set_exposure)(struct camera *c, double exposure_us, struct vt_err *err);
	/* The exposure the camera applied, read back (optional: cam_applied_exposure only, so
	 * that a scan's exposure changes cost one round trip, not two). */
	int (*read_exposure)(struct camera *c, double *applied_us, struct vt_err *err);
	int (*trigger)(struct camera *c, struct vt_err *err);
	/* Wait for the triggered frame: 0, -VT_ETIMEOUT, -VT_EDEVICE (damaged), -ENODEV. */
	int (*wait)(struct camera *c, int timeout_ms, struct vt_image *dn, struct vt_err *err);
};

struct camera {
	const struct cam_ops *ops;
	struct rig_camera rig;      /* serial, size, bits, bayer */
	int index;                  /* rig camera index, for messages */
	double gain_db;
	double exposure_us;         /* as set; < 0 unknown */
	double applied_us;          /* what the camera applied for it (read back by
				     * cam_applied_exposure); < 0 not read since the last set */
	double dn_step;             /* DN between frame codes (cam_dn_step); 0 unknown */
	int frame_timeout_ms;       /* beyond the exposure */
	struct cam_status st;
	void *priv;
	void *worker;               /* capture thread of cam_capture_all (camera.c) */
	void (*last_trigger)(void *arg, size_t i, uint64_t t_ns); /* cam_set_last_trigger_hook */
	void *last_trigger_arg;
	size_t last_trigger_i;
};

extern const struct cam_ops cam_aravis_ops;

#endif
