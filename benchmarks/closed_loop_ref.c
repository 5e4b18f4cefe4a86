/* Reference closed loop in C for benchmarks/bench_loop.py (gcc -O2 -shared -fPIC).
 *
 * The same loop as resetfx.emulation.loop's numba kernel (fixed-point controller only): a generic
 * interpreter of the flat IR arrays of resetfx.emulation.emulate.flatten (op table, coefficients, sources,
 * align shifts, step starts), the arithmetic of resetfx.fixedpoint.arithmetic (shift_round, fit), the reset
 * test, the exact split-ZOH plant, the encoder latch and the DAC timeline.  It is written
 * independently of the Python code so the benchmark also checks the emulator bit for bit.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

enum { K_KIND, K_DST, K_NT, K_T0, K_SHIFT, K_RND, K_OVF, K_MIN, K_MAX, K_WHEN, K_TRIG, K_PSIGN, K_ZERO, K_ZENO, N_COLS };

/* arithmetic shift right, defined for negative values (C leaves >> of negatives implementation-defined) */
static inline int64_t asr(int64_t a, int64_t s) { return a >= 0 ? a >> s : ~(~a >> s); }
/* left shift without signed-overflow UB (the IR proves the result fits) */
static inline int64_t lsl(int64_t a, int64_t s) { return (int64_t)((uint64_t)a << s); }

static inline int64_t shift_round(int64_t acc, int64_t s, int64_t mode) {
    if (s <= 0) return lsl(acc, -s);
    int64_t q = asr(acc, s);
    if (mode == 0) return q;                                   /* floor */
    if (mode == 2) return q + (asr(acc, s - 1) & 1);           /* half up */
    int64_t r = acc & (int64_t)(((uint64_t)1 << s) - 1);
    if (mode == 1) return (acc < 0 && r != 0) ? q + 1 : q;     /* toward zero */
    int64_t h = (int64_t)1 << (s - 1);                         /* half even */
    return (r > h || (r == h && (q & 1))) ? q + 1 : q;
}

static inline int64_t fit(int64_t q, int64_t lo, int64_t hi, int64_t ovf) {
    if (q >= lo && q <= hi) return q;
    if (ovf == 1) return q > hi ? hi : lo;
    int64_t span = hi - lo + 1;
    int64_t m = (q - lo) % span;
    if (m < 0) m += span;
    return m + lo;
}

static void controller_sample(int64_t *regs, int64_t *res, const int64_t *ops, const int64_t *coef,
                              const int64_t *src, const int64_t *align, const int64_t *step_start, int64_t n_steps) {
    for (int64_t s = 0; s < n_steps; s++) {
        int64_t a = step_start[s], b = step_start[s + 1];
        for (int64_t i = a; i < b; i++) {
            const int64_t *op = ops + i * N_COLS;
            if (op[K_KIND] == 0) {
                if (op[K_WHEN] >= 0 && regs[op[K_WHEN]] == 0) { res[2 * i] = regs[op[K_DST]]; continue; }
                int64_t acc = 0;
                for (int64_t t = op[K_T0]; t < op[K_T0] + op[K_NT]; t++) acc += lsl(coef[t] * regs[src[t]], align[t]);
                res[2 * i] = fit(shift_round(acc, op[K_SHIFT], op[K_RND]), op[K_MIN], op[K_MAX], op[K_OVF]);
            } else {
                int64_t trig = regs[op[K_TRIG]], prev = regs[op[K_PSIGN]], last = regs[op[K_DST]];
                int64_t sgn = trig > 0 ? 1 : (trig < 0 ? -1 : 0);
                int cond = (trig > 0 && prev < 0) || (trig < 0 && prev > 0);
                if (op[K_ZERO] == 1 && trig == 0) cond = 1;
                if (op[K_ZENO] == 1 && last != 0) cond = 0;
                res[2 * i] = cond;
                res[2 * i + 1] = sgn;
            }
        }
        for (int64_t i = a; i < b; i++) {
            const int64_t *op = ops + i * N_COLS;
            regs[op[K_DST]] = res[2 * i];
            if (op[K_KIND] == 1) regs[op[K_PSIGN]] = res[2 * i + 1];
        }
    }
}

/* One closed-loop run.  summary[0] = max |e| (k >= k_ss), summary[1] = max |dac| (k >= k_ss).
 * tr_dac / tr_cnt may be NULL. */
void closed_loop(int64_t *regs, int64_t *res, const int64_t *ops, const int64_t *coef, const int64_t *src,
                 const int64_t *align, const int64_t *step_start, int64_t n_steps, int64_t raw_idx, int64_t out_idx,
                 int64_t n, const double *phi1, const double *gam1, const double *phi2, const double *gam2,
                 const double *c, double d, double in_per_code, double out_to_counts, double inv_res, int64_t enc_round,
                 const int64_t *ref, const double *noise_m, const double *dist, int64_t n_samples, int64_t k_ss,
                 int64_t *tr_dac, int64_t *tr_cnt, double *summary) {
    double x[8] = {0}, xm[8] = {0};
    double code_prev = (double)regs[out_idx];
    double max_e = 0.0, max_dac = 0.0;
    for (int64_t k = 0; k < n_samples; k++) {
        double dk = dist[k];
        double y = d * (code_prev * in_per_code + dk);
        for (int64_t i = 0; i < n; i++) y += c[i] * x[i];
        double pc = y * out_to_counts + noise_m[k] * inv_res;
        if (enc_round == 1) pc = pc + 0.5;
        double pf = floor(pc);
        if (pf > 2147483647.0) pf = 2147483647.0;
        else if (pf < -2147483648.0) pf = -2147483648.0;
        int64_t cnt = (int64_t)pf;
        int64_t e = ref[k] - cnt;
        if (e > 2147483647) e = 2147483647;
        else if (e < -2147483648LL) e = -2147483648LL;
        regs[raw_idx] = e;
        controller_sample(regs, res, ops, coef, src, align, step_start, n_steps);
        double code = (double)regs[out_idx];
        double u1 = code_prev * in_per_code + dk, u2 = code * in_per_code + dk;
        for (int64_t i = 0; i < n; i++) {
            double acc = 0.0;
            for (int64_t j = 0; j < n; j++) acc += phi1[i * n + j] * x[j];
            xm[i] = acc + gam1[i] * u1;
        }
        for (int64_t i = 0; i < n; i++) {
            double acc = 0.0;
            for (int64_t j = 0; j < n; j++) acc += phi2[i * n + j] * xm[j];
            x[i] = acc + gam2[i] * u2;
        }
        if (k >= k_ss) {
            double ae = fabs((double)e), ac = fabs(code);
            if (ae > max_e) max_e = ae;
            if (ac > max_dac) max_dac = ac;
        }
        if (tr_dac) tr_dac[k] = (int64_t)code;
        if (tr_cnt) tr_cnt[k] = cnt;
        code_prev = code;
    }
    summary[0] = max_e;
    summary[1] = max_dac;
}
