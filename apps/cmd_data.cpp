// `auxft data ...`: dataset tools (docs/data.md).
//   auxft data synth --out DIR [--seed S] [--world v1|v2] [--scale small|full|paper]
//   auxft data openimages --src OI_ROOT --out DIR [--splits train,validation,test] [--replace]
//   auxft data check --data data.yaml [--split train] [--lenient] [--verify-images]
//   auxft data perseg --src RAW --out DIR [--episodes N] [--seed S] [--replace]
//   auxft data core50 --src RAW --out DIR [--bbox DIR] [--sessions 1,2] [--frame-step K] [--replace]
#include <chrono>
#include <cstdio>
#include <memory>
#include <sstream>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "datasets/core50_convert.h"
#include "datasets/openimages.h"
#include "datasets/perseg_convert.h"
#include "datasets/synth.h"
#include "data/yolo_dataset.h"

namespace auxft::apps {
namespace {

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

void add_synth(CLI::App& data) {
  auto opt = std::make_shared<datasets::SynthOptions>();
  CLI::App* cmd = data.add_subcommand("synth", "render the synthetic benchmark (OpenImages layout + POD layout)");
  cmd->add_option("--out", opt->out, "output folder")->required();
  cmd->add_option("--seed", opt->seed, "random seed (same seed, same files)")->capture_default_str();
  cmd->add_option("--world", opt->world,
                  "v1 (instances differ by hue) or v2 (class = shape + colour family, instances differ by pattern, "
                  "placement, marks; built for distillation headroom, docs/data.md 4.1)")
      ->check(CLI::IsMember({"v1", "v2"}))
      ->capture_default_str();
  cmd->add_option("--scale", opt->scale, "small (seconds), full (v1 only) or paper (v2 only: the paper experiment's size)")
      ->check(CLI::IsMember({"small", "full", "paper"}))
      ->capture_default_str();
  cmd->add_option("--remap", opt->remap, "class remap table (default: data/tables/openimages_auxft31.csv)");
  cmd->add_option("--threads", opt->threads, "worker threads (0 = all cores)")->capture_default_str()->check(ThreadCount);
  cmd->add_flag("--quiet", opt->quiet, "no progress output");
  cmd->callback([opt] {
    const auto t0 = std::chrono::steady_clock::now();
    const datasets::SynthReport r = datasets::generate_synth(*opt);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("pre-training set (OpenImages layout): %s\n", r.openimages_dir.c_str());
    for (const auto& sp : r.splits) {
      int64_t boxes = 0;
      for (auto n : sp.per_class) boxes += n;
      std::printf("  %-10s %6lld images, %7lld rows, %7lld kept boxes (%lld depictions, %lld distractors dropped)\n",
                  sp.split.c_str(), static_cast<long long>(sp.images), static_cast<long long>(sp.rows),
                  static_cast<long long>(boxes), static_cast<long long>(sp.depiction_rows),
                  static_cast<long long>(sp.distractor_rows));
    }
    if (!r.pod_dir.empty())
      std::printf("personalization set (POD layout): %s (%lld train, %lld val images per lighting set)\n",
                  r.pod_dir.c_str(), static_cast<long long>(r.pod_train_images),
                  static_cast<long long>(r.pod_val_images / 2));
    std::printf("%lld files written in %.1f s; import with: auxft data openimages --src %s --out DIR\n",
                static_cast<long long>(r.files_written), s, r.openimages_dir.c_str());
  });
}

void add_openimages(CLI::App& data) {
  auto opt = std::make_shared<datasets::OpenImagesOptions>();
  auto splits = std::make_shared<std::string>();
  auto place = std::make_shared<std::string>("auto");
  CLI::App* cmd = data.add_subcommand("openimages", "import OpenImages boxes as the AuXFT 31-class YOLO dataset");
  cmd->add_option("--src", opt->src, "OpenImages root (CSVs + <split>/<ImageID>.jpg)")->required();
  cmd->add_option("--out", opt->out, "output dataset folder")->required();
  cmd->add_option("--splits", *splits, "comma-separated: train,validation,test (default: those present)");
  cmd->add_option("--remap", opt->remap, "class remap table (default: data/tables/openimages_auxft31.csv)");
  cmd->add_option("--classes", opt->classes, "class-descriptions CSV (default: searched in --src)");
  cmd->add_option("--mode", *place, "how images get in place: auto (hard link, else copy), hardlink, symlink, copy")
      ->check(CLI::IsMember({"auto", "hardlink", "symlink", "copy"}))
      ->capture_default_str();
  cmd->add_flag("--lenient", opt->lenient, "skip and count malformed CSV rows instead of stopping");
  cmd->add_flag("--replace", opt->replace,
                "--out holds an earlier import of other inputs: delete the files it wrote (only those its "
                "manifest lists) and import afresh");
  cmd->add_flag("--quiet", opt->quiet, "no progress output");
  cmd->callback([opt, splits, place] {
    if (!splits->empty()) {
      opt->splits = split_commas(*splits);
      opt->splits_given = true;
    }
    opt->place = data::parse_place_mode(*place);
    const datasets::OpenImagesReport r = datasets::import_openimages(*opt);
    std::printf("%s", datasets::format_report(r).c_str());
  });
}

void add_check(CLI::App& data) {
  auto yaml = std::make_shared<std::string>();
  auto split = std::make_shared<std::string>();
  auto so = std::make_shared<data::ScanOptions>();
  CLI::App* cmd = data.add_subcommand("check", "scan a YOLO dataset: label errors, backgrounds, per-class counts");
  cmd->add_option("--data", *yaml, "data.yaml")->required();
  cmd->add_option("--split", *split, "train, val or test (default: all in the yaml)");
  cmd->add_flag("--lenient", so->labels.lenient, "count malformed label lines instead of stopping");
  cmd->add_flag("--verify-images", so->verify_images, "check every image file (truncated/unreadable are skipped)");
  cmd->callback([yaml, split, so] {
    const auto y = data::DataYaml::load(*yaml);
    for (const char* s : {"train", "val", "test"}) {
      if ((!split->empty() && *split != s) || !y.has_split(s)) continue;
      const auto ds = data::YoloDataset::from_yaml(y, s, *so);
      const auto counts = ds.class_counts();
      std::printf("%s: %s\n", s, ds.summary().c_str());
      for (size_t c = 0; c < counts.size(); ++c)
        if (counts[c] > 0)
          std::printf("  %4zu %-16s %8lld\n", c, c < ds.names().size() ? ds.names()[c].c_str() : "?",
                      static_cast<long long>(counts[c]));
    }
  });
}

// "1,5" -> {1, 5}; a bad item is an error naming the option.
std::vector<int> parse_int_list(const std::string& text, const char* option) {
  std::vector<int> out;
  for (const auto& item : split_commas(text)) out.push_back(util::parse_int(item, option));
  return out;
}

void add_place_mode(CLI::App* cmd, std::string& place) {
  cmd->add_option("--mode", place, "how images get in place: auto (hard link, else copy), hardlink, symlink, copy")
      ->check(CLI::IsMember({"auto", "hardlink", "symlink", "copy"}))
      ->capture_default_str();
}

void add_perseg(CLI::App& data) {
  auto opt = std::make_shared<datasets::PerSegConvertOptions>();
  auto place = std::make_shared<std::string>("auto");
  CLI::App* cmd = data.add_subcommand(
      "perseg", "convert the raw PerSeg download (Images/<object>/, Annotations/<object>/ masks) for `eval fewshot`");
  cmd->add_option("--src", opt->src, "PerSeg folder holding Images/ and Annotations/ (or PerSeg/)")->required();
  cmd->add_option("--out", opt->out, "output folder (images/, labels/, episodes.json, data.yaml)")->required();
  cmd->add_option("--meta", opt->meta,
                  "yaml with fine_names, coarse_names, idmap (default: data/tables/perseg.yaml, the reference's); "
                  "object folders it does not list are skipped");
  add_bounded_option(*cmd, "--episodes", opt->episodes, "episodes to draw", 1, kMaxEpisodes);
  add_bounded_option(*cmd, "--shots", opt->shots, "support images per object and episode", 1, kMaxShots);
  cmd->add_option("--seed", opt->seed, "seed of the episode draw (same seed, same episodes.json)")->capture_default_str();
  add_bounded_option(*cmd, "--max-images", opt->max_images, "at most N images per object, in name order (0 = all)", 0,
                     kMaxPerObject);
  add_place_mode(cmd, *place);
  cmd->add_flag("--replace", opt->replace,
                "--out holds an earlier conversion of other inputs: delete the files it wrote and convert afresh");
  cmd->add_flag("--quiet", opt->quiet, "no progress output");
  cmd->callback([opt, place] {
    opt->place = data::parse_place_mode(*place);
    std::printf("%s", datasets::format_report(datasets::convert_perseg(*opt)).c_str());
  });
}

void add_core50(CLI::App& data) {
  auto opt = std::make_shared<datasets::Core50ConvertOptions>();
  auto place = std::make_shared<std::string>("auto");
  auto sessions = std::make_shared<std::string>();
  auto shots = std::make_shared<std::string>("1,5");
  CLI::App* cmd = data.add_subcommand(
      "core50", "convert the raw CORe50 download (core50_350x350/sN/oM/*.png + bbox/) for `eval fewshot`");
  cmd->add_option("--src", opt->src, "folder holding core50_350x350/ (and bbox/), or core50_350x350 itself")->required();
  cmd->add_option("--out", opt->out, "output folder (train/, episodes_{S}shot.json, data.yaml)")->required();
  cmd->add_option("--bbox", opt->bbox, "the extracted bbox.zip (sN/CropC_oM.txt); default: searched next to --src");
  cmd->add_option("--meta", opt->meta, "yaml with fine_names, coarse_names, idmap (default: data/tables/core50.yaml)");
  cmd->add_option("--sessions", *sessions, "comma-separated session numbers (default: every sN present)");
  add_bounded_option(*cmd, "--frame-step", opt->frame_step, "keep every K-th frame of each object and session", 1,
                     kMaxPerObject);
  add_bounded_option(*cmd, "--max-frames", opt->max_frames, "then at most N frames per object and session (0 = all)", 0,
                     kMaxPerObject);
  cmd->add_option("--shots", *shots, "comma-separated support shots S, one episodes_{S}shot.json each")
      ->capture_default_str()
      ->check(IntListRange(1, kMaxShots));
  cmd->add_option("--episodes", opt->episodes, "episodes per file")
      ->capture_default_str()
      ->check(IntRange(1, kMaxEpisodes));
  cmd->add_option("--queries", opt->queries, "query frames per object and episode (0 = all its other frames)")
      ->capture_default_str()
      ->check(IntRange(0, kMaxPerObject));
  cmd->add_option("--seed", opt->seed, "seed of the episode draw")->capture_default_str();
  add_place_mode(cmd, *place);
  cmd->add_flag("--replace", opt->replace,
                "--out holds an earlier conversion of other inputs: delete the files it wrote and convert afresh");
  cmd->add_flag("--quiet", opt->quiet, "no progress output");
  cmd->callback([opt, place, sessions, shots] {
    opt->place = data::parse_place_mode(*place);
    opt->sessions = parse_int_list(*sessions, "--sessions");
    opt->shots = parse_int_list(*shots, "--shots");
    std::printf("%s", datasets::format_report(datasets::convert_core50(*opt)).c_str());
  });
}

void setup_data(CLI::App& root) {
  CLI::App* data = root.add_subcommand("data", "datasets: synthetic benchmark, OpenImages import, PerSeg/CORe50 converters, checks");
  data->require_subcommand(1);
  add_synth(*data);
  add_openimages(*data);
  add_check(*data);
  add_perseg(*data);
  add_core50(*data);
}

}  // namespace
}  // namespace auxft::apps

AUXFT_REGISTER_COMMAND(data, auxft::apps::setup_data);
