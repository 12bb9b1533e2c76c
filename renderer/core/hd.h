// One header decides the qualifiers of code shared by the CPU and CUDA backends.
#pragma once

#if defined(__CUDACC__)
#define SURLENS_HD __host__ __device__
#define SURLENS_INLINE __forceinline__
#elif defined(__GNUC__)
#define SURLENS_HD
#define SURLENS_INLINE inline __attribute__((always_inline))
#else
#define SURLENS_HD
#define SURLENS_INLINE inline
#endif

// SURLENS_HOST_INLINE: always inlined by the host compiler (a CPU frame's whole ray in one
// function, so what the caller drops, such as a picked depth, is not computed), left to nvcc on
// the device.
#if defined(__CUDA_ARCH__)
#define SURLENS_HOST_INLINE
#else
#define SURLENS_HOST_INLINE SURLENS_INLINE
#endif

#include <math.h>
#if !defined(__CUDA_ARCH__)
#include <cmath>
#endif
