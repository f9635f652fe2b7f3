/* noise/mcra.py's McraEstimator._process and noise/snr_weight.py's SnrWeighting.process for one frame (a live
 * run's batch of 1), with numpy's float32 operations in numpy's order, so the same bits: the 3-bin frequency
 * smoothing with its renormalised ends, the time smoothing and running minima, the speech presence and its
 * smoothing with the subnormal floor, the noise update; then eqs 2-4 of the SNR weighting.  numpy's minimum and
 * maximum propagate NaN.  Built with -ffp-contract=off (blocks/_native.c).
 */
#include <stdint.h>

/* no-trapping-math for this file: its loops may then be vectorized (comparisons and divisions computed for every
 * lane); the values, and so the bits, are IEEE's either way */
#pragma GCC optimize("no-trapping-math")

static inline float np_min(float a, float b)
{
    float m = (a <= b) ? a : b;       /* in this order, so that the compiler can turn each choice into a blend */
    m = (b != b) ? b : m;
    return (a != a) ? a : m;
}
static inline float np_max(float a, float b) { return (a != a) ? a : (b != b) ? b : (a >= b ? a : b); }

/* y: (rows, k) power of this frame; state: (5, rows, k) S, S_min, S_tmp, P, noise, updated in place;
 * c: b0, b1, b2, b1 + b2, b0 + b1, alpha_s, 1 - alpha_s, delta, alpha_p, 1 - alpha_p, floor, base, 1 - base
 * (float32, as numpy computes them); restart: the minimum window starts again at this frame;
 * out: (rows, k) the noise after the frame.  k >= 2.  Returns 0. */
/* one row of the frame (the smoothed power already in o); restart is a constant where it is inlined */
static inline __attribute__((always_inline)) void mcra_row(const float *restrict yr, float *restrict o,
                                                           float *restrict sr, float *restrict mn,
                                                           float *restrict tm, float *restrict pr,
                                                           float *restrict lr, int64_t k, const float *c,
                                                           const int restart)
{
    const float a_s = c[5], one_a_s = c[6], delta = c[7], a_p = c[8], one_a_p = c[9], floor_ = c[10],
                base = c[11], one_base = c[12];
    for (int64_t j = 0; j < k; j++) {
        /* time smoothing, then the minima of the pair (S_min, S_tmp); at a restart S_min = min(S_tmp, S) and
         * S_tmp = S */
        const float ss = sr[j] * a_s + o[j] * one_a_s;
        sr[j] = ss;
        const float m = np_min(restart ? tm[j] : mn[j], ss);
        mn[j] = m;
        tm[j] = restart ? ss : np_min(tm[j], ss);
        /* speech presence, its smoothing and the floor */
        const float present = (ss > m * delta) ? one_a_p : 0.0f;
        float pp = pr[j] * a_p + present;
        pp = pp * (float)(pp >= floor_);
        pr[j] = pp;
        /* the noise update at rate base + (1 - base) p */
        float rate = one_base * pp;
        rate += base;
        const float l = rate * lr[j] + (1.0f - rate) * yr[j];
        lr[j] = l;
        o[j] = l;
    }
}

int flowears_mcra_frame(const float *y, int64_t rows, int64_t k, float *state, const float *c,
                                     int restart, float *out)
{
    const float b0 = c[0], b1 = c[1], b2 = c[2], e0 = c[3], e1 = c[4];
    const int64_t n = rows * k;
    for (int64_t r = 0; r < rows; r++) {
        const float *restrict yr = y + r * k;
        float *restrict o = out + r * k;
        /* the 3-bin smoothing first, into the output row (overwritten by the noise): inside, then the ends */
        for (int64_t j = 1; j < k - 1; j++)
            o[j] = (yr[j] * b1 + yr[j - 1] * b0) + yr[j + 1] * b2;
        o[0] = (b1 * yr[0] + b2 * yr[1]) / e0;
        o[k - 1] = (b0 * yr[k - 2] + b1 * yr[k - 1]) / e1;
        float *sr = state + r * k, *mn = state + n + r * k, *tm = state + 2 * n + r * k,
              *pr = state + 3 * n + r * k, *lr = state + 4 * n + r * k;
        if (restart)
            mcra_row(yr, o, sr, mn, tm, pr, lr, k, c, 1);
        else
            mcra_row(yr, o, sr, mn, tm, pr, lr, k, c, 0);
    }
    return 0;
}

/* x2, noise: (n,) this frame's power and stationary noise; state: (2, n) reverberation and previous |zeta X|^2,
 * updated; c: gamma, (1 - gamma) / delta, 1 - alpha_d, alpha_d, eps, tiny (float32); subtract: eq 3's
 * decision-directed form, else the paper's alpha_d |X|^2; out: (n,) zeta.  Returns 0. */
/* eqs 2-4 over the frame; subtract is a constant where it is inlined (so that each loop has no branch) */
static inline __attribute__((always_inline)) void snr_weight_loop(const float *restrict x2,
                                                                  const float *restrict noise, int64_t n,
                                                                  float *restrict rev, float *restrict prev,
                                                                  const float *c, float *restrict out,
                                                                  const int subtract)
{
    const float g = c[0], c0 = c[1], c1 = c[2], a = c[3], eps = c[4], tiny = c[5];
    for (int64_t i = 0; i < n; i++) {
        const float s0 = prev[i] * c0, s1 = prev[i] * c1;
        const float r = rev[i] * g + s0;
        rev[i] = r;
        float den = r + noise[i];
        float post;
        if (subtract) {
            const float d = x2[i] - den;
            post = (d >= 0.0f || d != d) ? d : 0.0f;     /* np.maximum(d, 0): NaN stays NaN */
            post *= a;
        } else {
            post = x2[i] * a;
        }
        const float num = s1 + post;
        den += num;
        den += eps;
        float z = num / den;
        z = z * (float)(z >= tiny);
        out[i] = z;
        prev[i] = (z * z) * x2[i];
    }
}

int flowears_snr_weight_frame(const float *x2, const float *noise, int64_t n, float *state, const float *c,
                              int subtract, float *out)
{
    if (subtract)
        snr_weight_loop(x2, noise, n, state, state + n, c, out, 1);
    else
        snr_weight_loop(x2, noise, n, state, state + n, c, out, 0);
    return 0;
}
