/*
 * bsdf — the scattering formulas of the simulator's ray tracer: exact
 * unpolarised dielectric Fresnel, refraction, and the GGX (Trowbridge–Reitz)
 * microfacet distribution with Smith masking and visible-normal sampling
 * (Walter et al. 2007; Heitz 2018, "Sampling the GGX Distribution of Visible
 * Normals").
 *
 * Workload: called per path vertex in trace.c's inner loop, so everything is
 * inline-cheap and allocation-free. Directions in the local shading frame
 * have the normal along +z; all vectors are unit length.
 */
#ifndef VT_BSDF_H
#define VT_BSDF_H

#include <stdbool.h>

#include "lib/vecmath.h"

/*
 * Exact unpolarised Fresnel reflectance (mean of s and p) for light arriving
 * at cos_i (> 0) from index n1 onto index n2 (eta = n1 / n2). Returns 1 on
 * total internal reflection; *cos_t receives the refracted cosine (> 0), or
 * 0 on TIR.
 */
double bsdf_fresnel(double cos_i, double eta, double *cos_t);

/*
 * Refract unit d (arriving, d . n < 0) through unit n facing the incoming
 * side, eta = n1 / n2, cos_i = -d . n, cos_t from bsdf_fresnel(). The result
 * is unit and points into the far side.
 */
static inline struct vec3 bsdf_refract(struct vec3 d, struct vec3 n, double eta, double cos_i,
				       double cos_t)
{
	return v3_add(v3_scale(d, eta), v3_scale(n, eta * cos_i - cos_t));
}

/* GGX normal distribution D(h) for alpha (> 0), h local (h.z = cos). */
double bsdf_ggx_d(struct vec3 h, double alpha);
/* Smith masking G1(w, h) for GGX: 0 if w and h disagree about the side. */
double bsdf_ggx_g1(struct vec3 w, struct vec3 h, double alpha);
/*
 * Sample a microfacet normal from the distribution of normals visible from
 * wo (local, wo.z > 0), with u1, u2 uniform in [0, 1). The pdf is
 * G1(wo) max(0, wo.h) D(h) / wo.z, so the estimator of a microfacet lobe is
 * F * G1(wi) (Smith separable G2 = G1(wo) G1(wi)), which never exceeds F.
 */
struct vec3 bsdf_ggx_sample_vndf(struct vec3 wo, double alpha, double u1, double u2);

/* Cosine-weighted direction on the local hemisphere (pdf cos / pi). */
struct vec3 bsdf_cosine_sample(double u1, double u2);

/* Local frame: world vector v into the frame (t, b, n) and back. */
static inline struct vec3 bsdf_to_local(struct vec3 v, struct vec3 t, struct vec3 b, struct vec3 n)
{
	return v3(v3_dot(v, t), v3_dot(v, b), v3_dot(v, n));
}
static inline struct vec3 bsdf_to_world(struct vec3 v, struct vec3 t, struct vec3 b, struct vec3 n)
{
	return v3_add(v3_add(v3_scale(t, v.x), v3_scale(b, v.y)), v3_scale(n, v.z));
}

#endif
