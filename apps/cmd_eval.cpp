// auxft eval fewshot: the episodic personalization benchmark (auxft.md §6).
//
//   auxft eval fewshot --model DISTILLED --base-model BASE | --single-model
//                      --dataset synth|pod|perseg|core50|icub --root DIR
//                      [--shots 1,5] [--episodes 100] [--features auxft,last,concat,oracle-single,oracle-multi]
//                      [--learner conditional,protonet-cos,protonet-l2,simpleshot] [--coarse]
//                      [--pool mean|max|median|std] [--oracle builtin|dinov2-vits14-eval --oracle-weights W]
//                      [--imgsz N] [--val-mode 3] [--csv FILE] [--mask-extra] [--square-boxes [--expand-rate r]]
//                      [--query-gt-boxes] [--table-csv FILE [--seed-tag N]] [--r2-concat]
//
// The paper's protocol (auxft.md §4.1, §6.5, §8.6): `auxft` from DISTILLED;
// `last`, `concat`, the oracle rows (their boxes) and the upper limit from
// BASE, each model detecting with its own boxes. --single-model takes every
// row from --model instead (the pre-issue-11 behaviour, not the protocol);
// with neither, only `--features auxft` is accepted. Every comma list is
// expanded into one table row per combination; the upper limit and the
// "rel." rows follow. `synth` is the POD-layout set of `auxft data synth`
// (<root>/pod or <root> itself).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "export/detector.h"
#include "core/kernels/parallel.h"
#include "personalize/eval_sets.h"
#include "oracle/oracle.h"
#include "personalize/episodic.h"
#include "personalize/feature_fit.h"
#include "personalize/report.h"
#include "personalize/upper_limit.h"
#include "util/atomic_file.h"
#include "util/parse.h"

namespace auxft::apps {
namespace {

namespace fs = std::filesystem;
namespace pz = personalize;

struct FewshotArgs {
  std::string model, base_model, dataset = "synth", root, meta, features = "auxft", learner = "conditional";
  std::string pool = "mean", shots = "1", oracle = "builtin", oracle_weights, csv, table_csv;
  int episodes = 100, first_episode = 0, imgsz = 0, val_mode = 3, threads = 0, seed_tag = 0;
  bool coarse = false, exclusive_end = false, quiet = false, mask_extra = false, square_boxes = false;
  bool query_gt_boxes = false, single_model = false, r2_concat = false;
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

// The option combinations, checked before the (slow) model loads.
void check_protocol(const FewshotArgs& a, const std::vector<std::string>& features, size_t learners) {
  for (const std::string& f : features) pz::parse_feature_kind(f);  // names the bad one
  if (!a.table_csv.empty() && learners > 1)
    throw std::invalid_argument("--table-csv has no learner column: give one --learner, not '" + a.learner + "'");
  if (a.single_model || !a.base_model.empty()) return;
  for (const std::string& f : features)
    if (f != "auxft")
      throw std::invalid_argument("--features " + f +
                                  ": the paper's protocol takes last, concat and the oracle rows from the base "
                                  "detector (trained without distillation): pass --base-model BASE, or "
                                  "--single-model to take every row from --model (not the paper's protocol)");
}

// Which checkpoint each row uses: the paper's protocol takes auxft from the
// distilled --model and everything else (oracle boxes and the upper limit
// included) from --base-model; --single-model takes every row from --model.
struct Models {
  std::unique_ptr<exporting::Detector> distilled, base;  // base: null in single-model mode
  bool single = false;

