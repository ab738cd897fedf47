#include "workers/em_sizetest.h"

#include <math.h>
#include <string.h>

#include "workers/em_format.h"
#include "workers/em_lobe.h"
#include "workers/envmatte.h"

bool em_size_quadratic(struct ems_problem *p, const double *x, double s2, size_t n,
		       double *pred, double *col, float *q)
{
	double x0[EMS_LOBE_PARAMS], xd[EMS_LOBE_PARAMS], S[3];
	memcpy(x0, x, sizeof(x0));
	em_cov_of_params(x0, &S[0], &S[1], &S[2]);
	/* a step well inside positive definiteness: a quarter of the least eigenvalue */
	double tr = 0.5 * (S[0] + S[1]), df = 0.5 * (S[0] - S[1]);
	double h = 0.25 * (tr - sqrt(df * df + S[2] * S[2]));
	if (!(h > 0) || !(s2 > 0) || n < 1)
		return false;
	x0[0] = 1;
	p->edge = em_near_edge(x0, 1, p->mon_w, p->mon_h);
	ems_predict(p, 1, x0, pred, NULL);
	double rr = 0, ry = 0;
	for (size_t k = 0; k < p->n; k++) {
		double w2 = p->w ? p->w[k] * p->w[k] : 1;
		rr += w2 * pred[k] * pred[k], ry += w2 * pred[k] * p->y[k];
	}
	if (!(rr > 0) || !(ry > 0))
		return false;
	double A = ry / rr;
	/* G: the normal matrix of the weighted columns dpred/d(suu, svv, suv, A);
	 * b: their products with the weighted residual */
	double G[4][4] = { { 0 } }, b[4] = { 0 };
	for (int j = 0; j < 3; j++) {
		double T[3] = { S[0], S[1], S[2] };
		T[j] += h;
		memcpy(xd, x0, sizeof(xd));
		em_params_from_cov(T[0], T[1], T[2], xd);
		double *cj = col + j * p->n;
		ems_predict(p, 1, xd, cj, NULL);
		for (size_t k = 0; k < p->n; k++)
			cj[k] = (p->w ? p->w[k] : 1) * A * (cj[k] - pred[k]) / h;
	}
	for (size_t k = 0; k < p->n; k++) {
		double w = p->w ? p->w[k] : 1, r = w * (p->y[k] - A * pred[k]);
		double c[4] = { col[k], col[p->n + k], col[2 * p->n + k], w * pred[k] };
		for (int i = 0; i < 4; i++) {
			b[i] += c[i] * r;
			for (int j = 0; j < 4; j++)
				G[i][j] += c[i] * c[j];
		}
	}
	if (!(G[3][3] > 0))
		return false;
	/* the amplitude profiled out: the Schur complement */
	double H[3][3], g[3];
	for (int i = 0; i < 3; i++) {
		g[i] = b[i] - G[i][3] * b[3] / G[3][3];
		for (int j = 0; j < 3; j++)
			H[i][j] = G[i][j] - G[i][3] * G[3][j] / G[3][3];
	}
	const double v[EM_SIZEQ] = { s2, (double)n, S[0], S[1], S[2], g[0], g[1], g[2],
				     H[0][0], H[1][1], H[2][2], H[0][1], H[0][2], H[1][2] };
	for (int i = 0; i < EM_SIZEQ; i++) {
		if (!isfinite(v[i]))
			return false;
		q[i] = (float)v[i];
	}
	return true;
}

bool em_size_accept(const float *q, double suu, double svv, double suv)
{
	double d[3] = { suu - q[2], svv - q[3], suv - q[4] };
	double H[3][3] = { { q[8], q[11], q[12] }, { q[11], q[9], q[13] }, { q[12], q[13], q[10] } };
	double drss = 0;
	for (int i = 0; i < 3; i++) {
		drss -= 2 * q[5 + i] * d[i];
		for (int j = 0; j < 3; j++)
			drss += d[i] * H[i][j] * d[j];
	}
	return drss / q[0] <= 3 * log(q[1]);
}
