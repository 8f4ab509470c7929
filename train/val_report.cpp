#include "train/val_report.h"

#include <charconv>
#include <cmath>
#include <numeric>

#include "util/atomic_file.h"

namespace auxft::train {
namespace {

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
      continue;
    }
    out += c;
  }
  return out + "\"";
}

std::string json_number(double v) { return std::isfinite(v) ? shortest(v) : "null"; }

std::string json_row(const ValRow& r) {
  std::string s = "{\"name\": " + json_string(r.name);
  if (r.cls >= 0) s += ", \"class\": " + std::to_string(r.cls);
  s += ", \"images\": " + std::to_string(r.images) + ", \"instances\": " + std::to_string(r.instances);
  s += ", \"precision\": " + json_number(r.precision) + ", \"recall\": " + json_number(r.recall);
  s += ", \"mAP50\": " + json_number(r.map50) + ", \"mAP50-95\": " + json_number(r.map50_95) + "}";
  return s;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

}  // namespace

std::string shortest(double v) {
  if (std::isnan(v)) return "nan";
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

std::vector<ValRow> val_rows(const ApResult& r, const Validator& v) {
  std::vector<ValRow> rows;
  ValRow all{"all", -1, v.num_images(), std::accumulate(r.instances.begin(), r.instances.end(), int64_t{0}),
             r.mp, r.mr, r.map50, r.map50_95};
  rows.push_back(all);
  for (size_t i = 0; i < r.classes.size(); ++i) {
    const int64_t c = r.classes[i];
    double ap = 0;
    for (double a : r.ap[i]) ap += a;
    const std::string name = c < static_cast<int64_t>(v.names().size()) ? v.names()[c] : "class" + std::to_string(c);
    rows.push_back({name, c, v.images_with_class(c), r.instances[i], r.precision[i], r.recall[i], r.ap[i][0],
                    ap / kIouThresholds});
  }
  return rows;
}

void print_val_table(std::FILE* out, const std::vector<ValRow>& rows, bool per_class) {
  std::fprintf(out, "%22s%11s%11s%11s%11s%11s%11s\n", "Class", "Images", "Instances", "Box(P", "R", "mAP50",
               "mAP50-95)");
  for (size_t i = 0; i < rows.size() && (per_class || i == 0); ++i) {
    const ValRow& r = rows[i];
    std::fprintf(out, "%22s%11lld%11lld%11.3g%11.3g%11.3g%11.3g\n", r.name.c_str(), static_cast<long long>(r.images),
                 static_cast<long long>(r.instances), r.precision, r.recall, r.map50, r.map50_95);
  }
}

void write_val_metrics(const std::filesystem::path& dir, const std::vector<ValRow>& rows,
                       const std::map<std::string, double>& extra) {
  std::string json = "{\n  \"all\": " + json_row(rows.at(0)) + ",\n  \"classes\": [";
  for (size_t i = 1; i < rows.size(); ++i) json += (i > 1 ? ",\n    " : "\n    ") + json_row(rows[i]);
  json += rows.size() > 1 ? "\n  ]" : "]";
  for (const auto& [k, v] : extra) json += ",\n  " + json_string(k) + ": " + json_number(v);
  json += "\n}\n";
  util::write_file_atomic((dir / "metrics.json").string(), json);
  std::string csv = "class,name,images,instances,precision,recall,mAP50,mAP50-95\n";
  for (const ValRow& r : rows)
    csv += (r.cls >= 0 ? std::to_string(r.cls) : std::string("all")) + "," + csv_field(r.name) + "," +
           std::to_string(r.images) + "," + std::to_string(r.instances) + "," + shortest(r.precision) + "," +
           shortest(r.recall) + "," + shortest(r.map50) + "," + shortest(r.map50_95) + "\n";
  util::write_file_atomic((dir / "metrics.csv").string(), csv);
}

}  // namespace auxft::train
