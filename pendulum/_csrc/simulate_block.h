/* The RK4 loop of one block of trajectories, included twice by simulate.c (hand-written, not derived):
 * as run_block with BLOCK_EFFECTS 0, the plain loop, and as run_block_effects with BLOCK_EFFECTS 1,
 * the loop with torque saturation and measurement noise (simulate.h). One source for both, and the
 * plain loop compiled without a trace of the other: its speed and its results stay those of a
 * driver without saturation and noise, bit for bit.
 *
 * Trajectories first .. first + count - 1, 1 <= count <= LANES, after done_before trajectory-steps
 * of this call; returns how many diverged, or -1 when cancelled. */
static long BLOCK_NAME(const sim_config *cfg, const sim_inputs *in, long first, int count,
                      double *records, double *summaries, const sim_control *ctl,
                      long long done_before) {
    const double h = cfg->dt;
    const long n = cfg->n_steps;
    const long samples = sim_record_count(cfg);
    const int open_loop = in->torque != NULL;
    const int continuous = !open_loop && cfg->hold_steps <= 0;
    block_constants c;
#if BLOCK_EFFECTS
    block_effects fx;
    double noise[NX * LANES];    /* the measurement noise of the current step or sample */
    double measured[NX * LANES]; /* x + noise: what the sampled-data controllers see */
    long clipped[LANES];
#endif
    ref_lanes r0, rh, r1;
    double x[NX * LANES], xs[NX * LANES], k1[NX * LANES], k2[NX * LANES], k3[NX * LANES], k4[NX * LANES];
    double tau[NU * LANES], held[NU * LANES], unused[NU * LANES];
    lane_book b;
    long k, recorded = 0;
    int i, j;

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
#if BLOCK_EFFECTS
        {
            const double *limit = in->tau_max != NULL ? in->tau_max + t * in->tau_max_stride : NULL;
            const double *std = in->noise_std != NULL ? in->noise_std + t * in->noise_std_stride : NULL;
            fx.noisy[j] = 0;
            for (i = 0; i < NU; ++i) fx.tau_max[i * LANES + j] = limit != NULL ? limit[i] : INFINITY;
            for (i = 0; i < NX; ++i) {
                fx.std[i * LANES + j] = std != NULL ? std[i] : 0.0;
                if (fx.std[i * LANES + j] != 0.0) fx.noisy[j] = 1;
            }
            fx.key[j] = noise_key(in->seed, in->trajectory_offset + t);
        }
#endif
    }
    book_open(&b, count);

#if BLOCK_EFFECTS
    {
        fx.saturate = in->tau_max != NULL;
        fx.any_noisy = fx.any_quiet = 0;
        for (i = 0; i < NX * LANES; ++i) noise[i] = 0.0;
        for (j = 0; j < LANES; ++j) {
            fx.any_noisy |= fx.noisy[j];
            fx.any_quiet |= !fx.noisy[j];
        }
    }
#endif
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
#if BLOCK_EFFECTS
            if (fx.saturate) saturate(&fx, held, clipped);
#endif
            for (j = 0; j < NU * LANES; ++j) tau[j] = held[j];
        } else if (continuous) {
#if BLOCK_EFFECTS
            if (fx.any_noisy) draw(&fx, k, noise); /* held over the step's stages */
            effects_stage(&c, &fx, x, noise, &r0, k1, tau);
#else
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, x, r0.x, r0.a, c.loop, k1, tau);
#endif
        } else {
            /* a digital controller samples every hold_steps steps, t_final included */
            if (k % cfg->hold_steps == 0) {
#if BLOCK_EFFECTS
                if (fx.any_noisy) draw(&fx, k, noise); /* one draw per sample */
                measure(&fx, x, noise, measured);
                control_lanes(&c, measured, &r0, held);
                if (fx.saturate) saturate(&fx, held, clipped);
#else
                SIM_MODEL(tracking_control_prepared_lanes)(LANES, x, r0.x, r0.a, c.control, held);
#endif
            }
            for (j = 0; j < NU * LANES; ++j) tau[j] = held[j];
        }
        book_step(&b, cfg, k, weight, x, r0.x, tau);
        book_record(&b, cfg, k, samples, records, &recorded, x, tau, r0.x, r0.a);
        if (k == n) break;

        reference_at(in, &c, 2 * k + 2, h, &r1);
        if (continuous) {
            reference_at(in, &c, 2 * k + 1, h, &rh);
            axpy(xs, x, 0.5 * h, k1);
#if BLOCK_EFFECTS
            /* the noise of step k held over its stages */
            effects_stage(&c, &fx, xs, noise, &rh, k2, unused);
            axpy(xs, x, 0.5 * h, k2);
            effects_stage(&c, &fx, xs, noise, &rh, k3, unused);
            axpy(xs, x, h, k3);
            effects_stage(&c, &fx, xs, noise, &r1, k4, unused);
#else
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, rh.x, rh.a, c.loop, k2, unused);
            axpy(xs, x, 0.5 * h, k2);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, rh.x, rh.a, c.loop, k3, unused);
            axpy(xs, x, h, k3);
            SIM_MODEL(closed_loop_prepared_lanes)(LANES, xs, r1.x, r1.a, c.loop, k4, unused);
#endif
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
        if (book_retire(&b, x, k, h, cfg->bound) == 0) break;
        book_park(&b, x);
    }
    return book_summarise(&b, x, n, summaries);
}

