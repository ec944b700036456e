/* Included after simulate.c by builds that also compile the model and the driver for AVX2 (a
 * second translation unit written by pendulum/_build_native.py, its functions named *_avx2):
 * sim_run_batch runs that copy on a CPU with AVX2 and the baseline copy (sim_run_batch_baseline)
 * elsewhere, so one extension is portable and still uses 4-lane vector sin/cos where it can.
 *
 * The two copies compute the same operations in the same order (-std=c99 contracts no a*b + c
 * into an FMA); only the vector sin/cos implementations of libmvec differ, by an ulp or so.
 */
#ifndef PENDULUM_ISA_DISPATCH_H
#define PENDULUM_ISA_DISPATCH_H

long sim_run_batch_avx2(const sim_config *cfg, const sim_inputs *in, long first, long count,
                        double *records, double *summaries, const sim_control *ctl);

long sim_run_batch(const sim_config *cfg, const sim_inputs *in, long first, long count,
                   double *records, double *summaries, const sim_control *ctl) {
    __builtin_cpu_init(); /* idempotent; needed before __builtin_cpu_supports outside main */
    if (__builtin_cpu_supports("avx2"))
        return sim_run_batch_avx2(cfg, in, first, count, records, summaries, ctl);
    return sim_run_batch_baseline(cfg, in, first, count, records, summaries, ctl);
}

#endif /* PENDULUM_ISA_DISPATCH_H */
