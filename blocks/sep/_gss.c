/* sep/gss.py's adaptation step (GeometricSourceSeparation._adapt, eqs 35-42) for one frame, with numpy's
 * operations in numpy's order, so the same bits: the products of W with [X; A] summed over the microphones
 * from +0 (numpy's add.reduce), |Y|^2 and its sum over the sources, the step's scale in double precision, the
 * decorrelation and geometric coefficients, and the update W <- shrink W - coef [X; A]^H subtracted term by
 * term (numpy's subtract.reduce).  numpy's complex64 product is re = ar br - ai bi, im = ar bi + ai br; on
 * processors with fused multiply-adds its vector loops compute it as fma(ar, br, -(ai bi)) and fma(ar, bi, ai br)
 * (one rounding fewer).  Both forms are here (fused: 1); blocks/sep/gss.py checks at start-up which one gives
 * numpy's bits on this machine, and uses neither when none does.  A real factor (float32) is a complex one
 * with imaginary part +0, as numpy casts it.  Built with -ffp-contract=off (blocks/_native.c).
 */
#include <stdint.h>
#include <stdlib.h>

#define GSS_BODY(CMUL)                                                                                          \
    const int64_t mk = m * k, rows = n + 1;                                                                    \
    float *wv = (float *)malloc(sizeof(float) * 2 * (size_t)(n * rows * k));   /* (n, n+1, k) complex */     \
    float *p = (float *)malloc(sizeof(float) * (size_t)(n * k));               /* |Y|^2, (n, k) */            \
    float *sc = (float *)malloc(sizeof(float) * (size_t)k);                    /* the step's scale, (k,) */   \
    float *coef = (float *)malloc(sizeof(float) * 2 * (size_t)(n * rows * k)); /* (n, n+1, k) complex */     \
    if (!wv || !p || !sc || !coef) {                                                                           \
        free(wv); free(p); free(sc); free(coef);                                                               \
        return -1;                                                                                             \
    }                                                                                                          \
    /* [W X | W A]: wv[s, r, kk] = sum over mm of w[s, mm, kk] v[r, mm, kk], from +0 */                         \
    for (int64_t s = 0; s < n; s++)                                                                            \
        for (int64_t r = 0; r < rows; r++) {                                                                   \
            float *o = wv + 2 * ((s * rows + r) * k);                                                          \
            for (int64_t kk = 0; kk < k; kk++) { o[2 * kk] = 0.0f; o[2 * kk + 1] = 0.0f; }                     \
            for (int64_t mm = 0; mm < m; mm++) {                                                               \
                const float *a = w + 2 * (s * mk + mm * k), *b = v + 2 * (r * mk + mm * k);                    \
                for (int64_t kk = 0; kk < k; kk++) {                                                           \
                    float re, im;                                                                              \
                    CMUL(a[2 * kk], a[2 * kk + 1], b[2 * kk], b[2 * kk + 1], re, im);                          \
                    o[2 * kk] += re;                                                                           \
                    o[2 * kk + 1] += im;                                                                       \
                }                                                                                              \
            }                                                                                                  \
        }                                                                                                      \
    /* Y = W X (eq 35), |Y|^2 = Re(Y conj Y) */                                                                \
    for (int64_t s = 0; s < n; s++) {                                                                          \
        const float *o = wv + 2 * (s * rows * k);                                                              \
        for (int64_t kk = 0; kk < k; kk++) {                                                                   \
            float yr = o[2 * kk], yi = o[2 * kk + 1], re, im;                                                  \
            y[2 * (s * k + kk)] = yr;                                                                          \
            y[2 * (s * k + kk) + 1] = yi;                                                                      \
            CMUL(yr, yi, yr, -yi, re, im);                                                                     \
            (void)im;                                                                                          \
            p[s * k + kk] = re;                                                                                \
        }                                                                                                      \
    }                                                                                                          \
    /* total = sum over the sources of |Y|^2 (from +0); the scale c / max(power, total, floor)^2 in double */  \
    for (int64_t kk = 0; kk < k; kk++) {                                                                       \
        float total = 0.0f;                                                                                    \
        for (int64_t s = 0; s < n; s++) total += p[s * k + kk];                                                \
        float a = power[kk], nrm;                                                                              \
        nrm = (a != a || a >= total) ? a : total;                                                              \
        if (total != total) nrm = total;                                                                       \
        nrm = (nrm != nrm || nrm >= floor_) ? nrm : floor_;                                                    \
        double d = (double)nrm;                                                                                \
        d *= d;                                                                                                \
        sc[kk] = (float)(c_scale / d);                                                                         \
        for (int64_t s = 0; s < n; s++) {                                                                      \
            /* decorrelation (eqs 36, 40-42): coef[s, 0] = Y (sum of the other |Y_r|^2) scale */               \
            float rest = total - p[s * k + kk];                                                                \
            rest *= sc[kk];                                                                                    \
            const float *o = wv + 2 * (s * rows * k);                                                          \
            float *c = coef + 2 * (s * rows * k);                                                              \
            float re, im;                                                                                      \
            CMUL(o[2 * kk], o[2 * kk + 1], rest, 0.0f, re, im);                                                \
            c[2 * kk] = re;                                                                                    \
            c[2 * kk + 1] = im;                                                                                \
        }                                                                                                      \
    }                                                                                                          \
    /* geometric constraint (eq 37): coef[s, 1 + r] = ((W A)[s, r] - [s == r]) geo */                          \
    for (int64_t s = 0; s < n; s++)                                                                            \
        for (int64_t r = 0; r < n; r++) {                                                                      \
            const float *o = wv + 2 * ((s * rows + 1 + r) * k);                                                \
            float *c = coef + 2 * ((s * rows + 1 + r) * k);                                                    \
            for (int64_t kk = 0; kk < k; kk++) {                                                               \
                float re = o[2 * kk], im = o[2 * kk + 1], cr, ci;                                              \
                if (s == r) { re = re - 1.0f; im = im - 0.0f; }                                                \
                CMUL(re, im, geo, 0.0f, cr, ci);                                                               \
                c[2 * kk] = cr;                                                                                \
                c[2 * kk + 1] = ci;                                                                            \
            }                                                                                                  \
        }                                                                                                      \
    /* update (eq 39): W <- shrink W - sum over r of coef[s, r] conj(v[r]), term by term */                    \
    for (int64_t s = 0; s < n; s++)                                                                            \
        for (int64_t mm = 0; mm < m; mm++) {                                                                   \
            float *a = w + 2 * (s * mk + mm * k);                                                              \
            for (int64_t kk = 0; kk < k; kk++) {                                                               \
                float accr, acci, tr, ti;                                                                      \
                CMUL(a[2 * kk], a[2 * kk + 1], shrink, 0.0f, accr, acci);                                      \
                for (int64_t r = 0; r < rows; r++) {                                                           \
                    const float *c = coef + 2 * ((s * rows + r) * k), *b = vc + 2 * (r * mk + mm * k);         \
                    CMUL(c[2 * kk], c[2 * kk + 1], b[2 * kk], b[2 * kk + 1], tr, ti);                          \
                    accr -= tr;                                                                                \
                    acci -= ti;                                                                                \
                }                                                                                              \
                a[2 * kk] = accr;                                                                              \
                a[2 * kk + 1] = acci;                                                                          \
            }                                                                                                  \
        }                                                                                                      \
    free(wv); free(p); free(sc); free(coef);                                                                   \
    return 0;

