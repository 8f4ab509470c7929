#include "datasets/synth.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstdio>
#include <exception>
#include <mutex>
#include <set>
#include <system_error>
#include <thread>

#include "data/files.h"
#include "util/progress.h"
#include "util/atomic_file.h"
#include "datasets/synth_objects.h"
#include "datasets/synth_scene.h"
#include "datasets/synth_util.h"
#include "util/threads.h"

namespace auxft::datasets {

using data::DataError;
using data::read_text_file;
namespace fs = std::filesystem;

namespace synth {

namespace {

// World v2 (docs/data.md §4.1): long side 320 px, objects large enough to
// cover several 14x14 oracle cells at --imgsz 224.
ScaleConfig scale_config_v2(const std::string& scale) {
  ScaleConfig c;
  c.world = World::kV2;
  if (scale == "small") {
    c.train = 160, c.validation = 40, c.test = 20, c.instance_pool = 40;
  } else if (scale == "paper") {
    // 400 instances per class; renders in well under 2 min on 2 cores and
    // trains BASE in ~10 min at 224 (docs/data.md §4.1).
    c.train = 1200, c.validation = 150, c.test = 50, c.instance_pool = 400;
  } else {
    throw std::invalid_argument("unknown synth scale '" + scale + "' for world v2 (small or paper)");
  }
  c.sizes = {{320, 240}, {240, 320}, {288, 288}, {320, 256}, {256, 320}, {320, 224}};
  c.oi_min = 0.25, c.oi_max = 0.6;
  c.support_min = 0.5, c.support_max = 0.75;
  c.val_min = 0.45, c.val_max = 0.58;
  // Upright POD objects: a stripe's orientation is an instance cue only if
  // support and query agree on it (docs/data.md §4.1, changes after measuring).
  c.pod_rotation_deg = 0;
  return c;
}

}  // namespace

ScaleConfig scale_config(const std::string& scale, const std::string& world) {
  if (parse_world(world) == World::kV2) return scale_config_v2(scale);
  ScaleConfig c;
  if (scale == "small") {
    // Small enough to render in a few seconds on 2 cores (tests, default job).
    c.train = 160, c.validation = 40, c.test = 20, c.instance_pool = 40;
    c.sizes = {{448, 336}, {336, 448}, {416, 416}, {512, 384}, {384, 512}, {480, 320}};
  } else if (scale == "full") {
    c.train = 20000, c.validation = 2000, c.test = 1000, c.instance_pool = 400;
    c.sizes = {{672, 504}, {504, 672}, {640, 640}, {672, 448}, {448, 672}, {600, 600}};
  } else {
    throw std::invalid_argument("unknown synth scale '" + scale + "' for world v1 (small or full)");
  }
  return c;
}

void parallel_items(int64_t n, int threads, const std::function<void(int64_t)>& f) {
  std::atomic<int64_t> next{0};
  std::exception_ptr error;
  std::mutex mu;
  auto work = [&] {
    for (int64_t i; (i = next.fetch_add(1)) < n;) {
      try {
        f(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!error) error = std::current_exception();
        next = n;  // stop handing out work
      }
    }
  };
  // The calling thread works too, so at most min(threads, n) - 1 helpers, and
  // never more than util::kMaxThreads in all. The output does not depend on
  // the count, so when the system refuses a thread the ones started finish.
  const int64_t helpers = std::min<int64_t>(util::clamp_thread_count(threads), n) - 1;
  std::vector<std::thread> pool;
  try {
    for (int64_t t = 0; t < helpers; ++t) pool.emplace_back(work);
  } catch (const std::system_error&) {
  }
  work();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

std::string encode_jpeg(const cv::Mat& bgr) {
  std::vector<uint8_t> buf;
  if (!cv::imencode(".jpg", bgr, buf, {cv::IMWRITE_JPEG_QUALITY, 92})) throw DataError("synth: JPEG encoding failed");
  return std::string(buf.begin(), buf.end());
}

void write_bytes(const std::string& path, const std::string& bytes, std::atomic<int64_t>& written) {
  if (util::write_file_if_changed(path, bytes)) ++written;
}

void write_jpeg(const std::string& path, const cv::Mat& bgr, std::atomic<int64_t>& written) {
  write_bytes(path, encode_jpeg(bgr), written);
}

int target_id_of(const ClassRemap& remap, int cls) {
  const SynthClass& c = synth_classes()[static_cast<size_t>(cls)];
  if (c.distractor) return -1;
  for (const auto& name : c.display_names)
    if (!remap.find(name)) throw DataError("synth: display name '" + name + "' is not in the remap table");
  return remap.find(c.display_names[0])->target_id;
}

namespace {

// One fake MID per display name, clearly not a real Knowledge Graph id.
std::string mid_of(int cls, int display) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "/m/auxft_synth_%d_%d", cls, display);
  return buf;
}

std::string image_id(uint64_t seed, int split_code, int64_t i) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%016llx",
                static_cast<unsigned long long>(mix_seed(mix_seed(seed ^ 0x1D5EEDull, static_cast<uint64_t>(split_code)),
                                                         static_cast<uint64_t>(i))));
  return buf;
}

