// matmul: batched matrix product with broadcasting batch dims.
//
//   out[b] = a[ba(b)] @ b[bb(b)]      a (..., M, K), b (..., K, N), out (batch..., M, N)
// where the batch dims (all but the last two) broadcast with numpy rules and
// ba(b) / bb(b) map an output batch index to the operands' own ones.
// VJPs (ADDED into the incoming gradient buffers, R2):
//   a: da[i] += sum_{b : ba(b) = i} dout[b] @ b[bb(b)]^T
//   b: db[j] += sum_{b : bb(b) = j} a[ba(b)]^T @ dout[b]
// The sums run over the batch entries that broadcast onto one operand slice,
// in increasing b: a fixed order, so backward is deterministic.
// Saves: a and b (contiguous aliases), each only when the other needs grad.
// Shapes: both operands at least 2-D (1-D operands are not promoted).
//
// Parallelisation: batch slices are independent; many small matrices
// ([B,H,T,D] attention) go through parallel_for over slices with one serial
// GEMM each, a few big ones use the GEMM's own thread split. When b has no
// batch dims of its own (x [B,T,K] @ w [K,N]), the batch folds into M and the
// whole product is one GEMM, and so are both of its VJPs.
#include <algorithm>

#include "core/autograd/tape.h"
#include "core/kernels/gemm.h"
#include "core/kernels/parallel.h"
#include "core/kernels/strided.h"
#include "core/ops/ops.h"

namespace auxft {

namespace {

// How the output batch maps to each operand's batch slices. Built once in
// forward and kept by the node, so backward does no index arithmetic.
struct BatchMap {
  Shape out_batch;              // broadcast batch shape
  std::vector<int64_t> a_slice;  // for each output batch entry: a's slice index
  std::vector<int64_t> b_slice;
  int64_t a_slices = 1, b_slices = 1;
  int64_t M = 0, K = 0, N = 0;
  bool fold_b = false;  // b is one matrix shared by every batch entry and a is not broadcast
};

// as (..., M, K), bs (..., K, N): shapes already checked by matmul().
BatchMap make_batch_map(const Shape& as, const Shape& bs) {
  BatchMap m;
  m.M = as[as.size() - 2];
  m.K = as[as.size() - 1];
  m.N = bs[bs.size() - 1];
  const Shape a_batch(as.begin(), as.end() - 2), b_batch(bs.begin(), bs.end() - 2);
  m.out_batch = broadcast_shapes("matmul", a_batch, b_batch);
  m.a_slices = numel_of(a_batch);
  m.b_slices = numel_of(b_batch);
  const int64_t nb = numel_of(m.out_batch);
  m.a_slice.resize(nb);
  m.b_slice.resize(nb);
  // Strides (in slices) of each operand's batch viewed at the output batch
  // shape: 0 along broadcast dims.
  const Shape sa = broadcast_strides(a_batch, m.out_batch), sb = broadcast_strides(b_batch, m.out_batch);
  const int64_t rank = static_cast<int64_t>(m.out_batch.size());
  // Walk the output batch in row-major order (odometer over idx).
  std::vector<int64_t> idx(rank, 0);
  for (int64_t e = 0; e < nb; ++e) {
    int64_t oa = 0, ob = 0;
    for (int64_t d = 0; d < rank; ++d) {
      oa += idx[d] * sa[d];
      ob += idx[d] * sb[d];
    }
    m.a_slice[e] = oa;
    m.b_slice[e] = ob;
    for (int64_t d = rank - 1; d >= 0; --d) {
      if (++idx[d] < m.out_batch[d]) break;
      idx[d] = 0;
    }
  }
  // a's slices are then laid out exactly as the output's batch, so a is one
  // (nb*M, K) row-major matrix and the whole product is a single GEMM.
  m.fold_b = m.b_slices == 1 && m.a_slices == nb;
  return m;
}

// out (nb, M, N) = a[a_slice] @ b[b_slice] for every batch entry. Slices
// run in parallel with serial GEMMs; with one slice (or little work),
// parallel_for runs inline and the GEMM splits across the threads itself.
template <typename T>
void matmul_forward(T* out, const T* a, const T* b, const BatchMap& m) {
  const int64_t M = m.M, K = m.K, N = m.N, nb = static_cast<int64_t>(m.a_slice.size());
  if (m.fold_b) {  // (nb*M, K) @ (K, N)
    gemm<T>(false, false, nb * M, N, K, T(1), a, K, b, N, T(0), out, N);
    return;
  }
  parallel_for(nb, M * N * K, [&](int64_t lo, int64_t hi) {
    for (int64_t e = lo; e < hi; ++e)
      gemm<T>(false, false, M, N, K, T(1), a + m.a_slice[e] * M * K, K, b + m.b_slice[e] * K * N, N,
              T(0), out + e * M * N, N);
  });
}

// Output batch entries grouped by the operand slice they read, each group in
// increasing order: groups[s] = { e : slice_of[e] == s }.
std::vector<std::vector<int64_t>> group_by_slice(const std::vector<int64_t>& slice_of, int64_t slices) {
  std::vector<std::vector<int64_t>> groups(static_cast<size_t>(slices));
  for (int64_t e = 0; e < static_cast<int64_t>(slice_of.size()); ++e) groups[slice_of[e]].push_back(e);
  return groups;
}

// da (a_slices, M, K) += sum over each group of dout[e] @ b[b_slice[e]]^T.
// Items are a's slices: each accumulates its group with beta = 1 GEMMs in
// increasing e, so a broadcast a (one slice) gets a fixed-order sum.
template <typename T>
void matmul_backward_a(T* da, const T* dout, const T* b, const BatchMap& m) {
  const int64_t M = m.M, K = m.K, N = m.N, nb = static_cast<int64_t>(m.a_slice.size());
  if (m.fold_b) {  // (nb*M, K) += (nb*M, N) @ (K, N)^T
    gemm<T>(false, true, nb * M, K, N, T(1), dout, N, b, N, T(1), da, K);
    return;
  }
  const auto groups = group_by_slice(m.a_slice, m.a_slices);
  parallel_for(m.a_slices, M * N * K * std::max<int64_t>(1, nb / m.a_slices), [&](int64_t lo, int64_t hi) {
    for (int64_t s = lo; s < hi; ++s)
      for (int64_t e : groups[s])
        gemm<T>(false, true, M, K, N, T(1), dout + e * M * N, N, b + m.b_slice[e] * K * N, N, T(1),
                da + s * M * K, K);
  });
}

// db (b_slices, K, N) += sum over each group of a[a_slice[e]]^T @ dout[e].
// Same scheme with b's slices as the items.
template <typename T>
void matmul_backward_b(T* db, const T* dout, const T* a, const BatchMap& m) {
  const int64_t M = m.M, K = m.K, N = m.N, nb = static_cast<int64_t>(m.a_slice.size());
  if (m.fold_b) {  // (K, N) += (nb*M, K)^T @ (nb*M, N): one GEMM reduces over the batch
    gemm<T>(true, false, K, N, nb * M, T(1), a, K, dout, N, T(1), db, N);
    return;
  }
  const auto groups = group_by_slice(m.b_slice, m.b_slices);
  parallel_for(m.b_slices, M * N * K * std::max<int64_t>(1, nb / m.b_slices), [&](int64_t lo, int64_t hi) {
    for (int64_t s = lo; s < hi; ++s)
      for (int64_t e : groups[s])
        gemm<T>(true, false, K, N, M, T(1), a + m.a_slice[e] * M * K, K, dout + e * M * N, N, T(1),
                db + s * K * N, N);
  });
}

struct MatmulNode : Node {
  Tensor a, b;  // contiguous aliases (a only if b needs grad, b only if a does)
  BatchMap map;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      if (dinp[0].defined()) matmul_backward_a<T>(dinp[0].data<T>(), dout[0].data<T>(), b.data<T>(), map);
      if (dinp[1].defined()) matmul_backward_b<T>(dinp[1].data<T>(), dout[0].data<T>(), a.data<T>(), map);
    });
  }
  void release_saved() override {
    a = Tensor();
    b = Tensor();
  }
};

}  // namespace

