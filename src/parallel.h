#pragma once
// KDEREG_OMP(omp ...) expands to the OpenMP pragma when the core is built with OpenMP
// (KDEREG_USE_OPENMP and a compiler that has it) and to nothing otherwise, so a build without
// OpenMP has no -Wunknown-pragmas warnings. Private to src/.
#ifdef _OPENMP
#define KDEREG_OMP(...) _Pragma(#__VA_ARGS__)
#else
#define KDEREG_OMP(...)
#endif