std::string fmt6(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6f", v);
  return buf;
}

struct ImageResult {
  std::string rows;
  SynthSplitTruth truth;
};

ImageResult render_oi_image(const SynthOptions& opt, const ScaleConfig& sc, const ClassRemap& remap,
                            const std::string& dir, const std::string& id, int split_code, int64_t index,
                            std::atomic<int64_t>& written) {
  Generator g(mix_seed(mix_seed(opt.seed, 0x0100ull + static_cast<uint64_t>(split_code)), static_cast<uint64_t>(index)));
  const auto [w, h] = sc.sizes[g.randint(sc.sizes.size())];
  SceneSpec spec;
  spec.world = sc.world;
  spec.width = w, spec.height = h;
  spec.min_size = sc.oi_min, spec.max_size = sc.oi_max;
  const int n_obj = g.uniform() < 0.05 ? 0 : 1 + static_cast<int>(g.randint(5));
  for (int k = 0; k < n_obj; ++k) {
    ObjectRequest r;
    r.cls = g.uniform() < 0.1 ? kNumCoarse : static_cast<int>(g.randint(kNumCoarse));  // kNumCoarse = the cone
    r.instance = static_cast<int>(g.randint(static_cast<uint64_t>(sc.instance_pool)));
    r.display = static_cast<int>(g.randint(synth_classes()[static_cast<size_t>(r.cls)].display_names.size()));
    spec.objects.push_back(r);
  }
  spec.posters = g.uniform() < 0.15 ? 1 : 0;
  const double lr = g.uniform();
  const Lighting light = lr < 0.7 ? Lighting::kNormal : lr < 0.85 ? Lighting::kLight : Lighting::kDark;
  Scene scene = compose_scene(spec, opt.seed, g);
  apply_lighting(scene.image, light, g);
  write_jpeg(dir + "/" + id + ".jpg", scene.image, written);

  ImageResult res;
  res.truth.per_class.assign(static_cast<size_t>(remap.num_classes()), 0);
  res.truth.images = 1;
  bool kept_any = false;
  for (const PlacedObject& p : scene.objects) {
    // Unknown (-1) IsDepiction on some real objects: the importer keeps those.
    const std::string dep = p.depiction ? "1" : (g.uniform() < 0.05 ? "-1" : "0");
    res.rows += id + ",xclick," + mid_of(p.req.cls, p.req.display) + ",1," + fmt6(p.box.x / w) + "," +
                fmt6((p.box.x + p.box.width) / w) + "," + fmt6(p.box.y / h) + "," + fmt6((p.box.y + p.box.height) / h) +
                "," + (p.occluded ? "1" : "0") + "," + (p.truncated ? "1" : "0") + ",0," + dep + ",0\n";
    ++res.truth.rows;
    const int tid = target_id_of(remap, p.req.cls);
    if (p.depiction) ++res.truth.depiction_rows;
    else if (tid < 0) ++res.truth.distractor_rows;
    else {
      ++res.truth.per_class[static_cast<size_t>(tid)];
      kept_any = true;
    }
  }
  res.truth.images_with_boxes = kept_any ? 1 : 0;
  return res;
}

void write_ground_truth(const std::string& path, const SynthOptions& opt, const SynthReport& rep) {
  nlohmann::ordered_json j;
  j["generator"] = "auxft data synth";
  j["seed"] = opt.seed;
  j["scale"] = opt.scale;
  j["world"] = opt.world;
  j["note"] = "boxes the importer must produce per AuXFT class: IsDepiction == 1 rows and classes outside the remap table excluded";
  j["names"] = rep.target_names;
  for (const auto& s : rep.splits) {
    nlohmann::ordered_json sj;
    sj["images"] = s.images;
    sj["images_with_boxes"] = s.images_with_boxes;
    sj["rows"] = s.rows;
    sj["depiction_rows"] = s.depiction_rows;
    sj["distractor_rows"] = s.distractor_rows;
    sj["boxes_per_class"] = s.per_class;
    j["splits"][s.split] = sj;
  }
  util::write_file_if_changed(path, j.dump(2) + "\n");
}

}  // namespace
}  // namespace synth

