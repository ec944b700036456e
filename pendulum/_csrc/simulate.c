/* Closed-loop RK4 driver; see simulate.h. Hand-written, compiled with the generated model.c. */
#include <math.h>
#include <stddef.h>

#include "model.h"
#include "simulate.h"

typedef struct {
    double x[2];
    double a[1];
} ref_sample;

/* The reference at t = half_index * dt / 2: the sinusoid from its constants, or a table row. */
static void reference_at(const sim_inputs *in, const double *ref_consts, long half_index, double dt,
                         ref_sample *out) {
    if (ref_consts != NULL) {
        const double t = 0.5 * (double)half_index * dt;
        pendulum_reference_sinusoid_prepared(&t, ref_consts, out->x, out->a);
    } else {
        const double *row = in->table + 3 * half_index;
        out->x[0] = row[0];
        out->x[1] = row[1];
        out->a[0] = row[2];
    }
}

long sim_record_count(const sim_config *cfg) {
    if (cfg->record_stride <= 0) return 0;
    /* every stride-th step, plus the final step when the stride does not land on it */
    return cfg->n_steps / cfg->record_stride + 1 + (cfg->n_steps % cfg->record_stride != 0);
}

static void record(double *row, const double *x, double tau, const ref_sample *r) {
    row[0] = x[0];
    row[1] = x[1];
    row[2] = tau;
    row[3] = r->x[0];
    row[4] = r->x[1];
    row[5] = r->a[0];
}

static int diverged(const double *x, double bound) {
    /* written so that NaN compares as divergence */
    return !(fabs(x[0]) <= bound && fabs(x[1]) <= bound);
}

/* One trajectory; returns 1 when it diverged. Everything that depends only on the gains and
 * parameters is computed once here (the generated _prepare functions), not at every stage. */
static int run_one(const sim_config *cfg, const sim_inputs *in, const double *x0,
                   const double *pp, const double *pc, const double *K, const double *ref,
                   double *rec, double *summary) {
    double loop_c[PENDULUM_CLOSED_LOOP_PREPARE_CONSTS_SIZE];
    double control_c[PENDULUM_TRACKING_CONTROL_PREPARE_CONSTS_SIZE];
    double plant_c[PENDULUM_XDOT_PREPARE_CONSTS_SIZE];
    double ref_c[PENDULUM_REFERENCE_SINUSOID_PREPARE_CONSTS_SIZE];
    const double *ref_consts = NULL;
    const double h = cfg->dt;
    const long n = cfg->n_steps;
    const long stride = cfg->record_stride;
    const int continuous = cfg->hold_steps <= 0;
    double x[2] = {x0[0], x0[1]};
    double k1[2], k2[2], k3[2], k4[2], xs[2], tau = 0.0, held = 0.0, unused;
    double sum_e2 = 0.0, max_e = 0.0, max_tau = 0.0;
    ref_sample r0, rh, r1;
    long k, recorded = 0;

    pendulum_closed_loop_prepare(K, pp, pc, loop_c);
    pendulum_tracking_control_prepare(K, pc, control_c);
    pendulum_xdot_prepare(pp, plant_c);
    if (ref != NULL) {
        pendulum_reference_sinusoid_prepare(ref, ref_c);
        ref_consts = ref_c;
    }

    reference_at(in, ref_consts, 0, h, &r0);
    for (k = 0; k <= n; ++k) {
        const double e = r0.x[0] - x[0];
        if (k == n || continuous) {
            pendulum_closed_loop_prepared(x, r0.x, r0.a, loop_c, k1, &tau);
        }
        if (!continuous && k < n) {
            if (k % cfg->hold_steps == 0) pendulum_tracking_control_prepared(x, r0.x, r0.a, control_c, &held);
            tau = held;
        }
        sum_e2 += e * e;
        if (k >= cfg->metric_from_step && fabs(e) > max_e) max_e = fabs(e);
        if (fabs(tau) > max_tau) max_tau = fabs(tau);
        if (rec != NULL && (k % stride == 0 || k == n)) record(rec + SIM_RECORD_SIZE * recorded++, x, tau, &r0);
        if (k == n) break;

        reference_at(in, ref_consts, 2 * k + 2, h, &r1);
        if (continuous) {
            reference_at(in, ref_consts, 2 * k + 1, h, &rh);
            xs[0] = x[0] + 0.5 * h * k1[0]; xs[1] = x[1] + 0.5 * h * k1[1];
            pendulum_closed_loop_prepared(xs, rh.x, rh.a, loop_c, k2, &unused);
            xs[0] = x[0] + 0.5 * h * k2[0]; xs[1] = x[1] + 0.5 * h * k2[1];
            pendulum_closed_loop_prepared(xs, rh.x, rh.a, loop_c, k3, &unused);
            xs[0] = x[0] + h * k3[0]; xs[1] = x[1] + h * k3[1];
            pendulum_closed_loop_prepared(xs, r1.x, r1.a, loop_c, k4, &unused);
        } else {
            pendulum_xdot_prepared(x, &held, plant_c, k1);
            xs[0] = x[0] + 0.5 * h * k1[0]; xs[1] = x[1] + 0.5 * h * k1[1];
            pendulum_xdot_prepared(xs, &held, plant_c, k2);
            xs[0] = x[0] + 0.5 * h * k2[0]; xs[1] = x[1] + 0.5 * h * k2[1];
            pendulum_xdot_prepared(xs, &held, plant_c, k3);
            xs[0] = x[0] + h * k3[0]; xs[1] = x[1] + h * k3[1];
            pendulum_xdot_prepared(xs, &held, plant_c, k4);
        }
        x[0] += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
        x[1] += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
        r0 = r1;
        if (diverged(x, cfg->bound)) {
            summary[0] = summary[1] = summary[2] = summary[3] = summary[4] = NAN;
            summary[5] = 1.0;
            summary[6] = (double)(k + 1) * h;
            return 1;
        }
    }
    summary[0] = x[0];
    summary[1] = x[1];
    summary[2] = sqrt(sum_e2 / (double)(n + 1));
    summary[3] = max_e;
    summary[4] = max_tau;
    summary[5] = 0.0;
    summary[6] = NAN;
    return 0;
}

long sim_run_batch(const sim_config *cfg, const sim_inputs *in, long first, long count,
                   double *records, double *summaries) {
    const long samples = sim_record_count(cfg);
    long i, n_diverged = 0;
    for (i = 0; i < count; ++i) {
        const long j = first + i;
        const double *ref = in->ref != NULL ? in->ref + j * in->ref_stride : NULL;
        double *rec = records != NULL ? records + i * samples * SIM_RECORD_SIZE : NULL;
        n_diverged += run_one(cfg, in, in->x0 + j * in->x0_stride, in->p_plant + j * in->p_plant_stride,
                              in->p_ctrl + j * in->p_ctrl_stride, in->K + j * in->K_stride, ref, rec,
                              summaries + i * SIM_SUMMARY_SIZE);
    }
    return n_diverged;
}
