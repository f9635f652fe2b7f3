/* sep/postfilter.py's recursion for one frame, up to the a-priori SNR (MultiSourcePostFilter._run without the
 * reverberation term: the MCRA step, the leakage noise, the decision-directed a-priori SNR xi, r = xi / (1 + xi)
 * and v = gamma r), with numpy's float32 operations in numpy's order, so the same bits; the logarithms and
 * exponentials after it stay numpy's (its vector loops round them differently from the C library's).
 * numpy's minimum and maximum propagate NaN; the sum over the sources starts from +0 as numpy's.  Built with
 * -ffp-contract=off (blocks/_native.c).
 */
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
