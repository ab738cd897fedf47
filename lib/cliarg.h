/*
 * cliarg — strict parsing of numeric command-line arguments, shared by every
 * program (scanrender, scanfit, scansim, scanctl, scanpool, ...).
 *
 * The C library's parsers are lenient where a command line must not be:
 * strtod takes "nan", "inf", hex floats and leading blanks; strtoul takes
 * "-1" (and wraps it to 18446744073709551615); sscanf("%zux%zu") takes
 * "-1x5" and "40x30x2". Here a value is the whole argument or an error:
 *   - a size is "WxH": decimal digits only on both sides of one 'x', no sign,
 *     no blanks, nothing after H, each side in [1, max], overflow-checked;
 *   - an integer is decimal digits with a '-' only where negative values are
 *     in range, overflow-checked, in [lo, hi];
 *   - a number is decimal (digits, one optional '.', an optional exponent,
 *     an optional leading sign), finite, in [lo, hi]; "nan", "inf", hex and
 *     blanks are refused;
 *   - a list is n numbers joined by ',' (e.g. --orbit AZ,EL,DIST), each a
 *     number with its own bounds.
 * Every error is -VT_EUSAGE with a message naming the option and the text
 * given: `--size -1x5: expected WxH, each 1..16384 (digits only)`. opt is the
 * option as the user typed it ("--size", or "move DEG" for a positional).
 *
 * Workload: a few calls per program start; nothing is allocated.
 */
#ifndef VT_CLIARG_H
#define VT_CLIARG_H

#include <stddef.h>
#include <stdint.h>

#include "lib/error.h"

/* "WxH" with 1 <= W, H <= max into *w, *h (untouched on error). */
int cliarg_size(const char *opt, const char *s, size_t max, size_t *w, size_t *h,
		struct vt_err *err);
/* A decimal integer in [lo, hi] into *v (untouched on error). */
int cliarg_long(const char *opt, const char *s, long lo, long hi, long *v, struct vt_err *err);
/* The same for int-typed options (lo, hi within int). */
int cliarg_int(const char *opt, const char *s, int lo, int hi, int *v, struct vt_err *err);
/* A decimal unsigned integer <= hi (seeds, counts): digits only, no sign. */
int cliarg_u64(const char *opt, const char *s, uint64_t hi, uint64_t *v, struct vt_err *err);
/* A finite decimal number in [lo, hi] into *v (untouched on error). */
int cliarg_double(const char *opt, const char *s, double lo, double hi, double *v,
		  struct vt_err *err);
/*
 * Exactly n (1..16) numbers separated by ',', number i finite and in
 * [lo[i], hi[i]]; names (may be NULL) is how the usage calls them ("AZ,EL,DIST")
 * and is quoted in the message. v[0..n) is written only on success.
 */
int cliarg_list(const char *opt, const char *s, size_t n, const double *lo, const double *hi,
		const char *names, double *v, struct vt_err *err);

#endif
