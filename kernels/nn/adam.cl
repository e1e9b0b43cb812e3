// adam_step: one Adam update over params[offset, offset + count) (Kingma & Ba 2015, Algorithm 1):
//   g = grads[i] + weight_decay * params[i]
//   m[i] = beta1 * m[i] + (1 - beta1) * g
//   v[i] = beta2 * v[i] + (1 - beta2) * g^2
//   params[i] -= step_size * m[i] / (sqrt(v[i]) * inv_sqrt_bias2 + epsilon)
// with step_size = lr / (1 - beta1^t) and inv_sqrt_bias2 = 1 / sqrt(1 - beta2^t), computed on the
// host in double. Shapes: params, grads, m, v float[≥ offset + count]. Units: those of the parameters.
// Non-finite values are caught where they start, for the host to read with the step's loss:
//   status[slot] |= 1 when g is NaN/inf (a gradient overflow, e.g. the hash grid's fixed-point flag, or
//                     a NaN weight feeding the decay term),
//   status[slot] |= 2 when g is finite but the updated m, v or parameter is not (the update overflowed,
//                     or the moments already held NaN).
// The flags are sticky (the host clears them); the update itself is applied as computed, the host stops
// the run before such parameters can reach a checkpoint. One atomic per bad value, none on a good step.
__kernel void adam_step(__global float* params, __global const float* grads, __global float* m, __global float* v,
                        const uint offset, const uint count, const float beta1, const float beta2,
                        const float epsilon, const float weight_decay, const float step_size,
                        const float inv_sqrt_bias2, __global uint* status, const uint slot) {
  const uint k = get_global_id(0);
  if (k >= count) return;
  const uint i = offset + k;
  const float p = params[i];
  const float g = grads[i] + weight_decay * p;
  const float m_new = beta1 * m[i] + (1.0f - beta1) * g;
  const float v_new = beta2 * v[i] + (1.0f - beta2) * g * g;
  m[i] = m_new;
  v[i] = v_new;
  const float p_new = p - step_size * m_new / (sqrt(v_new) * inv_sqrt_bias2 + epsilon);
  params[i] = p_new;
  if (!isfinite(g))
    atomic_or((volatile __global uint*)&status[slot], 1u);
  else if (!isfinite(p_new) || !isfinite(m_new) || !isfinite(v_new))
    atomic_or((volatile __global uint*)&status[slot], 2u);
}