#define CMUL_PLAIN(ar, ai, br, bi, re, im) do { re = (ar) * (br) - (ai) * (bi); im = (ar) * (bi) + (ai) * (br); } while (0)
#define CMUL_FUSED(ar, ai, br, bi, re, im) do { re = __builtin_fmaf((ar), (br), -((ai) * (bi))); \
                                                im = __builtin_fmaf((ar), (bi), (ai) * (br)); } while (0)

static int gss_plain(float *w, const float *v, const float *vc, const float *power, float *y, int64_t n, int64_t m,
                     int64_t k, double c_scale, float geo, float shrink, float floor_)
{
    GSS_BODY(CMUL_PLAIN)
}

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#include <immintrin.h>
#define GSS_AVX2 1

/* four complex64 products at once in numpy's fused form: even lanes fma(ar, br, -(ai bi)), odd lanes
 * fma(ar, bi, ai br) (fmaddsub of the duplicated real parts with b and of ai times b's swapped pair) */
__attribute__((target("avx2,fma"))) static inline __m256 cmul4(__m256 a, __m256 b)
{
    __m256 ar = _mm256_moveldup_ps(a), ai = _mm256_movehdup_ps(a);
    __m256 bs = _mm256_permute_ps(b, 0xB1);
    return _mm256_fmaddsub_ps(ar, b, _mm256_mul_ps(ai, bs));
}

