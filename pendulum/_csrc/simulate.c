/* Closed-loop (or open-loop) RK4 driver; see simulate.h. Hand-written, compiled with the generated model.c.
 *
 * State and stage values are stored lane-minor (element i of lane j at [i * SIM_LANES + j]),
 * the layout of the generated _lanes functions.
 *
 * The same source serves every model: pendulum/_build_native.py compiles it once per model with
 * SIM_MODEL(name) naming that model's generated functions (pendulum_##name, arm2_##name, ...),
 * SIM_CONSTS(name) its generated size enums, and SIM_NQ, SIM_NU its generated sizes
 * (<PREFIX>_NQ, _NU, _NP of model.h).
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
#ifndef SIM_MODEL /* the paper's pendulum, when built without the per-model macros */
#define SIM_MODEL(name) pendulum_##name
#define SIM_CONSTS(name) PENDULUM_##name
#define SIM_NQ PENDULUM_NQ
#define SIM_NU PENDULUM_NU
#endif
#define LANES SIM_LANES
#define NQ SIM_NQ       /* coordinates */
#define NX SIM_CONSTS(NX) /* state [q, dq/dt], 2 NQ */
#define NU SIM_NU       /* inputs */
#define RECORD_SIZE (NX + NU + NX + NQ) /* x, u, x_ref, a_ref */
#define SUMMARY_SIZE (NX + 5)           /* x final, rms e, max |e| after, max |u|, diverged, time */
#define LOOP_CONSTS SIM_CONSTS(CLOSED_LOOP_PREPARE_CONSTS_SIZE)
#define CONTROL_CONSTS SIM_CONSTS(TRACKING_CONTROL_PREPARE_CONSTS_SIZE)
#define PLANT_CONSTS SIM_CONSTS(XDOT_PREPARE_CONSTS_SIZE)
#define REF_CONSTS SIM_CONSTS(REFERENCE_SINUSOID_PREPARE_CONSTS_SIZE)

typedef struct {
    double x[NX * LANES]; /* q_d, dq_d/dt */
    double a[NQ * LANES]; /* d2q_d/dt2 */
} ref_lanes;

typedef struct {
    double loop[LOOP_CONSTS * LANES];
    double control[CONTROL_CONSTS * LANES];
    double plant[PLANT_CONSTS * LANES];
    double ref[REF_CONSTS * LANES];
    int sinusoid; /* ref holds sinusoid constants; else the shared table is read */
} block_constants;

int sim_record_size(void) { return RECORD_SIZE; }
int sim_summary_size(void) { return SUMMARY_SIZE; }
int sim_dof(void) { return NQ; }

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
        SIM_MODEL(reference_sinusoid_prepared_lanes)(LANES, t, c->ref, out->x, out->a);
    } else {
        const double *row = in->table + (NX + NQ) * half_index;
        int i;
        for (j = 0; j < LANES; ++j) {
            for (i = 0; i < NX; ++i) out->x[i * LANES + j] = row[i];
            for (i = 0; i < NQ; ++i) out->a[i * LANES + j] = row[NX + i];
        }
    }
}

/* xs = x + scale * k, for every state component of every lane. */
static void axpy(double *xs, const double *x, double scale, const double *k) {
    int i;
    for (i = 0; i < NX * LANES; ++i) xs[i] = x[i] + scale * k[i];
}

