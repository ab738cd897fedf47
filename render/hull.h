/*
 * hull — the opacity hull's geometry (paper §5.2): an image-based visual hull
 * from the binary silhouettes of every viewpoint, resampled along the three
 * axes into layered depth images (LDIs) and merged into surface points with a
 * normal, a splat radius and one visibility bit per viewpoint.
 *
 * Frames: everything here is in the object frame, i.e. the lab frame at
 * turntable angle 0. A viewpoint (camera c at turntable position θ) is camera
 * c's pose rotated by −θ about z (hull_camera_to_object); the object turns by
 * +θ (X_lab = R_z(θ) X_obj), as in the simulator.
 *
 * Construction:
 *  1. a conservative box: the coarse cells whose projection overlaps every
 *     silhouette's bounding rectangle (views whose silhouette is empty are
 *     ignored), padded;
 *  2. three LDIs with spacing h = longest box side / resolution: per ray along
 *     an axis, the intersection over all views of the intervals in which the
 *     ray projects inside the silhouette (the silhouette cone), each view
 *     marched at half-pixel steps in its image and boundaries refined by
 *     bisection on the bilinearly interpolated silhouette (threshold 0.5), so
 *     the hull is sub-pixel smooth rather than staircased;
 *  3. an occupancy grid (spacing h) from the LDIs: per voxel the mean over the
 *     three axes of the inside fraction of the LDI ray through its centre;
 *  4. normals: the gradient of the smoothed occupancy; every LDI interval
 *     endpoint becomes a point, kept only from the axis it is well sampled
 *     along (|n · axis| >= 0.55: the layered depth cube's merge, no holes, little
 *     redundancy); the splat radius covers the LDI cell lifted onto the
 *     tangent plane (its far corner, +10 %), so the disks leave no holes;
 *  5. visibility per viewpoint by marching the occupancy grid (steps of 0.75 h) from the point
 *     to the camera centre (occluded where occupancy > 0.5 beyond 1.5 h), the
 *     point also projecting inside the view's image and not facing away.
 *
 * Workload: 24 viewpoints at 160x120, resolution 128: ~30k points in about a
 * second on 2 cores; 432 viewpoints scale the LDI and visibility steps
 * linearly.
 */
#ifndef VT_HULL_H
#define VT_HULL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"
#include "lib/image.h"
#include "lib/rig.h"

#define HULL_MAX_VIEWS 4096
#define HULL_MIN_RESOLUTION 8
#define HULL_MAX_RESOLUTION 1024

/* One viewpoint given to the builder. */
struct hull_view {
	struct rig_camera cam;          /* object frame, the silhouette's size */
	const struct vt_image *sil;     /* borrowed: silhouette, W x H x >= 1 */
	size_t sil_channel;             /* channel holding S (> 0.5 = object) */
	int32_t pos, camera;            /* turntable position and camera index */
	double turntable_deg;
};

/* What hull.bin records per viewpoint (bit i of a point's vector is view i). */
struct hull_view_info {
	int32_t pos, camera;
	double turntable_deg;
};

struct hull_point {
	float p[3];                     /* mm, object frame */
	float n[3];                     /* unit outward normal */
	float radius;                   /* splat radius, mm */
	uint32_t axis;                  /* LDI axis it came from: 0 x, 1 y, 2 z */
};

struct hull {
	size_t n_points;
	struct hull_point *pt;          /* owned */
	size_t n_views;
	struct hull_view_info *view;    /* owned, n_views */
	size_t vis_words;               /* 64-bit words per point: ceil(n_views / 64) */
	uint64_t *vis;                  /* owned, n_points x vis_words */
	double bmin[3], bmax[3];        /* the occupancy grid's box, mm */
	double spacing;                 /* h, mm */
	uint32_t dim[3];                /* occupancy grid size, voxels */
	uint8_t *occ;                   /* owned: occupancy 0..255 (255 = inside), x fastest */
	uint32_t resolution;            /* as built */
};

struct hull_opts {
	size_t resolution;              /* LDI samples along the longest box side (default 128) */
	double threshold;               /* silhouette threshold (default 0.5) */
	int threads;                    /* 0: par_threads() */
};

void hull_opts_default(struct hull_opts *o);

/* Camera `lab` (lab frame) seen from the object at turntable angle tt_deg. */
void hull_camera_to_object(const struct rig_camera *lab, double tt_deg, struct rig_camera *obj);

/*
 * Build the hull of n views (n <= HULL_MAX_VIEWS). Errors: no view, a
 * silhouette of the wrong size, empty silhouettes everywhere, an empty hull
 * (inconsistent silhouettes or poses). Free with hull_free.
 */
int hull_build(const struct hull_view *views, size_t n, const struct hull_opts *o,
	       struct hull *h, struct vt_err *err);
void hull_free(struct hull *h);

static inline bool hull_visible(const struct hull *h, size_t point, size_t view)
{
	return (h->vis[point * h->vis_words + view / 64] >> (view % 64)) & 1;
}

/* Occupancy in [0, 1] at p (trilinear; 0 outside the box). */
double hull_occupancy(const struct hull *h, const double p[3]);

#endif
