/* Closed-loop RK4 driver; see simulate.h. Hand-written, compiled with the generated model.c.
 *
 * State and stage values are stored lane-minor (element i of lane j at [i * SIM_LANES + j]),
 * the layout of the generated _lanes functions.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>

#include "model.h"
#include "simulate.h"

/* Trajectories per block: the vector width of the build (set by pendulum/_build_native.py). */
#ifndef SIM_LANES
#define SIM_LANES 1
#endif
#define LANES SIM_LANES
#define LOOP_CONSTS PENDULUM_CLOSED_LOOP_PREPARE_CONSTS_SIZE
#define CONTROL_CONSTS PENDULUM_TRACKING_CONTROL_PREPARE_CONSTS_SIZE
#define PLANT_CONSTS PENDULUM_XDOT_PREPARE_CONSTS_SIZE
#define REF_CONSTS PENDULUM_REFERENCE_SINUSOID_PREPARE_CONSTS_SIZE

typedef struct {
    double x[2 * LANES]; /* theta_d, dtheta_d */
    double a[LANES];     /* ddtheta_d */
} ref_lanes;

typedef struct {
    double loop[LOOP_CONSTS * LANES];
    double control[CONTROL_CONSTS * LANES];
    double plant[PLANT_CONSTS * LANES];
    double ref[REF_CONSTS * LANES];
    int sinusoid; /* ref holds sinusoid constants; else the shared table is read */
} block_constants;

long sim_record_count(const sim_config *cfg) {
    if (cfg->record_stride <= 0) return 0;
    /* every stride-th step, plus the final step when the stride does not land on it */
    return cfg->n_steps / cfg->record_stride + 1 + (cfg->n_steps % cfg->record_stride != 0);
}

/* Put one lane's constants (size values) into a lane-minor array. */
static void scatter(double *lane_minor, const double *values, int size, int lane) {
    int i;
    for (i = 0; i < size; ++i) lane_minor[i * LANES + lane] = values[i];
}

/* The reference of every lane at t = half_index * dt / 2. */
static void reference_at(const sim_inputs *in, const block_constants *c, long half_index, double dt,
                         ref_lanes *out) {
    int j;
    if (c->sinusoid) {
        double t[LANES];
        for (j = 0; j < LANES; ++j) t[j] = 0.5 * (double)half_index * dt;
        pendulum_reference_sinusoid_prepared_lanes(LANES, t, c->ref, out->x, out->a);
    } else {
        const double *row = in->table + 3 * half_index;
        for (j = 0; j < LANES; ++j) {
            out->x[j] = row[0];
            out->x[LANES + j] = row[1];
            out->a[j] = row[2];
        }
    }
}

/* xs = x + scale * k, for both state components of every lane. */
static void axpy(double *xs, const double *x, double scale, const double *k) {
    int i;
    for (i = 0; i < 2 * LANES; ++i) xs[i] = x[i] + scale * k[i];
}

static int diverged(double theta, double dtheta, double bound) {
    /* written so that NaN compares as divergence */
    return !(fabs(theta) <= bound && fabs(dtheta) <= bound);
}

static int cancelled(const sim_control *ctl) { return ctl != NULL && ctl->cancel != NULL && *ctl->cancel; }

static void report(const sim_control *ctl, long long done) {
    if (ctl != NULL && ctl->done != NULL) *ctl->done = done;
}

/* Trajectories first .. first + count - 1, 1 <= count <= LANES, after done_before trajectory-steps
 * of this call; returns how many diverged, or -1 when cancelled. */
