/*
 * Float to binary16 and back in one step, on the bits: a normal half keeps
 * the top 10 of the float's 23 mantissa bits (the carry of rounding may step
 * the exponent, up to infinity); below 2^-14 the half is subnormal, a
 * multiple of 2^-24. Checked against GCC's _Float16 on every non-NaN float.
 */
#include "lib/half.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

float half_round(float f)
{
	uint32_t x, sign, ax, rem, base, r;

	memcpy(&x, &f, sizeof(x));
	sign = x & 0x80000000u;
	ax = x & 0x7fffffffu;
	if (ax >= 0x7f800000u) /* infinity, NaN */
		return f;
	if (ax < 0x38800000u) { /* under 2^-14: a multiple of 2^-24, rint rounds half to even */
		float q = rintf(fabsf(f) * 16777216.0f) / 16777216.0f;
		return sign ? -q : q;
	}
	rem = ax & 0x1fffu;
	base = ax & ~0x1fffu;
	if (rem > 0x1000u || (rem == 0x1000u && (base & 0x2000u)))
		base += 0x2000u;
	if (base >= 0x47800000u) /* 65520 and above: past the largest half, 65504 */
		base = 0x7f800000u;
	r = sign | base;
	memcpy(&f, &r, sizeof(f));
	return f;
}
