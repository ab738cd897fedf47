/*
 * scene — the objects scansim puts on the turntable (tests/sim/scenes/*.json).
 *
 * Geometry in the object frame (turntable frame at angle 0; mm; z up; the
 * object stands on z = 0): spheres, surfaces of revolution about z from a
 * profile polyline, triangle meshes from PLY. Materials: dielectric (IOR,
 * per-channel absorption per mm, roughness), mirror, diffuse + glossy coat.
 * Nested media (liquid inside glass) by priority. The JSON format is
 * documented in tests/sim/scenes/README.md.
 */
#ifndef VT_SCENE_H
#define VT_SCENE_H

#include "lib/error.h"
#include "lib/vecmath.h"

struct scene;

/* Load a scene file (PLY paths relative to it); errors name the file and field. */
int scene_load(const char *path, struct scene **out, struct vt_err *err);
void scene_free(struct scene *s);
const char *scene_name(const struct scene *s);
/* Axis-aligned bounds of all geometry, object frame, mm. */
void scene_bounds(const struct scene *s, struct vec3 *lo, struct vec3 *hi);

#endif
