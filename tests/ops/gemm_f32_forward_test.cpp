// gemm<float>'s own AVX-512 kernel (core/kernels/gemm_f32_avx512.h) against
// the double-precision naive GEMM: all transpose combinations, sizes around
// the register tile (8 x 48, narrow panels of 16 and 32 columns) and the K
// block (256), padded leading dimensions, alpha/beta, beta = 0 with NaN in C,
// nothing written outside C's M x N window, and bitwise equality of 1 and 2
// threads. On a build without AVX-512, GemmF32Kernel::avx512 runs Eigen and
// the same checks hold.
//
// Bound: each C element is a sum of K products accumulated in float (in K
// blocks added to C), so |c - exact| <= (K + 2) * u * (|alpha| * sum_k
// |a_ik b_kj| + |beta c0|), u = 2^-24: a wrong index, lane or mask gives an
// error of the size of the terms themselves, far above it.
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "core/kernels/gemm.h"
#include "core/kernels/gemm_f32_avx512.h"
#include "core/kernels/parallel.h"

namespace auxft {
namespace {

constexpr float kSentinel = 12345.f;

struct Case {
  bool ta, tb;
  int64_t M, N, K;
  int64_t pad;  // extra elements per row in every leading dimension
  float alpha, beta;
};

struct Operands {
  int64_t lda, ldb, ldc;
  std::vector<float> A, B, C0;  // exact sizes: a read past the end is an ASan error
};

Operands make_operands(const Case& c, uint32_t seed) {
  Operands o;
  const int64_t a_rows = c.ta ? c.K : c.M, a_cols = c.ta ? c.M : c.K;
  const int64_t b_rows = c.tb ? c.N : c.K, b_cols = c.tb ? c.K : c.N;
  o.lda = a_cols + c.pad;
  o.ldb = b_cols + c.pad;
  o.ldc = c.N + c.pad;
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  // The last row holds only its used columns: nothing after it to read.
  o.A.resize(a_rows > 0 ? (a_rows - 1) * o.lda + a_cols : 0);
  o.B.resize(b_rows > 0 ? (b_rows - 1) * o.ldb + b_cols : 0);
  for (float& x : o.A) x = u(gen);
  for (float& x : o.B) x = u(gen);
  o.C0.assign(c.M * o.ldc, kSentinel);  // padding columns keep the sentinel
  for (int64_t i = 0; i < c.M; ++i)
    for (int64_t j = 0; j < c.N; ++j)
      o.C0[i * o.ldc + j] = c.beta == 0.f ? std::numeric_limits<float>::quiet_NaN() : u(gen);
  return o;
}

std::vector<float> run(GemmF32Kernel kernel, const Case& c, const Operands& o) {
  std::vector<float> C = o.C0;
  gemm_f32_using(kernel, c.ta, c.tb, c.M, c.N, c.K, c.alpha, o.A.data(), o.lda, o.B.data(), o.ldb, c.beta, C.data(),
                 o.ldc);
  return C;
}

// Checks C against the exact product (double naive GEMM on the same float
// inputs) within the bound above; the padding must keep the sentinel.
void expect_matches_naive(const Case& c, const Operands& o, const std::vector<float>& C, const char* what) {
  std::vector<double> A(o.A.begin(), o.A.end()), B(o.B.begin(), o.B.end()), ref(o.C0.begin(), o.C0.end());
  std::vector<double> absA(A.size()), absB(B.size()), mag(ref.size());
  for (size_t i = 0; i < A.size(); ++i) absA[i] = std::fabs(A[i]);
  for (size_t i = 0; i < B.size(); ++i) absB[i] = std::fabs(B[i]);
  for (size_t i = 0; i < ref.size(); ++i) mag[i] = c.beta == 0.f ? 0.0 : std::fabs(ref[i]);
  gemm_naive<double>(c.ta, c.tb, c.M, c.N, c.K, c.alpha, A.data(), o.lda, B.data(), o.ldb, c.beta, ref.data(), o.ldc);
  gemm_naive<double>(c.ta, c.tb, c.M, c.N, c.K, std::fabs(c.alpha), absA.data(), o.lda, absB.data(), o.ldb,
                     std::fabs(c.beta), mag.data(), o.ldc);
  const double u = std::ldexp(1.0, -24);
  int reported = 0;
  for (int64_t i = 0; i < c.M; ++i) {
    for (int64_t j = 0; j < o.ldc; ++j) {
      const int64_t at = i * o.ldc + j;
      if (j >= c.N) {
        ASSERT_EQ(C[at], kSentinel) << what << ": wrote padding (" << i << ", " << j << ")";
        continue;
      }
      const double bound = (static_cast<double>(c.K) + 2.0) * u * mag[at] + 1e-30;
      if (!(std::fabs(C[at] - ref[at]) <= bound) && reported++ < 5)
        ADD_FAILURE() << what << " " << (c.ta ? 'T' : 'N') << (c.tb ? 'T' : 'N') << " M=" << c.M << " N=" << c.N
                      << " K=" << c.K << " pad=" << c.pad << " alpha=" << c.alpha << " beta=" << c.beta << ": C("
                      << i << ", " << j << ") = " << C[at] << ", exact " << ref[at] << ", bound " << bound;
    }
  }
}

const bool kTrans[][2] = {{false, false}, {false, true}, {true, false}, {true, true}};

TEST(GemmF32, matches_naive_around_tile_and_block_edges) {
  // M around MR = 8, N around the 16/32/48-wide panels, K around KC = 384.
  constexpr int64_t MR = kGemmF32MR, NR = kGemmF32NR, KC = kGemmF32KC;
  const int64_t Ms[] = {1, MR - 1, MR, MR + 1, 2 * MR + 1};
  const int64_t Ns[] = {1, 15, 17, 33, NR - 1, NR, NR + 1, 2 * NR + 1};
  const int64_t Ks[] = {1, 5, KC - 1, KC + 1, 2 * KC + 1};
  uint32_t seed = 1;
  for (auto& t : kTrans)
    for (int64_t M : Ms)
      for (int64_t N : Ns)
        for (int64_t K : Ks) {
          const Case c{t[0], t[1], M, N, K, static_cast<int64_t>(seed % 3) * 5, 1.f, 0.f};
          const Operands o = make_operands(c, seed++);
          expect_matches_naive(c, o, run(GemmF32Kernel::avx512, c, o), "avx512");
        }
}

TEST(GemmF32, alpha_beta_and_padded_leading_dims) {
  uint32_t seed = 100;
  for (auto& t : kTrans)
    for (const auto& [alpha, beta] : {std::pair{1.f, 1.f}, {1.5f, -0.5f}, {-2.f, 0.f}, {0.25f, 3.f}}) {
      const Case c{t[0], t[1], 19, 61, 300, 7, alpha, beta};
      const Operands o = make_operands(c, seed++);
      expect_matches_naive(c, o, run(GemmF32Kernel::avx512, c, o), "avx512");
      expect_matches_naive(c, o, run(GemmF32Kernel::automatic, c, o), "automatic");
    }
}

TEST(GemmF32, beta_zero_never_reads_c_and_k_zero_scales) {
  for (auto& t : kTrans) {
    Case c{t[0], t[1], 9, 50, 3, 2, 1.f, 0.f};
    Operands o = make_operands(c, 7);  // C holds NaN: any read would show
    for (float x : run(GemmF32Kernel::avx512, c, o)) EXPECT_FALSE(std::isnan(x));
    // K = 0: C = beta * C, and beta = 0 writes zeros without reading NaN.
    c.K = 0;
    for (int64_t i = 0; i < c.M; ++i)
      for (int64_t j = 0; j < c.N; ++j) {
        const float x = run(GemmF32Kernel::avx512, c, o)[i * o.ldc + j];
        ASSERT_EQ(x, 0.f) << i << ", " << j;
      }
    c.beta = 0.5f;
    o = make_operands(c, 8);
    const std::vector<float> C = run(GemmF32Kernel::avx512, c, o);
    for (size_t i = 0; i < C.size(); ++i) EXPECT_EQ(C[i], C[i] == kSentinel ? kSentinel : 0.5f * o.C0[i]);
  }
}

TEST(GemmF32, large_shape_against_double_naive) {
  // Several K blocks, full and tail tiles in both directions.
  for (auto& t : kTrans) {
    const Case c{t[0], t[1], 133, 517, 700, 3, 1.f, 0.f};
    const Operands o = make_operands(c, 42);
    expect_matches_naive(c, o, run(GemmF32Kernel::automatic, c, o), "automatic");
  }
}

// Every element is reduced over K in the same order whatever the thread
// split: 1 and 2 threads give the same bits, for a wide C (split by columns),
// a tall one (rows) and a small, deep one.
TEST(GemmF32, one_and_two_threads_bitwise_equal) {
  const Case cases[] = {{false, false, 64, 7056 / 4, 576, 0, 1.f, 0.f},
                        {false, true, 2305 / 4, 384, 384, 0, 1.f, 0.f},
                        {true, false, 150, 1000, 64, 1, 1.f, 1.f},
                        {false, true, 16, 27, 28224, 0, 1.f, 0.f}};
  const int saved = num_threads();
  for (const Case& c : cases) {
    const Operands o = make_operands(c, 5);
    for (GemmF32Kernel k : {GemmF32Kernel::avx512, GemmF32Kernel::automatic}) {
      set_num_threads(1);
      const std::vector<float> one = run(k, c, o);
      set_num_threads(2);
      const std::vector<float> two = run(k, c, o);
      EXPECT_EQ(std::memcmp(one.data(), two.data(), one.size() * sizeof(float)), 0)
          << "M=" << c.M << " N=" << c.N << " K=" << c.K;
    }
  }
  set_num_threads(saved);
}

// Floats placed so that the last one ends right before a PROT_NONE page:
// a vector lane enabled past an operand's end faults (AddressSanitizer does
// not see masked vector loads, so this is the check that the masks are right).
class GuardedFloats {
 public:
  explicit GuardedFloats(const std::vector<float>& v) {
    const size_t page = static_cast<size_t>(sysconf(_SC_PAGESIZE));
    data_pages_ = (v.size() * sizeof(float) + page - 1) / page + 1;
    bytes_ = (data_pages_ + 1) * page;
    void* p = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) throw std::runtime_error("mmap failed");
    base_ = static_cast<char*>(p);
    mprotect(base_ + data_pages_ * page, page, PROT_NONE);
    data_ = reinterpret_cast<float*>(base_ + data_pages_ * page) - v.size();
    std::memcpy(data_, v.data(), v.size() * sizeof(float));
  }
  ~GuardedFloats() { munmap(base_, bytes_); }
  const float* data() const { return data_; }

