/* Distance-only trilinear lookup in an SDF grid: the native twin of sdf.py's
 * `_trilinear_distance` (same operations in the same order, no fused multiply-adds), for the
 * hot loops of closing, interpenetration and collision tests.  Built on first use by
 * fingan/objects/native.py with the system C compiler and loaded through ctypes; eager torch
 * is the fallback wherever it is missing.
 *
 * points (n, 3) contiguous, metres; values (N,) node distances, C order; meta (7,) = origin (3),
 * 1 / pitch, last node index per axis (nx - 1, ny - 1, nz - 1); strides (3,) flat-index
 * strides; out (n,).
 * Points outside the grid box are clamped onto it and get the distance to the box added;
 * non-finite points give NaN or inf without reading outside the grid (fmin/fmax drop NaN).
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>

#define DEFINE_KERNEL(NAME, T, FLOOR, FMIN, FMAX, SQRT)                                         \
    typedef struct {                                                                          \
        const T *pts; int64_t lo, hi; const T *values; const T *meta; const int64_t *strides;   \
        T *out;                                                                               \
    } NAME##_job;                                                                             \
                                                                                              \
    static void NAME##_range(const NAME##_job *j) {                                           \
        const T ox = j->meta[0], oy = j->meta[1], oz = j->meta[2], ip = j->meta[3];           \
        const T lx = j->meta[4], ly = j->meta[5], lz = j->meta[6];  /* last node index */                            \
        const T mx = FMAX(lx - (T)1, (T)0), my = FMAX(ly - (T)1, (T)0), mz = FMAX(lz - (T)1, (T)0); \
        const int64_t sx = j->strides[0], sy = j->strides[1], sz = j->strides[2];             \
        for (int64_t i = j->lo; i < j->hi; i++) {                                             \
            const T *p = j->pts + 3 * i;                                                      \
            T ux = (p[0] - ox) * ip, uy = (p[1] - oy) * ip, uz = (p[2] - oz) * ip;             \
            T cx = FMIN(FMAX(ux, (T)0), lx), cy = FMIN(FMAX(uy, (T)0), ly), cz = FMIN(FMAX(uz, (T)0), lz); \
            T ix = FMIN(FLOOR(cx), mx), iy = FMIN(FLOOR(cy), my), iz = FMIN(FLOOR(cz), mz);    \
            T fx = cx - ix, fy = cy - iy, fz = cz - iz;                                       \
            T gx = (T)1 - fx, gy = (T)1 - fy, gz = (T)1 - fz;                                 \
            const T *v = j->values + ((int64_t)ix * sx + (int64_t)iy * sy + (int64_t)iz * sz); \
            T c00 = v[0] * gz + v[sz] * fz;                                                   \
            T c01 = v[sy] * gz + v[sy + sz] * fz;                                             \
            T c10 = v[sx] * gz + v[sx + sz] * fz;                                             \
            T c11 = v[sx + sy] * gz + v[sx + sy + sz] * fz;                                   \
            T inside = (c00 * gy + c01 * fy) * gx + (c10 * gy + c11 * fy) * fx;               \
            T dx = (ux - cx) / ip, dy = (uy - cy) / ip, dz = (uz - cz) / ip;                  \
            j->out[i] = inside + SQRT(dx * dx + dy * dy + dz * dz);                           \
        }                                                                                     \
    }                                                                                         \
                                                                                              \
    static void *NAME##_thread(void *arg) { NAME##_range((const NAME##_job *)arg); return 0; } \
                                                                                              \
    /* Splits the points over `threads` threads (this one included) from `min_chunk` points  \
     * per thread; returns 0, or the number of threads that could not be started (their     \
     * ranges are then done here, so the result is complete either way). */                  \
    int NAME(const T *pts, int64_t n, const T *values, const T *meta, const int64_t *strides,  \
             T *out, int threads, int64_t min_chunk) {                                        \
        enum { MAX_THREADS = 64 };                                                            \
        if (threads < 1) threads = 1;                                                         \
        if (threads > MAX_THREADS) threads = MAX_THREADS;                                     \
        if (min_chunk < 1) min_chunk = 1;                                                     \
        if (n / min_chunk < threads) threads = (int)(n / min_chunk > 0 ? n / min_chunk : 1);   \
        NAME##_job jobs[MAX_THREADS];                                                         \
        pthread_t tid[MAX_THREADS];                                                           \
        int started[MAX_THREADS] = {0}, failed = 0;                                           \
        for (int t = 0; t < threads; t++) {                                                   \
            NAME##_job job = {pts, n * t / threads, n * (t + 1) / threads, values, meta, strides, out}; \
            jobs[t] = job;                                                                    \
        }                                                                                     \
        for (int t = 1; t < threads; t++)                                                     \
            started[t] = pthread_create(&tid[t], 0, NAME##_thread, &jobs[t]) == 0;            \
        NAME##_range(&jobs[0]);                                                               \
        for (int t = 1; t < threads; t++) {                                                   \
            if (started[t]) pthread_join(tid[t], 0);                                          \
            else { NAME##_range(&jobs[t]); failed++; }                                        \
        }                                                                                     \
        return failed;                                                                        \
    }

DEFINE_KERNEL(fingan_trilinear_distance_f32, float, floorf, fminf, fmaxf, sqrtf)
DEFINE_KERNEL(fingan_trilinear_distance_f64, double, floor, fmin, fmax, sqrt)
