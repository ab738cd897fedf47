/*
 * vecmath — small double-precision vector, 3x3 matrix and quaternion maths.
 *
 * Header-only and inline: used in the ray tracer's inner loops and in the
 * renderer. Matrices are row-major 3x3 (m[r][c]); rotations act on column
 * vectors (v' = M v). Quaternions are (w, x, y, z), unit for rotations.
 */
#ifndef VT_VECMATH_H
#define VT_VECMATH_H

#include <math.h>

struct vec3 {
	double x, y, z;
};

struct mat3 {
	double m[3][3];
};

struct quat {
	double w, x, y, z;
};

#define VT_PI 3.14159265358979323846

static inline struct vec3 v3(double x, double y, double z) { return (struct vec3){ x, y, z }; }
static inline struct vec3 v3_add(struct vec3 a, struct vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline struct vec3 v3_sub(struct vec3 a, struct vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline struct vec3 v3_scale(struct vec3 a, double s) { return v3(a.x * s, a.y * s, a.z * s); }
static inline struct vec3 v3_mul(struct vec3 a, struct vec3 b) { return v3(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline struct vec3 v3_madd(struct vec3 a, struct vec3 b, double s) { return v3(a.x + b.x * s, a.y + b.y * s, a.z + b.z * s); }
static inline double v3_dot(struct vec3 a, struct vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline struct vec3 v3_cross(struct vec3 a, struct vec3 b)
{
	return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline double v3_len(struct vec3 a) { return sqrt(v3_dot(a, a)); }
static inline struct vec3 v3_norm(struct vec3 a)
{
	double l = v3_len(a);
	return l > 0 ? v3_scale(a, 1.0 / l) : a;
}
/*
 * The angle between unit vectors a and b, radians: 2 asin(|a - b| / 2), by
 * its Taylor series below 0.5 rad (truncation under 3e-11 rad; more accurate
 * than acos of the dot product near 0, which loses half the digits there),
 * acos above. Why: the renderer takes two such angles per reprojected lobe
 * (its widths), and libm's acos was 4-6 % of a frame (issue 14).
 */
static inline double v3_unit_angle(struct vec3 a, struct vec3 b)
{
	struct vec3 d = v3(a.x - b.x, a.y - b.y, a.z - b.z);
	double q = 0.25 * (d.x * d.x + d.y * d.y + d.z * d.z); /* (|a - b| / 2)^2 = sin^2 of half the angle */
	if (q < 0.0612) { /* sin^2(0.25) */
		double x = sqrt(q);
		double p = 1 + q * (1.0 / 6 + q * (3.0 / 40 + q * (5.0 / 112 + q * (35.0 / 1152 + q * (63.0 / 2816 +
			   q * (231.0 / 13312 + q * (143.0 / 10240)))))));
		return 2 * x * p;
	}
	double c = a.x * b.x + a.y * b.y + a.z * b.z;
	c = !(c < 1) ? 1 : c < -1 ? -1 : c; /* NaN to 1, as fmin has it */
	return acos(c);
}
static inline struct vec3 v3_neg(struct vec3 a) { return v3(-a.x, -a.y, -a.z); }
static inline double v3_max(struct vec3 a) { return fmax(a.x, fmax(a.y, a.z)); }
/*
 * fmax(x, lo), fmin(x, hi) for a bound that is not NaN, as comparisons (libm's
 * are calls, in the renderer's loops by the million a frame): a NaN x gives
 * the bound, as fmax and fmin do.
 */
static inline double vt_max_lo(double x, double lo) { return x > lo ? x : lo; }
static inline double vt_min_hi(double x, double hi) { return x < hi ? x : hi; }

/* Reflect d about unit normal n. */
static inline struct vec3 v3_reflect(struct vec3 d, struct vec3 n)
{
	return v3_sub(d, v3_scale(n, 2.0 * v3_dot(d, n)));
}

/* An orthonormal basis (t, b) completing unit n (Duff et al. 2017). */
static inline void v3_basis(struct vec3 n, struct vec3 *t, struct vec3 *b)
{
	double s = copysign(1.0, n.z);
	double a = -1.0 / (s + n.z);
	double c = n.x * n.y * a;
	*t = v3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
	*b = v3(c, s + n.y * n.y * a, -n.y);
}

static inline struct mat3 m3_identity(void)
{
	return (struct mat3){ { { 1, 0, 0 }, { 0, 1, 0 }, { 0, 0, 1 } } };
}
static inline struct vec3 m3_apply(const struct mat3 *m, struct vec3 v)
{
	return v3(m->m[0][0] * v.x + m->m[0][1] * v.y + m->m[0][2] * v.z,
		  m->m[1][0] * v.x + m->m[1][1] * v.y + m->m[1][2] * v.z,
		  m->m[2][0] * v.x + m->m[2][1] * v.y + m->m[2][2] * v.z);
}
/* M^T v: the inverse for a rotation. */
static inline struct vec3 m3_apply_t(const struct mat3 *m, struct vec3 v)
{
	return v3(m->m[0][0] * v.x + m->m[1][0] * v.y + m->m[2][0] * v.z,
		  m->m[0][1] * v.x + m->m[1][1] * v.y + m->m[2][1] * v.z,
		  m->m[0][2] * v.x + m->m[1][2] * v.y + m->m[2][2] * v.z);
}
static inline struct mat3 m3_mul(const struct mat3 *a, const struct mat3 *b)
{
	struct mat3 r;
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			r.m[i][j] = a->m[i][0] * b->m[0][j] + a->m[i][1] * b->m[1][j] +
				    a->m[i][2] * b->m[2][j];
	return r;
}
static inline struct mat3 m3_transpose(const struct mat3 *a)
{
	struct mat3 r;
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			r.m[i][j] = a->m[j][i];
	return r;
}
/* Rotation by angle_rad about the z axis (right-handed). */
static inline struct mat3 m3_rot_z(double angle_rad)
{
	double c = cos(angle_rad), s = sin(angle_rad);
	return (struct mat3){ { { c, -s, 0 }, { s, c, 0 }, { 0, 0, 1 } } };
}
/* Rotation by angle_rad about unit axis a (Rodrigues). */
static inline struct mat3 m3_rot_axis(struct vec3 a, double angle_rad)
{
	double c = cos(angle_rad), s = sin(angle_rad), t = 1 - c;
	return (struct mat3){ { { t * a.x * a.x + c, t * a.x * a.y - s * a.z, t * a.x * a.z + s * a.y },
				{ t * a.x * a.y + s * a.z, t * a.y * a.y + c, t * a.y * a.z - s * a.x },
				{ t * a.x * a.z - s * a.y, t * a.y * a.z + s * a.x, t * a.z * a.z + c } } };
}

static inline struct quat q_mul(struct quat a, struct quat b)
{
	return (struct quat){ a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
			      a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
			      a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
			      a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w };
}
static inline struct quat q_from_axis_angle(struct vec3 axis, double angle_rad)
{
	double s = sin(angle_rad / 2);
	struct vec3 a = v3_norm(axis);
	return (struct quat){ cos(angle_rad / 2), a.x * s, a.y * s, a.z * s };
}
static inline struct quat q_norm(struct quat q)
{
	double l = sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
	return l > 0 ? (struct quat){ q.w / l, q.x / l, q.y / l, q.z / l } : (struct quat){ 1, 0, 0, 0 };
}
static inline struct mat3 q_to_m3(struct quat q)
{
	double w = q.w, x = q.x, y = q.y, z = q.z;
	return (struct mat3){ { { 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y) },
				{ 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x) },
				{ 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y) } } };
}
struct quat q_from_m3(const struct mat3 *m);
/* Spherical linear interpolation, shortest arc; t in [0, 1]. */
struct quat q_slerp(struct quat a, struct quat b, double t);
/* Weighted average of n unit quaternions (sign-aligned to q[0], normalised). */
struct quat q_weighted_mean(const struct quat *q, const double *w, int n);

#endif