  exporting::Detector& for_kind(pz::FeatureKind k) const {
    return single || k == pz::FeatureKind::auxft ? *distilled : *base;
  }
  std::string label(pz::FeatureKind k) const {
    return single ? "single" : k == pz::FeatureKind::auxft ? "distilled" : "base";
  }
  // The upper limit's detector: base, --model in single-model mode, none with only --model.
  exporting::Detector* upper_limit() const { return single ? distilled.get() : base.get(); }
  std::string upper_limit_label() const { return single ? "single" : "base"; }
};

int pick_imgsz(const FewshotArgs& a, const Models& m) {
  int imgsz = a.imgsz;
  if (imgsz <= 0) {
    imgsz = static_cast<int>(m.distilled->imgsz());
    if (m.base && m.base->imgsz() != m.distilled->imgsz())
      throw std::invalid_argument("--model " + a.model + " was trained at imgsz " + std::to_string(imgsz) +
                                  ", --base-model " + a.base_model + " at " + std::to_string(m.base->imgsz()) +
                                  ": pass --imgsz");
  }
  if (imgsz % 32 != 0) throw std::invalid_argument("--imgsz " + std::to_string(imgsz) + " must be a multiple of 32");
  return imgsz;
}

// Every query image's GT-box vectors, in query-set order (one per box).
std::vector<std::vector<float>> query_gt_vectors(const pz::EvalSet& set, pz::FeatureCache& cache) {
  std::vector<std::vector<float>> out;
  for (const data::Sample& s : set.query_set()->samples()) {
    const pz::ImageFeatures& f = cache.get(s, true);
    out.insert(out.end(), f.gt_vectors.begin(), f.gt_vectors.end());
  }
  return out;
}

pz::FeatureOptions feature_options(const FewshotArgs& a, pz::FeatureKind kind, const std::vector<int>& keep) {
  pz::FeatureOptions fo;
  fo.kind = kind;
  fo.pool = pz::parse_pool_mode(a.pool);
  fo.exclusive_end = a.exclusive_end;
  fo.keep_classes = keep;
  return fo;
}

// --r2-concat: pooled R1 of --model fitted from its own pooled concat on the query GT boxes.
pz::FeatureR2 r2_concat(const FewshotArgs& a, const Models& m, const pz::EvalSet& set, int imgsz) {
  const pz::GtBoxOptions gt{a.square_boxes, a.expand_rate};
  std::vector<std::vector<float>> vecs[2];
  const pz::FeatureKind kinds[2] = {pz::FeatureKind::concat, pz::FeatureKind::auxft};
  for (int i = 0; i < 2; ++i) {
    pz::FeatureExtractor fx(*m.distilled, feature_options(a, kinds[i], {}));
    pz::FeatureCache cache(fx, imgsz, pz::query_nms_options(), gt);
    vecs[i] = query_gt_vectors(set, cache);
  }
  return pz::feature_r2(vecs[0], vecs[1]);
}

std::string r2_line(const FewshotArgs& a, const pz::FeatureR2& r) {
  auto num = [](double v, bool ridge) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.4f", v);
    return std::string(buf) + (ridge ? " [ridge 1e-6 trace/dim: boxes <= dim]" : "");
  };
  std::ostringstream out;
  out << "R^2 of pooled R1 (" << r.out_dim << "-d) fitted from pooled concat (" << r.in_dim << "-d) of " << a.model
      << ", OLS with intercept on " << r.rows << " query GT boxes: in-sample " << num(r.in_sample, r.ridge_in_sample)
      << ", held-out " << num(r.held_out, r.ridge_held_out) << " (fit on even-indexed boxes, scored on the odd ones)\n";
  return out.str();
}

// The upper-limit row (personalize/upper_limit.h) from the detector's own
// boxes: no --mask-extra, no --square-boxes (the reference's eval_dataset.py has neither).
pz::ReportRow upper_limit_row(const Models& m, const pz::EvalSet& set, int imgsz, pz::FeatureCache* reuse) {
  pz::ReportRow r;
  r.features = pz::kUpperLimitRow;
  r.model = m.upper_limit_label();
  if (reuse) {
    r.summary = pz::upper_limit(set, *reuse);
  } else {
    pz::FeatureOptions fo;
    fo.kind = pz::FeatureKind::last;  // any plain kind: only its detections are used
    pz::FeatureExtractor fx(*m.upper_limit(), fo);
    pz::FeatureCache cache(fx, imgsz, pz::query_nms_options());
    r.summary = pz::upper_limit(set, cache);
  }
  r.peak_mib = pz::peak_rss_mib();
  r.size_mb = 4.0 * static_cast<double>(m.upper_limit()->num_parameters(false)) / 1e6;
  return r;
}

std::string table_title(const FewshotArgs& a, const std::string& root, int imgsz, double secs) {
  std::ostringstream t;
  if (a.single_model)
    t << "Few-shot personalization, single-model mode: every row from --model, not the paper's protocol: " << a.model;
  else if (!a.base_model.empty())
    t << "Few-shot personalization (the paper's protocol): auxft from " << a.model
      << " (distilled); last, concat, oracle-*, upper-limit from " << a.base_model << " (base)";
  else
    t << "Few-shot personalization: auxft from " << a.model;
  t << ", on " << a.dataset << " (" << root << "), imgsz " << imgsz << ", " << a.episodes << " episodes, pool "
    << a.pool << " (" << secs << " s)";
  return t.str();
}

void write_output(const std::string& path, const std::string& text, const char* what) {
  util::write_file_atomic(path, text);
  std::printf("%s written to %s\n", what, path.c_str());
}

void run_fewshot(const FewshotArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  std::vector<int> shot_list;  // checked before the (slow) model load
  for (const auto& s : split_list(a.shots))
    shot_list.push_back(static_cast<int>(util::parse_int64_in(s, 1, kMaxShots, "--shots")));
  const auto feature_list = split_list(a.features);
  const auto learner_list = split_list(a.learner);
  check_protocol(a, feature_list, learner_list.size());
  Models models;
  models.single = a.single_model;
  models.distilled = exporting::load_detector(a.model);
  if (!a.base_model.empty()) models.base = exporting::load_detector(a.base_model);
  const int imgsz = pick_imgsz(a, models);
  const bool wants_r1 = a.r2_concat || std::find(feature_list.begin(), feature_list.end(), "auxft") != feature_list.end();
  if (wants_r1 && !models.distilled->has_translator())  // before the (slow) data scan
    throw std::invalid_argument(std::string(a.r2_concat ? "--r2-concat" : "--features auxft") + ": --model " + a.model +
                                " has no Translator (fmap*) tensors: the auxft row needs the distilled model");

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
  so.support = shot_list.front();
  const pz::EvalSet first_set = pz::EvalSet::open(so);  // valid_coarse and the query folder do not depend on the shots
  const std::vector<int> keep = a.mask_extra ? first_set.meta().valid_coarse() : std::vector<int>{};

  std::unique_ptr<oracle::Oracle> oracle;  // made and checked before the first row runs
  for (const std::string& fname : feature_list) {
    const pz::FeatureKind kind = pz::parse_feature_kind(fname);
    if (pz::needs_oracle(kind) && !oracle) oracle = oracle::make_oracle(a.oracle, a.oracle_weights);
    if (kind == pz::FeatureKind::oracle_single && imgsz % oracle->info().patch != 0)
      throw std::invalid_argument("--features oracle-single: --imgsz " + std::to_string(imgsz) +
                                  " must be a multiple of the oracle patch " + std::to_string(oracle->info().patch));
  }
  std::vector<pz::ReportRow> rows;
  std::optional<pz::ReportRow> upper;
  const auto t_start = std::chrono::steady_clock::now();
  for (const std::string& fname : feature_list) {
    const pz::FeatureOptions fo = feature_options(a, pz::parse_feature_kind(fname), keep);
    exporting::Detector& model = models.for_kind(fo.kind);
    pz::FeatureExtractor fx(model, fo, pz::needs_oracle(fo.kind) ? oracle.get() : nullptr);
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
          std::fprintf(stderr, "fewshot: %s (%s), %s, %d-shot, %d episodes\n", fname.c_str(),
                       models.label(fo.kind).c_str(), lname.c_str(), shots, a.episodes);
        pz::ReportRow r;
        r.features = fname;
        r.model = models.label(fo.kind);
        r.learner = lname;
        r.shots = shots;
        r.coarse = a.coarse;
        r.dim = fx.dim();
        r.summary = pz::run_episodes(set, cache, eo);
        r.peak_mib = pz::peak_rss_mib();
        r.size_mb = 4.0 * static_cast<double>(model.num_parameters(fo.kind == pz::FeatureKind::auxft)) / 1e6;
        if (pz::needs_oracle(fo.kind)) r.size_note = "+ oracle " + oracle->info().name;
        rows.push_back(std::move(r));
      }
    }
    // The upper limit reuses this cache's query passes when its detections are the plain ones.
    const bool plain = keep.empty() && !a.square_boxes && fo.kind != pz::FeatureKind::oracle_multi;
    if (!upper && plain && &model == models.upper_limit()) upper = upper_limit_row(models, first_set, imgsz, &cache);
  }
  if (!upper && models.upper_limit()) upper = upper_limit_row(models, first_set, imgsz, nullptr);
  if (upper) rows.push_back(*upper);
  std::optional<pz::FeatureR2> r2;
  if (a.r2_concat) {
    r2 = r2_concat(a, models, first_set, imgsz);
    for (pz::ReportRow& r : rows)
      if (r.features == "auxft") r.r2_in = r2->in_sample, r.r2_heldout = r2->held_out;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::printf("%s", pz::format_table(rows, table_title(a, root, imgsz, secs)).c_str());
  std::printf("%s", pz::format_relative(pz::relative_rows(rows)).c_str());
  if (r2) std::printf("%s", r2_line(a, *r2).c_str());
  if (!a.csv.empty()) write_output(a.csv, pz::format_csv(rows), "CSV");
  if (!a.table_csv.empty()) write_output(a.table_csv, pz::format_table_csv(rows, a.seed_tag), "Table CSV");
}

void setup_eval(CLI::App& root) {
  CLI::App* eval = root.add_subcommand("eval", "evaluations: episodic few-shot personalization");
  eval->require_subcommand(1);
  auto a = std::make_shared<FewshotArgs>();
  CLI::App* cmd = eval->add_subcommand("fewshot", "episodic few-shot evaluation (the paper's Table I protocol)");
  cmd->add_option("--model", a->model,
                  "DISTILLED checkpoint (auxft train, or an auxft export file): the auxft row (and its boxes)")
      ->required()
      ->check(CLI::ExistingFile);
  CLI::Option* base = cmd->add_option("--base-model", a->base_model,
                                      "BASE detector trained without distillation: the last, concat, oracle-single, "
                                      "oracle-multi and upper-limit rows (and their boxes), as the paper's protocol")
                          ->check(CLI::ExistingFile);
  cmd->add_flag("--single-model", a->single_model,
                "NOT the paper's protocol: every row (and the upper limit) from --model, as before issue 11")
      ->excludes(base);
  cmd->add_option("--dataset", a->dataset, "synth | pod | perseg | core50 | icub")
      ->check(CLI::IsMember({"synth", "pod", "perseg", "core50", "icub", "icubworld"}))
      ->capture_default_str();
  cmd->add_option("--root", a->root, "dataset folder (synth: the `auxft data synth --out` folder or its pod/)")
      ->required();
  cmd->add_option("--meta", a->meta, "meta yaml with coarse_names/fine_names/idmap (default: see personalize/eval_sets.h)");
  cmd->add_option("--shots", a->shots, "support shots, comma list (1,5), each 1..1000")->capture_default_str();
  add_bounded_option(*cmd, "--episodes", a->episodes, "episodes (seeds 0..N-1)", 1, kMaxEpisodes);
  add_bounded_option(*cmd, "--first-episode", a->first_episode, "first episode index", 0, kMaxFirstEpisode);
  cmd->add_option("--features", a->features, "auxft (from --model) | last | concat | oracle-single | oracle-multi (from --base-model), comma list")
      ->capture_default_str();
  cmd->add_option("--learner", a->learner, "conditional | protonet-cos | protonet-l2 | simpleshot, comma list")
      ->capture_default_str();
  cmd->add_flag("--coarse", a->coarse, "keep a coarse fallback prototype per coarse class (Table IV)");
  cmd->add_option("--pool", a->pool, "DDFP pooling: mean | max | median | std")->capture_default_str();
  cmd->add_flag("--mask-extra", a->mask_extra, "zero the scores of coarse classes outside the set's valid_coarse before NMS");
  cmd->add_flag("--square-boxes", a->square_boxes, "square the GT boxes (support and scored query), side r (w + h)/2");
  cmd->add_option("--expand-rate", a->expand_rate, "r for --square-boxes, 0.01..100")
      ->capture_default_str()
      ->check(RealRange(0.01, 100));
  cmd->add_flag("--query-gt-boxes", a->query_gt_boxes,
                "also report fine top-1 accuracy on the GT query boxes (gt-top1 column; independent of detection)");
  cmd->add_flag("--exclusive-end", a->exclusive_end, "the paper's [x0, x1) DDFP instead of the reference's inclusive end");
  cmd->add_option("--oracle", a->oracle, "oracle for oracle-single/-multi: builtin | dinov2-vits14-eval")
      ->capture_default_str();
  cmd->add_option("--oracle-weights", a->oracle_weights, "DINOv2 safetensors (scripts/convert_dinov2.py)");
  cmd->add_option("--imgsz", a->imgsz, "network input, 32..4096, rounded up to a multiple of 32 (default: the checkpoint's imgsz)")
      ->transform(StrideImageSize());
  cmd->add_option("--val-mode", a->val_mode, "POD query folder 0..5 (3 = val_crop)")
      ->capture_default_str()
      ->check(IntRange(0, 5));
  cmd->add_option("--csv", a->csv, "also write the table as CSV (every column, means and stds)");
  cmd->add_option("--table-csv", a->table_csv,
                  "also write row,model,seed,shots,gt_acc,acc,map50_95,map50 (issue 11's machine-readable table; one --learner)");
  cmd->add_option("--seed-tag", a->seed_tag, "the seed column of --table-csv (which training seed made the models)")
      ->capture_default_str();
  cmd->add_flag("--r2-concat", a->r2_concat,
                "diagnostic: R^2 of pooled R1 of --model fitted (OLS + intercept) from its own pooled concat on the "
                "query GT boxes, in-sample and held-out (r2_in, r2_heldout in --csv)");
  cmd->add_option("--threads", a->threads, "CPU threads (default: all)")->check(ThreadCount);
  cmd->add_flag("--quiet", a->quiet, "no progress lines");
  cmd->callback([a] { run_fewshot(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(eval, setup_eval);

}  // namespace auxft::apps
