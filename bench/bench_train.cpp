// Training-step benchmark: ms/image of one step (zero_grad, train-mode
// forward, loss, backward, Adam step) of YOLOv8n (31 classes) with and
// without the 3x3 AuXFT Translator, next to our own PyTorch model
// (bench/ref/train_step_ref.py) measured in the same run with the same
// threads (torch.set_num_threads, OPENBLAS_NUM_THREADS, tcmalloc preloaded
// when present), and the peak resident memory of each side (every case runs
// in a fresh process, ours and torch's).
//
// Default: 672 batch 4 and 320 batch 16, detector only and + Translator, at
// each thread count of --threads (default 1,2), one ratio column per count.
// --sweep: the cost table (docs/performance.md) with the Translator: batch
// 1, 2, 4, 8, 16 at 320 and imgsz 224, 320, 448, 672 at batch 4.
//
// loss = sum of the three head maps' means [+ sum_i MSE + L1 (R_i, O)] with a
// fixed random oracle target O on the grid round(imgsz / 14) (the oracle's:
// 48 at 672, 23 at 320). The detection loss and its assigner are left out on
// both sides (plain-C++ bookkeeping, not the network; see bench/bench_yolo
// for the forward alone).
//
//   build/bench/bench_train [--threads 1,2] [--iters 3] [--no-torch] [--sweep] [--csv FILE]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_torch.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/optimizer.h"
#include "util/atomic_file.h"

using namespace auxft;

