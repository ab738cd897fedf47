/*
 * ply — triangle meshes in the PLY format (Turk 1994), for scene objects.
 *
 * Reads "format ascii 1.0" and "format binary_little_endian 1.0": a vertex
 * element with x, y, z (any scalar type; other properties ignored), a face
 * element with a list property vertex_indices (or vertex_index) whose
 * polygons are fan-triangulated, and any other elements skipped. Every count
 * and index is checked, so a truncated or corrupt file fails with an error
 * naming the file and what is wrong, never a crash. Meshes are small
 * (a mug handle, a test slab): the whole file is read into memory, capped
 * at PLY_MAX_BYTES.
 */
#ifndef VT_PLY_H
#define VT_PLY_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"

#define PLY_MAX_BYTES ((size_t)512 << 20)
#define PLY_MAX_ELEMENTS ((size_t)50000000)

struct ply_mesh {
	size_t n_vert;          /* vertices */
	size_t n_tri;           /* triangles */
	double *v;              /* owned: 3 * n_vert coordinates */
	uint32_t *tri;          /* owned: 3 * n_tri vertex indices */
};

/* Load path into m (overwritten). Free with ply_free(). Errors name the file. */
int ply_load(const char *path, struct ply_mesh *m, struct vt_err *err);
/* Write m as ASCII or binary little-endian PLY (float32 vertices, uint32 indices). */
int ply_save(const char *path, const struct ply_mesh *m, bool binary, struct vt_err *err);
/* Free the arrays and zero m; NULL and zeroed meshes are fine. */
void ply_free(struct ply_mesh *m);

#endif
