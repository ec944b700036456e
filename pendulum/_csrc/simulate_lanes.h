/* The bookkeeping of a block's lanes, included by simulate.c (hand-written, not derived) for every
 * loop of the driver (simulate_block.h's and simulate_general.h's): the error and torque metrics of
 * each step, the recorded samples, the lanes retired when they diverge, the dead lanes parked at
 * rest, and the summaries. One source, so that every loop reports a trajectory the same way. The
 * per-step ones are inline: called once a step, they must cost what the loops' own code did. */

typedef struct {
    double sum_e2[LANES], sum_tau2[LANES]; /* trapezoid sums of |e|^2 and |u|^2 on the step grid */
    double max_e[LANES], max_tau[LANES];   /* max |e_i| from cfg->metric_from_step, max |u_i| */
    double died_at[LANES];                 /* NaN while alive */
    int alive[LANES];
    int count; /* the block's trajectories, 1 .. LANES; the lanes after them are padding */
    int live;  /* how many of them are alive */
} lane_book;

/* Every lane alive with zero sums. */
static void book_open(lane_book *b, int count) {
    int j;
    for (j = 0; j < LANES; ++j) {
        b->sum_e2[j] = b->sum_tau2[j] = b->max_e[j] = b->max_tau[j] = 0.0;
        b->alive[j] = 1;
        b->died_at[j] = NAN;
    }
    b->count = b->live = count;
}

/* The metrics of step k (trapezoid weight `weight`) of the state x, its reference x_ref and the
 * applied torque tau (lane-minor); e = q_d - q over the joints: e^2 is its squared norm, |e| its
 * largest entry. A state within the bound can still overflow e^2 or tau: a lane whose sums stop
 * being finite dies at t_k, so that no metric is inf or NaN (a finite sum keeps every summary
 * finite: sqrt(sum / n) <= max |e|). */
static inline void book_step(lane_book *b, const sim_config *cfg, long k, double weight, const double *x,
                             const double *x_ref, const double *tau) {
    int i, j;
    for (j = 0; j < b->count; ++j) {
        double e2 = 0.0, tau2 = 0.0;
        int finite_tau = 1;
        if (!b->alive[j]) continue;
        for (i = 0; i < NQ; ++i) {
            const double e = x_ref[i * LANES + j] - x[i * LANES + j];
            e2 += e * e;
            if (k >= cfg->metric_from_step && fabs(e) > b->max_e[j]) b->max_e[j] = fabs(e);
        }
        for (i = 0; i < NU; ++i) {
            const double magnitude = fabs(tau[i * LANES + j]);
            tau2 += magnitude * magnitude;
            if (magnitude > b->max_tau[j]) b->max_tau[j] = magnitude;
            if (!(magnitude <= DBL_MAX)) finite_tau = 0;
        }
        b->sum_e2[j] += weight * e2;
        b->sum_tau2[j] += weight * tau2;
        if (!(b->sum_e2[j] <= DBL_MAX && b->sum_tau2[j] <= DBL_MAX && finite_tau)) {
            b->alive[j] = 0;
            b->died_at[j] = (double)k * cfg->dt;
            --b->live;
        }
    }
}

/* Sample *recorded of the live lanes at step k when it is one (every record_stride-th step and
 * the last): x, u, x_ref, a_ref; a dead lane's rows stay NaN. */
static inline void book_record(const lane_book *b, const sim_config *cfg, long k, long samples,
                               double *records, long *recorded, const double *x, const double *tau,
                               const double *x_ref, const double *a_ref) {
    const long stride = cfg->record_stride;
    int i, j;
    if (records == NULL || stride <= 0 || (k % stride != 0 && k != cfg->n_steps)) return;
    for (j = 0; j < b->count; ++j) {
        double *row = records + ((long)j * samples + *recorded) * RECORD_SIZE;
        if (!b->alive[j]) continue;
        for (i = 0; i < NX; ++i) row[i] = x[i * LANES + j];
        for (i = 0; i < NU; ++i) row[NX + i] = tau[i * LANES + j];
        for (i = 0; i < NX; ++i) row[NX + NU + i] = x_ref[i * LANES + j];
        for (i = 0; i < NQ; ++i) row[2 * NX + NU + i] = a_ref[i * LANES + j];
    }
    ++*recorded;
}

/* After step k: the live lanes whose new state x left the bound (or is not finite) die at
 * t_{k+1}. Returns how many are still alive. */
static inline int book_retire(lane_book *b, const double *x, long k, double h, double bound) {
    int j;
    for (j = 0; j < b->count; ++j) {
        if (b->alive[j] && diverged(x, j, bound)) {
            b->alive[j] = 0;
            b->died_at[j] = (double)(k + 1) * h;
            --b->live;
        }
    }
    return b->live;
}

/* A dead lane is parked at rest so that it cannot slow the others down (a padding lane goes with
 * the trajectory it repeats). */
static inline void book_park(const lane_book *b, double *x) {
    int i, j;
    for (j = 0; j < LANES; ++j) {
        if (j >= b->count ? !b->alive[b->count - 1] : !b->alive[j]) {
            for (i = 0; i < NX; ++i) x[i * LANES + j] = 0.0;
        }
    }
}

/* The summaries of the block's trajectories after n steps from the final state x; returns how
 * many diverged (their metrics NaN, diverged 1 and the time they died). */
static long book_summarise(const lane_book *b, const double *x, long n, double *summaries) {
    long n_diverged = 0;
    int i, j;
    for (j = 0; j < b->count; ++j) {
        double *s = summaries + (long)j * SUMMARY_SIZE;
        if (b->alive[j]) {
            for (i = 0; i < NX; ++i) s[i] = x[i * LANES + j];
            s[NX] = sqrt(b->sum_e2[j] / (double)n); /* (1/T) h sum = sum / n */
            s[NX + 1] = b->max_e[j];
            s[NX + 2] = b->max_tau[j];
            s[NX + 3] = 0.0;
            s[NX + 4] = NAN;
            s[NX + 5] = sqrt(b->sum_tau2[j] / (double)n);
        } else {
            for (i = 0; i < NX + 3; ++i) s[i] = NAN;
            s[NX + 3] = 1.0;
            s[NX + 4] = b->died_at[j];
            s[NX + 5] = NAN;
            ++n_diverged;
        }
    }
    return n_diverged;
}
