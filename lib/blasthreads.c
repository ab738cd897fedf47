#include "lib/blasthreads.h"

/* OpenBLAS's own (exported, undocumented); weak: absent in other BLAS builds */
int blas_thread_shutdown_(void) __attribute__((weak));

void blasthreads_park(void)
{
	if (blas_thread_shutdown_)
		blas_thread_shutdown_();
}
