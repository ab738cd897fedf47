/*
 * blasthreads — keep OpenBLAS's idle server threads from spinning.
 *
 * OpenBLAS (pthreads build) starts its server threads when the library is
 * loaded, and each spins on sched_yield for about 2^28 TSC cycles (~0.1 s)
 * waiting for work before it sleeps. A process that never calls a threaded
 * BLAS routine pays that as CPU time: 0.02-0.09 s of every scanfit envmatte
 * run on 2 cores (10-30 % of the stage at 160 x 120; alpha and pca alike),
 * more the longer the run, up to the timeout. Our own threads
 * (lib/parallel.h) do the parallel work.
 */
#ifndef VT_BLASTHREADS_H
#define VT_BLASTHREADS_H

/*
 * Stop OpenBLAS's server threads now (its blas_thread_shutdown_, the same
 * call its fork handler makes). A later threaded BLAS call starts them again,
 * with the same thread count, so results do not change. No-op when the
 * library has no such threads or no such function.
 */
void blasthreads_park(void);

#endif