/* the two large loops (W [X; A] and the update) four bins at a time, the rest as GSS_BODY */
__attribute__((target("avx2,fma")))
static int gss_fused(float *w, const float *v, const float *vc, const float *power, float *y, int64_t n, int64_t m,
                     int64_t k, double c_scale, float geo, float shrink, float floor_)
{
    const int64_t mk = m * k, rows = n + 1, k4 = k / 4 * 4;
    float *wv = (float *)malloc(sizeof(float) * 2 * (size_t)(n * rows * k));
    float *p = (float *)malloc(sizeof(float) * (size_t)(n * k));
    float *sc = (float *)malloc(sizeof(float) * (size_t)k);
    float *coef = (float *)malloc(sizeof(float) * 2 * (size_t)(n * rows * k));
    if (!wv || !p || !sc || !coef) {
        free(wv); free(p); free(sc); free(coef);
        return -1;
    }
    for (int64_t s = 0; s < n; s++)
        for (int64_t r = 0; r < rows; r++) {
            float *o = wv + 2 * ((s * rows + r) * k);
            for (int64_t kk = 0; kk < 2 * k; kk++) o[kk] = 0.0f;
            for (int64_t mm = 0; mm < m; mm++) {
                const float *a = w + 2 * (s * mk + mm * k), *b = v + 2 * (r * mk + mm * k);
                int64_t kk = 0;
                for (; kk < k4; kk += 4) {
                    __m256 acc = _mm256_loadu_ps(o + 2 * kk);
                    acc = _mm256_add_ps(acc, cmul4(_mm256_loadu_ps(a + 2 * kk), _mm256_loadu_ps(b + 2 * kk)));
                    _mm256_storeu_ps(o + 2 * kk, acc);
                }
                for (; kk < k; kk++) {
                    float re, im;
                    CMUL_FUSED(a[2 * kk], a[2 * kk + 1], b[2 * kk], b[2 * kk + 1], re, im);
                    o[2 * kk] += re;
                    o[2 * kk + 1] += im;
                }
            }
        }
    for (int64_t s = 0; s < n; s++) {
        const float *o = wv + 2 * (s * rows * k);
        for (int64_t kk = 0; kk < k; kk++) {
            float yr = o[2 * kk], yi = o[2 * kk + 1], re, im;
            y[2 * (s * k + kk)] = yr;
            y[2 * (s * k + kk) + 1] = yi;
            CMUL_FUSED(yr, yi, yr, -yi, re, im);
            (void)im;
            p[s * k + kk] = re;
        }
    }
    for (int64_t kk = 0; kk < k; kk++) {
        float total = 0.0f;
        for (int64_t s = 0; s < n; s++) total += p[s * k + kk];
        float a = power[kk], nrm;
        nrm = (a != a || a >= total) ? a : total;
        if (total != total) nrm = total;
        nrm = (nrm != nrm || nrm >= floor_) ? nrm : floor_;
        double d = (double)nrm;
        d *= d;
        sc[kk] = (float)(c_scale / d);
        for (int64_t s = 0; s < n; s++) {
            float rest = total - p[s * k + kk];
            rest *= sc[kk];
            const float *o = wv + 2 * (s * rows * k);
            float *c = coef + 2 * (s * rows * k);
            float re, im;
            CMUL_FUSED(o[2 * kk], o[2 * kk + 1], rest, 0.0f, re, im);
            c[2 * kk] = re;
            c[2 * kk + 1] = im;
        }
    }
    for (int64_t s = 0; s < n; s++)
        for (int64_t r = 0; r < n; r++) {
            const float *o = wv + 2 * ((s * rows + 1 + r) * k);
            float *c = coef + 2 * ((s * rows + 1 + r) * k);
            for (int64_t kk = 0; kk < k; kk++) {
                float re = o[2 * kk], im = o[2 * kk + 1], cr, ci;
                if (s == r) { re = re - 1.0f; im = im - 0.0f; }
                CMUL_FUSED(re, im, geo, 0.0f, cr, ci);
                c[2 * kk] = cr;
                c[2 * kk + 1] = ci;
            }
        }
    const __m256 shrink4 = _mm256_setr_ps(shrink, 0.0f, shrink, 0.0f, shrink, 0.0f, shrink, 0.0f);
    for (int64_t s = 0; s < n; s++)
        for (int64_t mm = 0; mm < m; mm++) {
            float *a = w + 2 * (s * mk + mm * k);
            int64_t kk = 0;
            for (; kk < k4; kk += 4) {
                __m256 acc = cmul4(_mm256_loadu_ps(a + 2 * kk), shrink4);
                for (int64_t r = 0; r < rows; r++) {
                    const float *c = coef + 2 * ((s * rows + r) * k), *b = vc + 2 * (r * mk + mm * k);
                    acc = _mm256_sub_ps(acc, cmul4(_mm256_loadu_ps(c + 2 * kk), _mm256_loadu_ps(b + 2 * kk)));
                }
                _mm256_storeu_ps(a + 2 * kk, acc);
            }
            for (; kk < k; kk++) {
                float accr, acci, tr, ti;
                CMUL_FUSED(a[2 * kk], a[2 * kk + 1], shrink, 0.0f, accr, acci);
                for (int64_t r = 0; r < rows; r++) {
                    const float *c = coef + 2 * ((s * rows + r) * k), *b = vc + 2 * (r * mk + mm * k);
                    CMUL_FUSED(c[2 * kk], c[2 * kk + 1], b[2 * kk], b[2 * kk + 1], tr, ti);
                    accr -= tr;
                    acci -= ti;
                }
                a[2 * kk] = accr;
                a[2 * kk + 1] = acci;
            }
        }
    free(wv); free(p); free(sc); free(coef);
    return 0;
}
#else
static int gss_fused(float *w, const float *v, const float *vc, const float *power, float *y, int64_t n, int64_t m,
                     int64_t k, double c_scale, float geo, float shrink, float floor_)
{
    GSS_BODY(CMUL_FUSED)
}
#endif

