/*
 * scene — the objects scansim puts on the turntable (tests/sim/scenes/NAME.json).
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

/*
 * The loaded scene, read-only once loaded (the tracer shares it between
 * threads). Everything below is owned by the scene and freed by scene_free().
 */
#include <stddef.h>

#include "tests/sim/geom.h"

enum scene_mat_kind { SCENE_DIELECTRIC, SCENE_MIRROR, SCENE_DIFFUSE };

struct scene_material {
	enum scene_mat_kind kind;
	double ior;             /* dielectric: refractive index, [1, 4] */
	double absorption[3];   /* dielectric: Beer–Lambert coefficient, 1/mm, RGB, >= 0 */
	double roughness;       /* dielectric: GGX alpha, [0, 1]; 0 = smooth */
	double reflectance[3];  /* mirror: RGB, [0, 1] */
	double albedo[3];       /* diffuse: Lambertian albedo, RGB, [0, 1] */
	double coat_ior;        /* diffuse: glossy coat index, [1, 4]; 0 = no coat */
	double coat_roughness;  /* diffuse: coat GGX alpha, [0, 1]; 0 = mirror-smooth coat */
};

#define SCENE_MAX_OBJECTS 32

struct scene_object {
	char name[32];
	struct geom_shape shape;        /* object frame, mm */
	struct scene_material mat;
	int priority;                   /* nested media: where media overlap, the higher wins */
};

struct scene {
	char name[64];
	size_t n_objects;
	struct scene_object obj[SCENE_MAX_OBJECTS];
	struct vec3 lo, hi;             /* bounds of all objects, mm */
};

#endif