namespace {

struct Case {
  int imgsz, batch;
  bool translator;
  int grid() const { return (imgsz + 7) / 14; }  // the oracle's grid, rounded
  std::string name() const {
    return std::to_string(imgsz) + " b" + std::to_string(batch) + (translator ? " +translator" : " detector");
  }
};

// One case in this process; prints {"ms_per_image": .., "peak_rss_mb": ..}.
int run_one(const Case& c, int threads, int iters) {
  set_num_threads(threads);
  nn::YoloV8Options yo;
  yo.nc = 31;
  auto model = std::make_shared<nn::YoloV8>(yo);
  std::shared_ptr<nn::Translator> tr;
  Generator gen(0);
  if (c.translator) tr = std::make_shared<nn::Translator>(nn::TranslatorConfig{}, &gen);
  std::vector<Tensor> params;
  for (auto& [n, p] : model->named_parameters(true)) params.push_back(p);
  if (tr)
    for (auto& [n, p] : tr->named_parameters(true)) params.push_back(p);
  train::Adam opt({{"all", params, 1e-3, 1e-4, 1e-3, 1e-4}});
  model->train();
  const Tensor x = Tensor::rand({c.batch, 3, c.imgsz, c.imgsz}, gen);
  const Tensor target = Tensor::randn({c.batch, 384, c.grid(), c.grid()}, gen);
  auto step = [&] {
    opt.zero_grad();
    nn::YoloV8Output out = model->forward(x);
    Tensor loss = mean(out.maps[0]);
    for (size_t i = 1; i < out.maps.size(); ++i) loss = add(loss, mean(out.maps[i]));
    if (tr)
      for (const Tensor& r : tr->forward(out.feats, {c.grid(), c.grid()}))
        loss = add(loss, add(mse_loss(r, target), l1_loss(r, target)));
    loss.backward();
    opt.step();
  };
  step();  // warm-up
  std::vector<double> ms;
  for (int i = 0; i < iters; ++i) {
    const double t0 = bench::now_s();
    step();
    ms.push_back((bench::now_s() - t0) * 1e3);
  }
  std::sort(ms.begin(), ms.end());
  std::printf("{\"ms_per_image\": %.3f, \"peak_rss_mb\": %.1f}\n", ms[ms.size() / 2] / c.batch, bench::peak_rss_mb());
  return 0;
}

struct Options {
  std::vector<int> threads = {1, 2};
  int iters = 3;
  bool torch = true, sweep = false;
  std::string csv, python = bench::default_python();
};

struct Result {
  double ours = -1, torch = -1, ours_rss = -1, torch_rss = -1;
};

std::vector<Case> default_cases() { return {{672, 4, false}, {672, 4, true}, {320, 16, false}, {320, 16, true}}; }

// The cost table: batch at 320, then imgsz at batch 4 (320 b4 once), all + Translator.
std::vector<Case> sweep_cases() {
  std::vector<Case> cs;
  for (int b : {1, 2, 4, 8, 16}) cs.push_back({320, b, true});
  for (int s : {224, 448, 672}) cs.push_back({s, 4, true});
  return cs;
}

Result measure(const Case& c, int threads, const Options& o) {
  const std::string n = std::to_string(threads), it = std::to_string(o.iters);
  const std::string ours = bench::run_capture(bench::thread_env(threads, false) + " " + bench::self_exe() + " --one " +
                                              std::to_string(c.imgsz) + " " + std::to_string(c.batch) + " " +
                                              (c.translator ? "1" : "0") + " --threads " + n + " --iters " + it);
  Result r{bench::json_number(ours, "ms_per_image"), -1, bench::json_number(ours, "peak_rss_mb"), -1};
  if (!o.torch) return r;
  const std::string ref = bench::run_capture(
      bench::torch_env(threads) + " " + o.python + " " AUXFT_SOURCE_DIR "/bench/ref/train_step_ref.py --threads " + n +
      " --imgsz " + std::to_string(c.imgsz) + " --batch " + std::to_string(c.batch) + " --grid " +
      std::to_string(c.grid()) + " --iters " + it + (c.translator ? " --translator" : ""));
  r.torch = bench::json_number(ref, "ms_per_image");
  r.torch_rss = bench::json_number(ref, "peak_rss_mb");
  return r;
}

// Work of one case for the ETA: pixels x images x (warm-up + timed steps); the Translator adds ~40%.
double work(const Case& c, const Options& o) {
  return static_cast<double>(c.imgsz) * c.imgsz * c.batch * (o.iters + 1) * (c.translator ? 1.4 : 1.0);
}

// A missing figure (< 0: torch skipped or failed) is an empty field.
std::string csv_field(double v, const char* f) {
  if (v < 0) return "";
  char b[32];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string csv_row(const Case& c, int threads, const Result& r) {
  return std::to_string(c.imgsz) + "," + std::to_string(c.batch) + "," + std::to_string(c.grid()) + "," +
         (c.translator ? "1," : "0,") + std::to_string(threads) + "," + csv_field(r.ours, "%.3f") + "," +
         csv_field(r.torch, "%.3f") + "," + csv_field(r.ours > 0 && r.torch > 0 ? r.ours / r.torch : -1.0, "%.4f") + "," +
         csv_field(r.ours_rss, "%.1f") + "," + csv_field(r.torch_rss, "%.1f") + "\n";
}

void print_header(const Options& o) {
  std::printf("%-20s", "case");
  for (int t : o.threads) std::printf(" | %2dt %8s %8s %7s", t, "ours", "torch", "ratio");
  std::printf(" | %8s %9s\n", "ours RSS", "torch RSS");
}

void print_row(const Case& c, const std::vector<Result>& rs) {
  std::printf("%-20s", c.name().c_str());
  for (const Result& r : rs)
    std::printf(" |     %8s %8s %7s", bench::fmt_ms(r.ours).c_str(), bench::fmt_ms(r.torch).c_str(),
                bench::fmt_ratio(r.ours, r.torch).c_str());
  const Result& last = rs.back();  // the RSS at the last thread count
  std::printf(" | %8s %9s\n", bench::fmt_ms(last.ours_rss).c_str(), bench::fmt_ms(last.torch_rss).c_str());
  std::fflush(stdout);
}

int run_all(const Options& o) {
  const std::vector<Case> cases = o.sweep ? sweep_cases() : default_cases();
  std::printf("training step, YOLOv8n nc=31, median of %d steps (ms/image; peak RSS MiB), OMP_WAIT_POLICY=%s%s\n", o.iters,
              bench::wait_policy(), o.sweep ? "; cost sweep with the Translator" : "");
  print_header(o);
  std::string csv = "imgsz,batch,grid,translator,threads,ours_ms_per_image,torch_ms_per_image,ratio,ours_rss_mb,torch_rss_mb\n";
  double total = 0, done = 0, spent = 0;
  for (const Case& c : cases) total += work(c, o) * static_cast<double>(o.threads.size());
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    if (done > 0)
      std::fprintf(stderr, "[case %zu/%zu %s] ETA %.0f s for the rest\n", i + 1, cases.size(), c.name().c_str(),
                   spent / done * (total - done));
    else
      std::fprintf(stderr, "[case %zu/%zu %s] (ETA after the first case)\n", i + 1, cases.size(), c.name().c_str());
    std::vector<Result> rs;
    for (int t : o.threads) {
      const double t0 = bench::now_s();
      rs.push_back(measure(c, t, o));
      spent += bench::now_s() - t0;
      done += work(c, o);
      csv += csv_row(c, t, rs.back());
    }
    print_row(c, rs);
  }
  std::fprintf(stderr, "total %.0f s\n", spent);
  if (!o.csv.empty()) util::write_file_atomic(o.csv, csv);
  return 0;
}

[[noreturn]] void usage(int code) {
  std::printf("usage: bench_train [--threads 1,2] [--iters 3] [--no-torch] [--sweep] [--csv FILE] [--python PATH]\n"
              "  default: 672 b4 and 320 b16, detector only and + Translator, ours vs torch per thread count\n"
              "  --sweep: + Translator at 320 batch 1,2,4,8,16 and batch 4 imgsz 224,320,448,672\n"
              "  --csv FILE: also write every (case, threads) row as CSV\n");
  std::exit(code);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&] { return bench::option_value(argc, argv, i, "bench_train"); };
    if (a == "--threads") o.threads = bench::parse_thread_list(next(), "bench_train");
    else if (a == "--iters") o.iters = std::max(1, std::atoi(next().c_str()));
    else if (a == "--no-torch") o.torch = false;
    else if (a == "--sweep") o.sweep = true;
    else if (a == "--csv") o.csv = next();
    else if (a == "--python") o.python = next();
    else usage(a == "--help" || a == "-h" ? 0 : 2);
  }
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  bench::ensure_passive_wait_policy(argv);
  // internal: --one IMGSZ BATCH TRANSLATOR --threads N --iters K (one side, in a fresh process)
  if (argc == 9 && std::string(argv[1]) == "--one")
    return run_one({std::atoi(argv[2]), std::atoi(argv[3]), argv[4][0] == '1'}, std::atoi(argv[6]), std::atoi(argv[8]));
  return run_all(parse(argc, argv));
}