SynthReport generate_synth(const SynthOptions& opt) {
  using namespace synth;
  if (opt.out.empty()) throw std::invalid_argument("synth: no output folder");
  ScaleConfig sc = scale_config(opt.scale, opt.world);
  if (opt.train_images >= 0) sc.train = opt.train_images;
  if (opt.val_images >= 0) sc.validation = opt.val_images;
  if (opt.test_images >= 0) sc.test = opt.test_images;
  const ClassRemap remap = ClassRemap::load(opt.remap.empty() ? find_table(kRemapTableName) : opt.remap);
  for (int c = 0; c < static_cast<int>(synth_classes().size()); ++c) target_id_of(remap, c);  // names all known
  const int threads = util::checked_thread_count(opt.threads, "synth: threads") > 0
                          ? opt.threads
                          : util::clamp_thread_count(std::thread::hardware_concurrency());
  std::atomic<int64_t> written{0};

  SynthReport rep;
  rep.target_names = remap.names();
  rep.openimages_dir = (fs::path(opt.out) / "openimages").string();
  const std::string oi = rep.openimages_dir;
  fs::create_directories(oi);

  std::string desc = "LabelName,DisplayName\n";
  for (int c = 0; c < static_cast<int>(synth_classes().size()); ++c)
    for (int d = 0; d < static_cast<int>(synth_classes()[static_cast<size_t>(c)].display_names.size()); ++d)
      desc += mid_of(c, d) + ",\"" + synth_classes()[static_cast<size_t>(c)].display_names[static_cast<size_t>(d)] + "\"\n";
  if (util::write_file_if_changed(oi + "/oidv6-class-descriptions.csv", desc)) ++written;

  struct SplitDef { const char* name; const char* csv; int count; };
  const SplitDef defs[] = {{"train", "oidv6-train-annotations-bbox.csv", sc.train},
                           {"validation", "validation-annotations-bbox.csv", sc.validation},
                           {"test", "test-annotations-bbox.csv", sc.test}};
  std::set<std::string> all_ids;
  for (int s = 0; s < 3; ++s) {
    const SplitDef& d = defs[s];
    if (d.count <= 0) continue;
    const std::string dir = oi + "/" + d.name;
    fs::create_directories(dir);
    std::vector<std::string> ids(static_cast<size_t>(d.count));
    for (int i = 0; i < d.count; ++i) {
      ids[static_cast<size_t>(i)] = image_id(opt.seed, s, i);
      if (!all_ids.insert(ids[static_cast<size_t>(i)]).second) throw DataError("synth: ImageID collision");
    }
    std::vector<ImageResult> results(static_cast<size_t>(d.count));
    Progress bar(std::string("synth ") + d.name, d.count, "", opt.quiet ? nullptr : stderr);
    std::atomic<int64_t> done{0};
    std::mutex bar_mu;
    parallel_items(d.count, threads, [&](int64_t i) {
      results[static_cast<size_t>(i)] = render_oi_image(opt, sc, remap, dir, ids[static_cast<size_t>(i)], s, i, written);
      const int64_t n = ++done;
      std::lock_guard<std::mutex> lock(bar_mu);
      bar.update(n);
    });
    bar.finish();
    SynthSplitTruth truth;
    truth.split = d.name;
    truth.per_class.assign(static_cast<size_t>(remap.num_classes()), 0);
    std::string csv = "ImageID,Source,LabelName,Confidence,XMin,XMax,YMin,YMax,IsOccluded,IsTruncated,IsGroupOf,IsDepiction,IsInside\n";
    for (const auto& r : results) {
      csv += r.rows;
      truth.images += r.truth.images;
      truth.images_with_boxes += r.truth.images_with_boxes;
      truth.rows += r.truth.rows;
      truth.depiction_rows += r.truth.depiction_rows;
      truth.distractor_rows += r.truth.distractor_rows;
      for (size_t c = 0; c < truth.per_class.size(); ++c) truth.per_class[c] += r.truth.per_class[c];
    }
    if (util::write_file_if_changed(oi + "/" + d.csv, csv)) ++written;
    rep.splits.push_back(std::move(truth));
  }
  write_ground_truth(oi + "/ground_truth.json", opt, rep);

  if (opt.write_pod) {
    rep.pod_dir = (fs::path(opt.out) / "pod").string();
    generate_pod(opt, sc, remap, rep.pod_dir, threads, written, rep);
  }
  rep.files_written = written.load();
  return rep;
}

std::vector<SynthSplitTruth> read_synth_ground_truth(const std::string& path) {
  const auto j = nlohmann::json::parse(read_text_file(path));
  std::vector<SynthSplitTruth> out;
  for (const auto& [name, sj] : j.at("splits").items()) {
    SynthSplitTruth t;
    t.split = name;
    t.images = sj.at("images");
    t.images_with_boxes = sj.at("images_with_boxes");
    t.rows = sj.at("rows");
    t.depiction_rows = sj.at("depiction_rows");
    t.distractor_rows = sj.at("distractor_rows");
    t.per_class = sj.at("boxes_per_class").get<std::vector<int64_t>>();
    out.push_back(std::move(t));
  }
  return out;
}

}  // namespace auxft::datasets