static long run_block(const sim_config *cfg, const sim_inputs *in, long first, int count,
                      double *records, double *summaries, const sim_control *ctl,
                      long long done_before) {
    const double h = cfg->dt;
    const long n = cfg->n_steps;
    const long stride = cfg->record_stride;
    const long samples = sim_record_count(cfg);
    const int continuous = cfg->hold_steps <= 0;
    block_constants c;
    ref_lanes r0, rh, r1;
    double x[2 * LANES], xs[2 * LANES], k1[2 * LANES], k2[2 * LANES], k3[2 * LANES], k4[2 * LANES];
    double tau[LANES], held[LANES], unused[LANES];
    double sum_e2[LANES], max_e[LANES], max_tau[LANES], died_at[LANES];
    int alive[LANES];
    long k, recorded = 0, n_diverged = 0;
    int j, live = count;

    /* also tells the compiler that count - 1, the padding lanes' source, is a lane */
    if (count < 1 || count > LANES) return 0;
    c.sinusoid = in->ref != NULL;
    for (j = 0; j < LANES; ++j) {
        /* padding lanes repeat the block's last trajectory; their results are dropped */
        const long t = first + (j < count ? j : count - 1);
        const double *K = in->K + t * in->K_stride;
        const double *pp = in->p_plant + t * in->p_plant_stride;
        const double *pc = in->p_ctrl + t * in->p_ctrl_stride;
        const double *x0 = in->x0 + t * in->x0_stride;
        double values[LOOP_CONSTS + CONTROL_CONSTS + PLANT_CONSTS + REF_CONSTS];
        pendulum_closed_loop_prepare(K, pp, pc, values);
        scatter(c.loop, values, LOOP_CONSTS, j);
        pendulum_tracking_control_prepare(K, pc, values);
        scatter(c.control, values, CONTROL_CONSTS, j);
        pendulum_xdot_prepare(pp, values);
        scatter(c.plant, values, PLANT_CONSTS, j);
        if (c.sinusoid) {
            pendulum_reference_sinusoid_prepare(in->ref + t * in->ref_stride, values);
            scatter(c.ref, values, REF_CONSTS, j);
        }
        x[j] = x0[0];
        x[LANES + j] = x0[1];
        sum_e2[j] = max_e[j] = max_tau[j] = 0.0;
        held[j] = 0.0;
        alive[j] = 1;
        died_at[j] = NAN;
    }

    reference_at(in, &c, 0, h, &r0);
    for (k = 0; k <= n; ++k) {
        /* trapezoid weights: the integral of e^2 counts both ends half */
        const double weight = k == 0 || k == n ? 0.5 : 1.0;
        if (k % SIM_POLL_STEPS == 0 && k > 0) {
            if (cancelled(ctl)) return -1;
            report(ctl, done_before + (long long)count * k);
        }
        if (continuous) {
            pendulum_closed_loop_prepared_lanes(LANES, x, r0.x, r0.a, c.loop, k1, tau);
        } else {
            /* a digital controller samples every hold_steps steps, t_final included */
            if (k % cfg->hold_steps == 0) {
                pendulum_tracking_control_prepared_lanes(LANES, x, r0.x, r0.a, c.control, held);
            }
            for (j = 0; j < LANES; ++j) tau[j] = held[j];
        }
        for (j = 0; j < count; ++j) {
            const double e = r0.x[j] - x[j];
            if (!alive[j]) continue;
            sum_e2[j] += weight * (e * e);
            if (k >= cfg->metric_from_step && fabs(e) > max_e[j]) max_e[j] = fabs(e);
            if (fabs(tau[j]) > max_tau[j]) max_tau[j] = fabs(tau[j]);
            /* a state within the bound can still overflow e^2 or tau: no metric may be inf or NaN.
               A finite sum keeps every summary finite: sqrt(sum / n) <= max |e| */
            if (!(sum_e2[j] <= DBL_MAX && fabs(tau[j]) <= DBL_MAX)) {
                alive[j] = 0;
                died_at[j] = (double)k * h;
                --live;
            }
        }
        if (records != NULL && stride > 0 && (k % stride == 0 || k == n)) {
            for (j = 0; j < count; ++j) {
                double *row = records + ((long)j * samples + recorded) * SIM_RECORD_SIZE;
                if (!alive[j]) continue;
                row[0] = x[j];
                row[1] = x[LANES + j];
                row[2] = tau[j];
                row[3] = r0.x[j];
                row[4] = r0.x[LANES + j];
                row[5] = r0.a[j];
            }
            ++recorded;
        }
        if (k == n) break;

        reference_at(in, &c, 2 * k + 2, h, &r1);
        if (continuous) {
            reference_at(in, &c, 2 * k + 1, h, &rh);
            axpy(xs, x, 0.5 * h, k1);
            pendulum_closed_loop_prepared_lanes(LANES, xs, rh.x, rh.a, c.loop, k2, unused);
            axpy(xs, x, 0.5 * h, k2);
            pendulum_closed_loop_prepared_lanes(LANES, xs, rh.x, rh.a, c.loop, k3, unused);
            axpy(xs, x, h, k3);
            pendulum_closed_loop_prepared_lanes(LANES, xs, r1.x, r1.a, c.loop, k4, unused);
        } else {
            pendulum_xdot_prepared_lanes(LANES, x, held, c.plant, k1);
            axpy(xs, x, 0.5 * h, k1);
            pendulum_xdot_prepared_lanes(LANES, xs, held, c.plant, k2);
            axpy(xs, x, 0.5 * h, k2);
            pendulum_xdot_prepared_lanes(LANES, xs, held, c.plant, k3);
            axpy(xs, x, h, k3);
            pendulum_xdot_prepared_lanes(LANES, xs, held, c.plant, k4);
        }
        for (j = 0; j < 2 * LANES; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        r0 = r1;
        for (j = 0; j < count; ++j) {
            if (alive[j] && diverged(x[j], x[LANES + j], cfg->bound)) {
                alive[j] = 0;
                died_at[j] = (double)(k + 1) * h;
                --live;
            }
        }
        if (live == 0) break;
        for (j = 0; j < LANES; ++j) {
            /* a dead lane is parked at rest so that it cannot slow the others down */
            if (j >= count ? !alive[count - 1] : !alive[j]) x[j] = x[LANES + j] = 0.0;
        }
    }

    for (j = 0; j < count; ++j) {
        double *s = summaries + (long)j * SIM_SUMMARY_SIZE;
        if (alive[j]) {
            s[0] = x[j];
            s[1] = x[LANES + j];
            s[2] = sqrt(sum_e2[j] / (double)n); /* (1/T) h sum = sum / n */
            s[3] = max_e[j];
            s[4] = max_tau[j];
            s[5] = 0.0;
            s[6] = NAN;
        } else {
            s[0] = s[1] = s[2] = s[3] = s[4] = NAN;
            s[5] = 1.0;
            s[6] = died_at[j];
            ++n_diverged;
        }
    }
    return n_diverged;
}

int sim_build_features(void) {
    int features = 0;
#ifdef PENDULUM_VECTOR_MATH
    features |= SIM_FEATURE_VECTOR_MATH;
#endif
#ifdef PENDULUM_NATIVE_ISA
    features |= SIM_FEATURE_NATIVE_ISA;
#endif
    return features;
}

int sim_lanes(void) { return LANES; }

long sim_run_batch(const sim_config *cfg, const sim_inputs *in, long first, long count,
                   double *records, double *summaries, const sim_control *ctl) {
    const long samples = sim_record_count(cfg);
    long b, n_diverged = 0;
    long long done = 0;
    for (b = 0; b < count; b += LANES) {
        const int lanes = count - b < LANES ? (int)(count - b) : LANES;
        double *rec = records != NULL ? records + b * samples * SIM_RECORD_SIZE : NULL;
        long block_diverged;
        if (cancelled(ctl)) return -1;
        block_diverged =
            run_block(cfg, in, first + b, lanes, rec, summaries + b * SIM_SUMMARY_SIZE, ctl, done);
        if (block_diverged < 0) return -1;
        n_diverged += block_diverged;
        /* a block whose lanes all diverged stops early: its remaining steps count as done */
        done += (long long)lanes * cfg->n_steps;
        report(ctl, done);
    }
    return n_diverged;
}
