#include "tests/sim/bsdf.h"

#include <math.h>

double bsdf_fresnel(double cos_i, double eta, double *cos_t)
{
	double sin2_t = eta * eta * (1.0 - cos_i * cos_i);

	if (sin2_t >= 1.0) {
		*cos_t = 0;
		return 1.0;
	}
	double ct = sqrt(1.0 - sin2_t);
	/* with eta = n1/n2: rs = (n1 ci - n2 ct)/(n1 ci + n2 ct), rp = (n2 ci - n1 ct)/(n2 ci + n1 ct) */
	double rs = (eta * cos_i - ct) / (eta * cos_i + ct);
	double rp = (cos_i - eta * ct) / (cos_i + eta * ct);
	*cos_t = ct;
	return 0.5 * (rs * rs + rp * rp);
}

double bsdf_ggx_d(struct vec3 h, double alpha)
{
	if (h.z <= 0)
		return 0;
	double a2 = alpha * alpha, c2 = h.z * h.z, k = c2 * (a2 - 1.0) + 1.0;
	return a2 / (VT_PI * k * k);
}

double bsdf_ggx_g1(struct vec3 w, struct vec3 h, double alpha)
{
	if (v3_dot(w, h) * w.z <= 0)
		return 0;
	double c2 = w.z * w.z;
	if (c2 >= 1.0)
		return 1.0;
	double tan2 = (1.0 - c2) / c2;
	return 2.0 / (1.0 + sqrt(1.0 + alpha * alpha * tan2));
}

struct vec3 bsdf_ggx_sample_vndf(struct vec3 wo, double alpha, double u1, double u2)
{
	/* Heitz 2018: stretch, sample the projected hemisphere, unstretch. */
	struct vec3 vh = v3_norm(v3(alpha * wo.x, alpha * wo.y, wo.z));
	double l2 = vh.x * vh.x + vh.y * vh.y;
	struct vec3 t1 = l2 > 0 ? v3_scale(v3(-vh.y, vh.x, 0), 1.0 / sqrt(l2)) : v3(1, 0, 0);
	struct vec3 t2 = v3_cross(vh, t1);
	double r = sqrt(u1), phi = 2.0 * VT_PI * u2;
	double p1 = r * cos(phi), p2 = r * sin(phi), s = 0.5 * (1.0 + vh.z);
	p2 = (1.0 - s) * sqrt(fmax(0.0, 1.0 - p1 * p1)) + s * p2;
	double p3 = sqrt(fmax(0.0, 1.0 - p1 * p1 - p2 * p2));
	struct vec3 nh = v3_add(v3_add(v3_scale(t1, p1), v3_scale(t2, p2)), v3_scale(vh, p3));
	return v3_norm(v3(alpha * nh.x, alpha * nh.y, fmax(1e-12, nh.z)));
}

struct vec3 bsdf_cosine_sample(double u1, double u2)
{
	double r = sqrt(u1), phi = 2.0 * VT_PI * u2;
	return v3(r * cos(phi), r * sin(phi), sqrt(fmax(0.0, 1.0 - u1)));
}
