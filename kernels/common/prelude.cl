// Prepended to every nerfcl program after the shared headers: small helpers all kernels may use.
// Kernels are launched with the global size rounded up to the work-group size, so each one starts
// with a bounds check on its own element count.

#ifndef NERFCL_PRELUDE_CL
#define NERFCL_PRELUDE_CL

// Guarded division: a / b, or 0 when |b| is below tiny (used wherever a denominator may vanish).
static inline float safe_div(float a, float b, float tiny) { return fabs(b) > tiny ? a / b : 0.0f; }

#endif