/* Whether the fused form runs in hardware here (else it would be a slow libm call per product). */
int flowears_gss_fused_available(void)
{
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
    __builtin_cpu_init();
    return __builtin_cpu_supports("fma") && __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
}

/* w: (n, m, k) complex64, updated in place; v, vc: (n+1, m, k) complex64 [X; A] and its conjugate; power: (k,)
 * float32; y: (n, k) complex64 out.  c_scale = 4 / m j1_weight mu; geo, shrink: the step's float32 constants;
 * floor_: the norm's floor.  fused: 1 for numpy's fused complex product.  Returns 0, or -1 without memory. */
int flowears_gss_adapt(float *w, const float *v, const float *vc, const float *power, float *y, int64_t n, int64_t m,
                       int64_t k, double c_scale, float geo, float shrink, float floor_, int fused)
{
    if (fused) return gss_fused(w, v, vc, power, y, n, m, k, c_scale, geo, shrink, floor_);
    return gss_plain(w, v, vc, power, y, n, m, k, c_scale, geo, shrink, floor_);
}

/* One frame of GeometricSourceSeparation.process after its steering vectors: the microphones' power
 * nx = Re(sum over mm of X conj X) / M (from +0, numpy's order), the running power (the frame's own at first:
 * first = 1; else power ns + (1 - ns) nx, floored), the adaptation step on v = [X; A] (its conjugate made here:
 * exact), and the DC (and Nyquist) outputs made real.  power: (k,) float32, updated; the rest as
 * flowears_gss_adapt.  Returns 0, or -1 without memory. */
#define NX_POWER_BODY(CMUL)                                                                                     \
    for (int64_t kk = 0; kk < k; kk++) {                                                                       \
        float acc = 0.0f;                                                                                      \
        for (int64_t mm = 0; mm < m; mm++) {                                                                   \
            const float xr = v[2 * (mm * k + kk)], xi = v[2 * (mm * k + kk) + 1];                              \
            float re, im;                                                                                      \
            CMUL(xr, xi, xr, -xi, re, im);                                                                     \
            (void)im;                                                                                          \
            acc += re;                                                                                         \
        }                                                                                                      \
        const float nx = acc * inv_m;                                                                          \
        if (first) {                                                                                           \
            power[kk] = nx;                                                                                    \
        } else {                                                                                               \
            float p = power[kk] * ns;                                                                          \
            p += one_minus_ns * nx;                                                                            \
            power[kk] = (p != p || p >= floor_) ? p : floor_;                                                  \
        }                                                                                                      \
    }

static void nx_power_plain(const float *v, float *power, int64_t m, int64_t k, float floor_, float ns,
                           float one_minus_ns, float inv_m, int first)
{
    NX_POWER_BODY(CMUL_PLAIN)
}

#if defined(GSS_AVX2)
__attribute__((target("avx2,fma")))
#endif
static void nx_power_fused(const float *v, float *power, int64_t m, int64_t k, float floor_, float ns,
                           float one_minus_ns, float inv_m, int first)
{
    NX_POWER_BODY(CMUL_FUSED)
}

int flowears_gss_step(float *w, const float *v, float *power, float *y, int64_t n, int64_t m, int64_t k,
                      double c_scale, float geo, float shrink, float floor_, float ns, float one_minus_ns, float inv_m,
                      int first, int nyquist, int fused)
{
    const int64_t total = 2 * (n + 1) * m * k;
    float *vc = (float *)malloc(sizeof(float) * (size_t)total);
    if (!vc) return -1;
    for (int64_t i = 0; i < total; i += 2) {
        vc[i] = v[i];
        vc[i + 1] = -v[i + 1];
    }
    if (fused) nx_power_fused(v, power, m, k, floor_, ns, one_minus_ns, inv_m, first);
    else nx_power_plain(v, power, m, k, floor_, ns, one_minus_ns, inv_m, first);
    int status = flowears_gss_adapt(w, v, vc, power, y, n, m, k, c_scale, geo, shrink, floor_, fused);
    free(vc);
    if (status) return status;
    for (int64_t s = 0; s < n; s++) {
        y[2 * (s * k) + 1] = 0.0f;
        if (nyquist) y[2 * (s * k + k - 1) + 1] = 0.0f;
    }
    return 0;
}