static int diverged(const double *x, int lane, double bound) {
    int i;
    for (i = 0; i < NX; ++i) {
        /* written so that NaN compares as divergence */
        if (!(fabs(x[i * LANES + lane]) <= bound)) return 1;
    }
    return 0;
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
    const int open_loop = in->torque != NULL;
    const int continuous = !open_loop && cfg->hold_steps <= 0;
    block_constants c;
    ref_lanes r0, rh, r1;
    double x[NX * LANES], xs[NX * LANES], k1[NX * LANES], k2[NX * LANES], k3[NX * LANES], k4[NX * LANES];
    double tau[NU * LANES], held[NU * LANES], unused[NU * LANES];
    double sum_e2[LANES], max_e[LANES], max_tau[LANES], died_at[LANES];
    int alive[LANES];
    long k, recorded = 0, n_diverged = 0;
    int i, j, live = count;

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
        SIM_MODEL(closed_loop_prepare)(K, pp, pc, values);
        scatter(c.loop, values, LOOP_CONSTS, j);
        SIM_MODEL(tracking_control_prepare)(K, pc, values);
        scatter(c.control, values, CONTROL_CONSTS, j);
        SIM_MODEL(xdot_prepare)(pp, values);
        scatter(c.plant, values, PLANT_CONSTS, j);
        if (c.sinusoid) {
            SIM_MODEL(reference_sinusoid_prepare)(in->ref + t * in->ref_stride, values);
            scatter(c.ref, values, REF_CONSTS, j);
        }
        for (i = 0; i < NX; ++i) x[i * LANES + j] = x0[i];
        for (i = 0; i < NU; ++i) held[i * LANES + j] = 0.0;
        sum_e2[j] = max_e[j] = max_tau[j] = 0.0;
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
        if (open_loop) {
            /* the given torque of step k, held over the step; padding lanes repeat the last */
            for (j = 0; j < LANES; ++j) {
                const long t = first + (j < count ? j : count - 1);
                const double *row = in->torque + t * in->torque_stride + (long)NU * k;
                for (i = 0; i < NU; ++i) held[i * LANES + j] = row[i];
            }
            for (j = 0; j < NU * LANES; ++j) tau[j] = held[j];
        } else if (continuous) {
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, x, r0.x, r0.a, c.loop, k1, tau);
        } else {
            /* a digital controller samples every hold_steps steps, t_final included */
            if (k % cfg->hold_steps == 0) {
                SIM_MODEL(tracking_control_prepared_lanes)(LANES, x, r0.x, r0.a, c.control, held);
            }
            for (j = 0; j < NU * LANES; ++j) tau[j] = held[j];
        }
        for (j = 0; j < count; ++j) {
            double e2 = 0.0;
            int finite_tau = 1;
            if (!alive[j]) continue;
            /* e = q_d - q summed over the joints: e^2 is its squared norm, |e| its largest entry */
            for (i = 0; i < NQ; ++i) {
                const double e = r0.x[i * LANES + j] - x[i * LANES + j];
                e2 += e * e;
                if (k >= cfg->metric_from_step && fabs(e) > max_e[j]) max_e[j] = fabs(e);
            }
            for (i = 0; i < NU; ++i) {
                const double magnitude = fabs(tau[i * LANES + j]);
                if (magnitude > max_tau[j]) max_tau[j] = magnitude;
                if (!(magnitude <= DBL_MAX)) finite_tau = 0;
            }
            sum_e2[j] += weight * e2;
            /* a state within the bound can still overflow e^2 or tau: no metric may be inf or NaN.
               A finite sum keeps every summary finite: sqrt(sum / n) <= max |e| */
            if (!(sum_e2[j] <= DBL_MAX && finite_tau)) {
                alive[j] = 0;
                died_at[j] = (double)k * h;
                --live;
            }
        }
        if (records != NULL && stride > 0 && (k % stride == 0 || k == n)) {
            for (j = 0; j < count; ++j) {
                double *row = records + ((long)j * samples + recorded) * RECORD_SIZE;
                if (!alive[j]) continue;
                for (i = 0; i < NX; ++i) row[i] = x[i * LANES + j];
                for (i = 0; i < NU; ++i) row[NX + i] = tau[i * LANES + j];
                for (i = 0; i < NX; ++i) row[NX + NU + i] = r0.x[i * LANES + j];
                for (i = 0; i < NQ; ++i) row[2 * NX + NU + i] = r0.a[i * LANES + j];
            }
            ++recorded;
        }
        if (k == n) break;

        reference_at(in, &c, 2 * k + 2, h, &r1);
        if (continuous) {
            reference_at(in, &c, 2 * k + 1, h, &rh);
            axpy(xs, x, 0.5 * h, k1);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, rh.x, rh.a, c.loop, k2, unused);
            axpy(xs, x, 0.5 * h, k2);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, rh.x, rh.a, c.loop, k3, unused);
            axpy(xs, x, h, k3);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, r1.x, r1.a, c.loop, k4, unused);
        } else {
            SIM_MODEL(xdot_prepared_lanes)(LANES, x, held, c.plant, k1);
            axpy(xs, x, 0.5 * h, k1);
            SIM_MODEL(xdot_prepared_lanes)(LANES, xs, held, c.plant, k2);
            axpy(xs, x, 0.5 * h, k2);
            SIM_MODEL(xdot_prepared_lanes)(LANES, xs, held, c.plant, k3);
            axpy(xs, x, h, k3);
            SIM_MODEL(xdot_prepared_lanes)(LANES, xs, held, c.plant, k4);
        }
        for (j = 0; j < NX * LANES; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        r0 = r1;
        for (j = 0; j < count; ++j) {
            if (alive[j] && diverged(x, j, cfg->bound)) {
                alive[j] = 0;
                died_at[j] = (double)(k + 1) * h;
                --live;
            }
        }
        if (live == 0) break;
        for (j = 0; j < LANES; ++j) {
            /* a dead lane is parked at rest so that it cannot slow the others down */
            if (j >= count ? !alive[count - 1] : !alive[j]) {
                for (i = 0; i < NX; ++i) x[i * LANES + j] = 0.0;
            }
        }
    }

    for (j = 0; j < count; ++j) {
        double *s = summaries + (long)j * SUMMARY_SIZE;
        if (alive[j]) {
            for (i = 0; i < NX; ++i) s[i] = x[i * LANES + j];
            s[NX] = sqrt(sum_e2[j] / (double)n); /* (1/T) h sum = sum / n */
            s[NX + 1] = max_e[j];
            s[NX + 2] = max_tau[j];
            s[NX + 3] = 0.0;
            s[NX + 4] = NAN;
        } else {
            for (i = 0; i < NX + 3; ++i) s[i] = NAN;
            s[NX + 3] = 1.0;
            s[NX + 4] = died_at[j];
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
        double *rec = records != NULL ? records + b * samples * RECORD_SIZE : NULL;
        long block_diverged;
        if (cancelled(ctl)) return -1;
        block_diverged =
            run_block(cfg, in, first + b, lanes, rec, summaries + b * SUMMARY_SIZE, ctl, done);
        if (block_diverged < 0) return -1;
        n_diverged += block_diverged;
        /* a block whose lanes all diverged stops early: its remaining steps count as done */
        done += (long long)lanes * cfg->n_steps;
        report(ctl, done);
    }
    return n_diverged;
}
