// Table I-style report (see report.h).
#include "personalize/report.h"

#include <sys/resource.h>

#include <cstdio>
#include <sstream>

namespace auxft::personalize {
namespace {

std::string fmt(const char* f, double a, double b = 0) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}

std::string pad(const std::string& s, size_t w) { return s.size() >= w ? s : s + std::string(w - s.size(), ' '); }

// --query-gt-boxes: the gt-top1 column is there when any row has it.
bool any_gt_top1(const std::vector<ReportRow>& rows) {
  for (const ReportRow& r : rows)
    if (r.summary.query_gt_boxes) return true;
  return false;
}

}  // namespace

double peak_rss_mib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

std::string format_table(const std::vector<ReportRow>& rows, const std::string& title) {
  const bool gt = any_gt_top1(rows);
  std::vector<std::string> head{"features", "learner", "shots", "coarse", "dim", "episodes", "mAP50-95",
                                "mAP50", "acc %", "ms/im query", "ms/im enroll", "peak MiB", "size MB"};
  if (gt) head.insert(head.begin() + 9, "gt-top1 %");
  std::vector<std::vector<std::string>> cells{head};
  for (const ReportRow& r : rows) {
    const EpisodicSummary& s = r.summary;
    cells.push_back({r.features, r.learner, std::to_string(r.shots), r.coarse ? "on" : "off", std::to_string(r.dim),
                     std::to_string(s.episodes.size()), fmt("%.1f ± %.1f", s.map50_95.mean, s.map50_95.std),
                     fmt("%.1f ± %.1f", s.map50.mean, s.map50.std), fmt("%.1f ± %.1f", s.accuracy.mean, s.accuracy.std),
                     fmt("%.1f ± %.1f", s.ms_query.mean, s.ms_query.std),
                     fmt("%.1f ± %.1f", s.ms_enroll.mean, s.ms_enroll.std), fmt("%.1f", r.peak_mib),
                     fmt("%.1f", r.size_mb) + (r.size_note.empty() ? "" : " " + r.size_note)});
    if (gt)
      cells.back().insert(cells.back().begin() + 9,
                          s.query_gt_boxes ? fmt("%.1f ± %.1f", s.gt_top1.mean, s.gt_top1.std) : std::string("-"));
  }
  std::vector<size_t> w(head.size(), 0);
  for (const auto& row : cells)
    for (size_t i = 0; i < row.size(); ++i) {
      // "±" is 2 bytes in UTF-8 but one column wide.
      size_t len = row[i].size();
      if (row[i].find("±") != std::string::npos) len -= 1;
      w[i] = std::max(w[i], len);
    }
  std::ostringstream out;
  out << title << "\n";
  for (size_t r = 0; r < cells.size(); ++r) {
    for (size_t i = 0; i < cells[r].size(); ++i) {
      const size_t extra = cells[r][i].find("±") != std::string::npos ? 1 : 0;
      out << pad(cells[r][i], w[i] + extra) << (i + 1 < cells[r].size() ? "  " : "");
    }
    out << "\n";
    if (r == 0) {
      size_t total = 0;
      for (size_t x : w) total += x + 2;
      out << std::string(total - 2, '-') << "\n";
    }
  }
  return out.str();
}

std::string format_csv(const std::vector<ReportRow>& rows) {
  const bool gt = any_gt_top1(rows);
  std::ostringstream out;
  out << "features,learner,shots,coarse,dim,episodes,map50_95_mean,map50_95_std,map50_mean,map50_std,acc_mean,acc_std,"
      << (gt ? "gt_top1_mean,gt_top1_std," : "")
      << "ms_query_mean,ms_query_std,ms_enroll_mean,ms_enroll_std,peak_mib,size_mb\n";
  for (const ReportRow& r : rows) {
    const EpisodicSummary& s = r.summary;
    char buf[512];
    std::snprintf(buf, sizeof buf, "%s,%s,%d,%d,%lld,%zu,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,", r.features.c_str(),
                  r.learner.c_str(), r.shots, r.coarse ? 1 : 0, static_cast<long long>(r.dim), s.episodes.size(),
                  s.map50_95.mean, s.map50_95.std, s.map50.mean, s.map50.std, s.accuracy.mean, s.accuracy.std);
    out << buf;
    if (gt) {
      if (s.query_gt_boxes)
        std::snprintf(buf, sizeof buf, "%.4f,%.4f,", s.gt_top1.mean, s.gt_top1.std);
      else
        std::snprintf(buf, sizeof buf, ",,");
      out << buf;
    }
    std::snprintf(buf, sizeof buf, "%.3f,%.3f,%.3f,%.3f,%.1f,%.3f\n", s.ms_query.mean, s.ms_query.std,
                  s.ms_enroll.mean, s.ms_enroll.std, r.peak_mib, r.size_mb);
    out << buf;
  }
  return out.str();
}

}  // namespace auxft::personalize
