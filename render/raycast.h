/*
 * raycast — the renderer's ray casting against the opacity hull's splat
 * disks (render/render.h: why ray casting, not splatting): a uniform grid of
 * cells over the hull's points, walked front to back along a ray; the
 * nearest front-facing disk gives the surface point, and the normals of the
 * disks within one spacing behind it are averaged.
 *
 * Workload: one grid per loaded hull (~30k disks, a few ms to build); one
 * cast per pixel of every frame, read-only and thread-safe on a built grid.
 */
#ifndef VT_RAYCAST_H
#define VT_RAYCAST_H

#include <stdbool.h>
#include <stddef.h>

#include <stdint.h>

#include "lib/rig.h"
#include "lib/vecmath.h"
#include "render/hull.h"

struct ray_grid;

/* What a ray met. */
struct ray_hit {
	double t;               /* along the ray, in units of |d| */
	size_t point;           /* the nearest disk: index into the hull's points */
	struct vec3 p, n;       /* the surface point and its averaged unit normal */
};

/* The grid over h's points into *out (free with ray_grid_free); -ENOMEM. */
int ray_grid_build(const struct hull *h, struct ray_grid **out);
void ray_grid_free(struct ray_grid *g);

/* Nearest front-facing splat disk of h (grid g) along o + t d, t > 0; false if none. */
bool ray_cast(const struct hull *h, const struct ray_grid *g, struct vec3 o, struct vec3 d,
	      struct ray_hit *out);

/*
 * Which pixels of a pinhole camera `cam` (lab frame; no lens distortion)
 * can see a disk of h (object frame, turned into the lab by to_lab): mask
 * (W x H, caller's) is 1 where the centre ray passes within a disk's
 * bounding sphere's bounding box, widened by a pixel, else 0; a ray through
 * a 0 pixel meets no disk, so ray_cast need not be called (the rays of a
 * frame mostly miss the object, and walking the cells they cross was most of
 * the cast). False, mask unset, when the camera has distortion or a disk
 * reaches behind its image plane: cast every pixel then.
 */
bool ray_pinhole_mask(const struct hull *h, const struct rig_camera *cam, const struct mat3 *to_lab,
		      uint8_t *mask);

#endif
