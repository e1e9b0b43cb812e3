// adam_step: one Adam update over params[offset, offset + count) (Kingma & Ba 2015, Algorithm 1):
//   g = grads[i] + weight_decay * params[i]
//   m[i] = beta1 * m[i] + (1 - beta1) * g
//   v[i] = beta2 * v[i] + (1 - beta2) * g^2
//   params[i] -= step_size * m[i] / (sqrt(v[i]) * inv_sqrt_bias2 + epsilon)
// with step_size = lr / (1 - beta1^t) and inv_sqrt_bias2 = 1 / sqrt(1 - beta2^t), computed on the
// host in double. Shapes: params, grads, m, v float[≥ offset + count]. Units: those of the parameters.
__kernel void adam_step(__global float* params, __global const float* grads, __global float* m, __global float* v,
                        const uint offset, const uint count, const float beta1, const float beta2,
                        const float epsilon, const float weight_decay, const float step_size,
                        const float inv_sqrt_bias2) {
  const uint k = get_global_id(0);
  if (k >= count) return;
  const uint i = offset + k;
  const float p = params[i];
  const float g = grads[i] + weight_decay * p;
  const float m_new = beta1 * m[i] + (1.0f - beta1) * g;
  const float v_new = beta2 * v[i] + (1.0f - beta2) * g * g;
  m[i] = m_new;
  v[i] = v_new;
  params[i] = p - step_size * m_new / (sqrt(v_new) * inv_sqrt_bias2 + epsilon);
}
