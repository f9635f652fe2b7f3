/* sep/postfilter.py's recursion for one frame, up to the a-priori SNR (MultiSourcePostFilter._run without the
 * reverberation term: the MCRA step, the leakage noise, the decision-directed a-priori SNR xi, r = xi / (1 + xi)
 * and v = gamma r), with numpy's float32 operations in numpy's order, so the same bits; the logarithms and
 * exponentials after it stay numpy's (its vector loops round them differently from the C library's).
 * numpy's minimum and maximum propagate NaN; the sum over the sources starts from +0 as numpy's.  Built with
 * -ffp-contract=off (blocks/_native.c).
 */
#include <math.h>
#include <stdint.h>

/* numpy's np.minimum / np.maximum: a NaN operand gives NaN */
static inline float np_min(float a, float b) { return (a != a) ? a : (b != b) ? b : (a <= b ? a : b); }
static inline float np_max(float a, float b) { return (a != a) ? a : (b != b) ? b : (a >= b ? a : b); }

enum { S_ = 0, SMIN = 1, STMP = 2, PMCRA = 3, LSTAT = 4, Z = 5, LREV = 6, R = 7, SH1 = 8 };

/* st: (11, n, k) float32 gathered state, updated in place (rows S, S_min, S_tmp, P, lambda_stat, Z, R);
 * pw, smoothed: (n, k) this frame's power and its 3-bin average; restart: (n,) 0/1 or NULL;
 * c: the constants c_s, c_p, c_d, delta, tiny, c_z, eta, a_pmin, xi_min (float32);
 * xi, v: (n, k) out.  Returns 0. */
int flowears_pf_recursion(float *st, int64_t n, int64_t k, const float *pw, const float *smoothed,
                          const uint8_t *restart, const float *c, float *xi, float *v)
{
    const float c_s = c[0], c_p = c[1], c_d = c[2], delta = c[3], tiny = c[4], c_z = c[5], eta = c[6],
                a_pmin = c[7], xi_min = c[8];
    const int64_t nk = n * k;
#define ST(row, s, kk) st[(row) * nk + (s) * k + (kk)]
    for (int64_t kk = 0; kk < k; kk++) {
        float total = 0.0f;
        for (int64_t s = 0; s < n; s++) {
            const int64_t i = s * k + kk;
            const float p_ = pw[i];
            /* MCRA: S += (S_f - S) c_s; the minima; P += (S > delta S_min - P) c_p; lambda += (1 - P) c_d (pw - lambda) */
            float sv = ST(S_, s, kk);
            sv += (smoothed[i] - sv) * c_s;
            ST(S_, s, kk) = sv;
            float smin = ST(SMIN, s, kk), stmp = ST(STMP, s, kk);
            if (restart && restart[s]) {
                smin = np_min(stmp, sv);
                stmp = sv;
            } else {
                smin = np_min(smin, sv);
                stmp = np_min(stmp, sv);
            }
            ST(SMIN, s, kk) = smin;
            ST(STMP, s, kk) = stmp;
            float p = ST(PMCRA, s, kk);
            const float above = (sv > smin * delta) ? 1.0f : 0.0f;
            p += (above - p) * c_p;
            p = np_max(p, tiny);
            ST(PMCRA, s, kk) = p;
            float t1 = (1.0f - p) * c_d;
            float lam = ST(LSTAT, s, kk);
            lam += t1 * (p_ - lam);
            ST(LSTAT, s, kk) = lam;
            /* the smoothed power of this source, for the others' leakage */
            float zs = ST(Z, s, kk);
            zs += (p_ - zs) * c_z;
            ST(Z, s, kk) = zs;
            total += zs;
        }
        for (int64_t s = 0; s < n; s++) {
            const int64_t i = s * k + kk;
            const float p_ = pw[i];
            const float lam = ST(LSTAT, s, kk) + (total - ST(Z, s, kk)) * eta;   /* stationary + leakage */
            const float inv = 1.0f / np_max(lam, tiny);
            const float gamma = p_ * inv;
            const float r = ST(R, s, kk);
            const float a_p = np_min(r * r + a_pmin, 1.0f);
            const float prior = ST(SH1, s, kk) * inv;
            float t3 = np_max(gamma - 1.0f, 0.0f);
            t3 -= prior;
            t3 *= a_p;
            float x = prior + t3;
            x = np_max(x, xi_min);
            xi[i] = x;
            const float rn = x / (1.0f + x);
            ST(R, s, kk) = rn;
            v[i] = gamma * rn;
        }
    }
#undef ST
    return 0;
}

