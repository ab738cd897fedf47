/*
 * half — rounding a float to the nearest IEEE binary16 value (round half to
 * even, subnormals kept, overflow to infinity), returned as a float: what a
 * half EXR channel stores. Portable C: clang 14 has no _Float16 on x86-64,
 * and the fuzz build compiles the daemon with it.
 */
#ifndef VT_LIB_HALF_H
#define VT_LIB_HALF_H

/* f rounded to binary16 precision and range; NaN and infinities pass through */
float half_round(float f);

#endif