Tensor matmul(const Tensor& a_in, const Tensor& b_in) {
  const char* op = "matmul";
  if (!a_in.defined() || !b_in.defined()) shape_error(op, "operands must be defined");
  const std::string shapes = shape_str(a_in.shape()) + " x " + shape_str(b_in.shape());
  if (a_in.dim() < 2 || b_in.dim() < 2) shape_error(op, "operands must be at least 2-D; got " + shapes);
  if (a_in.dtype() != b_in.dtype())
    shape_error(op, std::string("dtype mismatch: ") + dtype_name(a_in.dtype()) + " " + shape_str(a_in.shape()) +
                        " vs " + dtype_name(b_in.dtype()) + " " + shape_str(b_in.shape()));
  if (a_in.size(-1) != b_in.size(-2))
    shape_error(op, "inner dims differ (" + std::to_string(a_in.size(-1)) + " vs " +
                        std::to_string(b_in.size(-2)) + "): " + shapes);
  const Shape &as = a_in.shape(), &bs = b_in.shape();
  const Shape a_batch(as.begin(), as.end() - 2), b_batch(bs.begin(), bs.end() - 2);
  try {
    broadcast_shapes(op, a_batch, b_batch);
  } catch (const std::invalid_argument&) {
    shape_error(op, "batch dims do not broadcast: " + shapes);
  }
  BatchMap map = make_batch_map(as, bs);

  const Tensor a = a_in.is_contiguous() ? a_in : a_in.contiguous_copy();
  const Tensor b = b_in.is_contiguous() ? b_in : b_in.contiguous_copy();
  Shape out_shape = map.out_batch;
  out_shape.push_back(map.M);
  out_shape.push_back(map.N);
  Tensor out = Tensor::empty(out_shape, a.dtype());
  dispatch_float(op, a.dtype(), [&](auto tag) {
    using T = decltype(tag);
    matmul_forward<T>(out.data<T>(), a.data<T>(), b.data<T>(), map);
  });
  if (needs_grad({&a_in, &b_in})) {
    auto node = record_node<MatmulNode>(OpId::Matmul, {&a_in, &b_in}, out);
    if (b_in.requires_grad()) node->a = a.detach();
    if (a_in.requires_grad()) node->b = b.detach();
    node->map = std::move(map);
  }
  return out;
}

}  // namespace auxft