 private:
  char* base_ = nullptr;
  size_t bytes_ = 0, data_pages_ = 0;
  float* data_ = nullptr;
};

TEST(GemmF32, reads_nothing_past_the_operands) {
  uint32_t seed = 200;
  for (auto& t : kTrans)
    for (int64_t N : {1, 17, 47, 49})
      for (int64_t K : {int64_t{3}, int64_t{17}, kGemmF32KC + 1}) {
        const Case c{t[0], t[1], 9, N, K, 0, 1.f, 0.f};
        const Operands o = make_operands(c, seed++);
        const GuardedFloats A(o.A), B(o.B);
        std::vector<float> C = o.C0;
        gemm_f32_using(GemmF32Kernel::avx512, c.ta, c.tb, c.M, c.N, c.K, c.alpha, A.data(), o.lda, B.data(), o.ldb,
                       c.beta, C.data(), o.ldc);
        expect_matches_naive(c, o, C, "guarded");
      }
}

// The dispatch rule of gemm.cpp: our kernel, except M <= 16 with K <= 32.
TEST(GemmF32, automatic_picks_the_measured_kernel) {
  const Case cases[] = {{false, true, 40, 100, 300, 0, 1.f, 0.f}, {false, false, 16, 500, 27, 0, 1.f, 0.f}};
  for (const Case& c : cases) {
    const bool ours = kHaveGemmF32Avx512 && !(c.M <= 16 && c.K <= 32);
    EXPECT_STREQ(gemm_f32_kernel_name(c.ta, c.tb, c.M, c.N, c.K), ours ? "AVX-512" : "Eigen");
    const Operands o = make_operands(c, 9);
    const std::vector<float> expected = run(ours ? GemmF32Kernel::avx512 : GemmF32Kernel::eigen, c, o);
    const std::vector<float> other = run(ours ? GemmF32Kernel::eigen : GemmF32Kernel::avx512, c, o);
    const std::vector<float> got = run(GemmF32Kernel::automatic, c, o);
    EXPECT_EQ(std::memcmp(got.data(), expected.data(), got.size() * sizeof(float)), 0) << "M=" << c.M;
    // The two kernels round differently here, so the check above can fail.
    if (kHaveGemmF32Avx512) EXPECT_NE(std::memcmp(expected.data(), other.data(), got.size() * sizeof(float)), 0);
  }
}

}  // namespace
}  // namespace auxft