/* smooth() for 3 taps (postfilter.py): out = h1 x, then + h0 x[i-1], + h2 x[i+1], and the mirrored ends
 * (out[0] + h0 x[1], out[k-1] + h2 x[k-2]), each a float32 operation in numpy's order.  x, out: (rows, k), k >= 2. */
int flowears_pf_smooth3(const float *x, int64_t rows, int64_t k, const float *h, float *out)
{
    const float h0 = h[0], h1 = h[1], h2 = h[2];
    for (int64_t r = 0; r < rows; r++) {
        const float *a = x + r * k;
        float *o = out + r * k;
        for (int64_t i = 0; i < k; i++) o[i] = a[i] * h1;
        for (int64_t i = 1; i < k; i++) o[i] += h0 * a[i - 1];
        for (int64_t i = 0; i + 1 < k; i++) o[i] += h2 * a[i + 1];
        o[0] += h0 * a[1];
        o[k - 1] += h2 * a[k - 2];
    }
    return 0;
}

/* The argument of the OM-LSA gain's exponential (MultiSourcePostFilter._gain): speech presence from the local,
 * global and frame averages of xi, p = 1 / (1 + odds (1 + xi) exp(-v)) and log_gmin + p (log_gh1 - log_gmin).
 * zl, zg, xi, e (= exp(-v), numpy's), lg: (rows, k); zf: (rows,); c: t_l, t_g, t_f, tiny, odds_max, log_gmin. */
int flowears_pf_gain_arg(const float *zl, const float *zg, const float *zf, const float *xi, const float *e,
                         const float *lg, int64_t rows, int64_t k, const float *c, float *out)
{
    const float t_l = c[0], t_g = c[1], t_f = c[2], tiny = c[3], odds_max = c[4], log_gmin = c[5];
    for (int64_t r = 0; r < rows; r++) {
        const float f = 1.0f + t_f / np_max(zf[r] * zf[r], tiny);
        for (int64_t i = r * k; i < (r + 1) * k; i++) {
            float ip = (1.0f + t_l / np_max(zl[i] * zl[i], tiny)) * (1.0f + t_g / np_max(zg[i] * zg[i], tiny));
            ip *= f;
            const float odds = np_min(ip - 1.0f, odds_max);
            const float p = 1.0f / (1.0f + odds * (1.0f + xi[i]) * e[i]);
            out[i] = log_gmin + p * (lg[i] - log_gmin);
        }
    }
    return 0;
}

/* The log LSA gain of the frame (MultiSourcePostFilter._log_gain before its exponential): E1(v)/2 from the
 * table (HalfExp1: ln v on its grid, linear between its points) plus ln r, at most 0; and twice it.
 * lr = ln r, lv = ln max(v, v_min) (numpy's logarithms): (rows, k); tab: f then df, (2, points);
 * c: u0, inv_du, last.  log_gh1, twice: (rows, k) out. */
int flowears_pf_log_gain(const float *lr, const float *lv, int64_t rows, int64_t k, const float *tab, int64_t points,
                         const float *c, float *log_gh1, float *twice)
{
    const float u0 = c[0], inv_du = c[1], last = c[2];
    const float *f = tab, *df = tab + points;
    for (int64_t i = 0; i < rows * k; i++) {
        float pos = lv[i] - u0;
        pos *= inv_du;
        pos = np_min(pos, last);
        float h;
        if (pos != pos) {
            h = pos;
        } else {
            int64_t j = (int64_t)pos;
            if (j < 0) j += points;   /* numpy's negative index (below the grid's first point by a rounding) */
            pos -= truncf(pos);
            h = f[j] + pos * df[j];
        }
        const float g = np_min(lr[i] + h, 0.0f);
        log_gh1[i] = g;
        twice[i] = g * 2.0f;
    }
    return 0;
}
