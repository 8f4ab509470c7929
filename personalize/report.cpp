// Table I-style report (see report.h).
#include "personalize/report.h"

#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <stdexcept>

namespace auxft::personalize {
namespace {

std::string fmt(const char* f, double a, double b = 0) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}

std::string pad(const std::string& s, size_t w) { return s.size() >= w ? s : s + std::string(w - s.size(), ' '); }

bool any_r2(const std::vector<ReportRow>& rows) {
  for (const ReportRow& r : rows)
    if (r.r2_in || r.r2_heldout) return true;
  return false;
}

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
  std::vector<std::string> head{"features", "model", "learner", "shots", "coarse", "dim", "episodes", "mAP50-95",
                                "mAP50", "acc %", "ms/im query", "ms/im enroll", "peak MiB", "size MB"};
  const size_t gt_col = 10;  // after acc %
  if (gt) head.insert(head.begin() + gt_col, "gt-top1 %");
  std::vector<std::vector<std::string>> cells{head};
  for (const ReportRow& r : rows) {
    const EpisodicSummary& s = r.summary;
    const std::string size = fmt("%.1f", r.size_mb) + (r.size_note.empty() ? "" : " " + r.size_note);
    if (r.is_upper_limit()) {  // one non-episodic pass: no learner, support or spread
      cells.push_back({r.features, r.model, "-", "-", "-", "-", "-", fmt("%.1f", s.map50_95.mean),
                       fmt("%.1f", s.map50.mean), fmt("%.1f", s.accuracy.mean), fmt("%.1f", s.ms_query.mean), "-",
                       fmt("%.1f", r.peak_mib), size});
      if (gt) cells.back().insert(cells.back().begin() + gt_col, "-");
      continue;
    }
    cells.push_back({r.features, r.model, r.learner, std::to_string(r.shots), r.coarse ? "on" : "off",
                     std::to_string(r.dim), std::to_string(s.episodes.size()),
                     fmt("%.1f ± %.1f", s.map50_95.mean, s.map50_95.std), fmt("%.1f ± %.1f", s.map50.mean, s.map50.std),
                     fmt("%.1f ± %.1f", s.accuracy.mean, s.accuracy.std),
                     fmt("%.1f ± %.1f", s.ms_query.mean, s.ms_query.std),
                     fmt("%.1f ± %.1f", s.ms_enroll.mean, s.ms_enroll.std), fmt("%.1f", r.peak_mib), size});
    if (gt)
      cells.back().insert(cells.back().begin() + gt_col,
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
  const bool gt = any_gt_top1(rows), r2 = any_r2(rows);
  std::ostringstream out;
  out << "features,model,learner,shots,coarse,dim,episodes,map50_95_mean,map50_95_std,map50_mean,map50_std,acc_mean,"
         "acc_std,"
      << (gt ? "gt_top1_mean,gt_top1_std," : "")
      << "ms_query_mean,ms_query_std,ms_enroll_mean,ms_enroll_std,peak_mib,size_mb" << (r2 ? ",r2_in,r2_heldout" : "")
      << "\n";
  for (const ReportRow& r : rows) {
    const EpisodicSummary& s = r.summary;
    const bool ul = r.is_upper_limit();  // no learner, shots, coarse setting or dim
    char buf[512];
    std::snprintf(buf, sizeof buf, "%s,%s,%s,%s,%s,%s,%zu,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,", r.features.c_str(),
                  r.model.c_str(), ul ? "" : r.learner.c_str(), ul ? "" : std::to_string(r.shots).c_str(),
                  ul ? "" : (r.coarse ? "1" : "0"), ul ? "" : std::to_string(r.dim).c_str(), s.episodes.size(),
                  s.map50_95.mean, s.map50_95.std, s.map50.mean, s.map50.std, s.accuracy.mean, s.accuracy.std);
    out << buf;
    if (gt) out << (s.query_gt_boxes ? fmt("%.4f,", s.gt_top1.mean) + fmt("%.4f,", s.gt_top1.std) : ",,");
    std::snprintf(buf, sizeof buf, "%.3f,%.3f,%.3f,%.3f,%.1f,%.3f", s.ms_query.mean, s.ms_query.std, s.ms_enroll.mean,
                  s.ms_enroll.std, r.peak_mib, r.size_mb);
    out << buf;
    if (r2) out << "," << (r.r2_in ? fmt("%.6f", *r.r2_in) : "") << "," << (r.r2_heldout ? fmt("%.6f", *r.r2_heldout) : "");
    out << "\n";
  }
  return out.str();
}

std::vector<RelativeRow> relative_rows(const std::vector<ReportRow>& rows) {
  auto ratio = [](double a, double b) { return b != 0 ? 100.0 * a / b : std::nan(""); };
  std::vector<RelativeRow> out;
  for (const char* against : {"last", "oracle-single"})
    for (const ReportRow& a : rows) {
      if (a.features != "auxft") continue;
      for (const ReportRow& b : rows) {
        if (b.features != against || b.learner != a.learner || b.shots != a.shots || b.coarse != a.coarse) continue;
        const EpisodicSummary &sa = a.summary, &sb = b.summary;
        RelativeRow r{against, a.learner, a.shots, ratio(sa.map50_95.mean, sb.map50_95.mean),
                      ratio(sa.map50.mean, sb.map50.mean), ratio(sa.accuracy.mean, sb.accuracy.mean), std::nullopt};
        if (sa.query_gt_boxes && sb.query_gt_boxes) r.gt_top1 = ratio(sa.gt_top1.mean, sb.gt_top1.mean);
        out.push_back(r);
      }
    }
  return out;
}

std::string format_relative(const std::vector<RelativeRow>& rel) {
  if (rel.empty()) return "";
  auto pct = [](double v) { return std::isnan(v) ? std::string("-") : fmt("%.1f%%", v); };
  std::ostringstream out;
  out << "AuXFT relative to (100 x auxft / row, same learner and shots; - where the row is 0):\n";
  for (const RelativeRow& r : rel) {
    const std::string name = r.against == "last" ? "rel. baseline (last)" : "rel. oracle (" + r.against + ")";
    out << "  " << pad(name, 28) << pad(r.learner, 13) << pad(std::to_string(r.shots) + "-shot", 8)
        << "mAP50-95 " << pad(pct(r.map50_95), 9) << "mAP50 " << pad(pct(r.map50), 9) << "acc " << pct(r.accuracy);
    if (r.gt_top1) out << "  gt-top1 " << pct(*r.gt_top1);
    out << "\n";
  }
  return out.str();
}

std::string format_table_csv(const std::vector<ReportRow>& rows, int seed) {
  std::vector<int> shots;
  std::set<std::pair<std::string, int>> seen;
  for (const ReportRow& r : rows) {
    if (r.is_upper_limit()) continue;
    if (!seen.insert({r.features, r.shots}).second)
      throw std::invalid_argument("--table-csv: two rows for features " + r.features + " at " +
                                  std::to_string(r.shots) + " shots (learner " + r.learner +
                                  "): the table has no learner column, give one --learner");
    if (std::find(shots.begin(), shots.end(), r.shots) == shots.end()) shots.push_back(r.shots);
  }
  std::ostringstream out;
  out << "row,model,seed,shots,gt_acc,acc,map50_95,map50\n";
  auto line = [&](const ReportRow& r, int n) {
    const EpisodicSummary& s = r.summary;
    const std::string gt = !r.is_upper_limit() && s.query_gt_boxes ? fmt("%.4f", s.gt_top1.mean) : "";
    out << r.features << ',' << r.model << ',' << seed << ',' << n << ',' << gt << ',' << fmt("%.4f", s.accuracy.mean)
        << ',' << fmt("%.4f", s.map50_95.mean) << ',' << fmt("%.4f", s.map50.mean) << "\n";
  };
  for (const ReportRow& r : rows)
    if (!r.is_upper_limit()) line(r, r.shots);
  for (const ReportRow& r : rows)
    if (r.is_upper_limit())
      for (int n : shots) line(r, n);
  return out.str();
}

}  // namespace auxft::personalize
