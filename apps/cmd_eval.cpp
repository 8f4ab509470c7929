// auxft eval fewshot: the episodic personalization benchmark (auxft.md §6).
//
//   auxft eval fewshot --model M --dataset synth|pod|perseg|core50|icub --root DIR
//                      [--shots 1,5] [--episodes 100] [--features auxft,last,concat,oracle-single,oracle-multi]
//                      [--learner conditional,protonet-cos,protonet-l2,simpleshot] [--coarse]
//                      [--pool mean|max|median|std] [--oracle builtin|dinov2-vits14-eval --oracle-weights W]
//                      [--imgsz N] [--val-mode 3] [--csv FILE] [--mask-extra] [--square-boxes [--expand-rate r]]
//                      [--query-gt-boxes]
//
// Every comma list is expanded into one table row per combination. `synth`
// is the POD-layout set of `auxft data synth` (<root>/pod or <root> itself).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "apps/command.h"
#include "export/detector.h"
#include "core/kernels/parallel.h"
#include "personalize/eval_sets.h"
#include "oracle/oracle.h"
#include "personalize/episodic.h"
#include "personalize/report.h"
#include "util/parse.h"

namespace auxft::apps {
namespace {

namespace fs = std::filesystem;
namespace pz = personalize;

struct FewshotArgs {
  std::string model, dataset = "synth", root, meta, features = "auxft", learner = "conditional", pool = "mean";
  std::string shots = "1", oracle = "builtin", oracle_weights, csv;
  int episodes = 100, first_episode = 0, imgsz = 0, val_mode = 3, threads = 0;
  bool coarse = false, exclusive_end = false, quiet = false, mask_extra = false, square_boxes = false;
  bool query_gt_boxes = false;
  double expand_rate = 1.0;
};

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  if (out.empty()) throw std::invalid_argument("empty list '" + s + "'");
  return out;
}

void run_fewshot(const FewshotArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  std::vector<int> shot_list;  // checked before the (slow) model load
  for (const auto& s : split_list(a.shots)) shot_list.push_back(util::parse_int(s, "--shots"));
  const std::unique_ptr<exporting::Detector> model = exporting::load_detector(a.model);
  const int imgsz = a.imgsz > 0 ? a.imgsz : static_cast<int>(model->imgsz());
  if (imgsz % 32 != 0) throw std::invalid_argument("--imgsz " + std::to_string(imgsz) + " must be a multiple of 32");

  personalize::EvalSetOptions so;
  std::string root = a.root;
  if (a.dataset == "synth") {
    if (fs::exists(fs::path(root) / "pod" / "data.yaml")) root = (fs::path(root) / "pod").string();
    so.kind = personalize::EvalSetKind::kPOD;
  } else {
    so.kind = personalize::parse_eval_set_kind(a.dataset);
  }
  so.root = root;
  so.meta = a.meta;
  so.val_mode = a.val_mode;
  so.scan.quiet = true;

  const auto feature_list = split_list(a.features);
  const auto learner_list = split_list(a.learner);

  std::unique_ptr<oracle::Oracle> oracle;
  std::vector<pz::ReportRow> rows;
  const auto t_start = std::chrono::steady_clock::now();
  for (const std::string& fname : feature_list) {
    pz::FeatureOptions fo;
    fo.kind = pz::parse_feature_kind(fname);
    fo.pool = pz::parse_pool_mode(a.pool);
    fo.exclusive_end = a.exclusive_end;
    if (a.mask_extra) {  // valid_coarse does not depend on the shots
      so.support = shot_list.front();
      fo.keep_classes = personalize::EvalSet::open(so).meta().valid_coarse();
    }
    if (pz::needs_oracle(fo.kind) && !oracle) oracle = oracle::make_oracle(a.oracle, a.oracle_weights);
    if (fo.kind == pz::FeatureKind::oracle_single && imgsz % oracle->info().patch != 0)
      throw std::invalid_argument("--features oracle-single: --imgsz " + std::to_string(imgsz) +
                                  " must be a multiple of the oracle patch " + std::to_string(oracle->info().patch));
    pz::FeatureExtractor fx(*model, fo, pz::needs_oracle(fo.kind) ? oracle.get() : nullptr);
    pz::FeatureCache cache(fx, imgsz, pz::query_nms_options(), {a.square_boxes, a.expand_rate});  // shared by every row
    for (int shots : shot_list) {
      so.support = shots;
      const personalize::EvalSet set = personalize::EvalSet::open(so);
      for (const std::string& lname : learner_list) {
        pz::EpisodicOptions eo;
        eo.episodes = a.episodes;
        eo.first_episode = a.first_episode;
        eo.learner = lname;
        eo.consider_coarse = a.coarse;
        eo.query_gt_boxes = a.query_gt_boxes;
        eo.log = a.quiet ? nullptr : stderr;
        if (!a.quiet)
          std::fprintf(stderr, "fewshot: %s, %s, %d-shot, %d episodes\n", fname.c_str(), lname.c_str(), shots,
                       a.episodes);
        pz::ReportRow r;
        r.features = fname;
        r.learner = lname;
        r.shots = shots;
        r.coarse = a.coarse;
        r.dim = fx.dim();
        r.summary = pz::run_episodes(set, cache, eo);
        r.peak_mib = pz::peak_rss_mib();
        r.size_mb = 4.0 * static_cast<double>(model->num_parameters(fo.kind == pz::FeatureKind::auxft)) / 1e6;
        if (pz::needs_oracle(fo.kind)) r.size_note = "+ oracle " + oracle->info().name;
        rows.push_back(std::move(r));
      }
    }
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::ostringstream title;
  title << "Few-shot personalization: " << a.model << " on " << a.dataset << " (" << root << "), imgsz " << imgsz
        << ", " << a.episodes << " episodes, pool " << a.pool << " (" << secs << " s)";
  std::printf("%s", pz::format_table(rows, title.str()).c_str());
  if (!a.csv.empty()) {
    const std::string tmp = a.csv + ".tmp";
    std::ofstream(tmp) << pz::format_csv(rows);
    fs::rename(tmp, a.csv);
    std::printf("CSV written to %s\n", a.csv.c_str());
  }
}

void setup_eval(CLI::App& root) {
  CLI::App* eval = root.add_subcommand("eval", "evaluations: episodic few-shot personalization");
  eval->require_subcommand(1);
  auto a = std::make_shared<FewshotArgs>();
  CLI::App* cmd = eval->add_subcommand("fewshot", "episodic few-shot evaluation (the paper's Table I protocol)");
  cmd->add_option("--model", a->model, "AuXFT checkpoint (.safetensors from auxft train)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--dataset", a->dataset, "synth | pod | perseg | core50 | icub")
      ->check(CLI::IsMember({"synth", "pod", "perseg", "core50", "icub", "icubworld"}))
      ->capture_default_str();
  cmd->add_option("--root", a->root, "dataset folder (synth: the `auxft data synth --out` folder or its pod/)")
      ->required();
  cmd->add_option("--meta", a->meta, "meta yaml with coarse_names/fine_names/idmap (default: see personalize/eval_sets.h)");
  cmd->add_option("--shots", a->shots, "support shots, comma list (1,5)")->capture_default_str();
  cmd->add_option("--episodes", a->episodes, "episodes (seeds 0..N-1)")->capture_default_str();
  cmd->add_option("--first-episode", a->first_episode, "first episode index")->capture_default_str();
  cmd->add_option("--features", a->features, "auxft | last | concat | oracle-single | oracle-multi, comma list")
      ->capture_default_str();
  cmd->add_option("--learner", a->learner, "conditional | protonet-cos | protonet-l2 | simpleshot, comma list")
      ->capture_default_str();
  cmd->add_flag("--coarse", a->coarse, "keep a coarse fallback prototype per coarse class (Table IV)");
  cmd->add_option("--pool", a->pool, "DDFP pooling: mean | max | median | std")->capture_default_str();
  cmd->add_flag("--mask-extra", a->mask_extra, "zero the scores of coarse classes outside the set's valid_coarse before NMS");
  cmd->add_flag("--square-boxes", a->square_boxes, "square the GT boxes (support and scored query), side r (w + h)/2");
  cmd->add_option("--expand-rate", a->expand_rate, "r for --square-boxes")->capture_default_str();
  cmd->add_flag("--query-gt-boxes", a->query_gt_boxes,
                "also report fine top-1 accuracy on the GT query boxes (gt-top1 column; independent of detection)");
  cmd->add_flag("--exclusive-end", a->exclusive_end, "the paper's [x0, x1) DDFP instead of the reference's inclusive end");
  cmd->add_option("--oracle", a->oracle, "oracle for oracle-single/-multi: builtin | dinov2-vits14-eval")
      ->capture_default_str();
  cmd->add_option("--oracle-weights", a->oracle_weights, "DINOv2 safetensors (scripts/convert_dinov2.py)");
  cmd->add_option("--imgsz", a->imgsz, "network input (default: the checkpoint's imgsz)");
  cmd->add_option("--val-mode", a->val_mode, "POD query folder 0..5 (3 = val_crop)")->capture_default_str();
  cmd->add_option("--csv", a->csv, "also write the table as CSV");
  cmd->add_option("--threads", a->threads, "CPU threads (default: all)")->check(ThreadCount);
  cmd->add_flag("--quiet", a->quiet, "no progress lines");
  cmd->callback([a] { run_fewshot(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(eval, setup_eval);

}  // namespace auxft::apps
