#include "lib/vecmath.h"

struct quat q_from_m3(const struct mat3 *r)
{
	const double (*m)[3] = r->m;
	double tr = m[0][0] + m[1][1] + m[2][2], s;
	struct quat q;

	if (tr > 0) {
		s = sqrt(tr + 1.0) * 2;
		q = (struct quat){ 0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s,
				   (m[1][0] - m[0][1]) / s };
	} else if (m[0][0] > m[1][1] && m[0][0] > m[2][2]) {
		s = sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2;
		q = (struct quat){ (m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s,
				   (m[0][2] + m[2][0]) / s };
	} else if (m[1][1] > m[2][2]) {
		s = sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2;
		q = (struct quat){ (m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s,
				   (m[1][2] + m[2][1]) / s };
	} else {
		s = sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2;
		q = (struct quat){ (m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s,
				   (m[1][2] + m[2][1]) / s, 0.25 * s };
	}
	return q_norm(q);
}

struct quat q_slerp(struct quat a, struct quat b, double t)
{
	double d = a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z, th, s, wa, wb;

	if (d < 0) {
		b = (struct quat){ -b.w, -b.x, -b.y, -b.z };
		d = -d;
	}
	if (d > 0.9995) { /* nearly parallel: lerp is exact enough and stable */
		wa = 1 - t;
		wb = t;
	} else {
		th = acos(d);
		s = sin(th);
		wa = sin((1 - t) * th) / s;
		wb = sin(t * th) / s;
	}
	return q_norm((struct quat){ wa * a.w + wb * b.w, wa * a.x + wb * b.x,
				     wa * a.y + wb * b.y, wa * a.z + wb * b.z });
}

struct quat q_weighted_mean(const struct quat *q, const double *w, int n)
{
	struct quat acc = { 0, 0, 0, 0 };

	for (int i = 0; i < n; i++) {
		double s = (q[i].w * q[0].w + q[i].x * q[0].x + q[i].y * q[0].y +
			    q[i].z * q[0].z) < 0 ? -w[i] : w[i];
		acc.w += s * q[i].w;
		acc.x += s * q[i].x;
		acc.y += s * q[i].y;
		acc.z += s * q[i].z;
	}
	return q_norm(acc);
}
