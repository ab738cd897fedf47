/*
 * lib/vecmath: v3_unit_angle (the renderer's lobe widths, issue 14
 * deliverable 5) against the angle computed in long double from the cross
 * and dot products (atan2l, accurate at every angle), from 1e-9 rad up to
 * pi, on either side of its switch from the series to acos (0.5 rad).
 */
#include "tests/unit/check.h"

#include "lib/rng.h"
#include "lib/vecmath.h"

/* atan2(|a x b|, a . b) in long double: the reference at any angle. */
static double ref_angle(struct vec3 a, struct vec3 b)
{
	long double cx = (long double)a.y * b.z - (long double)a.z * b.y;
	long double cy = (long double)a.z * b.x - (long double)a.x * b.z;
	long double cz = (long double)a.x * b.y - (long double)a.y * b.x;
	long double d = (long double)a.x * b.x + (long double)a.y * b.y + (long double)a.z * b.z;
	return (double)atan2l(sqrtl(cx * cx + cy * cy + cz * cz), d);
}

/* Unit b at angle th from unit a, about a random axis perpendicular to a. */
static struct vec3 at_angle(struct rng *r, struct vec3 a, double th)
{
	struct vec3 u, w;
	v3_basis(a, &u, &w);
	double phi = 2 * VT_PI * rng_uniform(r);
	struct vec3 p = v3_add(v3_scale(u, cos(phi)), v3_scale(w, sin(phi)));
	return v3_norm(v3_add(v3_scale(a, cos(th)), v3_scale(p, sin(th))));
}

static void test_unit_angle(void)
{
	struct rng r;
	rng_seed(&r, 59);
	double worst = 0, worst_rel = 0;
	for (int i = 0; i < 20000; i++) {
		struct vec3 a = v3_norm(v3(rng_uniform(&r) - 0.5, rng_uniform(&r) - 0.5, rng_uniform(&r) - 0.5));
		/* log-uniform from 1e-9 to pi, and a dense band about the switch at 0.5 rad */
		double th = i % 4 ? exp(log(1e-9) + (log(VT_PI) - log(1e-9)) * rng_uniform(&r))
				  : 0.45 + 0.1 * rng_uniform(&r);
		struct vec3 b = at_angle(&r, a, th);
		double got = v3_unit_angle(a, b), want = ref_angle(a, b);
		double e = fabs(got - want);
		worst = e > worst ? e : worst;
		worst_rel = e / want > worst_rel ? e / want : worst_rel;
	}
	printf("  largest error %.3g rad, relative %.3g\n", worst, worst_rel);
	CHECK(worst < 4e-12);
	CHECK(worst_rel < 1e-9);
	/* equal, opposite, and not finite: 0, pi, and not a crash */
	struct vec3 z = v3(0, 0, 1);
	CHECK(v3_unit_angle(z, z) == 0);
	CHECK_NEAR(v3_unit_angle(z, v3_neg(z)), VT_PI, 1e-12);
	(void)v3_unit_angle(z, v3(NAN, 0, 0));
}

int main(int argc, char **argv)
{
	check_init(argc, argv);
	RUN(test_unit_angle);
	return check_done();
}
